"""Side-by-side comparison of controllers on the same scenario and the same plant.

``compare(scenario, controllers=[...])`` runs every controller in the sampled-data loop of
the scenario (its sensors, actuators and rates; ideal sensors at 2 kHz when the scenario has
no ``sampling``) and tabulates RMS and peak image error, settling time, peak torque, actuator
saturation and divergence. The scenario is any :class:`avservo.Scenario` (the paper's arm or any
chain); with m points the RMS is taken over every point and row, and
the peak, final error and settling time use the worst point of each row (for one point both
are the point's error).
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from os import PathLike
from typing import TYPE_CHECKING, Any

import numpy as np

from .. import _convert as cv
from .._errors import DivergenceError
from ..config.baselines import DEFAULT_CONTROLLERS
from ..config.sampling import Sampling
from ..config.scenario import Scenario
from .result import SimResult

if TYPE_CHECKING:
    Run = SimResult | DivergenceError

__all__ = ["Comparison", "compare", "DEFAULT_CONTROLLERS", "COLUMNS"]


#: Columns of the comparison table.
COLUMNS = (
    "controller",
    "rms_error_px",
    "peak_error_px",
    "final_error_px",
    "settling_time_s",
    "peak_torque_Nm",
    "max_saturation",
    "diverged",
    "t_diverged",
    "cause",
)


def _name(c: Any, i: int) -> str:
    name = c if isinstance(c, str) else getattr(c, "name", type(c).__name__)
    if not isinstance(name, str):
        raise cv._fail(f"controllers[{i}].name", "a string", name)
    return name


def _checked(sc: Scenario, c: Any, i: int, plant: Any) -> None:
    """The validation of :func:`avservo.simulate` for controller ``controllers[i]``, its errors
    naming it so."""
    from .._errors import ConfigError
    from .prepare import prepare

    try:
        prepare(sc, c, plant, False)
    except ConfigError as e:
        f = e.field or ""
        for head in ("controller", "baseline"):
            if f == head or f.startswith(head + "."):
                new = f"controllers[{i}]" + f[len(head) :]
                raise ConfigError(str(e).replace(f, new, 1), new, e.expected) from None
        raise


def settling_time(t: np.ndarray, err: np.ndarray, band: float) -> float:
    """The first time after which ``err`` stays below ``band`` to the end (NaN if it never
    does or ends above it)."""
    if len(err) == 0 or err[-1] >= band:
        return math.nan
    above = np.nonzero(err >= band)[0]
    return float(t[0]) if len(above) == 0 else float(t[above[-1] + 1])


def _row(name: str, r: Run, band: float) -> dict[str, Any]:
    res = r.partial if isinstance(r, DivergenceError) else r
    diverged = isinstance(r, DivergenceError)
    if res is None or len(res) == 0:
        e = np.zeros(0)
        t = np.zeros(0)
        u = np.zeros((0, 3))
        sat = None
        rms = math.nan
    else:
        t, u, sat = res.t, res.u, res.saturation
        rms = float(np.sqrt(np.mean(res.point_errors**2)))
        e = res.image_error
    return {
        "controller": name,
        "rms_error_px": rms,
        "peak_error_px": float(e.max()) if len(e) else math.nan,
        "final_error_px": float(e[-1]) if len(e) else math.nan,
        "settling_time_s": math.nan if diverged else settling_time(t, e, band),
        "peak_torque_Nm": float(np.abs(u).max()) if len(u) else math.nan,
        "max_saturation": float(np.max(sat)) if sat is not None and len(sat) else 0.0,
        "diverged": diverged,
        "t_diverged": r.t if diverged else math.nan,
        "cause": r.cause if diverged else "",
    }


@dataclass
class Comparison:
    """The runs of a comparison and their table (one row per controller, in order)."""

    scenario: Scenario
    results: dict[str, Run]
    rows: list[dict[str, Any]]
    settle_px: float = 1.0
    notes: list[str] = field(default_factory=list)

    @property
    def table(self) -> Any:
        """A pandas DataFrame when pandas is installed, else a dict of columns."""
        cols = {k: [r[k] for r in self.rows] for k in COLUMNS}
        try:
            import pandas as pd
        except ImportError:
            return {k: np.asarray(v) for k, v in cols.items()}
        return pd.DataFrame(cols)

    def to_csv(self, path: str | PathLike[str] | None = None) -> str:
        """The table as CSV (written to ``path`` when given)."""
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=list(COLUMNS), lineterminator="\n")
        w.writeheader()
        for r in self.rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
        text = buf.getvalue()
        if path is not None:
            with open(path, "w") as f:
                f.write(text)
        return text

    def to_markdown(self, path: str | PathLike[str] | None = None) -> str:
        """The table as Markdown (written to ``path`` when given)."""

        def fmt(k: str, v: Any) -> str:
            if isinstance(v, bool):
                return "yes" if v else "no"
            if isinstance(v, float):
                if math.isnan(v):
                    return "—"
                if k == "max_saturation":
                    return f"{100 * v:.1f} %"
                return f"{v:.3g}"
            return str(v)

        heads = {
            "controller": "controller",
            "rms_error_px": "RMS error (px)",
            "peak_error_px": "peak error (px)",
            "final_error_px": "final error (px)",
            "settling_time_s": f"settling to {self.settle_px:g} px (s)",
            "peak_torque_Nm": "peak torque (N m)",
            "max_saturation": "saturated (max joint)",
            "diverged": "diverged",
            "t_diverged": "at t (s)",
        }
        keys = list(heads)
        lines = ["| " + " | ".join(heads[k] for k in keys) + " |", "|" + "---|" * len(keys)]
        for r in self.rows:
            lines.append("| " + " | ".join(fmt(k, r[k]) for k in keys) + " |")
        text = "\n".join(lines) + "\n"
        if self.notes:
            text += "\n" + "\n".join(f"- {n}" for n in self.notes) + "\n"
        if path is not None:
            with open(path, "w") as f:
                f.write(text)
        return text


def compare(
    scenario: Scenario,
    controllers: Sequence[Any] = DEFAULT_CONTROLLERS,
    *,
    settle_px: float = 1.0,
    plant: Any = "avservo",
) -> Comparison:
    """Runs each controller on ``scenario`` (same plant, same sensors and actuators, same seed)
    and returns a :class:`Comparison` with the runs and the table. ``scenario``: any
    :class:`avservo.Scenario` (the paper's arm, or any chain with m points).

    ``controllers``: names ("paper", "no_adaptation", "fixed_depth", "ibvs", "ibvs_fixed_depth",
    "ibvs_estimated_depth", "computed_torque") or baseline objects (:class:`avservo.IBVS`,
    :class:`avservo.ComputedTorque`). A run that diverges is reported in its row (and its
    partial result kept), never raised. ``plant``: the plant every controller drives, as in
    :func:`avservo.simulate` ("avservo", "mujoco", a ``mujoco.MjModel`` or an MJCF file path).
    Ctrl-C raises ``KeyboardInterrupt`` whose ``partial`` is the :class:`Comparison` of the
    controllers that finished (its last note names the one interrupted).
    """
    from .prepare import check_plant, is_avservo
    from .simulate import simulate

    if not isinstance(scenario, Scenario):
        raise cv._fail("scenario", "an avservo.Scenario", scenario)
    band = cv.scalar(settle_px, "settle_px", positive=True)
    expected = "a list of controller names or baseline objects"
    if isinstance(controllers, (str, bytes)):  # not the list of its characters
        raise cv._fail("controllers", expected, controllers)
    try:
        ctrls = list(controllers)
    except TypeError:
        raise cv._fail("controllers", expected, controllers) from None
    if not ctrls:
        raise cv._fail("controllers", "a non-empty list of controller names or baseline objects", controllers)
    sc = scenario.copy()
    check_plant(plant)
    notes = []
    if not is_avservo(plant):
        what = "plant='mujoco'" if isinstance(plant, str) and plant == "mujoco" else "the given model"
        notes.append(f"Every controller drove the MuJoCo plant ({what}).")
    if sc.sampling is None:
        sc.sampling = Sampling()
        notes.append(
            "The scenario has no sampling: every controller ran in the sampled-data loop with ideal "
            f"sensors at {sc.sampling.control_rate_hz:g} Hz."
        )
    names = [_name(c, i) for i, c in enumerate(ctrls)]
    if len(set(names)) != len(names):
        raise cv._fail("controllers", "controllers with distinct names", names)
    for i, c in enumerate(ctrls):  # every setting before the first run
        _checked(sc, c, i, plant)
    results: dict[str, Run] = {}
    rows = []
    for c, name in zip(ctrls, names, strict=True):
        try:
            # a comparison shows what every controller does: a loop too stiff for its control
            # period diverges in its row (the cause then says so) instead of stopping the table
            r: Run = simulate(sc, controller=c, plant=plant, check_stiffness=False)
        except DivergenceError as e:
            r = e
        except KeyboardInterrupt as e:  # Ctrl-C: the table of the controllers that finished
            t = getattr(e, "t", None)
            stop = f"Interrupted (Ctrl-C) while running {name!r}" + (
                f" at t = {t:g} s" if t is not None else ""
            )
            e.partial = Comparison(  # type: ignore[attr-defined]
                scenario=sc, results=results, rows=rows, settle_px=band, notes=[*notes, stop + "."]
            )
            raise
        results[name] = r
        rows.append(_row(name, r, band))
    return Comparison(scenario=sc, results=results, rows=rows, settle_px=band, notes=notes)
