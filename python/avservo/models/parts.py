"""The parts of a serial chain, :class:`Joint` and :class:`Link`; the validation of their values
(shared by the chain and its readers); and the call into the Rust core's chain functions."""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import _convert as cv
from .. import ranges as rg
from .._errors import ConfigError
from .._strict import strict
from .geometry import _pose, inertial_to_params

__all__ = ["Joint", "Link"]


@strict
@dataclass
class Joint:
    """A revolute joint: its fixed origin in the parent link's frame (``origin_rotation``,
    ``origin_xyz``), its axis in the joint frame, position limits (rad, infinite when unlimited),
    reflected rotor inertia ``armature`` (added to M's diagonal) and viscous ``friction``.

    ``effort`` (N m) and ``velocity`` (rad/s) are the actuator's limits the model carries
    (``None`` when it carries none): |u| <= effort, |qd| <= velocity. They belong to the
    actuators, not to the dynamics: the Rust core never reads them. They are read by
    :meth:`avservo.Actuators.from_robot` and :func:`avservo.limits.check` (see docs/limits.md)."""

    name: str
    origin_xyz: Any = field(default_factory=lambda: np.zeros(3))
    origin_rotation: Any = field(default_factory=lambda: np.eye(3))
    axis: Any = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    lower: float = -math.inf
    upper: float = math.inf
    armature: float = 0.0
    friction: float = 0.0
    effort: float | None = None
    velocity: float | None = None

    @property
    def origin(self) -> NDArray[np.float64]:
        """The origin as a 4x4 homogeneous transform."""
        return _pose(np.asarray(self.origin_rotation, float), np.asarray(self.origin_xyz, float))


@strict
@dataclass
class Link:
    """A rigid link: mass (kg), centre of mass ``com`` (m, link frame) and ``inertia`` (3x3, kg m^2)
    about the centre of mass, in link-frame axes."""

    name: str
    mass: float = 0.0
    com: Any = field(default_factory=lambda: np.zeros(3))
    inertia: Any = field(default_factory=lambda: np.zeros((3, 3)))

    def parameters(self) -> NDArray[np.float64]:
        """The 10 standard parameters about the link frame origin (see :func:`inertial_to_params`)."""
        return inertial_to_params(float(self.mass), self.com, self.inertia)


def _core_fn(name: str):
    from .. import _core

    fn = getattr(_core, name, None)
    if fn is None:
        raise RuntimeError(
            f"avservo._core has no {name}(): the installed extension predates serial chains; rebuild it"
        )
    return fn


def _call(name: str, *args: Any) -> Any:
    """Call the Rust core's ``name`` with already validated arguments."""
    return _core_fn(name)(*args)


def _matrix(
    value: Any, shape: tuple[int, ...], fld: str, within: rg.Range | None = None
) -> NDArray[np.float64]:
    """A finite array of this shape; ``within``: every nonzero entry in that range in
    magnitude."""
    expected = f"an array of shape {shape} of finite numbers"
    if within is not None:
        expected += f", each {within.text()} in magnitude"
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise cv._fail(fld, expected, value) from None
    if a.shape != shape:
        raise cv._fail(fld, expected, f"shape {a.shape}")
    if not np.all(np.isfinite(a)) or within is not None and not within.contains_magnitudes(a):
        raise cv._fail(fld, expected, value)
    return a


def _limit(value: Any, fld: str) -> float:
    """A joint's position limit: -inf or inf (unlimited), or within :data:`avservo.ranges.ANGLE`."""
    expected = f"-inf or inf (unlimited), or a number {rg.ANGLE.text()}"
    try:
        v = float(value)
    except (TypeError, ValueError, OverflowError):
        raise cv._fail(fld, expected, value) from None
    if math.isnan(v) or math.isfinite(v) and not rg.ANGLE.contains(np.float64(v)):
        raise cv._fail(fld, expected, value)
    return v


def _real(value: Any, fld: str, *, nonneg: bool = False, expected: str | None = None) -> float:
    """A finite real number: Python or NumPy ints and floats (a 0-d array too); bool, complex,
    str, None and the like are refused."""
    expected = expected or ("a finite number" + (" >= 0" if nonneg else ""))
    v = value
    if isinstance(v, np.ndarray) and v.ndim == 0:
        v = v[()]
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Real):
        raise cv._fail(fld, expected, value)
    try:
        x = float(v)
    except (OverflowError, TypeError, ValueError):
        raise cv._fail(fld, expected, value) from None
    if not math.isfinite(x) or (nonneg and x < 0):
        raise cv._fail(fld, expected, value)
    return x


def _actuator_limit(value: Any, fld: str) -> float | None:
    """A joint's ``effort`` or ``velocity`` limit: ``None`` (the model gives none) or a number
    > 0 (``inf`` reads as ``None``: no limit)."""
    if value is None:
        return None
    expected = f"None (no limit in the model) or a number > 0, {rg.TORQUE.text()}"
    v = value[()] if isinstance(value, np.ndarray) and value.ndim == 0 else value
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Real):
        raise cv._fail(fld, expected, value)
    try:
        x = float(v)
    except OverflowError:
        raise cv._fail(fld, expected, value) from None
    if math.isnan(x) or x <= 0 or not rg.TORQUE.contains(np.float64(x)):
        raise cv._fail(fld, expected, value)
    return None if math.isinf(x) else x


def _add_armature(joints: list[Joint], armature: Any) -> None:
    """Add ``armature`` to a chain's ``joints``: a number for every joint, a sequence of ``dof``
    numbers, or a ``{joint_name: number}`` dict (each >= 0, kg m^2)."""
    if armature is None:
        return
    n, names = len(joints), [j.name for j in joints]
    expected = (
        f"a number >= 0 (every joint), a sequence of {n} numbers >= 0 (one per joint, in the order "
        f"{names}), or a {{joint_name: number >= 0}} dict"
    )
    if isinstance(armature, Mapping):
        for name, value in armature.items():
            fld = f"armature[{name!r}]"
            if name not in names:
                raise ConfigError(
                    f"invalid {fld}: {name!r} is not a joint of the chain (joints: {names})",
                    fld,
                    "a joint name of the chain: " + ", ".join(names),
                )
            jt = joints[names.index(name)]
            jt.armature = float(jt.armature) + _real(value, fld, nonneg=True)
        return
    if isinstance(armature, (str, bytes)) or not (
        isinstance(armature, (list, tuple)) or (isinstance(armature, np.ndarray) and armature.ndim > 0)
    ):
        add = [_real(armature, "armature", nonneg=True, expected=expected)] * n
    else:
        items = list(armature) if isinstance(armature, (list, tuple)) else list(armature.reshape(-1))
        if (isinstance(armature, np.ndarray) and armature.ndim != 1) or len(items) != n:
            shape = armature.shape if isinstance(armature, np.ndarray) else (len(items),)
            raise cv._fail("armature", expected, f"shape {shape}")
        add = [_real(v, f"armature[{i}]", nonneg=True, expected=expected) for i, v in enumerate(items)]
    for j, a in zip(joints, add, strict=True):
        j.armature = float(j.armature) + a
