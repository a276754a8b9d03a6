"""The controller's picture of the plant at t = 0, what the gain design and the null-space design
read (the plant itself is never read): the believed robot, camera and points
(:func:`believed_model`), their image Jacobian (:func:`image_jacobian`), the value of a named
uncertain quantity (:func:`_quantity_value`), and the nominal inertia, gravity and image
Jacobian at q0 (:class:`_Picture`)."""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _convert as cv
from .._errors import ConfigError
from .loop import _Loop

__all__ = ["believed_model", "image_jacobian"]


def believed_model(sc: Any) -> tuple[Any, Any, list[Any]]:
    """The controller's picture of the plant at t = 0: its nominal robot, camera and points
    with ``estimate.initial`` applied (the quantities it treats as uncertain at their initial
    estimates). Points come back resolved, as ``FeaturePoint(link index, offset in the link)``.
    Nothing of the true plant is read (unless ``estimate`` is None: the controller then knows
    the truth)."""
    from ..config.chain_estimate import ChainEstimate
    from ..models.pinhole import FeaturePoint, _points_to_core

    est = sc.estimate
    if est is None:
        est = ChainEstimate(sc.robot, sc.camera, sc.points)
    robot = copy.deepcopy(est.robot)
    cam = copy.deepcopy(est.camera)
    cam.rotation = np.array(cam.rotation, dtype=float)
    cam.position = np.array(cam.position, dtype=float)
    pts = [FeaturePoint(p["link"], list(p["offset"])) for p in _points_to_core(est.points, robot, "points")]
    axes = {"x": 0, "y": 1, "z": 2}
    names = robot.joint_names
    for name, v in dict(est.initial).items():
        v = float(v)
        if name in ("alpha_x", "alpha_y", "u0", "v0"):
            setattr(cam, name, v)
        elif name.startswith("camera.R") and len(name) == 10:
            cam.rotation[int(name[8]), int(name[9])] = v
        elif name.startswith("camera.") and name[7:] in axes:
            cam.position[axes[name[7:]]] = v
        else:
            base, _, ax = name.rpartition(".")
            if ax not in axes:
                continue  # the core names the error when the run is built
            if base.startswith("point") and base[5:].isdigit() and int(base[5:]) < len(pts):
                pts[int(base[5:])].offset[axes[ax]] = v
            elif base in names:
                jt = robot.joints[names.index(base)]
                xyz = np.array(jt.origin_xyz, dtype=float)
                xyz[axes[ax]] = v
                jt.origin_xyz = xyz
    return robot, cam, pts


def image_jacobian(robot: Any, cam: Any, points: Sequence[Any], q: ArrayLike) -> NDArray[np.float64]:
    """``Z^-1 J`` (2m x n, px/rad): the image velocity of every point per joint velocity."""
    q = np.asarray(q, dtype=float)
    rot = np.asarray(cam.rotation, dtype=float)
    pos = np.asarray(cam.position, dtype=float)
    rows = []
    for p in points:
        r = robot.point(q, p.link, p.offset)
        jac = robot.point_jacobian(q, p.link, p.offset)
        c = rot.T @ (r - pos)
        if c[2] <= 0:
            raise ConfigError(
                f"invalid camera: point {p.link}/{list(p.offset)} is behind it (depth {c[2]:.3g} m)",
                "camera",
            )
        rows.append(float(cam.alpha_x) / c[2] * (rot[:, 0] - c[0] / c[2] * rot[:, 2]) @ jac)
        rows.append(float(cam.alpha_y) / c[2] * (rot[:, 1] - c[1] / c[2] * rot[:, 2]) @ jac)
    return np.array(rows)


def _quantity_value(robot: Any, cam: Any, pts: Sequence[Any], name: str) -> float:
    axes = {"x": 0, "y": 1, "z": 2}
    if name in ("alpha_x", "alpha_y", "u0", "v0"):
        return float(getattr(cam, name))
    if name.startswith("camera.R"):
        return float(np.asarray(cam.rotation)[int(name[8]), int(name[9])])
    if name.startswith("camera."):
        return float(np.asarray(cam.position)[axes[name[7:]]])
    base, _, ax = name.rpartition(".")
    if base.startswith("point") and base[5:].isdigit():
        return float(pts[int(base[5:])].offset[axes[ax]])
    return float(np.asarray(robot.joints[robot.joint_names.index(base)].origin_xyz)[axes[ax]])


