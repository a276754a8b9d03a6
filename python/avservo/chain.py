"""Generic serial chains of revolute joints: URDF and DH input, a Rust core for the kinematics,
the rigid-body dynamics and their linear parametrization.

Conventions (those of URDF and Pinocchio): joint ``i`` sits at a fixed origin (rotation and
translation) in link ``i-1``'s frame (link ``-1`` is the base); link ``i``'s frame is the joint
frame rotated by ``q_i`` about the joint's unit axis. A :class:`Link` holds its mass, centre of
mass and inertia tensor about the centre of mass, all in its own frame. Named extra frames (the
fixed links of a URDF such as ``tool0``, the DH ``"flange"``) are rigidly attached to one link, so
a feature point can be named by frame. Units: m, kg, kg m^2, rad, N m s/rad.

    >>> import avservo
    >>> arm = avservo.chain.puma560()           # doctest: +SKIP
    >>> arm.point_jacobian([0.0] * 6, "flange", [0, 0, 0.05]).shape   # doctest: +SKIP
    (3, 6)
"""

from __future__ import annotations

import math
import numbers
import os
import stat
import time
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _convert as cv
from . import ranges as rg
from ._errors import ConfigError
from ._strict import strict

__all__ = [
    "BaseParameters",
    "InertiaRepair",
    "InertiaRepairWarning",
    "Joint",
    "Link",
    "SerialChain",
    "balance_inertia",
    "paper_arm",
    "paper_arm_chain",
    "puma560",
    "ur5",
]

#: |limit| at or above this is read from a URDF as unlimited (``to_urdf`` writes infinite limits so).
URDF_INFINITE_LIMIT = 1e300

#: The largest robot description :meth:`SerialChain.from_urdf` and :meth:`SerialChain.from_mjcf`
#: read (bytes, the files an MJCF includes counted together): a robot of a few hundred links
#: is well under 1 MB. Assign another value to change it (``float("inf")``: none).
MAX_MODEL_BYTES = 16 * 2**20

#: The longest a URDF or MJCF may take to read (s, wall time): avservo's own work on the
#: model is checked against it as it goes (MuJoCo's compilation of an MJCF is bounded by
#: :data:`MAX_MODEL_BYTES` instead). Assign another value to change it.
MAX_MODEL_SECONDS = 30.0

_MOVABLE_TYPES = ("revolute", "continuous", "prismatic", "floating", "planar")
_URDF_TYPES = (*_MOVABLE_TYPES, "fixed")


# --------------------------------------------------------------------------------------------
# small geometry helpers
# --------------------------------------------------------------------------------------------


def _rot_x(a: float) -> NDArray[np.float64]:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot_y(a: float) -> NDArray[np.float64]:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rot_z(a: float) -> NDArray[np.float64]:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rpy_to_matrix(rpy: ArrayLike) -> NDArray[np.float64]:
    """URDF roll-pitch-yaw to a rotation matrix: ``R = Rz(yaw) Ry(pitch) Rx(roll)``."""
    r, p, y = (float(v) for v in np.asarray(rpy, dtype=float).reshape(3))
    return _rot_z(y) @ _rot_y(p) @ _rot_x(r)


def matrix_to_rpy(rot: ArrayLike) -> NDArray[np.float64]:
    """Roll, pitch, yaw with ``rpy_to_matrix(matrix_to_rpy(R)) == R`` to rounding, also at and
    near the gimbal lock (pitch = +-pi/2): yaw is taken first, then roll and pitch from
    ``Rz(-yaw) R = Ry(pitch) Rx(roll)``, whose entries are well conditioned everywhere."""
    r = np.asarray(rot, dtype=float).reshape(3, 3)
    yaw = math.atan2(r[1, 0], r[0, 0]) if math.hypot(r[0, 0], r[1, 0]) > 1e-12 else 0.0
    rp = _rot_z(-yaw) @ r  # = Ry(pitch) Rx(roll)
    roll = math.atan2(-rp[1, 2], rp[1, 1])
    pitch = math.atan2(-rp[2, 0], rp[0, 0])
    return np.array([roll, pitch, yaw])


def _rot_axis(axis: NDArray[np.float64], angle: float) -> NDArray[np.float64]:
    """Rotation by ``angle`` about the unit ``axis`` (Rodrigues)."""
    k = _skew(np.asarray(axis, dtype=float))
    return np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)


def _pose(rot: ArrayLike, xyz: ArrayLike) -> NDArray[np.float64]:
    t = np.eye(4)
    t[:3, :3] = rot
    t[:3, 3] = xyz
    return t


