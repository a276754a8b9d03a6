"""Conversion of user input (scalars, sequences, arrays) into validated plain values.

Every function names the field it checks, so that the error says what to fix, and every one
applies the same rule to what counts as a number (:func:`real`): Python ``int`` and ``float``,
NumPy integer and floating scalars, and lists, tuples and arrays of them (anything with
``__array__`` of such a dtype too). Refused, each with :class:`avservo.ConfigError`: ``bool``,
complex numbers (also NumPy's, even with a zero imaginary part), strings, ``Decimal`` and other
number types, ``None``, iterators and generators (use a list), and integers too large for a
float. A bad value never escapes as a builtin exception.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from ._errors import ConfigError

if TYPE_CHECKING:  # pragma: no cover
    from .ranges import Range

_REAL_KINDS = "iuf"  # numpy dtype kinds of real numbers (signed, unsigned, floating)
_MAX_DEPTH = 8  # no avservo field nests deeper; deeper is a wrong shape


def _fail(field: str, expected: str, got: Any, why: str | None = None) -> ConfigError:
    try:
        got_s = repr(got)
    except Exception:  # a user object whose repr fails
        got_s = f"a {type(got).__name__}"
    if len(got_s) > 120:
        got_s = got_s[:117] + "..."
    tail = f" ({why})" if why else ""
    return ConfigError(f"invalid {field}: expected {expected}, got {got_s}{tail}", field, expected)


def _refusal(value: Any, depth: int = 0) -> str | None:
    """Why ``value`` is not a real number or a nested sequence or array of them (None if it is)."""
    t = type(value)
    if t is float or t is np.ndarray and value.dtype.kind in _REAL_KINDS:  # the common cases
        return None
    if (t is list or t is tuple) and all(type(x) is float for x in value):
        return None
    if isinstance(value, (bool, np.bool_)):
        return "a bool is not a number"
    if isinstance(value, (float, np.integer, np.floating)):
        return None
    if isinstance(value, int):
        try:
            float(value)
        except OverflowError:
            return "an integer too large for a float"
        return None
    if isinstance(value, (complex, np.complexfloating)):
        return "a complex number, not a real one"
    if isinstance(value, (str, bytes)):
        return "a string is not a number"
    if value is None:
        return "None is not a number"
    if depth >= _MAX_DEPTH:
        return "nested too deeply"
    if isinstance(value, np.ndarray):
        kind = value.dtype.kind
        if kind in _REAL_KINDS:
            return None
        if kind == "O":
            for x in value.flat:
                why = _refusal(x, depth + 1)
                if why:
                    return why
            return None
        return {"b": "a bool array", "c": "a complex array, not a real one"}.get(
            kind, f"an array of dtype {value.dtype}"
        )
    if isinstance(value, Sequence):  # list, tuple, range, ...; str and bytes are refused above
        for x in value:
            why = _refusal(x, depth + 1)
            if why:
                return why
        return None
    if isinstance(value, Iterator):
        return "an iterator or generator; give a list or an array"
    if hasattr(value, "__array__"):  # pandas, xarray, array-likes of other libraries
        try:
            a = np.asarray(value)
        except Exception:
            return f"a {type(value).__name__} that numpy cannot read"
        return _refusal(a, depth + 1) if isinstance(a, np.ndarray) else f"a {type(value).__name__}"
    t = type(value)
    name = t.__qualname__ if t.__module__ == "builtins" else f"{t.__module__}.{t.__qualname__}"
    return f"a value of type {name}, not a number"


def real(value: Any, field: str, expected: str) -> np.ndarray:
    """``value`` as a float64 array of any shape (0-d for a scalar), after the number rule of
    the module; finiteness and shape are the caller's to check."""
    why = _refusal(value)
    if why:
        raise _fail(field, expected, value, why)
    try:
        if getattr(value, "dtype", None) == np.longdouble:
            with np.errstate(over="ignore"):  # beyond float64 it becomes inf: refused as not finite
                return np.asarray(value, dtype=float)
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):  # ragged nesting
        raise _fail(field, expected, value, "not a regular array") from None


def _bound_text(positive: bool, nonneg: bool, inf_ok: bool) -> str:
    return (" > 0" if positive else " >= 0" if nonneg else "") + (" or inf" if inf_ok else "")


