"""Robustness sweeps: draw uncertain quantities (or walk a grid), run every scenario with the
batch engine, and tabulate the drawn values beside each run's summary figures.

    >>> import avservo
    >>> table = avservo.sweep(avservo.paper_scenario(),
    ...                       vary={"robot.link_lengths": avservo.Uniform(-0.2, 0.2),
    ...                             "camera.distance": avservo.Uniform(-0.2, 0.2)},
    ...                       samples=8, seed=1)                           # doctest: +SKIP
    >>> table["converged"].mean()                                          # doctest: +SKIP
"""

from __future__ import annotations

import itertools
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import _convert as cv
from .._errors import ConfigError
from .._strict import field_names, is_strict, strict, suggestion
from ..config.scenario import Scenario
from .batch import MAX_BATCH_STEPS, MAX_RUNS, _plant_steps, _workers, simulate_many

__all__ = ["Uniform", "Normal", "Grid", "sweep", "MODES"]

#: How a draw d becomes a value: "relative" nominal * (1 + d), "offset" nominal + d, "value" d.
MODES = ("relative", "offset", "value")


def _check_mode(mode: str, what: str) -> str:
    if not isinstance(mode, str) or mode not in MODES:
        raise cv._fail(f"{what}.mode", f"one of {MODES}", mode)
    return mode