def _skew(v: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _shift(mass: float, c: NDArray[np.float64]) -> NDArray[np.float64]:
    """m (|c|^2 I - c c^T): the parallel-axis term."""
    return mass * (float(c @ c) * np.eye(3) - np.outer(c, c))


def inertial_to_params(mass: float, com: ArrayLike, inertia: ArrayLike) -> NDArray[np.float64]:
    """The 10 standard parameters ``[m, m c, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]`` about the frame
    origin (Pinocchio's ``Inertia.toDynamicParameters`` order) from mass, centre of mass and the
    inertia tensor about the centre of mass (all in that frame)."""
    c = np.asarray(com, dtype=float).reshape(3)
    io = np.asarray(inertia, dtype=float).reshape(3, 3) + _shift(mass, c)
    return np.array(
        [mass, *(mass * c), io[0, 0], io[0, 1], io[1, 1], io[0, 2], io[1, 2], io[2, 2]], dtype=float
    )


def params_to_inertial(p: ArrayLike) -> tuple[float, NDArray[np.float64], NDArray[np.float64]]:
    """Inverse of :func:`inertial_to_params`: (mass, com, inertia about the com)."""
    p = np.asarray(p, dtype=float).reshape(10)
    m = float(p[0])
    c = p[1:4] / m if m > 0 else np.zeros(3)
    io = np.array([[p[4], p[5], p[7]], [p[5], p[6], p[8]], [p[7], p[8], p[9]]])
    return m, c, io - _shift(m, c)


# --------------------------------------------------------------------------------------------
# data classes
# --------------------------------------------------------------------------------------------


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


@dataclass
class BaseParameters:
    """The identifiable (base) dynamic parameters of a chain: ``values = theta_b = k @ theta``
    (p_b,) with ``Y[:, independent] @ values == Y @ theta`` for every state (``k``: the (p_b, 12 n)
    projection matrix); ``names`` describe them."""

    independent: list[int]
    k: NDArray[np.float64]
    names: list[str]
    values: NDArray[np.float64]


def _core_fn(name: str):
    from . import _core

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


def _add_armature(chain: SerialChain, armature: Any) -> None:
    """Add ``armature`` to the chain's joints: a number for every joint, a sequence of ``dof``
    numbers, or a ``{joint_name: number}`` dict (each >= 0, kg m^2)."""
    if armature is None:
        return
    n, names = chain.dof, chain.joint_names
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
            jt = chain.joints[names.index(name)]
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
    for j, a in zip(chain.joints, add, strict=True):
        j.armature = float(j.armature) + a


#: A joint axis's entries in magnitude (normalized by the core; 1e308 would overflow the norm).
_AXIS = rg.Range(1e-300, 1e6, "")


# --------------------------------------------------------------------------------------------
# the chain
# --------------------------------------------------------------------------------------------


@strict
@dataclass
class SerialChain:
    """A serial chain of ``n`` revolute joints and ``n`` links (see the module docs for the frame
    conventions), gravity in the base frame, and extra named ``frames`` mapping a name to
    ``(link index, 4x4 pose in that link's frame)``.

    Build one with :meth:`from_urdf`, :meth:`from_dh`, a preset (:func:`puma560`, :func:`ur5`,
    :func:`paper_arm`) or directly. Points on the robot are named by ``(link, offset)`` where
    ``link`` is a link index, a link name, a joint name (the link it moves) or a frame name (the
    offset is then in that frame); see :meth:`resolve_point`.
    """

    joints: list[Joint]
    links: list[Link]
    gravity_acceleration: Any = field(default_factory=lambda: np.array([0.0, 0.0, -9.81]))
    name: str = ""
    frames: dict[str, tuple[int, Any]] = field(default_factory=dict)
    #: Name of the base (root) link, used by :meth:`to_urdf`.
    base_link: str = "base_link"

    # ---------------------------------------------------------------- conversion

    @property
    def dof(self) -> int:
        """Number of joints."""
        return len(self.joints)

    def to_core(self) -> dict[str, Any]:
        """The chain as the dict the Rust core takes (validated here for shapes and finiteness)."""
        n = self.dof
        if n == 0:
            raise ConfigError("invalid chain.joints: expected at least one joint, got none", "chain.joints")
        if len(self.links) != n:
            raise cv._fail("chain.links", f"{n} links, one per joint", f"{len(self.links)} links")
        rot = np.empty((n, 3, 3))
        xyz = np.empty((n, 3))
        axis = np.empty((n, 3))
        lower = np.empty(n)
        upper = np.empty(n)
        arm = np.empty(n)
        fric = np.empty(n)
        inertia = np.empty((n, 10))
        for i, (j, lk) in enumerate(zip(self.joints, self.links, strict=True)):
            pre = f"chain.joints[{i}]"
            r = _matrix(j.origin_rotation, (3, 3), f"{pre}.origin_rotation")
            if np.abs(r).max() > 1 + 1e-9 or np.abs(r.T @ r - np.eye(3)).max() > 1e-9 or np.linalg.det(r) < 0:
                raise cv._fail(
                    f"{pre}.origin_rotation", "a rotation matrix (orthonormal, det +1)", r.tolist()
                )
            rot[i] = r
            xyz[i] = _matrix(j.origin_xyz, (3,), f"{pre}.origin_xyz", rg.POSITION)
            a = _matrix(j.axis, (3,), f"{pre}.axis", _AXIS)
            na = float(np.linalg.norm(a))
            if na < 1e-12:
                raise cv._fail(f"{pre}.axis", "a nonzero 3-vector", a.tolist())
            axis[i] = a / na
            lower[i] = _limit(j.lower, f"{pre}.lower")
            upper[i] = _limit(j.upper, f"{pre}.upper")
            if lower[i] > upper[i]:
                raise cv._fail(f"{pre}.lower", f"lower <= upper ({upper[i]})", lower[i])
            _actuator_limit(j.effort, f"{pre}.effort")  # validated here, not read by the core
            _actuator_limit(j.velocity, f"{pre}.velocity")
            arm[i] = cv.scalar(j.armature, f"{pre}.armature", nonneg=True, within=rg.ARMATURE)
            fric[i] = cv.scalar(j.friction, f"{pre}.friction", nonneg=True, within=rg.FRICTION)
            lpre = f"chain.links[{i}]"
            m = cv.scalar(lk.mass, f"{lpre}.mass", nonneg=True, within=rg.MASS)
            inertia[i] = inertial_to_params(
                m,
                _matrix(lk.com, (3,), f"{lpre}.com", rg.POSITION),
                _matrix(lk.inertia, (3, 3), f"{lpre}.inertia", rg.Range(0.0, rg.INERTIA.hi, rg.INERTIA.unit)),
            )
        return {
            "joint_names": [str(j.name) for j in self.joints],
            "origin_rotation": rot,
            "origin_xyz": xyz,
            "axis": axis,
            "lower": lower,
            "upper": upper,
            "armature": arm,
            "friction": fric,
            "inertia": inertia,
            "gravity": np.asarray(
                cv.vector(self.gravity_acceleration, 3, "chain.gravity_acceleration", within=rg.GRAVITY)
            ),
        }

    @classmethod
    def from_core(
        cls,
        d: dict[str, Any],
        *,
        link_names: list[str] | None = None,
        name: str = "",
        frames: dict[str, tuple[int, Any]] | None = None,
    ) -> SerialChain:
        """A chain from the Rust core's dict form (see :meth:`to_core`)."""
        n = len(d["joint_names"])
        names = (
            link_names
            if link_names is not None
            else d.get("link_names") or [f"link{i + 1}" for i in range(n)]
        )
        joints, links = [], []
        for i in range(n):
            joints.append(
                Joint(
                    name=str(d["joint_names"][i]),
                    origin_xyz=np.array(d["origin_xyz"][i], dtype=float),
                    origin_rotation=np.array(d["origin_rotation"][i], dtype=float),
                    axis=np.array(d["axis"][i], dtype=float),
                    lower=float(d["lower"][i]),
                    upper=float(d["upper"][i]),
                    armature=float(d["armature"][i]),
                    friction=float(d["friction"][i]),
                )
            )
            m, c, ic = params_to_inertial(d["inertia"][i])
            links.append(Link(str(names[i]), m, c, ic))
        return cls(joints, links, np.array(d["gravity"], dtype=float), name, dict(frames or {}))

    # ---------------------------------------------------------------- points and frames

    def resolve_point(
        self, link: int | str, offset: ArrayLike = (0.0, 0.0, 0.0)
    ) -> tuple[int, NDArray[np.float64]]:
        """``(link index, offset in that link's frame)`` of a point given as ``offset`` (m) in
        ``link``: a link index (negative counts from the end), a link name, a joint name (the
        link it moves) or a frame name of :attr:`frames` (``offset`` is then in that frame)."""
        off = np.asarray(cv.vector(offset, 3, "offset"))
        n = self.dof
        if isinstance(link, (int, np.integer)) and not isinstance(link, bool):
            i = int(link)
            if not -n <= i < n:
                raise cv._fail("link", f"a link index in [-{n}, {n})", i)
            return i % n, off
        if isinstance(link, str):
            for i, lk in enumerate(self.links):
                if lk.name == link:
                    return i, off
            for i, j in enumerate(self.joints):
                if j.name == link:
                    return i, off
            if link in self.frames:
                i, pose = self.frames[link]
                t = _matrix(pose, (4, 4), f"frames[{link!r}]")
                return int(i), t[:3, :3] @ off + t[:3, 3]
        known = [lk.name for lk in self.links] + [j.name for j in self.joints] + list(self.frames)
        raise cv._fail(
            "link", f"a link index, or one of the link, joint or frame names {sorted(set(known))}", link
        )

    # ---------------------------------------------------------------- evaluation

    def _q(self, q: ArrayLike, fld: str = "q") -> NDArray[np.float64]:
        return np.asarray(cv.vector(q, self.dof, fld))

    def check(self) -> None:
        """Validate the chain in the Rust core (inertials physical, M(q) positive definite, ...)."""
        _call("chain_check", self.to_core())

    @property
    def limits(self) -> NDArray[np.float64]:
        """Joint position limits (n, 2): ``[lower, upper]`` rows (rad; +-inf when unlimited)."""
        return np.array([[float(j.lower), float(j.upper)] for j in self.joints]).reshape(self.dof, 2)

    @property
    def effort_limits(self) -> NDArray[np.float64]:
        """The actuators' torque limits (n,) of :attr:`Joint.effort` (N m; ``inf`` where the
        model gives none)."""
        return self._joint_limits("effort")

    @property
    def velocity_limits(self) -> NDArray[np.float64]:
        """The joints' velocity limits (n,) of :attr:`Joint.velocity` (rad/s; ``inf`` where the
        model gives none)."""
        return self._joint_limits("velocity")

    def _joint_limits(self, attr: str) -> NDArray[np.float64]:
        return np.array(
            [
                _actuator_limit(getattr(j, attr), f"chain.joints[{i}].{attr}") or math.inf
                for i, j in enumerate(self.joints)
            ]
        )

    @property
    def joint_names(self) -> list[str]:
        return [j.name for j in self.joints]

    @property
    def link_names(self) -> list[str]:
        return [lk.name for lk in self.links]

    @property
    def repairs(self) -> tuple[InertiaRepair, ...]:
        """The inertias :meth:`from_urdf` or :meth:`from_mjcf` with ``inertia="balance"``
        repaired to load this chain (:class:`InertiaRepair` records, in the order the file was
        read; each was also an :class:`InertiaRepairWarning`). Empty for every other chain, and
        for copies made through :func:`dataclasses.replace` or :meth:`from_core`."""
        return tuple(getattr(self, "_repairs", ()))

    def forward_kinematics(self, q: ArrayLike) -> NDArray[np.float64]:
        """Poses (n, 4, 4) of every link frame in the base frame."""
        return np.asarray(_call("chain_fk", self.to_core(), self._q(q)))

    def frame_pose(self, q: ArrayLike, frame: int | str) -> NDArray[np.float64]:
        """Pose (4x4) in the base frame of a link (index or name) or a named frame."""
        i, _ = self.resolve_point(frame)
        t = self.forward_kinematics(q)[i]
        if (
            isinstance(frame, str)
            and frame in self.frames
            and frame not in self.link_names + self.joint_names
        ):
            t = t @ _matrix(self.frames[frame][1], (4, 4), f"frames[{frame!r}]")
        return t

    def point(
        self, q: ArrayLike, link: int | str, offset: ArrayLike = (0.0, 0.0, 0.0)
    ) -> NDArray[np.float64]:
        """Position (m, base frame) of the point ``offset`` on ``link`` (see :meth:`resolve_point`)."""
        i, off = self.resolve_point(link, offset)
        t = self.forward_kinematics(q)[i]
        return t[:3, :3] @ off + t[:3, 3]

    def point_jacobian(
        self, q: ArrayLike, link: int | str, offset: ArrayLike = (0.0, 0.0, 0.0)
    ) -> NDArray[np.float64]:
        """Translational Jacobian (3, n) of that point, in the base frame: ``rdot = J qd``."""
        i, off = self.resolve_point(link, offset)
        return np.asarray(_call("chain_point_jacobian", self.to_core(), self._q(q), i, off))

    def inertia(self, q: ArrayLike) -> NDArray[np.float64]:
        """Joint-space inertia matrix M(q) (n, n), armature included."""
        return np.asarray(_call("chain_inertia", self.to_core(), self._q(q)))

    def coriolis(self, q: ArrayLike, qd: ArrayLike) -> NDArray[np.float64]:
        """Christoffel Coriolis matrix C(q, qd) (n, n); Mdot - 2C is skew-symmetric."""
        return np.asarray(_call("chain_coriolis", self.to_core(), self._q(q), self._q(qd, "qd")))

    def gravity(self, q: ArrayLike) -> NDArray[np.float64]:
        """Gravity torques g(q) (n,) (N m), for the acceleration :attr:`gravity_acceleration`."""
        return np.asarray(_call("chain_gravity", self.to_core(), self._q(q)))

    def slotine_li(self, q: ArrayLike, qd: ArrayLike, v: ArrayLike, a: ArrayLike) -> NDArray[np.float64]:
        """``M(q) a + C(q, qd) v + g(q) + F v`` (n,), F = diag(friction)."""
        return np.asarray(
            _call(
                "chain_slotine_li",
                self.to_core(),
                self._q(q),
                self._q(qd, "qd"),
                self._q(v, "v"),
                self._q(a, "a"),
            )
        )

    def dynamics_regressor(
        self, q: ArrayLike, qd: ArrayLike, v: ArrayLike, a: ArrayLike
    ) -> NDArray[np.float64]:
        """Slotine–Li regressor Y (n, 12 n) with ``Y @ parameters() == slotine_li(q, qd, v, a)``;
        columns: 10 per link (see :meth:`parameter_names`), then n armatures, then n frictions."""
        return np.asarray(
            _call(
                "chain_regressor",
                self.to_core(),
                self._q(q),
                self._q(qd, "qd"),
                self._q(v, "v"),
                self._q(a, "a"),
            )
        )

    def parameters(self) -> NDArray[np.float64]:
        """The standard parameters theta (12 n,) in the order of :meth:`dynamics_regressor`."""
        return np.asarray(_call("chain_parameters", self.to_core()))

    def parameter_names(self) -> list[str]:
        """Names of the entries of :meth:`parameters`."""
        return list(_call("chain_parameter_names", self.to_core()))

    def base_parameters(self, samples: int = 200, seed: int = 0, tol: float = 1e-10) -> BaseParameters:
        """The identifiable base parameters, found numerically from ``samples`` random states."""
        # range-checked before the casts (the core takes samples and the seed as integers)
        samples = int(cv.scalar(samples, "samples", within=rg.Range(1.0, 1e6, "states")))
        seed = cv.integer(seed, "seed", lo=0, hi=2**64 - 1, expected="an integer in [0, 2**64)")
        tol = cv.scalar(tol, "tol", positive=True)
        r = _call("chain_base_parameters", self.to_core(), samples, seed, tol)
        return BaseParameters(
            independent=[int(i) for i in r["independent"]],
            k=np.asarray(r["k"], dtype=float),
            names=list(r["names"]),
            values=np.asarray(r["theta_b"], dtype=float),
        )

    def forward_dynamics(self, q: ArrayLike, qd: ArrayLike, u: ArrayLike) -> NDArray[np.float64]:
        """Joint accelerations ``qdd = M^-1 (u - C qd - g - F qd)``."""
        return np.asarray(
            _call("chain_forward_dynamics", self.to_core(), self._q(q), self._q(qd, "qd"), self._q(u, "u"))
        )

    # ---------------------------------------------------------------- constructors

    @classmethod
    def from_dh(
        cls,
        rows: ArrayLike,
        convention: str = "standard",
        masses: ArrayLike | None = None,
        coms: ArrayLike | None = None,
        inertias: ArrayLike | None = None,
        armature: ArrayLike | None = None,
        friction: ArrayLike | None = None,
        gravity: ArrayLike = (0.0, 0.0, -9.81),
        limits: ArrayLike | None = None,
        joint_names: list[str] | None = None,
        name: str = "",
    ) -> SerialChain:
        """A chain from a Denavit–Hartenberg table, rows ``(theta_offset, d, a, alpha)`` (``q_i``
        adds to ``theta_offset``).

        - ``convention="standard"``: ``T_i = Rz(theta) Tz(d) Tx(a) Rx(alpha)``;
        - ``convention="modified"`` (Craig): rows hold ``(theta_offset, d_i, a_{i-1}, alpha_{i-1})``
          and ``T_i = Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(theta) Tz(d)``.

        ``masses`` (n,), ``coms`` (n, 3) and ``inertias`` (n, 3, 3, about the centre of mass) are
        given in DH frame ``i`` (zero when omitted); ``limits`` (n, 2). The frames ``"dh1"`` ..
        ``"dhN"`` (DH frame i) and ``"flange"`` (the last DH frame) are added to :attr:`frames`.
        """
        conv = {"standard": False, "modified": True}
        if convention not in conv:
            raise cv._fail("convention", "'standard' or 'modified'", convention)
        try:
            r = np.asarray(rows, dtype=float)
        except (TypeError, ValueError):
            r = None
        if r is None or r.ndim != 2 or r.shape[1] != 4 or r.shape[0] == 0:
            raise cv._fail("rows", "an (n, 4) array of (theta_offset, d, a, alpha) rows", rows)
        n = r.shape[0]
        r = _matrix(r, (n, 4), "rows")
        m = np.zeros(n) if masses is None else np.asarray(cv.vector(masses, n, "masses", nonneg=True))
        c = np.zeros((n, 3)) if coms is None else _matrix(coms, (n, 3), "coms")
        ic = np.zeros((n, 3, 3)) if inertias is None else _matrix(inertias, (n, 3, 3), "inertias")
        arm = np.zeros(n) if armature is None else np.asarray(cv.vector(armature, n, "armature", nonneg=True))
        fr = np.zeros(n) if friction is None else np.asarray(cv.vector(friction, n, "friction", nonneg=True))
        g = np.asarray(cv.vector(gravity, 3, "gravity"))
        lim = None
        if limits is not None:
            try:
                lim = np.asarray(limits, dtype=float)
            except (TypeError, ValueError):
                lim = np.full((0,), np.nan)
            if lim.shape != (n, 2) or np.isnan(lim).any() or np.any(lim[:, 0] > lim[:, 1]):
                raise cv._fail("limits", f"an ({n}, 2) array of [lower, upper] rows, lower <= upper", limits)
        if joint_names is not None and (len(joint_names) != n or len(set(joint_names)) != n):
            raise cv._fail("joint_names", f"{n} distinct names", joint_names)
        params = np.array([inertial_to_params(m[i], c[i], ic[i]) for i in range(n)])
        d, flange = _call("chain_from_dh", r, conv[convention], params, arm, fr, g)
        if joint_names is not None:
            d = dict(d, joint_names=[str(s) for s in joint_names])
        chain = cls.from_core(d, name=name)
        if lim is not None:
            for j, (lo, hi) in zip(chain.joints, lim, strict=True):
                j.lower, j.upper = float(lo), float(hi)
        for i in range(n):
            if conv[convention]:
                t = np.eye(4)
            else:
                _, dd, aa, al = r[i]
                t = _pose(_rot_x(al), [aa, 0.0, dd])
            chain.frames[f"dh{i + 1}"] = (i, t)
        chain.frames["flange"] = (n - 1, np.asarray(flange, dtype=float).reshape(4, 4))
        return chain

    @classmethod
    def from_urdf(
        cls,
        source: str | os.PathLike[str] | bytes,
        tip_link: str | None = None,
        root_link: str | None = None,
        gravity: ArrayLike = (0.0, 0.0, -9.81),
        locked: dict[str, float] | None = None,
        armature: Any = None,
        inertia: str = "check",
    ) -> SerialChain:
        """The serial chain from ``root_link`` (default: the tree's root) to ``tip_link`` of a URDF,
        with everything else that hangs from the chain locked rigidly onto it.

        - Input: the path of a regular file (``str``, ``bytes`` or path-like), or the XML text
          itself (``str`` or ``bytes`` whose first character after an optional UTF-8 byte-order
          mark and white space is ``<``). A path that is not a regular file (a FIFO, a directory,
          a device) is refused before it is opened.
        - Joints: ``revolute`` (``<limit lower upper>``; unlimited without ``<limit>``) and
          ``continuous`` (unlimited); ``<origin xyz rpy>`` with ``R = Rz(yaw) Ry(pitch) Rx(roll)``;
          ``<axis xyz>`` (default 1 0 0, normalized); ``<dynamics damping>`` is the viscous
          friction, and an avservo-specific ``<dynamics armature="...">`` the armature (URDF's
          Coulomb ``friction`` is ignored). Limits of magnitude >= 1e300 read as unlimited.
        - Actuator limits: ``<limit effort velocity>`` of revolute and continuous joints become
          :attr:`Joint.effort` (N m) and :attr:`Joint.velocity` (rad/s). The URDF specification
          requires both attributes, so generated files often write 0 for "not given": an absent
          attribute, 0 or a value >= 1e300 reads as ``None`` (no limit in the model); a negative
          one is an error. Locked joints' limits are dropped with the joints.
        - ``fixed`` joints are composed into the next joint's origin; the inertials of links
          fixed to a moving link are merged into it, and every fixed link attached to a moving
          link (``tool0``, ``ee_link``, sensor frames) becomes a named frame. Links fixed to the
          root do not move and are dropped, and so are movable branches on the root link.
        - **Lock, don't drop.** Every other movable joint that is not a joint of the chain (the
          fingers of a gripper, a side branch off a moving link, everything beyond the tip) is
          locked: revolute and continuous joints rotate, prismatic ones translate, by their
          value in ``locked`` (``{joint_name: value}``, rad or m, within the joint's limits);
          without one, a ``<mimic>`` joint takes ``multiplier * value + offset`` of the joint it
          mimics, any other joint 0, clipped into its limits (floating and planar joints: their
          zero configuration). The links they carry are then merged rigidly into the chain link
          they hang from (mass, centre of mass and the full inertia tensor, rotated and moved by
          the parallel-axis theorem) and become named frames at their locked pose, exactly as
          Pinocchio's ``buildReducedModel(model, joints, q_ref)``. A joint of the path named in
          ``locked`` is locked too (it leaves the chain). A ``<mimic>`` joint whose master is a
          joint of the chain is not rigid and must be given in ``locked`` explicitly.
        - **The tip without ``tip_link``.** The chain follows fixed joints, joints named in
          ``locked`` and *candidate* joints: revolute or continuous joints that neither carry a
          ``<mimic>`` nor are mimicked by one (the coupled joints of a gripper's jaws). Prismatic,
          planar and floating joints are never candidates, so a prismatic jaw is always locked.
          From the root, the chain goes down while exactly one child branch holds candidate
          joints, and ends at a link where none does. Where several do, they are taken for an end
          effector (e.g. the revolute fingers of a gripper) and locked if each has fewer candidate
          joints than the chain before the branch point; otherwise (two arms on a torso, a side
          branch as long as the rest of the arm) the tip is ambiguous and ``tip_link`` is
          required; the error lists the leaf links. A single revolute jaw without ``<mimic>``
          cannot be told from a wrist joint: pass ``tip_link`` for such a gripper.
        - Links: ``<inertial>`` (``<mass>``, ``<origin xyz rpy>`` of the centre-of-mass frame,
          ``<inertia>`` in that frame, rotated here into the link frame). Every link moved by a
          joint of the chain must have one (a zero mass must be written out). Every inertial
          that enters the chain must be one of a rigid body: principal moments >= 0 with each
          at most the sum of the other two (the triangle inequality), both to a relative
          tolerance of :data:`INERTIA_RTOL` times their sum, and an all-zero tensor for a zero
          mass (the PUMA 560 and paper-arm presets break this, so their ``to_urdf()`` is refused).
        - ``inertia``: ``"check"`` (the default) refuses such an inertial, naming the link and
          the option below. ``"balance"`` repairs one that breaks the triangle inequality (as
          vendor files' rounded tensors do, often by 0.4-7 %; Pinocchio and PyBullet load them
          as they are) by the smallest change, :func:`balance_inertia`: the two smaller principal
          moments are raised and the largest lowered by the same amount, along the same
          principal axes, the mass and the centre of mass kept (MuJoCo's ``balanceinertia`` sets
          all three moments to their mean instead). Each repair issues an
          :class:`InertiaRepairWarning` naming the link, the old and new principal moments and
          the relative change, and is recorded in the chain's :attr:`repairs`. A negative
          principal moment and a zero mass with inertia are refused in both modes; inertials that
          do not enter the chain (links fixed to the root) are neither checked nor repaired.
        - Prismatic, planar and floating joints on the chain are an error (lock them with
          ``locked`` or choose another ``tip_link``).
        - ``armature``: added to each joint's armature, as a number (every joint), a sequence of
          :attr:`dof` numbers in chain order, or a ``{joint_name: number}`` dict (kg m^2, >= 0).

        Errors raise :class:`avservo.ConfigError` naming the URDF element or the argument
        (``tip_link``, ``locked['j']``, ``armature``, ``armature['j']``, ``inertia``).
        """
        mode = _inertia_mode(inertia)
        deadline = _Deadline("urdf")
        root = _parse_xml(source)
        chain = _UrdfTree(root, deadline).chain(cls, tip_link, root_link, gravity, locked, armature, mode)
        _warn_repairs(list(chain.repairs), "SerialChain.from_urdf")
        return chain

    @classmethod
    def from_mjcf(
        cls,
        source: Any,
        tip_body: str | None = None,
        locked: dict[str, float] | None = None,
        armature: Any = None,
        inertia: str = "check",
    ) -> SerialChain:
        """The serial chain of hinge joints from MuJoCo's world body to ``tip_body`` of an MJCF
        model (a file path, the XML text as ``str`` or ``bytes``, or a compiled
        ``mujoco.MjModel``), read through the ``mujoco`` package (``pip install
        "avservo[mujoco]"``; a :class:`ConfigError` says so when it is missing).

        - MuJoCo compiles the model (defaults, ``inertiafromgeom``, units), and the chain takes
          the compiled body poses and inertials (``body_mass``, ``body_ipos``, ``body_iquat``,
          ``body_inertia``), each hinge's anchor ``pos`` and ``axis``, its ``range`` (when
          limited; unlimited otherwise), ``armature`` and ``damping`` (the viscous friction).
          MuJoCo's ``frictionloss`` (Coulomb) is ignored (``avservo.simulate(sc,
          plant="mujoco")`` runs the model itself, with it, its limits and its contacts).
          Joint coordinates are MuJoCo's ``qpos``: a hinge rotates by ``qpos - ref``.
        - Actuator limits: :attr:`Joint.effort` is the largest torque the model's actuators can
          apply to the hinge in both directions: the sum over the actuators with a joint
          transmission on it of ``|gear| * F``, ``F`` the actuator's ``forcerange`` when
          ``forcelimited``, else, for a ``<motor>`` (or any fixed-gain, bias-free actuator
          without integrator state), ``|gain| * ctrlrange`` when ``ctrllimited``; then at most the
          joint's ``actuatorfrcrange`` when set. A range ``[lo, hi]`` counts ``min(-lo, hi)``.
          ``None`` when nothing bounds it: no actuator and no ``actuatorfrcrange``, a servo
          (``<position>``, ``<velocity>``, ...) or an unlimited motor without ``forcerange``, or
          a tendon actuator across the joint. MJCF has no joint velocity limit (a
          ``<velocity>`` actuator's ``ctrlrange`` is a set point's range, not a limit), so
          :attr:`Joint.velocity` is ``None``.
        - A link's frame is its joint's frame: the body frame moved to the joint's ``pos``
          (the same as the body frame when ``pos`` is 0). A body with several hinges gives one
          link per hinge (the first ones massless, named ``body/joint``; the last carries the
          body and its name). Bodies fixed to the world are the base; bodies without a joint of
          the chain are merged into their link and become named frames, and so do named sites.
        - Everything that hangs off the chain is locked and merged as in :meth:`from_urdf`:
          hinges and slides at ``locked[name]`` (MuJoCo ``qpos`` units), else, for the first joint
          of an active joint equality, the equality's polynomial of the other joint's value,
          else ``qpos0``; clipped into the range. Ball joints are locked at ``qpos0``.
        - The tip without ``tip_body``: the rule of :meth:`from_urdf`, on bodies: hinges in an
          active joint or tendon equality (a gripper's coupled jaws) and slide, ball and free
          joints are never taken.
        - Refused, with a :class:`ConfigError` naming the body or joint: free, ball and slide
          joints on the chain (lock a slide with ``locked``), springs (``stiffness``) and
          nonlinear damping on its joints, gravity compensation (``gravcomp``) on a body that
          enters the chain, an equality constraint on a joint of the chain, a connect or weld
          between bodies on different links, and a passive tendon across the chain.
        - Gravity: ``<option gravity>``, zero when gravity is disabled. ``armature`` as in
          :meth:`from_urdf` (added to MuJoCo's).
        - ``inertia``: MuJoCo's compiler refuses a body whose principal moments break the
          triangle inequality (unless the file sets ``<compiler balanceinertia="true"/>``, which
          sets them to their mean). ``"check"`` (the default) passes that refusal on as a
          :class:`ConfigError` naming the body and the option; ``"balance"`` repairs, before
          MuJoCo compiles the model again, each explicit ``<inertial>`` (``diaginertia`` or
          ``fullinertia``) that breaks it by the rule of :meth:`from_urdf`
          (:func:`balance_inertia`; then, should MuJoCo still refuse one that its own
          diagonalization puts on the wrong side of the boundary, those within
          :data:`INERTIA_BALANCE_MARGIN` of it), with the same warning and record in
          :attr:`repairs`. Bodies fixed to the world are repaired too (MuJoCo needs them to
          compile), so they have records. It needs ``mujoco.MjSpec`` (mujoco >= 3.2).
          A model MuJoCo compiles as it is is never changed, and an ``MjModel`` (compiled, so
          already physical) is taken as it is.
        """
        from . import _mjcf

        mode = _inertia_mode(inertia)
        mj = _mjcf.mujoco_module()
        repairs: list[InertiaRepair] = []
        model = _mjcf.load_model(mj, source, mode, repairs)
        chain = _mjcf.build_chain(cls, mj, model, tip_body, locked, armature)
        chain._repairs = tuple(repairs)
        chain._mjcf_origin = _mjcf.MjcfOrigin(model, source, chain)
        _warn_repairs(repairs, "SerialChain.from_mjcf")
        return chain

    # ---------------------------------------------------------------- output

    def to_urdf(self, name: str | None = None) -> str:
        """The chain as URDF text (revolute joints, inertials about the centre of mass with the
        full tensor, limits, ``<dynamics damping armature>``, a fixed link per named frame), such
        that :meth:`from_urdf` and Pinocchio's URDF parser read the same robot. Infinite limits
        are written as +-1e300 (URDF has no unlimited revolute joint with one coordinate). :meth:`from_urdf`
        refuses the result when an inertial is not one of a rigid body (the PUMA 560 and paper-arm
        presets' link 1)."""
        d = self.to_core()  # validates
        if name is not None and not isinstance(name, str):
            raise cv._fail("name", "None (the chain's name) or a string", name)
        robot = name if name is not None else (self.name or "avservo_chain")
        names = [self.base_link, *(lk.name for lk in self.links)]
        if len(set(names)) != len(names):
            raise cv._fail("chain.links", "distinct link names, none equal to base_link", names)
        if len(set(self.joint_names)) != self.dof:
            raise cv._fail("chain.joints", "distinct joint names", self.joint_names)
        used = set(names)
        for fname in self.frames:
            if fname in used:
                raise cv._fail(f"frames[{fname!r}]", "a frame name distinct from the link names", fname)
        out = [
            '<?xml version="1.0"?>',
            f'<robot name="{_esc(robot)}">',
            f'  <link name="{_esc(self.base_link)}"/>',
        ]
        parent = self.base_link
        for i, (j, lk) in enumerate(zip(self.joints, self.links, strict=True)):
            lo, hi = (float(d["lower"][i]), float(d["upper"][i]))
            lo = max(lo, -URDF_INFINITE_LIMIT)
            hi = min(hi, URDF_INFINITE_LIMIT)
            out += [
                f'  <joint name="{_esc(j.name)}" type="revolute">',
                f'    <parent link="{_esc(parent)}"/>',
                f'    <child link="{_esc(lk.name)}"/>',
                f"    {_origin(d['origin_rotation'][i], d['origin_xyz'][i])}",
                f'    <axis xyz="{_nums(d["axis"][i])}"/>',
                f'    <limit lower="{_num(lo)}" upper="{_num(hi)}" '
                f'effort="{_num(_actuator_limit(j.effort, f"chain.joints[{i}].effort") or 0.0)}" '
                f'velocity="{_num(_actuator_limit(j.velocity, f"chain.joints[{i}].velocity") or 0.0)}"/>',
                f'    <dynamics damping="{_num(d["friction"][i])}" armature="{_num(d["armature"][i])}"/>',
                "  </joint>",
            ]
            m, c, ic = params_to_inertial(d["inertia"][i])
            out += [
                f'  <link name="{_esc(lk.name)}">',
                "    <inertial>",
                f'      <origin xyz="{_nums(c)}" rpy="0 0 0"/>',
                f'      <mass value="{_num(m)}"/>',
                f'      <inertia ixx="{_num(ic[0, 0])}" ixy="{_num(ic[0, 1])}" ixz="{_num(ic[0, 2])}"'
                f' iyy="{_num(ic[1, 1])}" iyz="{_num(ic[1, 2])}" izz="{_num(ic[2, 2])}"/>',
                "    </inertial>",
                "  </link>",
            ]
            parent = lk.name
        for fname, (li, pose) in self.frames.items():
            li = int(li)
            if not 0 <= li < self.dof:
                raise cv._fail(f"frames[{fname!r}]", f"a link index in [0, {self.dof})", li)
            t = _matrix(pose, (4, 4), f"frames[{fname!r}]")
            out += [
                f'  <joint name="{_esc(fname)}_fixed_joint" type="fixed">',
                f'    <parent link="{_esc(self.links[li].name)}"/>',
                f'    <child link="{_esc(fname)}"/>',
                f"    {_origin(t[:3, :3], t[:3, 3])}",
                "  </joint>",
                f'  <link name="{_esc(fname)}"/>',
            ]
        out.append("</robot>")
        return "\n".join(out) + "\n"


# --------------------------------------------------------------------------------------------
# URDF writing helpers
# --------------------------------------------------------------------------------------------


def _esc(s: str) -> str:
    return str(s).replace("&", "&amp;").replace('"', "&quot;").replace("<", "&lt;").replace(">", "&gt;")


def _num(v: float) -> str:
    v = float(v)
    return "0" if v == 0 else repr(v)


def _nums(v: ArrayLike) -> str:
    return " ".join(_num(x) for x in np.asarray(v, dtype=float).reshape(-1))


def _origin(rot: ArrayLike, xyz: ArrayLike) -> str:
    return f'<origin xyz="{_nums(xyz)}" rpy="{_nums(matrix_to_rpy(rot))}"/>'


# --------------------------------------------------------------------------------------------
# URDF parsing
# --------------------------------------------------------------------------------------------


def _urdf_error(where: str, problem: str, expected: str | None = None) -> ConfigError:
    msg = f"invalid URDF: {where}: {problem}" + (f" (expected {expected})" if expected else "")
    return ConfigError(msg, f"urdf {where}", expected)


_BOM = "\ufeff"


def _looks_like_xml(source: str | bytes) -> bool:
    """XML text, not a path: its first character after an optional UTF-8 byte-order mark and
    white space is ``<`` (no file path of a URDF starts so)."""
    if isinstance(source, (bytes, bytearray)):
        return bytes(source).removeprefix(b"\xef\xbb\xbf").lstrip().startswith(b"<")
    return source.removeprefix(_BOM).lstrip().startswith("<")


class _Deadline:
    """The time limit of reading a model (:data:`MAX_MODEL_SECONDS` from now): ``check()``
    raises a :class:`ConfigError` naming ``what`` once it has passed."""

    def __init__(self, what: str) -> None:
        self.what = what
        self.limit = cv.scalar(
            MAX_MODEL_SECONDS, "avservo.chain.MAX_MODEL_SECONDS", positive=True, inf_ok=True
        )
        self.end = time.monotonic() + self.limit

    def check(self) -> None:
        if time.monotonic() > self.end:
            raise ConfigError(
                f"invalid {self.what}: reading it took longer than {self.limit:g} s "
                "(avservo.chain.MAX_MODEL_SECONDS; raise it for a model this large)",
                self.what,
                f"a model read within {self.limit:g} s",
            )


def _size_limit(size: int, what: str, expected: str) -> None:
    """Refuses a model of more than :data:`MAX_MODEL_BYTES` bytes."""
    limit = cv.scalar(MAX_MODEL_BYTES, "avservo.chain.MAX_MODEL_BYTES", positive=True, inf_ok=True)
    if size > limit:
        raise ConfigError(
            f"invalid {what.lower()}: the model is {size / 2**20:.1f} MiB, more than the "
            f"{limit / 2**20:.1f} MiB of avservo.chain.MAX_MODEL_BYTES (raise it for a model this "
            "large)",
            what.lower(),
            expected,
        )


def _read_regular_file(source: str | os.PathLike[str] | bytes, what: str, used: int = 0) -> bytes:
    """The bytes of a regular file of at most :data:`MAX_MODEL_BYTES` - ``used`` bytes.
    Anything else (a FIFO, a directory, a device, a socket) is refused from ``os.stat`` before
    it is opened, so that a FIFO cannot block the call; the file is then opened non-blocking
    and checked again with ``fstat``, in case it was replaced."""
    path = os.fsdecode(source)
    expected = f"a {what} file path or the {what} XML text"

    def fail(problem: str) -> ConfigError:
        return ConfigError(f"invalid {what.lower()}: {problem}", what.lower(), expected)

    try:
        st = os.stat(path)
    except (OSError, ValueError) as e:
        raise fail(f"cannot read the file {path!r}: {getattr(e, 'strerror', None) or e}") from None
    if not stat.S_ISREG(st.st_mode):
        raise fail(f"{path!r} is not a regular file ({_file_kind(st.st_mode)})")
    _size_limit(used + st.st_size, what, expected)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0))
    except OSError as e:
        raise fail(f"cannot read the file {path!r}: {e.strerror or e}") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise fail(f"{path!r} is not a regular file ({_file_kind(st.st_mode)})")
        _size_limit(used + st.st_size, what, expected)
        with os.fdopen(fd, "rb", closefd=False) as f:
            data = f.read(int(min(st.st_size, 2**62)) + 1)
        _size_limit(used + len(data), what, expected)  # a file that grew since fstat
        return data
    except OSError as e:
        raise fail(f"cannot read the file {path!r}: {e.strerror or e}") from None
    finally:
        os.close(fd)