def _check_values(
    a: np.ndarray, field: str, expected: str, value: Any, positive: bool, nonneg: bool, inf_ok: bool
) -> None:
    ok = np.isfinite(a) | (a == math.inf) if inf_ok else np.isfinite(a)
    if not ok.all() or positive and (a <= 0).any() or nonneg and (a < 0).any():
        raise _fail(field, expected, value)


def _plain(
    value: list[Any] | tuple[Any, ...], positive: bool, nonneg: bool, inf_ok: bool, within: Range | None
) -> bool:
    """Whether a list or tuple holds Python floats only, each finite (or +inf with ``inf_ok``),
    > 0 with ``positive``, >= 0 with ``nonneg`` and in ``within``: what :func:`vector` accepts
    as it is."""
    for x in value:
        if type(x) is not float or not (math.isfinite(x) or inf_ok and x == math.inf):
            return False
        if positive and x <= 0 or nonneg and x < 0 or within is not None and not within.contains(x):
            return False
    return True


def _within_text(within: Range | None, each: bool = False) -> str:
    if within is None:
        return ""
    return (", each " if each else ", ") + within.text()


def scalar(
    value: Any,
    field: str,
    *,
    positive: bool = False,
    nonneg: bool = False,
    inf_ok: bool = False,
    within: Range | None = None,
) -> float:
    """A finite float (optionally > 0 or >= 0; ``inf_ok`` also lets +inf through), in the range
    ``within`` (one of :mod:`avservo.ranges`) when given."""

    def expected() -> str:
        head = "a number" if inf_ok else "a finite number"
        return head + _bound_text(positive, nonneg, inf_ok) + _within_text(within)

    if type(value) is float:  # the common case, without numpy
        v = value
    else:
        a = real(value, field, expected())
        if a.ndim != 0:
            raise _fail(field, expected(), value, "not a single number")
        v = float(a)
    if not (math.isfinite(v) or inf_ok and v == math.inf) or positive and v <= 0 or nonneg and v < 0:
        raise _fail(field, expected(), value)
    if within is not None and not within.contains(np.float64(v)):
        raise _fail(field, expected(), value)
    return v


def vector(
    value: Any,
    n: int | None,
    field: str,
    *,
    positive: bool = False,
    nonneg: bool = False,
    inf_ok: bool = False,
    broadcast: bool = False,
    expected: str | None = None,
    within: Range | None = None,
) -> list[float]:
    """A list of n finite floats (any length if n is None). ``broadcast``: a single number
    stands for n equal entries; ``inf_ok``: +inf entries are allowed; ``within``: every entry
    in this range (one of :mod:`avservo.ranges`)."""
    if (
        type(value) in (list, tuple)
        and (n is None or len(value) == n)
        and _plain(value, positive, nonneg, inf_ok, within)
    ):
        return list(value)  # the common case, without numpy (any failure takes the path below)
    if expected is None:
        count = f"{n} " if n is not None else ""
        fin = "" if inf_ok else "finite "
        one = "a number or " if broadcast else ""
        expected = f"{one}a vector of {count}{fin}numbers" + _bound_text(positive, nonneg, inf_ok)
    expected += _within_text(within, each=True)
    a = real(value, field, expected)
    if broadcast and a.ndim == 0 and n is not None:
        a = np.full(n, float(a))
    if a.ndim != 1 or (n is not None and a.shape != (n,)):
        raise _fail(field, expected, f"shape {a.shape}" if a.ndim else value)
    _check_values(a, field, expected, value, positive, nonneg, inf_ok)
    if within is not None and not within.contains(a):
        raise _fail(field, expected, value)
    return a.tolist()


def array(
    value: Any, shape: tuple[int, ...], field: str, expected: str | None = None, within: Range | None = None
) -> np.ndarray:
    """A float64 array of exactly this shape, every entry finite (and in ``within``)."""
    expected = (expected or f"an array of shape {shape} of finite numbers") + _within_text(within, each=True)
    a = real(value, field, expected)
    if a.shape != shape:
        raise _fail(field, expected, f"shape {a.shape}" if a.ndim else value)
    if not np.all(np.isfinite(a)) or within is not None and not within.contains(a):
        raise _fail(field, expected, value)
    return a


def integer(
    value: Any, field: str, *, lo: int | None = None, hi: int | None = None, expected: str | None = None
) -> int:
    """A Python or NumPy integer (not a bool, not a float) in [lo, hi]."""
    if expected is None:
        if lo is not None and hi is not None:
            expected = f"an integer in {lo}..{hi}"
        elif lo is not None:
            expected = f"an integer >= {lo}"
        else:
            expected = "an integer"
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise _fail(field, expected, value, _refusal(value) or "not an integer")
    v = int(value)
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        raise _fail(field, expected, value)
    return v


