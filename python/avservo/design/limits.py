"""Joint limits from the model: torque limits for the sampled-data loop's actuators, and a
check of a finished run against the model's torque, velocity and position limits.

A :class:`avservo.Joint` carries the limits its model gives: ``effort`` (N m) and ``velocity``
(rad/s), ``None`` when the model has none (see :meth:`avservo.SerialChain.from_urdf` and
:meth:`avservo.SerialChain.from_mjcf`; the :func:`avservo.ur5` preset has the vendor's), and
the position range ``[lower, upper]`` (rad), ``-inf`` / ``inf`` where the model gives no bound
(a URDF ``continuous`` joint, a revolute joint without ``<limit>``, an MJCF hinge that is not
``limited``, every joint of :func:`avservo.paper_arm_chain`).

- :func:`torque_limits` (and :meth:`avservo.Actuators.from_robot`, which calls it) turns the
  efforts into the per-joint torque saturation of the sampled-data loop. A joint without one is
  an error unless ``default=`` says what to use.
- A velocity limit is not a torque limit: the plant does not clip joint velocities, and neither
  loop has a velocity limit. :func:`check` records the run's peak |qd_i| against each joint's
  limit, with the peak |u_i| against its effort, so a run that leaves the model's envelope is
  reported instead of silently accepted.
- Position ranges are not enforced either: the plant has no joint stops and neither loop
  keeps q within the range. :func:`check` records each joint's extremes of q, the first time
  it leaves its range and the fraction of rows it spends outside.

See docs/limits.md for the torque peak of a vendor arm, how to keep it within its limits, and
the position entries of the report.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import _convert as cv
from ..models.limits import _chain, position_ranges, torque_limits, velocity_limits

__all__ = ["LimitReport", "check", "position_ranges", "torque_limits", "velocity_limits"]


@dataclass
class LimitReport:
    """A run against the model's limits (see :func:`check`); ``inf`` limits where the model has
    none. ``torque_ratio`` and ``velocity_ratio`` are peak / limit (0 where unlimited).

    Torque and velocity are peaks of |u_i| and |qd_i|; a position is within its range when
    ``lower_i <= q_i <= upper_i`` (the bounds included). A joint whose range is unbounded on
    both sides is never outside it."""

    joint_names: list[str]
    peak_torque: NDArray[np.float64]
    effort: NDArray[np.float64]
    peak_velocity: NDArray[np.float64]
    velocity: NDArray[np.float64]
    #: Fraction of the recorded rows in which some joint's |qd_i| exceeds its limit.
    velocity_exceeded_fraction: float
    #: First recorded time at which some joint's |qd_i| exceeds its limit (None: never).
    velocity_exceeded_at: float | None
    #: Per joint, the lower and upper bound of its position range (rad; -inf / inf: no bound).
    lower: NDArray[np.float64]
    upper: NDArray[np.float64]
    #: Per joint, the smallest and largest q_i of the run (rad; nan for a run without rows).
    min_position: NDArray[np.float64]
    max_position: NDArray[np.float64]
    #: Per joint, the fraction of the recorded rows in which q_i is outside [lower_i, upper_i].
    position_exceeded_fraction: NDArray[np.float64]
    #: Per joint, the first recorded time at which q_i is outside its range (None: never).
    position_exceeded_at: list[float | None]

    @property
    def torque_ratio(self) -> NDArray[np.float64]:
        return np.where(np.isinf(self.effort), 0.0, self.peak_torque / self.effort)

    @property
    def velocity_ratio(self) -> NDArray[np.float64]:
        return np.where(np.isinf(self.velocity), 0.0, self.peak_velocity / self.velocity)

    @property
    def position_exceeded(self) -> NDArray[np.bool_]:
        """Per joint, whether q_i left its range at some recorded time."""
        return np.array([at is not None for at in self.position_exceeded_at], dtype=bool)

    @property
    def within(self) -> bool:
        """Whether every joint stayed within its torque and velocity limits and its position
        range over the run."""
        return bool(
            np.all(self.torque_ratio <= 1.0)
            and np.all(self.velocity_ratio <= 1.0)
            and not self.position_exceeded.any()
        )

    def __str__(self) -> str:
        """Two tables, one row per joint: the peaks of |u| and |qd| against the effort and
        velocity limits; then the position range, the extremes of q, the first time q left
        the range (``-``: never) and the percentage of rows outside it."""
        w = max([5, *(len(nm) for nm in self.joint_names)])
        rows = [f"{'joint':{w}s} peak |u|   effort  ratio   peak |qd|  velocity  ratio"]
        for i, name in enumerate(self.joint_names):
            rows.append(
                f"{name:{w}s} {self.peak_torque[i]:8.3g} {self.effort[i]:8.3g} "
                f"{self.torque_ratio[i]:6.2f}   {self.peak_velocity[i]:8.3g} {self.velocity[i]:9.3g} "
                f"{self.velocity_ratio[i]:6.2f}"
            )
        rows.append(f"{'joint':{w}s}    lower    upper    min q    max q  left at  outside %")
        for i, name in enumerate(self.joint_names):
            at = self.position_exceeded_at[i]
            left = "-" if at is None else f"{at:.6g}"
            rows.append(
                f"{name:{w}s} {self.lower[i]:8.3g} {self.upper[i]:8.3g} {self.min_position[i]:8.3g} "
                f"{self.max_position[i]:8.3g} {left:>8s} {100.0 * self.position_exceeded_fraction[i]:10.3g}"
            )
        return "\n".join(rows)


def _first_times(t: NDArray[np.float64], out: NDArray[np.bool_]) -> list[float | None]:
    """Per column of ``out`` (T, n), the time of its first True row (None: none)."""
    first = np.argmax(out, axis=0) if len(out) else np.zeros(out.shape[1], dtype=int)
    return [float(t[k]) if len(out) and out[k, i] else None for i, k in enumerate(first)]


def _run_array(result: Any, name: str) -> NDArray[np.float64]:
    try:
        return np.asarray(getattr(result, name, None), dtype=float)
    except (TypeError, ValueError):
        return np.empty(0)


def check(result: Any, robot: Any) -> LimitReport:
    """A run (a chain result with ``t`` of shape (T,) and ``q``, ``qd``, ``u`` of shape (T, n))
    against ``robot``'s limits: peak |u_i| (the applied torque) and peak |qd_i| against
    :attr:`Joint.effort` and :attr:`Joint.velocity` (``inf`` where the model has none), and
    each q_i against its range [:attr:`Joint.lower`, :attr:`Joint.upper`] (see
    :func:`position_ranges`): its extremes, the first time it is outside and the fraction of
    rows it is outside. Nothing is clipped; the run is only reported on."""
    chain = _chain(robot)
    n = chain.dof
    u, qd, q, t = (_run_array(result, name) for name in ("u", "qd", "q", "t"))
    if u.ndim != 2 or u.shape[1] != n or not qd.shape == q.shape == u.shape or t.shape != u.shape[:1]:
        raise cv._fail(
            "result",
            f"a run of this {n}-joint robot (t (T,), q, qd and u (T, {n}))",
            type(result).__name__,
        )
    vel = chain.velocity_limits
    over = np.any(np.abs(qd) > vel, axis=1) if len(qd) else np.zeros(0, dtype=bool)
    first = int(np.argmax(over)) if over.any() else None
    lower, upper = position_ranges(chain)
    outside = (q < lower) | (q > upper)
    return LimitReport(
        joint_names=chain.joint_names,
        peak_torque=np.abs(u).max(axis=0) if len(u) else np.zeros(n),
        effort=chain.effort_limits,
        peak_velocity=np.abs(qd).max(axis=0) if len(qd) else np.zeros(n),
        velocity=vel,
        velocity_exceeded_fraction=float(over.mean()) if len(over) else 0.0,
        velocity_exceeded_at=None if first is None else float(t[first]),
        lower=lower,
        upper=upper,
        min_position=q.min(axis=0) if len(q) else np.full(n, math.nan),
        max_position=q.max(axis=0) if len(q) else np.full(n, math.nan),
        position_exceeded_fraction=outside.mean(axis=0) if len(q) else np.zeros(n),
        position_exceeded_at=_first_times(t, outside),
    )