def _file_kind(mode: int) -> str:
    for test, kind in (
        (stat.S_ISDIR, "a directory"),
        (stat.S_ISFIFO, "a FIFO"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISSOCK, "a socket"),
    ):
        if test(mode):
            return kind
    return "not a regular file"


def _parse_xml(source: str | os.PathLike[str] | bytes) -> ET.Element:
    """The root element of a URDF given as XML text (``str`` or ``bytes``, with or without a
    UTF-8 byte-order mark) or as the path of a regular file (``str``, ``bytes`` or path-like)."""
    expected = "a URDF file path or the URDF XML text"
    try:
        if isinstance(source, (str, bytes, bytearray)) and _looks_like_xml(source):
            _size_limit(len(source), "URDF", expected)
            # the mark and leading white space go (an XML declaration must come first)
            if isinstance(source, str):
                root = ET.fromstring(source.removeprefix(_BOM).lstrip())
            else:
                root = ET.fromstring(bytes(source).removeprefix(b"\xef\xbb\xbf").lstrip())
        elif isinstance(source, (str, bytes, os.PathLike)):
            root = ET.fromstring(_read_regular_file(source, "URDF"))
        else:
            raise cv._fail("urdf", expected, source)
    except ET.ParseError as e:
        raise ConfigError(f"invalid urdf: not well-formed XML: {e}", "urdf", "URDF XML text") from None
    if root.tag != "robot":
        raise _urdf_error(f"root element <{root.tag}>", "not a URDF", "a <robot> root element")
    return root


