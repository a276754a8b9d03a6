"""The limits a robot model gives for its joints: ``effort`` (N m) and ``velocity`` (rad/s) of each
:class:`avservo.Joint` (``None`` where the model has none) and its position range ``[lower,
upper]`` (rad, ``-inf`` / ``inf`` where unbounded), read by the user's path. The sampled loop's
actuators take the torque limits (:meth:`avservo.Actuators.from_robot`); a run is checked
against all three by :func:`avservo.limits.check` (docs/limits.md)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import _convert as cv
from .._errors import ConfigError

__all__ = ["position_ranges", "torque_limits", "velocity_limits"]


def _chain(robot: Any, fld: str = "robot") -> Any:
    from ..models.chain import SerialChain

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


def _bound(value: Any, fld: str) -> float:
    expected = "a number (rad; -inf or inf for no bound)"
    a = cv.real(value, fld, expected)
    if a.ndim != 0 or math.isnan(float(a)):
        raise cv._fail(fld, expected, value)
    return float(a)


def position_ranges(robot: Any) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per-joint position ranges ``(lower, upper)`` (rad) of ``robot`` (a
    :class:`avservo.SerialChain`, or a chain scenario: its plant's robot) from each
    :attr:`Joint.lower` and :attr:`Joint.upper`; ``-inf`` / ``inf`` where the model gives no
    bound. A bound that is not a number, or ``lower > upper``, raises
    :class:`avservo.ConfigError` naming ``robot.joints[i].lower`` (or ``.upper``)."""
    chain = _chain(robot)
    lower, upper = np.empty(chain.dof), np.empty(chain.dof)
    for i, j in enumerate(chain.joints):
        fld = f"robot.joints[{i}]"
        lower[i] = _bound(j.lower, f"{fld}.lower")
        upper[i] = _bound(j.upper, f"{fld}.upper")
        if lower[i] > upper[i]:
            raise cv._fail(f"{fld}.lower", f"lower <= upper ({upper[i]})", j.lower)
    return lower, upper
