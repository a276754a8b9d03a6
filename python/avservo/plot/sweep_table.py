"""The numbers the sweep figures draw from a sweep table (the table of :func:`avservo.sweep`, a
pandas DataFrame or a dict of arrays): its columns, which runs diverged or converged, the axes
of a grid, the nominal value of a varied field, and the Wilson interval of a rate.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

# ------------------------------------------------------------------------------------ sweeps

#: Label and unit of the summary columns of a sweep table.
_SUMMARY_LABELS = {
    "final_error_px": ("final image error", "px"),
    "peak_error_px": ("peak image error", "px"),
    "rms_error_px": ("RMS image error", "px"),
    "tail_peak_error_px": ("tail peak image error", "px"),
    "peak_torque_Nm": ("peak joint torque", "N m"),
    "t_diverged": ("time of divergence", "s"),
    "steps": ("steps run", "count"),
}

#: Units of the scenario fields a sweep varies, by the field's name.
_FIELD_UNITS = {
    "link_lengths": "m",
    "distance": "m",
    "camera_distance": "m",
    "height": "m",
    "alpha_x": "px",
    "alpha_y": "px",
    "masses": "kg",
    "com": "m",
    "link1_inertia": "kg m$^2$",
    "inertia_transverse": "kg m$^2$",
    "inertia_axial": "kg m$^2$",
    "armature": "kg m$^2$",
    "gravity_acceleration": "m/s$^2$",
    "q0": "rad",
    "qd0": "rad/s",
    "dt": "s",
    "duration": "s",
    "center": "px",
    "radius": "px",
    "omega": "rad/s",
    "phase": "rad",
}


def _table_columns(table: Any) -> dict[str, np.ndarray]:
    """The columns of a sweep table (a pandas DataFrame or a dict of arrays) as numpy arrays."""
    if hasattr(table, "columns") and hasattr(table, "to_numpy"):  # a DataFrame
        cols = {str(c): table[c].to_numpy() for c in table.columns}
    elif isinstance(table, Mapping):
        cols = {str(k): np.asarray(list(v) if k == "cause" else v) for k, v in table.items()}
    else:
        raise TypeError(
            f"expected a sweep table (a pandas DataFrame or a dict of arrays), got {type(table).__name__}"
        )
    lengths = {len(v) for v in cols.values()}
    if len(lengths) > 1:
        raise ValueError(f"the table's columns have different lengths: {sorted(lengths)}")
    return cols


def _n_rows(cols: dict[str, np.ndarray]) -> int:
    return len(next(iter(cols.values()))) if cols else 0


def _need(cols: dict[str, np.ndarray], name: str, what: str) -> np.ndarray:
    if name not in cols:
        raise ValueError(f"{what}: the table has no column {name!r} (columns: {', '.join(cols)})")
    return cols[name]


def _diverged(cols: dict[str, np.ndarray]) -> np.ndarray:
    return np.asarray(_need(cols, "diverged", "a sweep table"), dtype=bool)


def _converged(cols: dict[str, np.ndarray], threshold: float) -> np.ndarray:
    """The table's ``converged`` column, else: not diverged and the tail error below threshold."""
    if "converged" in cols:
        return np.asarray(cols["converged"], dtype=bool)
    tail = np.asarray(_need(cols, "tail_peak_error_px", "convergence"), dtype=float)
    with np.errstate(invalid="ignore"):
        return ~_diverged(cols) & (tail < threshold)


def _field_unit(path: str) -> str:
    name = path.removeprefix("grid:").split("[")[0].split(".")[-1]
    return _FIELD_UNITS.get(name, "")


def _element_columns(cols: dict[str, np.ndarray], path: str) -> list[str]:
    """The value columns a varied field path fills: ``path`` itself or ``path[0]``, ``path[1]``..."""
    if path in cols:
        return [path]
    return sorted((c for c in cols if c.startswith(path + "[") and c.endswith("]")), key=_index_of)


def _index_of(column: str) -> int:
    try:
        return int(column.rsplit("[", 1)[1][:-1])
    except (IndexError, ValueError):
        return -1


def _grid_key(cols: dict[str, np.ndarray], path: str) -> str | None:
    key = path if path.startswith("grid:") else f"grid:{path}"
    return key if key in cols else None


def _grid_mode(cols: dict[str, np.ndarray], path: str) -> str:
    """How the grid over ``path`` set its field: 'relative', 'offset' or 'value' (inferred from
    the grid coordinate and the values set; 'value' when it cannot tell)."""
    path = path.removeprefix("grid:")
    g = np.asarray(cols[f"grid:{path}"], dtype=float)
    elems = _element_columns(cols, path)
    if not elems:
        return "value"
    modes = []
    for c in elems:
        v = np.asarray(cols[c], dtype=float)
        if np.allclose(v, g, rtol=1e-12, atol=0):
            modes.append("value")
            continue
        with np.errstate(divide="ignore", invalid="ignore"):
            nom = v / (1.0 + g)
        if np.all(np.isfinite(nom)) and np.ptp(nom) <= 1e-9 * max(np.abs(nom).max(), 1e-300):
            modes.append("relative")
        elif np.ptp(v - g) <= 1e-9 * max(np.abs(v).max(), 1e-300):
            modes.append("offset")
        else:
            modes.append("value")
    return modes[0] if len(set(modes)) == 1 else "value"


def _grid_axis(cols: dict[str, np.ndarray], path: str) -> tuple[np.ndarray, list[str], str]:
    """(sorted grid values, tick labels, axis label) of the grid over ``path``."""
    path = path.removeprefix("grid:")
    values = np.unique(np.asarray(cols[f"grid:{path}"], dtype=float))
    mode = _grid_mode(cols, path)
    unit = _field_unit(path)
    if mode == "relative":
        return values, [f"{100 * v:+.4g} %" for v in values], f"relative error of {path} (%)"
    if mode == "offset":
        return values, [f"{v:+.4g}" for v in values], f"offset of {path} from nominal ({unit or 'units'})"
    return values, [f"{v:.4g}" for v in values], f"{path} ({unit or 'as set'})"


def _wilson(k: np.ndarray, n: np.ndarray, z: float = 1.96) -> tuple[np.ndarray, np.ndarray]:
    """The Wilson score interval (lower, upper) of a binomial proportion k / n (95 % for z = 1.96)."""
    k = np.asarray(k, dtype=float)
    n = np.asarray(n, dtype=float)
    p = k / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    # the interval holds p (at k = 0 or k = n one end is p itself, up to rounding)
    return np.minimum(np.clip(centre - half, 0.0, 1.0), p), np.maximum(np.clip(centre + half, 0.0, 1.0), p)


def _nominal_of(path: str, base: Any, nominal: Any) -> tuple[np.ndarray, str]:
    """The nominal value(s) of a field path, and where they came from."""
    if nominal is not None:
        return np.atleast_1d(np.asarray(nominal, dtype=float)), "given"
    from ..config.scenario import paper_scenario
    from ..run.sweep import _nominal  # no public alternative: sweep's own reading of a field path

    src = "base" if base is not None else "paper_scenario()"
    return np.atleast_1d(_nominal(base if base is not None else paper_scenario(), path)), src