def _floats(text: str | None, n: int, where: str, default: list[float] | None = None) -> NDArray[np.float64]:
    if text is None:
        if default is None:
            raise _urdf_error(where, "missing", f"{n} numbers")
        return np.array(default, dtype=float)
    parts = text.split()
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        vals = None
    if vals is None or len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise _urdf_error(where, f"malformed value {text!r}", f"{n} finite number{'s' if n > 1 else ''}")
    return np.array(vals)


def _float(el: ET.Element, attr: str, where: str, default: float | None = None, finite: bool = True) -> float:
    text = el.get(attr)
    if text is None:
        if default is None:
            raise _urdf_error(f"{where} {attr}", "missing attribute", "a number")
        return default
    try:
        v = float(text.strip())
    except ValueError:
        raise _urdf_error(f"{where} {attr}", f"malformed value {text!r}", "a number") from None
    if math.isnan(v) or (finite and not math.isfinite(v)):
        raise _urdf_error(f"{where} {attr}", f"malformed value {text!r}", "a finite number")
    return v


def _origin_of(el: ET.Element, where: str) -> NDArray[np.float64]:
    o = el.find("origin")
    if o is None:
        return np.eye(4)
    xyz = _floats(o.get("xyz"), 3, f"{where} <origin xyz>", [0.0, 0.0, 0.0])
    rpy = _floats(o.get("rpy"), 3, f"{where} <origin rpy>", [0.0, 0.0, 0.0])
    return _pose(rpy_to_matrix(rpy), xyz)