@dataclasses.dataclass
class _Picture:
    """The controller's own picture at q0, what :func:`design_gains` reads: the nominal
    inertia ``mass``, the image Jacobian ``p`` (``Zhat^-1 Jhat``, 2m x n, px/rad) of the
    believed model, the joints' ``friction``, the nominal ``gravity`` and its regressor columns
    (``Y_d(q0, 0, 0, 0)``, n x n_d, None when unknown); ``believed`` (the believed model as the
    plant, the controller knowing it: its estimates are the initial ones of the scenario) and
    ``start`` (the nominal model as the plant, the controller at its initial estimates)."""

    q0: NDArray[np.float64]
    mass: NDArray[np.float64]
    p: NDArray[np.float64]
    friction: NDArray[np.float64]
    gravity: NDArray[np.float64]
    gravity_columns: NDArray[np.float64] | None
    joint_names: list[str]
    believed: Any
    start: Any
    chain: bool
    #: the actuators' efforts the model carries (N m, inf where it has none)
    effort: NDArray[np.float64]
    theta_k0: NDArray[np.float64]
    theta_z0: NDArray[np.float64]
    #: ``q -> (Y_d(q, 0, 0, 0), M(q))`` of the believed model at any posture (the gravity
    #: columns and inertia ``gravity_columns`` and ``mass`` are at q0); None when the gravity
    #: regressor is unknown
    gravity_loop: Callable[[NDArray[np.float64]], tuple[NDArray[np.float64], NDArray[np.float64]]] | None = (
        dataclasses.field(default=None, repr=False)
    )

    @property
    def n(self) -> int:
        return len(self.q0)

    def gains(self, kp: float, kv: float, alpha: float, l_d: Any, l_k: float, l_z: float, k_s: Any) -> Any:
        """The gains of the scenario's kind; ``l_k``, ``l_z`` relative (times theta(0)^2)."""
        ld = l_d if np.isscalar(l_d) else [float(v) for v in l_d]
        if self.chain:
            from ..config.chain_gains import ChainGains

            return ChainGains(
                kp=kp, kv=kv, alpha=alpha, l_d=ld, l_k=l_k, l_z=l_z, k_s=k_s, scale_by_estimate=True
            )
        from ..config.scenario import Gains

        def scaled(lv: float, th: NDArray[np.float64]) -> list[float]:
            return [float(lv * max(abs(t), 1e-3) ** 2) for t in th]

        return Gains(
            kp=kp, kv=kv, alpha=alpha, l_d=ld, l_k=scaled(l_k, self.theta_k0),
            l_z=scaled(l_z, self.theta_z0), k_s=k_s,
        )  # fmt: skip


def _picture(sc: Any) -> _Picture:
    """The :class:`_Picture` of scenario ``sc`` (a chain or the paper's arm)."""
    if sc.is_chain:
        robot, cam, pts = believed_model(sc)
        n = robot.dof
        q0 = np.zeros(n) if sc.q0 is None else np.asarray(cv.vector(sc.q0, n, "q0"))
        believed = sc.copy()
        believed.robot, believed.camera, believed.points = robot, cam, pts
        believed.estimate = None
        start = _nominal_plant(sc)
        friction = np.array([float(j.friction) for j in robot.joints])
        effort = np.array([math.inf if j.effort is None else float(j.effort) for j in robot.joints])
        names = list(robot.joint_names)
        keep: Any = None  # the gravity regressor's columns theta_d holds (None: unknown)
        if sc.base_parameters:
            base = robot.base_parameters()
            if list(base.names) == list(sc.info()["theta_d_names"]):
                keep = base.independent
    else:
        # the paper's arm: its nominal model is the scenario's arm with the estimated lengths and
        # camera (the paper's scenario carries no other description of the dynamics, as a
        # chain's nominal model in scenario_for is its plant's description)
        from ..config.scenario import Estimate

        est = sc.estimate
        robot = copy.deepcopy(sc.robot)
        robot.link_lengths = [float(v) for v in est.link_lengths]
        cam = copy.deepcopy(sc.camera)
        cam.distance, cam.alpha_x, cam.alpha_y = (
            float(v) for v in (est.camera_distance, est.alpha_x, est.alpha_y)
        )
        n = 3
        q0 = np.asarray(cv.vector(sc.q0, n, "q0"))
        believed = sc.copy()
        believed.robot, believed.camera = robot, cam
        believed.estimate = Estimate(
            link_lengths=list(robot.link_lengths), camera_distance=cam.distance, alpha_x=cam.alpha_x,
            alpha_y=cam.alpha_y, theta_d=[float(v) for v in robot.base_parameters()],
            gravity_acceleration=float(est.gravity_acceleration),
        )  # fmt: skip
        start = sc.copy()
        friction = np.zeros(n)
        effort = np.full(n, math.inf)  # the paper's arm carries no actuator limits
        names = ["joint 1", "joint 2", "joint 3"]
        keep = slice(None)
    lp = _Loop(believed)

    def inertia(q: Any) -> NDArray[np.float64]:
        m = np.asarray(lp.inertia(q), dtype=float)
        return 0.5 * (m + m.T)

    def gravity_loop(q: Any) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        z = np.zeros(n)
        return np.asarray(robot.dynamics_regressor(q, z, z, z), dtype=float)[:, keep], inertia(q)

    mass = inertia(q0)
    yg = None if keep is None else gravity_loop(q0)[0]
    # Zhat^-1 Jhat: the believed model's image velocity per joint velocity (a chain's refuses a
    # point behind the camera; the paper's camera keeps its depth positive by its validation)
    if sc.is_chain:
        p = image_jacobian(believed.robot, believed.camera, believed.points, q0)
    else:
        p = np.array([np.asarray(lp.measure(q0, e)[1], dtype=float) for e in np.eye(n)]).T
    est = lp.ctl.estimates
    return _Picture(
        q0=q0, mass=mass, p=p, friction=friction, gravity=np.asarray(robot.gravity(q0), dtype=float),
        gravity_columns=yg, joint_names=names,
        believed=believed, start=start, chain=sc.is_chain, effort=effort,
        theta_k0=np.asarray(est["theta_k"], dtype=float), theta_z0=np.asarray(est["theta_z"], dtype=float),
        gravity_loop=None if keep is None else gravity_loop,
    )  # fmt: skip


def _nominal_plant(sc: Any) -> Any:
    """``sc`` with its controller's nominal robot, camera and points (``estimate``, without the
    initial estimates applied) as the plant: the loop the design can know at its start."""
    p = sc.copy()
    est = sc.estimate
    if est is not None:
        p.robot, p.camera, p.points = (copy.deepcopy(v) for v in (est.robot, est.camera, est.points))
    return p
