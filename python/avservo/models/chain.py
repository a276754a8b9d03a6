"""Generic serial chains of revolute joints: URDF and DH input, a Rust core for the kinematics,
the rigid-body dynamics and their linear parametrization.

Conventions (those of URDF and Pinocchio): joint ``i`` sits at a fixed origin (rotation and
translation) in link ``i-1``'s frame (link ``-1`` is the base); link ``i``'s frame is the joint
frame rotated by ``q_i`` about the joint's unit axis. A :class:`Link` holds its mass, centre of
mass and inertia tensor about the centre of mass, all in its own frame. Named extra frames (the
fixed links of a URDF such as ``tool0``, the DH ``"flange"``) are rigidly attached to one link, so
a feature point can be named by frame. Units: m, kg, kg m^2, rad, N m s/rad.

The chain's readers and writers are the modules beside this one: :mod:`~avservo.models.urdf`
and :mod:`~avservo.models.urdf_tree` (URDF), :mod:`~avservo.models.mjcf` and
:mod:`~avservo.models.mjcf_tree` (MJCF), :mod:`~avservo.models.dh` (DH tables); its parts in
:mod:`~avservo.models.parts`, the presets in :mod:`~avservo.models.arms`.

    >>> import avservo
    >>> arm = avservo.puma560()           # doctest: +SKIP
    >>> arm.point_jacobian([0.0] * 6, "flange", [0, 0, 0.05]).shape   # doctest: +SKIP
    (3, 6)
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _convert as cv
from .. import ranges as rg
from .._errors import ConfigError
from .._strict import strict
from . import chain_key, dh, mjcf, mjcf_tree, urdf
from .files import _Deadline
from .geometry import inertial_to_params, params_to_inertial
from .inertia import InertiaRepair, _inertia_mode, _warn_repairs
from .parts import Joint, Link, _actuator_limit, _call, _limit, _matrix
from .urdf_tree import _UrdfTree

__all__ = ["BaseParameters", "SerialChain"]


@dataclass
class BaseParameters:
    """The identifiable (base) dynamic parameters of a chain: ``values = theta_b = k @ theta``
    (p_b,) with ``Y[:, independent] @ values == Y @ theta`` for every state (``k``: the (p_b, 12 n)
    projection matrix); ``names`` describe them."""

    independent: list[int]
    k: NDArray[np.float64]
    names: list[str]
    values: NDArray[np.float64]


#: A joint axis's entries in magnitude (normalized by the core; 1e308 would overflow the norm).
_AXIS = rg.Range(1e-300, 1e6, "")


@strict
@dataclass
class SerialChain:
    """A serial chain of ``n`` revolute joints and ``n`` links (see the module docs for the frame
    conventions), gravity in the base frame, and extra named ``frames`` mapping a name to
    ``(link index, 4x4 pose in that link's frame)``.

    Build one with :meth:`from_urdf`, :meth:`from_dh`, a preset (:func:`avservo.puma560`, :func:`avservo.ur5`,
    :func:`avservo.paper_arm_chain`) or directly. Points on the robot are named by ``(link, offset)`` where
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

    def __repr__(self) -> str:
        # the joints' and links' numbers (thousands of characters for a 6-joint arm, and a
        # scenario prints its robot twice) are the fields' own reprs: sc.robot.joints[i]
        frames = f", frames {sorted(self.frames)!r}" if self.frames else ""
        names = [getattr(j, "name", "?") for j in self.joints]
        return f"SerialChain(name={self.name!r}, {len(self.joints)} joints {names!r}{frames})"

    # ---------------------------------------------------------------- conversion

    @property
    def dof(self) -> int:
        """Number of joints."""
        return len(self.joints)

    def to_core(self) -> dict[str, Any]:
        """The chain as the dict the Rust core takes (validated here for shapes and finiteness).
        A chain whose numbers are those of its last conversion, entry for entry and of the same
        types (:func:`avservo.models.chain_key.fingerprint`), gives a copy of that conversion
        without converting again: the methods below call the core with it at every call."""
        key = chain_key.fingerprint(self)
        memo = self.__dict__.get("_core_memo")
        if key is not None and memo is not None and memo[0] == key:
            return chain_key.copied(memo[1])
        d = self._converted()
        if key is not None:
            self._core_memo = (key, chain_key.copied(d))
        return d

    def _converted(self) -> dict[str, Any]:
        """:meth:`to_core`'s conversion, every number checked."""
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
        repaired to load this chain (:class:`avservo.models.inertia.InertiaRepair` records, in
        the order the file was read; each was also an :class:`avservo.InertiaRepairWarning`).
        Empty for every other chain, and for copies made through :func:`dataclasses.replace` or
        :meth:`from_core`."""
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
        return dh.build_chain(
            cls,
            rows,
            convention,
            masses,
            coms,
            inertias,
            armature,
            friction,
            gravity,
            limits,
            joint_names,
            name,
        )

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
          planar and floating joints are never candidates, so a prismatic jaw is always locked;
          one with revolute joints after it (a linear axis, a torso lift) is refused instead of
          ending the chain before them, naming the fixes (``locked={name: value}``, ``tip_link``).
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
          tolerance of :data:`avservo.models.inertia.INERTIA_RTOL` times their sum, and an
          all-zero tensor for a zero mass (the PUMA 560 and paper-arm presets break this, so
          their ``to_urdf()`` is refused).
        - ``inertia``: ``"check"`` (the default) refuses such an inertial, naming the link and
          the option below. ``"balance"`` repairs one that breaks the triangle inequality (as
          vendor files' rounded tensors do, often by 0.4-7 %; Pinocchio and PyBullet load them
          as they are) by the smallest change, :func:`avservo.models.inertia.balance_inertia`:
          the two smaller principal moments are raised and the largest lowered by the same
          amount, along the same principal axes, the mass and the centre of mass kept (MuJoCo's
          ``balanceinertia`` sets all three moments to their mean instead). Each repair issues an
          :class:`avservo.InertiaRepairWarning` naming the link, the old and new principal
          moments and the relative change, and is recorded in the chain's :attr:`repairs`. A negative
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
        root = urdf._parse_xml(source)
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
          (:func:`avservo.models.inertia.balance_inertia`; then, should MuJoCo still refuse one
          that its own diagonalization puts on the wrong side of the boundary, those within
          :data:`avservo.models.inertia.INERTIA_BALANCE_MARGIN` of it), with the same warning
          and record in :attr:`repairs`. Bodies fixed to the world are repaired too (MuJoCo needs them to
          compile), so they have records. It needs ``mujoco.MjSpec`` (mujoco >= 3.2).
          A model MuJoCo compiles as it is is never changed, and an ``MjModel`` (compiled, so
          already physical) is taken as it is.
        """
        mode = _inertia_mode(inertia)
        mj = mjcf.mujoco_module()
        repairs: list[InertiaRepair] = []
        model = mjcf.load_model(mj, source, mode, repairs)
        chain = mjcf_tree.build_chain(cls, mj, model, tip_body, locked, armature)
        chain._repairs = tuple(repairs)
        chain._mjcf_origin = mjcf.MjcfOrigin(model, source, chain)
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
        return urdf.to_urdf(self, name)