class _UrdfTree:
    def __init__(self, robot: ET.Element, deadline: _Deadline | None = None) -> None:
        self.deadline = deadline or _Deadline("urdf")
        self.robot_name = robot.get("name", "")
        #: The inertias ``inertia="balance"`` repaired, in the order the tree is walked.
        self.repairs: list[InertiaRepair] = []
        self.links: dict[str, ET.Element] = {}
        for k, el in enumerate(robot.findall("link")):
            if k % 1024 == 0:
                self.deadline.check()
            name = el.get("name")
            if not name:
                raise _urdf_error("<link>", "a link without a name", 'a name="..." attribute')
            if name in self.links:
                raise _urdf_error(f"link {name!r}", "defined twice", "unique link names")
            self.links[name] = el
        if not self.links:
            raise _urdf_error("<robot>", "no <link>", "at least one link")
        self.joints: dict[str, dict[str, Any]] = {}
        self.parent_joint: dict[str, str] = {}
        self.children: dict[str, list[str]] = {k: [] for k in self.links}
        for k, el in enumerate(robot.findall("joint")):
            if k % 1024 == 0:
                self.deadline.check()
            name = el.get("name")
            if not name:
                raise _urdf_error("<joint>", "a joint without a name", 'a name="..." attribute')
            if name in self.joints:
                raise _urdf_error(f"joint {name!r}", "defined twice", "unique joint names")
            jtype = el.get("type", "")
            where = f"joint {name!r} (type {jtype})"
            if jtype not in _URDF_TYPES:
                raise _urdf_error(where, "unknown joint type", "one of " + ", ".join(_URDF_TYPES))
            pe, ce = el.find("parent"), el.find("child")
            parent = pe.get("link") if pe is not None else None
            child = ce.get("link") if ce is not None else None
            if not parent or not child:
                raise _urdf_error(where, "missing <parent link> or <child link>", "both")
            for role, ln in (("parent", parent), ("child", child)):
                if ln not in self.links:
                    raise _urdf_error(where, f"its {role} link {ln!r} is not defined", "a <link> of the URDF")
            if child in self.parent_joint:
                raise _urdf_error(
                    f"link {child!r}",
                    f"has more than one parent joint ({self.parent_joint[child]!r}, {name!r})",
                    "a tree (one parent joint per link)",
                )
            self.joints[name] = {"el": el, "type": jtype, "parent": parent, "child": child, "where": where}
            self.parent_joint[child] = name
            self.children[parent].append(name)
        # cycles: every link must reach a root by walking up (each link is walked once: a walk
        # stops at a link known to reach one)
        reaches: set[str] = set()
        for k, start in enumerate(self.links):
            if k % 1024 == 0:
                self.deadline.check()
            seen: set[str] = set()
            ln = start
            while ln in self.parent_joint and ln not in reaches:
                if ln in seen:
                    raise _urdf_error(f"link {start!r}", "lies on a cycle of joints", "a tree")
                seen.add(ln)
                ln = self.joints[self.parent_joint[ln]]["parent"]
            reaches.update(seen)

    def _path(self, root: str, tip: str) -> list[str]:
        """Joint names from root down to tip."""
        path = []
        ln = tip
        while ln != root:
            if ln not in self.parent_joint:
                raise _urdf_error(f"tip link {tip!r}", f"is not below the root link {root!r}", "a descendant")
            jn = self.parent_joint[ln]
            path.append(jn)
            ln = self.joints[jn]["parent"]
        return path[::-1]

    def _leaves(self, root: str) -> list[str]:
        out, stack = [], [root]
        while stack:
            ln = stack.pop()
            kids = self.children[ln]
            if not kids:
                out.append(ln)
            stack.extend(self.joints[j]["child"] for j in reversed(kids))
        return out

    # ------------------------------------------------------------ joint data

    def _axis(self, name: str) -> NDArray[np.float64]:
        j = self.joints[name]
        ax_el = j["el"].find("axis")
        where = j["where"]
        axis = _floats(
            ax_el.get("xyz") if ax_el is not None else None, 3, f"{where} <axis xyz>", [1.0, 0.0, 0.0]
        )
        big = float(np.abs(axis).max())
        if big < 1e-12:
            raise _urdf_error(f"{where} <axis xyz>", "a zero axis", "a nonzero 3-vector")
        axis = axis / big  # no overflow in the norm of a huge axis
        return axis / float(np.linalg.norm(axis))

    def _limits(self, name: str) -> tuple[float, float]:
        """``(lower, upper)`` of a revolute or prismatic joint's ``<limit>`` (unlimited without
        one, and for continuous joints; |limit| >= 1e300 reads as unlimited)."""
        j = self.joints[name]
        lim = j["el"].find("limit")
        if j["type"] not in ("revolute", "prismatic") or lim is None:
            return -math.inf, math.inf
        where = j["where"]
        lower = _float(lim, "lower", f"{where} <limit>", 0.0, finite=False)
        upper = _float(lim, "upper", f"{where} <limit>", 0.0, finite=False)
        if lower <= -URDF_INFINITE_LIMIT:
            lower = -math.inf
        if upper >= URDF_INFINITE_LIMIT:
            upper = math.inf
        if lower > upper:
            raise _urdf_error(f"{where} <limit>", f"lower {lower} > upper {upper}", "lower <= upper")
        return lower, upper

    def _actuator_limits(self, name: str) -> tuple[float | None, float | None]:
        """``(effort, velocity)`` of a joint's ``<limit>`` (N m, rad/s): ``None`` when the
        attribute is absent, 0 (URDF's placeholder: the specification requires both attributes,
        and generated files write 0 for "not given") or >= 1e300 (unlimited); negative values
        are an error."""
        j = self.joints[name]
        lim = j["el"].find("limit")
        if lim is None:
            return None, None
        where = f"{j['where']} <limit>"
        out: list[float | None] = []
        for attr in ("effort", "velocity"):
            v = _float(lim, attr, where, 0.0, finite=False)
            if v < 0:
                raise _urdf_error(f"{where} {attr}", f"negative value {v}", "a number >= 0 (0: not given)")
            out.append(None if v == 0.0 or v >= URDF_INFINITE_LIMIT else v)
        return out[0], out[1]

    def _mimic(self, name: str) -> tuple[str, float, float] | None:
        """``(joint it mimics, multiplier, offset)`` of a ``<mimic>`` joint, else None."""
        el = self.joints[name]["el"].find("mimic")
        if el is None:
            return None
        where = f"{self.joints[name]['where']} <mimic>"
        master = el.get("joint")
        if not master or master not in self.joints:
            raise _urdf_error(where, f"mimics an undefined joint {master!r}", "a joint of the URDF")
        return master, _float(el, "multiplier", where, 1.0), _float(el, "offset", where, 0.0)

    def _motion(self, name: str, value: float) -> NDArray[np.float64]:
        """The transform a locked joint adds after its origin: a rotation by ``value`` about a
        revolute or continuous joint's axis, a translation along a prismatic one's."""
        t = self.joints[name]["type"]
        if t in ("revolute", "continuous"):
            return _pose(_rot_axis(self._axis(name), value), np.zeros(3))
        if t == "prismatic":
            return _pose(np.eye(3), self._axis(name) * value)
        return np.eye(4)  # floating, planar: their zero configuration

    # ------------------------------------------------------------ locked joints

    def _locked_arg(self, locked: Any) -> dict[str, float]:
        """``locked`` validated: joint names of the URDF, each with a number within its limits."""
        if locked is None:
            return {}
        if not isinstance(locked, Mapping):
            raise cv._fail("locked", "a {joint_name: value} dict (rad or m)", locked)
        out: dict[str, float] = {}
        for name, value in locked.items():
            fld = f"locked[{name!r}]"
            if not isinstance(name, str) or name not in self.joints:
                raise ConfigError(
                    f"invalid {fld}: no joint {name!r} in the URDF (joints: {sorted(self.joints)})",
                    fld,
                    "a joint name of the URDF",
                )
            jtype = self.joints[name]["type"]
            if jtype not in ("revolute", "continuous", "prismatic"):
                raise cv._fail(
                    fld,
                    "a revolute, continuous or prismatic joint (fixed joints are rigid already; "
                    f"floating and planar ones are locked at their zero configuration), not a {jtype} one",
                    value,
                )
            v = _real(value, fld)
            lo, hi = self._limits(name)
            if not lo <= v <= hi:
                raise cv._fail(fld, f"a value within the joint's limits [{lo}, {hi}]", value)
            out[name] = v
        return out

    def _lock_value(
        self, name: str, locked: dict[str, float], chain: set[str], memo: dict[str, float], seen: tuple = ()
    ) -> float:
        """The value a joint off the chain is locked at: ``locked[name]``, else, for a ``<mimic>``
        joint, ``multiplier * (value of the joint it mimics) + offset``, else 0; clipped into the
        joint's limits."""
        if name in locked:
            return locked[name]
        if name in memo:
            return memo[name]
        j = self.joints[name]
        if j["type"] not in ("revolute", "continuous", "prismatic"):
            return 0.0
        v = 0.0
        mimic = self._mimic(name)
        if mimic is not None and self.joints[mimic[0]]["type"] != "fixed":
            master, mult, off = mimic
            if master in chain:
                fld = f"locked[{name!r}]"
                raise ConfigError(
                    f"invalid {fld}: joint {name!r} mimics {master!r}, a joint of the chain, so it is not "
                    f"rigid and the chain cannot model the coupling; pass locked={{{name!r}: value}} to "
                    "lock it anyway, or choose another tip_link",
                    fld,
                    "a value for a joint that mimics a joint of the chain",
                )
            if master in seen:
                raise _urdf_error(j["where"], "lies on a cycle of <mimic> joints", "acyclic <mimic>")
            v = mult * self._lock_value(master, locked, chain, memo, (*seen, name)) + off
        lo, hi = self._limits(name)
        v = min(max(v, lo), hi)
        memo[name] = v
        return v

    # ------------------------------------------------------------ choosing the chain

    def _candidate(self, name: str, locked: dict[str, float]) -> bool:
        """Whether the automatic chain may take this joint: revolute or continuous, not locked by
        the caller, and neither a ``<mimic>`` joint nor a joint that another one mimics (the
        coupled joints of a gripper's jaws)."""
        j = self.joints[name]
        return (
            j["type"] in ("revolute", "continuous")
            and name not in locked
            and self._mimic(name) is None
            and name not in self._mimicked()
        )

    def _mimicked(self) -> set[str]:
        if not hasattr(self, "_mimicked_cache"):
            self._mimicked_cache = {m[0] for jn in self.joints if (m := self._mimic(jn)) is not None}
        return self._mimicked_cache

    def _auto_path(self, root: str, locked: dict[str, float]) -> list[str]:
        """The joints from ``root`` to the automatic tip (see :meth:`SerialChain.from_urdf`)."""

        def follows(jn: str) -> bool:
            return self.joints[jn]["type"] == "fixed" or jn in locked or self._candidate(jn, locked)

        order, stack = [], [root]
        while stack:
            ln = stack.pop()
            order.append(ln)
            stack.extend(self.joints[jn]["child"] for jn in self.children[ln] if follows(jn))
        depth: dict[str, int] = {}  # most candidate joints on a path below each link

        def below(jn: str) -> int:
            return int(self._candidate(jn, locked)) + depth[self.joints[jn]["child"]]

        for ln in reversed(order):
            depth[ln] = max((below(jn) for jn in self.children[ln] if follows(jn)), default=0)
        path: list[str] = []
        ln, n = root, 0
        while True:
            live = [jn for jn in self.children[ln] if follows(jn) and below(jn) > 0]
            if not live:
                return path
            if len(live) > 1:
                if n > max(below(jn) for jn in live):
                    return path  # shorter branches after the chain: an end effector, locked
                leaves = self._leaves(root)
                branches = ", ".join(f"{jn!r} ({below(jn)} joints)" for jn in live)
                raise ConfigError(
                    f"invalid tip_link: the URDF tree branches at link {ln!r} into chains of revolute "
                    f"joints ({branches}) at least as long as the {n} joints before it, so the tip is "
                    f"ambiguous (leaf links: {leaves}); pass tip_link= to choose the chain",
                    "tip_link",
                    "one of the leaf links " + ", ".join(repr(lf) for lf in leaves),
                )
            jn = live[0]
            path.append(jn)
            n += int(self._candidate(jn, locked))
            ln = self.joints[jn]["child"]

    def _first_movable_below(self, link: str) -> str | None:
        stack = [link]
        while stack:
            ln = stack.pop(0)
            for jn in self.children[ln]:
                if self.joints[jn]["type"] != "fixed":
                    return jn
                stack.append(self.joints[jn]["child"])
        return None

    # ------------------------------------------------------------ the chain

    def chain(
        self,
        cls: type[SerialChain],
        tip: str | None,
        root: str | None,
        gravity: ArrayLike,
        locked: Any = None,
        armature: Any = None,
        inertia: str = "check",
    ) -> SerialChain:
        g = np.asarray(cv.vector(gravity, 3, "gravity"))
        if root is None:
            roots = [k for k in self.links if k not in self.parent_joint]
            if len(roots) != 1:  # cycles are caught above, so there is at least one
                raise _urdf_error("<robot>", f"several root links {roots}", "one tree, or pass root_link")
            root = roots[0]
        elif root not in self.links:
            raise ConfigError(
                f"invalid root_link: no link {root!r} in the URDF (links: {sorted(self.links)})",
                "root_link",
                "a link name of the URDF",
            )
        lock = self._locked_arg(locked)
        if tip is not None:
            if tip not in self.links:
                raise ConfigError(
                    f"invalid tip_link: no link {tip!r} in the URDF (links: {sorted(self.links)})",
                    "tip_link",
                    "a link name of the URDF",
                )
            path = self._path(root, tip)
        else:
            path = self._auto_path(root, lock)
        on_path = set(path)
        movable = [j for j in path if self.joints[j]["type"] != "fixed" and j not in lock]
        for jn in movable:
            j = self.joints[jn]
            if j["type"] not in ("revolute", "continuous"):
                raise _urdf_error(
                    j["where"],
                    "unsupported joint on the chain",
                    f"revolute or continuous joints; lock it with locked={{{jn!r}: value}} or choose "
                    "another tip_link",
                )
        if not movable:
            end = self.joints[path[-1]]["child"] if path else root
            first = self._first_movable_below(end) if tip is None else None
            if first is not None:
                raise _urdf_error(
                    self.joints[first]["where"],
                    "unsupported joint on the chain",
                    "revolute or continuous joints (or pass tip_link=)",
                )
            raise _urdf_error(
                f"chain {root!r} -> {end!r}", "no revolute joint", "at least one revolute or continuous joint"
            )
        index = {jn: i for i, jn in enumerate(movable)}
        n = len(movable)

        # walk the tree from the root: fixed joints and locked joints are rigid, the chain's
        # joints start a new link
        body: dict[str, int] = {root: -1}
        pose: dict[str, NDArray[np.float64]] = {root: np.eye(4)}
        joints: list[Joint | None] = [None] * n
        acc = np.zeros((n, 10))
        moved: set[str] = set()
        frames: dict[str, tuple[int, NDArray[np.float64]]] = {}
        memo: dict[str, float] = {}
        stack = [root]
        while stack:
            ln = stack.pop()
            for jn in self.children[ln]:
                j = self.joints[jn]
                child = j["child"]
                origin = pose[ln] @ _origin_of(j["el"], j["where"])
                if j["type"] == "fixed":
                    body[child], pose[child] = body[ln], origin
                elif jn in index:
                    i = index[jn]
                    body[child], pose[child] = i, np.eye(4)
                    joints[i] = self._joint(jn, origin)
                    moved.add(child)
                elif body[ln] == -1 and jn not in on_path:
                    continue  # a movable branch on the fixed base: it cannot move the chain
                else:  # locked: rigid at its value
                    value = self._lock_value(jn, lock, set(index), memo)
                    body[child], pose[child] = body[ln], origin @ self._motion(jn, value)
                stack.append(child)
        for ln, b in body.items():
            if ln in moved:
                inert = self._inertial(ln, required=True, mode=inertia)
            else:
                inert = self._inertial(ln, required=False, check=b >= 0, mode=inertia)
                if b >= 0:
                    frames[ln] = (b, pose[ln])
            if inert is not None and b >= 0:
                m, c, ic = inert
                t = pose[ln]
                acc[b] += inertial_to_params(m, t[:3, :3] @ c + t[:3, 3], t[:3, :3] @ ic @ t[:3, :3].T)
        links = []
        for i, jn in enumerate(movable):
            with np.errstate(all="ignore"):
                m, c, ic = params_to_inertial(acc[i])
            if not (
                np.all(np.isfinite(acc[i]))
                and np.isfinite(m)
                and np.all(np.isfinite(c))
                and np.all(np.isfinite(ic))
            ):
                raise _urdf_error(
                    f"link '{self.joints[jn]['child']}' <inertial>",
                    "its inertial, merged with those of the links fixed to it, is not finite (it overflows)",
                    "masses, centres of mass and inertias whose products stay below 1e308",
                )
            links.append(Link(self.joints[jn]["child"], m, c, 0.5 * ic + 0.5 * ic.T))
        out = cls([j for j in joints if j is not None], links, g, self.robot_name, frames, base_link=root)
        _add_armature(out, armature)
        out._repairs = tuple(self.repairs)
        return out

    def _joint(self, name: str, origin: NDArray[np.float64]) -> Joint:
        self.deadline.check()
        j = self.joints[name]
        el, where = j["el"], j["where"]
        axis = self._axis(name)
        lower, upper = self._limits(name)
        friction = armature = 0.0
        dyn = el.find("dynamics")
        if dyn is not None:
            friction = _float(dyn, "damping", f"{where} <dynamics>", 0.0)
            armature = _float(dyn, "armature", f"{where} <dynamics>", 0.0)
            for attr, v in (("damping", friction), ("armature", armature)):
                if v < 0:
                    raise _urdf_error(f"{where} <dynamics> {attr}", f"negative value {v}", "a number >= 0")
        effort, velocity = self._actuator_limits(name)
        return Joint(
            name,
            origin[:3, 3].copy(),
            origin[:3, :3].copy(),
            axis,
            lower,
            upper,
            armature,
            friction,
            effort,
            velocity,
        )

    def _inertial(self, link: str, required: bool, check: bool = True, mode: str = "check"):
        """``(mass, centre of mass, inertia about it)`` of a link's ``<inertial>`` in the link
        frame, or None without one. ``check``: refuse an inertial no rigid body has, or, with
        ``mode="balance"``, repair one that breaks the triangle inequality (recorded in
        ``self.repairs``)."""
        self.deadline.check()
        el = self.links[link].find("inertial")
        where = f"link {link!r}"
        if el is None:
            if required:
                parent = self.parent_joint.get(link)
                raise _urdf_error(
                    where,
                    f"moved by joint {parent!r} but has no <inertial>",
                    "an <inertial> with <mass> and <inertia> (write mass 0 explicitly for a massless link)",
                )
            return None
        me = el.find("mass")
        if me is None:
            raise _urdf_error(f"{where} <inertial>", "no <mass>", '<mass value="..."/>')
        m = _float(me, "value", f"{where} <mass>")
        if m < 0:
            raise _urdf_error(f"{where} <mass> value", f"negative mass {m}", "a number >= 0")
        ie = el.find("inertia")
        if ie is None:
            if m != 0:
                raise _urdf_error(f"{where} <inertial>", "no <inertia>", "<inertia ixx ixy ixz iyy iyz izz/>")
            ic = np.zeros((3, 3))
        else:
            v = {
                k: _float(ie, k, f"{where} <inertia>", 0.0)
                for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
            }
            ic = np.array(
                [
                    [v["ixx"], v["ixy"], v["ixz"]],
                    [v["ixy"], v["iyy"], v["iyz"]],
                    [v["ixz"], v["iyz"], v["izz"]],
                ]
            )
        if check:
            ic, rec = _check_physical(m, ic, where, mode, link)
            if rec is not None:
                self.repairs.append(rec)
        t = _origin_of(el, f"{where} <inertial>")
        r = t[:3, :3]
        return m, t[:3, 3].copy(), r @ ic @ r.T


