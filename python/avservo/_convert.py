"""Conversion of user input (scalars, sequences, arrays) into validated plain values.

Every function names the field it checks, so that the error says what to fix.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ._errors import ConfigError


def _fail(field: str, expected: str, got: Any) -> ConfigError:
    got_s = repr(got)
    if len(got_s) > 120:
        got_s = got_s[:117] + "..."
    return ConfigError(f"invalid {field}: expected {expected}, got {got_s}", field, expected)


def scalar(value: Any, field: str, *, positive: bool = False, nonneg: bool = False) -> float:
    """A finite float (optionally > 0 or >= 0)."""
    expected = "a finite number" + (" > 0" if positive else " >= 0" if nonneg else "")
    if isinstance(value, bool):
        raise _fail(field, expected, value)
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise _fail(field, expected, value) from None
    if not math.isfinite(v) or (positive and v <= 0) or (nonneg and v < 0):
        raise _fail(field, expected, value)
    return v


def vector(value: Any, n: int, field: str, *, positive: bool = False, nonneg: bool = False) -> list[float]:
    """A list of n finite floats."""
    expected = f"a vector of {n} finite numbers" + (" > 0" if positive else " >= 0" if nonneg else "")
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise _fail(field, expected, value) from None
    if a.shape != (n,):
        raise _fail(field, expected, f"shape {a.shape}" if a.ndim else value)
    if not np.all(np.isfinite(a)):
        raise _fail(field, expected, value)
    if positive and np.any(a <= 0) or nonneg and np.any(a < 0):
        raise _fail(field, expected, value)
    return a.tolist()


def gain(value: Any, n: int, field: str) -> list[list[float]]:
    """A gain given as a scalar (times I), a vector of n diagonal entries, or an n x n matrix.

    Returns the full matrix; symmetry and positive definiteness are checked here too.
    """
    expected = f"a scalar, a vector of {n} diagonal entries, or a symmetric positive definite {n}x{n} matrix"
    if isinstance(value, bool):
        raise _fail(field, expected, value)
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise _fail(field, expected, value) from None
    if a.ndim == 0:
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
