"""Actuator limits from the model: torque limits for the sampled-data loop's actuators, and a
check of a finished run against the model's torque and velocity limits.

A :class:`avservo.Joint` carries the limits its model gives: ``effort`` (N m) and ``velocity``
(rad/s), ``None`` when the model has none (see :meth:`avservo.SerialChain.from_urdf` and
:meth:`avservo.SerialChain.from_mjcf`; the :func:`avservo.ur5` preset has the vendor's).

- :func:`torque_limits` (and :meth:`avservo.Actuators.from_robot`, which calls it) turns the
  efforts into the per-joint torque saturation of the sampled-data loop. A joint without one is
  an error unless ``default=`` says what to use.
- A velocity limit is not a torque limit: the plant does not clip joint velocities, and neither
  loop has a velocity limit. :func:`check` records the run's peak |qd_i| against each joint's
  limit, with the peak |u_i| against its effort, so a run that leaves the model's envelope is
  reported instead of silently accepted.

See docs/limits.md for the torque peak of a vendor arm and how to keep it within its limits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import _convert as cv
from ._errors import ConfigError

__all__ = ["LimitReport", "check", "torque_limits", "velocity_limits"]


def _chain(robot: Any, fld: str = "robot") -> Any:
    from .chain import SerialChain

    if isinstance(robot, SerialChain):
        return robot
    inner = getattr(robot, "robot", None)  # a chain scenario: its plant's robot
    if isinstance(inner, SerialChain):
        return inner
    raise cv._fail(fld, "an avservo.SerialChain (or a scenario of one)", robot)


def _default(default: Any, fld: str) -> float | None:
    if default is None:
        return None
    return cv.scalar(default, fld, positive=True, inf_ok=True)


def _limits(robot: Any, attr: str, default: Any, unit: str, what: str) -> list[float]:
    chain = _chain(robot)
    dflt = _default(default, "default")
    values = chain.effort_limits if attr == "effort" else chain.velocity_limits
    out = []
    for i, (j, v) in enumerate(zip(chain.joints, values, strict=True)):
        if math.isinf(v):
            if dflt is None:
                fld = f"robot.joints[{i}].{attr}"
                raise ConfigError(
                    f"invalid {fld}: joint {j.name!r} has no {what} limit in the model (None); set "
                    f"{fld} = <{unit}> or pass default=<{unit}> (inf for no limit)",
                    fld,
                    f"a number > 0 ({unit})",
                )
            v = dflt
        out.append(float(v))
    return out


def torque_limits(robot: Any, default: float | None = None) -> list[float]:
    """Per-joint torque limits (N m) of ``robot`` (a :class:`avservo.SerialChain`, or a chain
    scenario: its plant's robot) from each :attr:`Joint.effort`. A joint without one raises
    :class:`avservo.ConfigError` naming ``robot.joints[i].effort``, unless ``default`` (a number
    > 0, ``inf`` for no limit) is given."""
    return _limits(robot, "effort", default, "N m", "effort (torque)")


def velocity_limits(robot: Any, default: float | None = None) -> list[float]:
    """Per-joint velocity limits (rad/s) from each :attr:`Joint.velocity`, as
    :func:`torque_limits` (``robot.joints[i].velocity`` is named when one is missing)."""
    return _limits(robot, "velocity", default, "rad/s", "velocity")


@dataclass
class LimitReport:
    """A run against the model's limits (see :func:`check`); ``inf`` limits where the model has
    none. ``torque_ratio`` and ``velocity_ratio`` are peak / limit (0 where unlimited)."""

    joint_names: list[str]
    peak_torque: NDArray[np.float64]
    effort: NDArray[np.float64]
    peak_velocity: NDArray[np.float64]
    velocity: NDArray[np.float64]
    #: Fraction of the recorded rows in which some joint's |qd_i| exceeds its limit.
    velocity_exceeded_fraction: float
    #: First recorded time at which some joint's |qd_i| exceeds its limit (None: never).
    velocity_exceeded_at: float | None

    @property
    def torque_ratio(self) -> NDArray[np.float64]:
        return np.where(np.isinf(self.effort), 0.0, self.peak_torque / self.effort)

    @property
    def velocity_ratio(self) -> NDArray[np.float64]:
        return np.where(np.isinf(self.velocity), 0.0, self.peak_velocity / self.velocity)

    @property
    def within(self) -> bool:
        """Whether every joint stayed within both of its limits over the run."""
        return bool(np.all(self.torque_ratio <= 1.0) and np.all(self.velocity_ratio <= 1.0))

    def __str__(self) -> str:
        w = max([5, *(len(nm) for nm in self.joint_names)])
        rows = [f"{'joint':{w}s} peak |u|   effort  ratio   peak |qd|  velocity  ratio"]
        for i, name in enumerate(self.joint_names):
            rows.append(
                f"{name:{w}s} {self.peak_torque[i]:8.3g} {self.effort[i]:8.3g} "
                f"{self.torque_ratio[i]:6.2f}   {self.peak_velocity[i]:8.3g} {self.velocity[i]:9.3g} "
                f"{self.velocity_ratio[i]:6.2f}"
            )
        return "\n".join(rows)


def check(result: Any, robot: Any) -> LimitReport:
    """Peak |u_i| (the applied torque) and peak |qd_i| of a run (a chain result with ``u`` and
    ``qd`` of shape (T, n)) against ``robot``'s :attr:`Joint.effort` and :attr:`Joint.velocity`
    (``inf`` where the model has none)."""
    chain = _chain(robot)
    n = chain.dof
    u = np.asarray(getattr(result, "u", None), dtype=float)
    qd = np.asarray(getattr(result, "qd", None), dtype=float)
    t = np.asarray(getattr(result, "t", None), dtype=float)
    if u.ndim != 2 or u.shape[1] != n or qd.shape != u.shape or t.shape != (u.shape[0],):
        raise cv._fail(
            "result", f"a run of this {n}-joint robot (t (T,), u and qd (T, {n}))", type(result).__name__
        )
    vel = chain.velocity_limits
    over = np.any(np.abs(qd) > vel, axis=1) if len(qd) else np.zeros(0, dtype=bool)
    first = int(np.argmax(over)) if over.any() else None
    return LimitReport(
        joint_names=chain.joint_names,
        peak_torque=np.abs(u).max(axis=0) if len(u) else np.zeros(n),
        effort=chain.effort_limits,
        peak_velocity=np.abs(qd).max(axis=0) if len(qd) else np.zeros(n),
        velocity=vel,
        velocity_exceeded_fraction=float(over.mean()) if len(over) else 0.0,
        velocity_exceeded_at=None if first is None else float(t[first]),
    )