#: Relative tolerance of the physical-inertia checks (principal moments >= 0 and the triangle
#: inequality), relative to the sum of the principal moments.
INERTIA_RTOL = 1e-9

#: ``inertia="balance"`` puts a repaired inertia this far (relative to the sum of its principal
#: moments before) inside the triangle inequality, ``I_1 + I_2 - I_3 = margin * (I_1 + I_2 + I_3)``,
#: not on it: a tensor exactly on the boundary is refused at random by an engine that
#: diagonalizes it again and compares exactly (MuJoCo 4.0 refused over a third of such rotated
#: tensors, none with this margin), while 1e-12 is far below any inertia's precision and far
#: above the rounding of a diagonalization.
INERTIA_BALANCE_MARGIN = 1e-12

#: The values of the ``inertia`` argument of :meth:`SerialChain.from_urdf` and
#: :meth:`SerialChain.from_mjcf`.
INERTIA_MODES = ("check", "balance")


class InertiaRepairWarning(UserWarning):
    """Issued by :meth:`SerialChain.from_urdf` and :meth:`SerialChain.from_mjcf` with
    ``inertia="balance"`` for every inertia they repaired (the link, the old and new principal
    moments, the relative change); :attr:`SerialChain.repairs` keeps the same records."""


class InertiaRepair(NamedTuple):
    """One inertia that ``inertia="balance"`` repaired (see :func:`balance_inertia` for the rule).

    ``where`` names it as the refusal would (``"urdf link 'b' <inertia>"``, ``"mjcf body 'b'
    <inertial>"``) and ``link`` is that URDF link or MJCF body. ``moments_before`` and
    ``moments_after`` are the principal moments (kg m^2, ascending, along the same principal
    axes); ``relative_change`` is ``|I_after - I_before|_F / |I_before|_F``. ``inertia_before`` and
    ``inertia_after`` are the 3x3 tensors in the frame the file writes them in (URDF: the
    ``<inertial><origin>`` frame; MJCF: the ``<inertial>`` frame, a diagonal for ``diaginertia``),
    so ``inertia_after`` can be written back to fix the file."""

    where: str
    link: str
    moments_before: tuple[float, float, float]
    moments_after: tuple[float, float, float]
    relative_change: float
    inertia_before: NDArray[np.float64]
    inertia_after: NDArray[np.float64]