def boolean(value: Any, field: str) -> bool:
    """True or False (a Python or NumPy bool; 0 and 1 are not accepted)."""
    if not isinstance(value, (bool, np.bool_)):
        raise _fail(field, "True or False", value)
    return bool(value)


def gain(value: Any, n: int, field: str, *, zero_ok: bool = False) -> list[list[float]]:
    """A gain given as a scalar (times I), a vector of n diagonal entries, or an n x n matrix,
    every nonzero entry within :data:`avservo.ranges.GAIN` in magnitude.

    Returns the full matrix; symmetry and positive definiteness are checked here too.
    ``zero_ok``: the number 0 means "off" and gives the zero matrix.
    """
    from . import ranges

    # the common cases, without numpy: a number, or n diagonal entries, each > 0 in range
    if type(value) is float and value > 0 and ranges.GAIN.contains(value):
        return [[value if i == j else 0.0 for j in range(n)] for i in range(n)]
    if type(value) in (list, tuple) and len(value) == n and _plain(value, True, False, False, ranges.GAIN):
        return [[value[i] if i == j else 0.0 for j in range(n)] for i in range(n)]
    expected = f"a scalar, a vector of {n} diagonal entries, or a symmetric positive definite {n}x{n} matrix"
    if zero_ok:
        expected = "0 (off), " + expected
    expected += f", its entries {ranges.GAIN.text()} in magnitude"
    a = real(value, field, expected)
    if not np.isfinite(a).all() or not ranges.GAIN.contains_magnitudes(a):
        raise _fail(field, expected, value)
    if a.ndim == 0:
        if zero_ok and float(a) == 0.0:
            return np.zeros((n, n)).tolist()
        m = float(a) * np.eye(n)
    elif a.shape == (n,):
        m = np.diag(a)
    elif a.shape == (n, n):
        m = a
    else:
        raise _fail(field, expected, f"shape {a.shape}")
    if not np.all(np.isfinite(m)):
        raise _fail(field, expected, value)
    if np.abs(m - m.T).max() > 1e-12 * max(np.abs(m).max(), 1e-300):
        raise _fail(field, expected, "a matrix that is not symmetric")
    try:
        np.linalg.cholesky(m)
    except np.linalg.LinAlgError:
        raise _fail(field, expected, "a matrix that is not positive definite" if a.ndim else value) from None
    return m.tolist()


#: Largest ``record_every`` (the cores take it as a 64-bit integer).
MAX_RECORD_EVERY = 2**63 - 1


def ramp(value: Any, fld: str) -> tuple[float, float, float]:
    """A gains' ``ramp`` (None or ``(start, end, share)``) as the core's triple."""
    if value is None:
        return (0.0, 0.0, 1.0)
    expected = "None or (start, end, share): 0 <= start <= end (s), 0 < share <= 1"
    a = real(value, fld, expected)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise _fail(fld, expected, value)
    start, end, share = (float(v) for v in a)
    if not (0.0 <= start <= end and 0.0 < share <= 1.0):
        raise _fail(fld, expected, value)
    return (start, end, share)


def depth_velocity(value: Any, field: str) -> bool:
    """A gains' ``depth_velocity`` ("measured" or "desired") as the core's flag."""
    if value not in ("measured", "desired") or not isinstance(value, str):
        raise _fail(field, "'measured' (the paper's (23)) or 'desired' (xd_d in Y_z)", value)
    return value == "desired"


def composite_weight(value: Any, field: str) -> float:
    """A gains' ``composite`` (the composite adaptation's frame weight, 1/px^2): 0 (off) or
    within the gains' range."""
    from .ranges import GAIN

    expected = f"0 (off) or a frame weight {GAIN.text()} (1/px^2)"
    v = scalar(value, field, nonneg=True)
    if v != 0.0 and not GAIN.contains(np.float64(v)):
        raise _fail(field, expected, value)
    return v


def image_prediction(value: Any, field: str) -> bool:
    """A gains' ``image_prediction`` ("none" or "encoders") as the core's flag."""
    if value not in ("none", "encoders") or not isinstance(value, str):
        raise _fail(
            field,
            "'none' (the camera's frames as they are) or 'encoders' (predicted to the control instant)",
            value,
        )
    return value == "encoders"