@strict
@dataclass(frozen=True)
class Uniform:
    """A uniform draw d in [low, high]; ``mode`` says how d sets the value (default: relative,
    so ``Uniform(-0.2, 0.2)`` is a +-20 % error)."""

    low: float
    high: float
    mode: str = "relative"

    def __post_init__(self) -> None:
        lo, hi = cv.scalar(self.low, "Uniform.low"), cv.scalar(self.high, "Uniform.high")
        if lo > hi:
            raise cv._fail("Uniform", "low <= high", (lo, hi))
        if not math.isfinite(hi - lo):
            raise cv._fail("Uniform", "high - low finite (a width below 1.8e308)", (lo, hi))
        object.__setattr__(self, "low", lo)
        object.__setattr__(self, "high", hi)
        _check_mode(self.mode, "Uniform")

    def draw(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return rng.uniform(self.low, self.high, n)


@strict
@dataclass(frozen=True)
class Normal:
    """A normal draw d ~ N(mean, std^2); ``mode`` as for :class:`Uniform`."""

    std: float
    mean: float = 0.0
    mode: str = "relative"

    def __post_init__(self) -> None:
        object.__setattr__(self, "std", cv.scalar(self.std, "Normal.std", nonneg=True))
        object.__setattr__(self, "mean", cv.scalar(self.mean, "Normal.mean"))
        _check_mode(self.mode, "Normal")

    def draw(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return rng.normal(self.mean, self.std, n)


@strict
@dataclass(frozen=True)
class Grid:
    """Walk the given values (one run per value and per combination with the other grids);
    ``mode`` as for :class:`Uniform`, default "value". A vector field gets the same value in
    every element."""

    values: Sequence[float]
    mode: str = "value"

    def __post_init__(self) -> None:
        expected = "a non-empty sequence of finite numbers"
        v = cv.real(self.values, "Grid.values", expected)
        if v.ndim != 1 or v.size == 0 or not np.all(np.isfinite(v)):
            raise cv._fail("Grid.values", expected, self.values)
        object.__setattr__(self, "values", tuple(float(x) for x in v))
        _check_mode(self.mode, "Grid")


_RUN_FIELD = re.compile(r"^scenarios\[(\d+)\]\.?(.*)$")
_SEGMENT = r"[A-Za-z_][A-Za-z0-9_]*(?:\[\d+\])?"
_PATH = re.compile(rf"^{_SEGMENT}(?:\.{_SEGMENT})*$")
_PART = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)(?:\[(\d+)\])?$")
_PATH_FORMS = (
    "keys like 'camera.distance', 'robot.link_lengths[1]', 'robot.links[2].mass' or 'points[1].offset[2]'"
)


def _resolve(sc: Any, path: str) -> tuple[Any, str, int | None]:
    """(parent object, attribute, index) of a dotted path like ``robot.link_lengths[1]``,
    ``robot.links[2].mass`` or ``points[1].offset[2]``: every name must be a field of the
    configuration object it is looked up on, and an index inside the path picks an element of
    a list of configuration objects (an index at the end, an element of a vector field)."""
    if not (isinstance(path, str) and _PATH.match(path)):
        raise cv._fail("vary", _PATH_FORMS, path)
    parts = [_PART.match(p).groups() for p in path.split(".")]  # type: ignore[union-attr]
    fld = f"vary[{path!r}]"
    obj: Any = sc
    for depth, (name, index) in enumerate(parts):
        where = path.split(".")[:depth]
        if not is_strict(obj):
            here = ".".join(where)
            if obj is None:
                expected = f"a path through fields that are set ({here} is None: set it first)"
            else:
                expected = f"a path to a field ({here} is a value, it has no fields)"
            raise cv._fail(fld, expected, path)
        if name not in field_names(type(obj)):
            raise cv._fail(fld, f"a field of {type(obj).__name__}{suggestion(type(obj), name)}", name)
        if depth == len(parts) - 1:
            return obj, name, None if index is None else int(index)
        obj = getattr(obj, name)
        if index is not None:
            if not isinstance(obj, (list, tuple)) or int(index) >= len(obj):
                size = len(obj) if isinstance(obj, (list, tuple)) else 0
                raise cv._fail(fld, f"an index below {size} into {name} (a list of {size})", path)
            obj = obj[int(index)]
    raise AssertionError("unreachable")


def _nominal(sc: Scenario, path: str) -> np.ndarray:
    obj, attr, idx = _resolve(sc, path)
    v = cv.real(getattr(obj, attr), f"vary[{path!r}]", "a numeric field (scalar or vector)")
    if idx is not None:
        if v.ndim != 1 or idx >= v.size:
            raise cv._fail(f"vary[{path!r}]", f"an index below {v.size if v.ndim == 1 else 0}", idx)
        v = v[idx]
    if v.ndim > 1:
        raise cv._fail(f"vary[{path!r}]", "a scalar or vector field (not a matrix)", v.shape)
    return v


def _apply(sc: Scenario, path: str, value: np.ndarray) -> None:
    obj, attr, idx = _resolve(sc, path)
    if idx is None:
        now = getattr(obj, attr)
        if np.ndim(value) == 0 and isinstance(now, (int, np.integer)) and not isinstance(now, bool):
            # an integer field (sampling.seed, sampling.substeps) takes a whole value as an int;
            # another value stays a float, which the field's own check refuses by name
            v = float(value)
            setattr(obj, attr, int(v) if v.is_integer() else v)
            return
        setattr(obj, attr, float(value) if np.ndim(value) == 0 else [float(x) for x in value])
    else:
        vec = [float(x) for x in np.asarray(getattr(obj, attr), dtype=float)]
        vec[idx] = float(value)
        setattr(obj, attr, vec)


def _value(nominal: np.ndarray, d: np.ndarray, mode: str) -> np.ndarray:
    """The value a draw d sets; one that overflows is inf, which the field's check refuses."""
    with np.errstate(over="ignore", invalid="ignore"):
        if mode == "relative":
            return nominal * (1.0 + d)
        if mode == "offset":
            return nominal + d
    return np.broadcast_to(d, np.shape(nominal)).astype(float) if np.ndim(nominal) else d


def _columns(path: str, nominal: np.ndarray) -> list[str]:
    return [path] if np.ndim(nominal) == 0 else [f"{path}[{i}]" for i in range(np.size(nominal))]


def sweep(
    base: Scenario,
    vary: Mapping[str, Uniform | Normal | Grid],
    samples: int | None = 100,
    seed: int | None = 0,
    *,
    workers: int | None = None,
    client: Any = None,
    chunk_size: int | None = None,
    tail_from: float | None = None,
    converged_px: float = 1.0,
    progress: bool | None = None,
    as_frame: bool | None = None,
) -> Any:
    """Runs ``base`` with the quantities in ``vary`` drawn or walked, and tabulates the runs.

    ``vary`` maps a field path of the scenario (``"camera.distance"``, ``"robot.masses"``,
    ``"robot.link_lengths[2]"``, ``"gains.kp"``, ``"q0"``, ...) to a :class:`Uniform`,
    :class:`Normal` or :class:`Grid`. A vector field gets an independent draw per element. Runs:
    every combination of the grids, each with ``samples`` random draws of the other quantities
    (``samples`` is ignored when everything is a grid). Draws come from
    ``numpy.random.default_rng(seed)`` in run order before anything runs, so the table is the
    same for a given seed whatever ``workers`` or ``client``.

    Returns one row per run: the values set (a column per element, e.g.
    ``robot.link_lengths[0]``), ``grid:<path>`` for each grid coordinate, and the summary figures
    of :func:`avservo.simulate_many` (``final_error_px``, ``peak_error_px``, ``rms_error_px``,
    ``tail_peak_error_px``, ``peak_torque_Nm``, ``steps``, ``diverged``, ``t_diverged``,
    ``cause``) plus ``converged``: not diverged and the image error below ``converged_px`` from
    ``tail_from`` on (default: the last quarter of the run). A pandas DataFrame when pandas is
    installed (``as_frame=None`` or True), else a dict of numpy arrays.

    Ctrl-C stops the sweep within 0.2 s; the ``KeyboardInterrupt`` keeps the rows of the runs
    that finished (``partial``, the table of those rows in run order, and ``finished``, their
    run indices).
    """
    if not isinstance(base, Scenario):
        raise cv._fail("base", "an avservo.Scenario", base)
    for name, flag in (("progress", progress), ("as_frame", as_frame)):
        if flag is not None:
            cv.boolean(flag, name)
    _workers(workers)
    if chunk_size is not None:
        cv.integer(chunk_size, "chunk_size", lo=1, expected="an integer >= 1, or None")
    if not isinstance(vary, Mapping) or not vary:
        raise cv._fail("vary", "a non-empty dict {field path: Uniform | Normal | Grid}", vary)
    for path, spec in vary.items():
        if not isinstance(spec, (Uniform, Normal, Grid)):
            raise cv._fail(f"vary[{path!r}]", "an avservo.Uniform, Normal or Grid", spec)
    nominal = {p: _nominal(base, p) for p in vary}
    for p, spec in vary.items():  # nominal * (1 + d) of zeros would vary nothing, silently
        if spec.mode == "relative" and np.all(np.atleast_1d(nominal[p]) == 0.0):
            raise cv._fail(
                f"vary[{p!r}]",
                "mode='offset' (nominal + d) or 'value' (d) for a field whose nominal value is 0 "
                "(mode='relative', nominal * (1 + d), would leave it at 0)",
                f"{p} = 0 with mode='relative'",
            )
    seen: dict[str, str] = {}
    for p in vary:  # "robot.link_lengths" and "robot.link_lengths[2]" would set one field twice
        for c in _columns(p, nominal[p]):
            if c in seen:
                raise cv._fail(f"vary[{p!r}]", f"a field not also set by vary[{seen[c]!r}]", c)
            seen[c] = p
    grids = [p for p, s in vary.items() if isinstance(s, Grid)]
    randoms = [p for p, s in vary.items() if not isinstance(s, Grid)]
    if randoms:
        n_draw = cv.integer(
            samples,
            "samples",
            lo=1,
            hi=MAX_RUNS,
            expected=f"an integer in 1..{MAX_RUNS} (runs per grid point)",
        )
    else:
        n_draw = 1
    # fail fast: the number of runs and their plant steps, before any scenario is built
    n_grid = math.prod(len(vary[p].values) for p in grids)
    knob = "samples" if randoms else "vary"
    if n_grid * n_draw > MAX_RUNS:
        raise cv._fail(
            knob,
            f"at most {MAX_RUNS} runs in one sweep (grid points x samples)",
            f"{n_grid} grid points x {n_draw} samples = {n_grid * n_draw} runs",
        )
    base_steps = _plant_steps(_validated(base))
    if n_grid * n_draw * base_steps > MAX_BATCH_STEPS:
        raise cv._fail(
            knob,
            f"at most {MAX_BATCH_STEPS:.0e} plant steps in one sweep (runs x steps per run)",
            f"{n_grid * n_draw} runs x {base_steps:.0f} steps = {n_grid * n_draw * base_steps:.3e} steps",
        )
    if tail_from is None:
        tail = 0.75 * cv.scalar(base.duration, "duration", positive=True)
    else:
        tail = cv.scalar(tail_from, "tail_from")
    conv = cv.scalar(converged_px, "converged_px", positive=True)
    if seed is not None:
        seed = cv.integer(
            seed, "seed", lo=0, expected="an integer >= 0 (or None for fresh, unrepeatable draws)"
        )
    rng = np.random.default_rng(seed)

    grid_points = list(itertools.product(*(vary[p].values for p in grids))) if grids else [()]
    scenarios: list[Scenario] = []
    table: dict[str, list[float]] = {}
    for p in vary:
        for c in _columns(p, nominal[p]):
            table[c] = []
    for p in grids:
        table[f"grid:{p}"] = []
    try:  # Ctrl-C while the scenarios are built: no run finished
        for point in grid_points:
            for _ in range(n_draw):
                sc = base.copy()
                for p, g in zip(grids, point, strict=True):
                    v = _value(nominal[p], np.asarray(g), vary[p].mode)
                    _apply(sc, p, v)
                    table[f"grid:{p}"].append(g)
                    for c, x in zip(_columns(p, nominal[p]), np.atleast_1d(v), strict=True):
                        table[c].append(float(x))
                for p in randoms:
                    spec = vary[p]
                    d = spec.draw(rng, max(1, np.size(nominal[p])))
                    d = d[0] if np.ndim(nominal[p]) == 0 else d
                    v = _value(nominal[p], d, spec.mode)
                    _apply(sc, p, v)
                    for c, x in zip(_columns(p, nominal[p]), np.atleast_1d(v), strict=True):
                        table[c].append(float(x))
                scenarios.append(sc)
    except KeyboardInterrupt as e:
        from .batch import _empty_summary, _stopped

        raise _stopped(e, _table(table, _empty_summary(), [], conv, as_frame), []) from None
    try:
        summary = simulate_many(
            scenarios,
            workers,
            summary=True,
            tail_from=tail,
            client=client,
            chunk_size=chunk_size,
            progress=progress,
        )
    except KeyboardInterrupt as e:  # Ctrl-C: the rows of the runs that finished go with it
        e.partial = _table(table, e.partial, e.finished, conv, as_frame)  # type: ignore[attr-defined]
        raise
    except ConfigError as e:  # a draw out of a field's range: say which run of the sweep
        m = _RUN_FIELD.match(e.field or "")
        if not m:
            raise
        i, inner = int(m.group(1)), m.group(2) or None
        msg = str(e).removeprefix(f"scenarios[{i}]: ")
        raise ConfigError(
            f"sweep run {i} (row {i} of the table): {msg} -- a drawn or grid value is outside the "
            "field's range; narrow the distribution in vary",
            inner,
            e.expected,
        ) from None
    return _table(table, summary, list(range(len(scenarios))), conv, as_frame)


def _table(
    values: dict[str, list[float]],
    summary: dict[str, Any],
    rows: list[int],
    conv: float,
    as_frame: bool | None,
) -> Any:
    """The sweep's table: the values set in the runs ``rows`` beside their summary columns."""
    out: dict[str, Any] = {k: np.asarray(v, dtype=float)[rows] for k, v in values.items()}
    out.update(summary)
    tail_err = np.asarray(summary["tail_peak_error_px"])
    with np.errstate(invalid="ignore"):
        out["converged"] = ~np.asarray(summary["diverged"]) & (tail_err < conv)
    out["cause"] = np.asarray(summary["cause"], dtype=object)
    return _as_table(out, as_frame)


def _validated(sc: Any) -> Any:
    """``sc`` after its validation (so that its duration, dt and sampling are numbers)."""
    sc.validate()
    return sc


def _as_table(cols: dict[str, Any], as_frame: bool | None) -> Any:
    if as_frame is False:
        return cols
    try:
        import pandas as pd
    except ImportError:
        if as_frame:
            raise ImportError(
                "avservo.sweep(as_frame=True) needs pandas: pip install pandas (or avservo[sweep])"
            ) from None
        return cols
    return pd.DataFrame(cols)