def _inertia_mode(value: Any) -> str:
    """The ``inertia`` argument validated: ``"check"`` or ``"balance"``."""
    if isinstance(value, str) and value in INERTIA_MODES:
        return value
    raise cv._fail(
        "inertia",
        '"check" (refuse an inertia no rigid body has, the default) or "balance" (repair one that '
        "breaks the triangle inequality by the smallest change, with a warning)",
        value,
    )


def _principal(inertia: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The principal moments ``w`` (3,), ascending, and axes ``v`` (3x3, columns) of a symmetric
    inertia tensor: ``inertia = v @ diag(w) @ v.T``. A diagonal tensor's are read off exactly (its
    diagonal sorted, ``v`` a permutation); otherwise ``numpy.linalg.eigh`` of the tensor scaled
    to unit size (no overflow near 1e308), scaled back."""
    a = np.asarray(inertia, dtype=float).reshape(3, 3)
    if not np.any(a - np.diag(np.diag(a))):
        order = np.argsort(np.diag(a), kind="stable")
        return np.diag(a)[order].copy(), np.eye(3)[:, order]
    scale = float(np.abs(a).max())
    w, v = np.linalg.eigh(0.5 * (a / scale + (a / scale).T))
    return w * scale, v


def balance_inertia(
    inertia: ArrayLike,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """The rule of ``inertia="balance"``: ``(repaired tensor, principal moments before, after)``.

    With principal moments ``I_1 <= I_2 <= I_3`` that break the triangle inequality
    (``I_3 > I_1 + I_2``), the two smaller moments are raised and the largest lowered, each by
    ``s = (I_3 - I_1 - I_2 + margin) / 3`` with ``margin = INERTIA_BALANCE_MARGIN * (I_1 + I_2 +
    I_3)``, along the same principal axes: ``I' = I + s (1 - 2 e_3 e_3^T)`` (``e_3`` the axis of
    ``I_3``), which leaves ``I_1' + I_2' - I_3' = margin``. Of all the tensors that satisfy
    ``I_1 + I_2 - I_3 >= margin`` this is the nearest one, in the Frobenius norm (the set is
    convex and invariant under rotations, so its nearest point keeps the principal axes, and the
    moments move perpendicularly onto the plane ``I_1 + I_2 - I_3 = margin``), and in the
    largest change of a moment. The trace grows by ``s``. MuJoCo's ``balanceinertia`` instead
    sets all three moments to their mean (keeping the trace), a far larger change: moments 1, 1,
    2.06 become 1.353 each where this rule gives 1.02, 1.02, 2.04, and a thin rod becomes a
    sphere. A tensor that satisfies the inequality with at least that margin is returned
    unchanged (a copy). Negative moments are not repaired here: callers refuse them."""
    a = cv.array(inertia, (3, 3), "inertia", "a 3x3 inertia tensor of finite numbers")
    w, v = _principal(a)
    total = float(w.sum())
    s = (w[2] - w[0] - w[1] + INERTIA_BALANCE_MARGIN * total) / 3.0
    if not s > 0.0:
        return a.copy(), w, w.copy()
    e = v[:, 2]
    out = a + s * (np.eye(3) - 2.0 * np.outer(e, e))
    return out, w, np.array([w[0] + s, w[1] + s, w[2] - s])


def _moments_text(w: ArrayLike) -> str:
    return ", ".join(f"{float(x):.6g}" for x in w)


def _triangle_text(w: NDArray[np.float64]) -> str:
    """``principal moments a, b, c kg m^2 break the triangle inequality (c > a + b) by x %``."""
    pair = float(w[0] + w[1])
    by = f"by {100.0 * (w[2] - pair) / pair:.3g} %" if pair > 0 else "(a lone moment about one axis)"
    return (
        f"principal moments {_moments_text(w)} kg m^2 break the triangle inequality "
        f"({w[2]:.6g} > {w[0]:.6g} + {w[1]:.6g}) {by}"
    )


def _balance_hint(loader: str) -> str:
    return (
        f'pass inertia="balance" to {loader} to repair it (the smallest change of the principal '
        "moments that makes it physical, reported in a warning and in chain.repairs; MuJoCo's "
        "balanceinertia instead sets all three to their mean), or fix the file"
    )


def _repair(where: str, link: str, inertia: NDArray[np.float64]) -> tuple[NDArray[np.float64], InertiaRepair]:
    """The inertia balanced (:func:`balance_inertia`) and its record."""
    out, before, after = balance_inertia(inertia)
    rel = float(np.linalg.norm(out - inertia) / np.linalg.norm(inertia))
    rec = InertiaRepair(
        where,
        link,
        tuple(float(x) for x in before),
        tuple(float(x) for x in after),
        rel,
        np.array(inertia, dtype=float),
        out.copy(),
    )
    return out, rec


def _warn_repairs(repairs: list[InertiaRepair], loader: str) -> None:
    """One :class:`InertiaRepairWarning` per repair, pointing at the caller of ``loader``."""
    import warnings

    for r in repairs:
        b = np.asarray(r.moments_before)
        warnings.warn(
            f'{loader}(inertia="balance"): {r.where}: {_triangle_text(b)}; balanced to '
            f"{_moments_text(r.moments_after)} kg m^2 (relative change {100.0 * r.relative_change:.3g} %; "
            "the principal axes, the mass and the centre of mass are kept). Fix the file "
            "with chain.repairs[i].inertia_after to silence this.",
            InertiaRepairWarning,
            stacklevel=3,
        )


def _check_physical(
    mass: float, inertia: NDArray[np.float64], where: str, mode: str = "check", link: str = ""
) -> tuple[NDArray[np.float64], InertiaRepair | None]:
    """Refuse an inertial no rigid body has: a zero mass with a nonzero inertia tensor, a
    negative principal moment, or principal moments ``I_1, I_2, I_3`` that break the triangle
    inequality ``I_i <= I_j + I_k`` (both to :data:`INERTIA_RTOL` times ``I_1 + I_2 + I_3``).
    With ``mode="balance"`` the last is repaired instead (:func:`balance_inertia`). Returns the
    tensor (the same object when nothing was repaired) and the repair's record, or None."""
    if mass == 0.0 and np.any(inertia != 0.0):
        raise _urdf_error(
            f"{where} <inertia>",
            "a zero mass with a nonzero inertia tensor",
            "an all-zero <inertia> for a massless link, or its mass",
        )
    scale = float(np.abs(inertia).max())
    if not (np.isfinite(scale) and scale < 1e300):
        raise _urdf_error(
            f"{where} <inertia>",
            f"an inertia tensor entry of {scale:.3g} kg m^2",
            "entries below 1e300 kg m^2 (its moments and products must not overflow)",
        )
    w, _ = _principal(inertia)
    total = float(np.abs(w).sum())
    tol = INERTIA_RTOL * total
    if w[0] < -tol:
        extra = (
            '; inertia="balance" repairs only the triangle inequality: a negative moment is a wrong '
            "sign, not the rounding of a rigid body's tensor"
            if mode == "balance"
            else ""
        )
        raise _urdf_error(
            f"{where} <inertia>",
            f"a negative principal moment (principal moments {_moments_text(w)} kg m^2){extra}",
            "a positive semi-definite inertia tensor",
        )
    if w[2] > w[0] + w[1] + tol:
        if mode == "balance":
            out, rec = _repair(f"urdf {where} <inertia>", link, inertia)
            return out, rec
        raise _urdf_error(
            f"{where} <inertia>",
            f"{_triangle_text(w)}; {_balance_hint('SerialChain.from_urdf')}",
            "principal moments with each <= the sum of the other two, as for every rigid body",
        )
    return inertia, None


# --------------------------------------------------------------------------------------------
# presets
# --------------------------------------------------------------------------------------------


#: Vendor actuator limits of the presets, ``(effort N m, velocity rad/s)`` per joint.
#: UR5: ros-industrial/universal_robot, ur_description/urdf/ur5.urdf.xacro (the Kinetic-era file
#: of tests/data/ur5.urdf): effort 150, 150, 150, 28, 28, 28 N m, velocity 3.15, 3.15, 3.15, 3.2,
#: 3.2, 3.2 rad/s (Universal Robots' UR5 datasheet: 180 deg/s on every joint). The PUMA 560 and
#: the paper's arm get none: no vendor file at hand gives them (set ``Joint.effort`` yourself).
PRESET_LIMITS: dict[str, list[tuple[float, float]]] = {
    "ur5": [(150.0, 3.15), (150.0, 3.15), (150.0, 3.15), (28.0, 3.2), (28.0, 3.2), (28.0, 3.2)],
}


def _preset(name: str, label: str) -> SerialChain:
    d, flange = _call("chain_preset", name)
    chain = SerialChain.from_core(d, name=label)
    chain.frames["flange"] = (chain.dof - 1, np.asarray(flange, dtype=float).reshape(4, 4))
    for j, (effort, velocity) in zip(chain.joints, PRESET_LIMITS.get(name, []), strict=False):
        j.effort, j.velocity = effort, velocity
    return chain


def paper_arm() -> SerialChain:
    """The paper's 3-DOF anthropomorphic arm as a chain; ``"flange"`` is the feature point (the
    tip of link 3)."""
    return _preset("paper_arm", "paper_arm")


#: Alias of :func:`paper_arm` (exported as ``avservo.paper_arm_chain``).
paper_arm_chain = paper_arm


def puma560() -> SerialChain:
    """The PUMA 560 (6 joints); ``"flange"`` is the wrist flange."""
    return _preset("puma560", "puma560")


def ur5() -> SerialChain:
    """The UR5 (6 joints); ``"flange"`` is the tool flange; the vendor's effort and velocity
    limits (:data:`PRESET_LIMITS`)."""
    return _preset("ur5", "ur5")
