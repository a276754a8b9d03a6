"""A scenario for any arm, and gains designed for its step.

:func:`scenario_for` sets up a complete :class:`avservo.Scenario` for a
:class:`avservo.SerialChain` and a few feature points; :func:`design_gains` (also
``avservo.ChainGains.design``) computes its gains for the loop the scenario will run: its
control period, its camera's rate, latency and filter, its encoders, its actuators and the
arm's own passive modes (docs/design.md).
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _convert as cv
from ._blas import single_threaded_blas
from ._errors import ConfigError
from ._strict import strict
from .config.scenario import Circle

__all__ = ["design_gains", "scenario_for", "believed_model", "loop_timing", "LoopTiming"]

#: Defaults of the design rule (see design_gains): the damping rate as a share of the zero-order
#: hold's real-axis limit 2 / T, the ratio of the damping rate to alpha, alpha's ceiling (1/s)
#: and the adaptation's relative rate per alpha.
SAFETY = 0.25
SEPARATION = 20.0
ALPHA_MAX = 20.0
ADAPTATION = 0.5
#: The control rate (Hz) a continuous-time scenario's gains are designed for: the rate of the
#: controller that will run them (a real arm's loop, or the sampled-data loop), not dt.
DESIGN_RATE_HZ = 1000.0
#: The phase (rad) the image loop may lose to the camera's delay at its bandwidth alpha.
PHASE = 0.15
#: The damping rate's ceiling as a share of 2 pi f_c of the encoders' velocity filter.
ENCODER_SHARE = 0.2
#: The image share of the damping with exact image measurements, and behind a camera.
SPLIT = 0.3
CAMERA_SPLIT = 0.01
#: The torque at t = 0 at most this share of what each effort leaves after the nominal gravity.
EFFORT_SHARE = 0.5
#: The dynamic adaptation's squared frequency per alpha kappa_s along the transient (its
#: integral zero at DYNAMICS alpha); gravity has its own, faster rule (GRAVITY).
DYNAMICS = 0.5
#: The gravity directions' adaptation: the squared frequency of that loop per kappa_s^2 (1/4:
#: critically damped with the joint damping), cut by NOISE_QD / nu where the camera's noise
#: mapped to the joints, nu = alpha noise_px / sigma_min(P) (rad/s), exceeds NOISE_QD: the
#: estimates integrate that noise (on ur5-triangle-realistic, whose image Jacobian's smallest
#: singular value is 3 px/rad, the uncut rate saturated the shoulder in a third of the periods).
NOISE_QD = 0.005
GRAVITY = 0.25
#: The gain margin at the camera the checked design keeps (rule 6 of design_gains).
GAIN_MARGIN = 1.5
#: A plant's passive mode (friction / inertia) at most this share of RK4's real limit.
PASSIVE_SHARE = 0.5
#: The relative error of the estimates the adaptation gains are scaled for (see design_gains),
#: and the initial transient's length in 1 / alpha, after which the kinematic and depth gains
#: ramp up, their loop's fastest mode along the path at most KINEMATIC_FAST alpha.
ENERGY_ERROR = 0.2
SETTLE = 3.0
KINEMATIC_FAST = 0.25
#: The nominal path's samples for the kinematic excitation, and the relative adaptation gain of
#: the probe that reads the laws' regressors (small, so that qdd_r carries no adaptation).
EXCITATION_SAMPLES = 40
PROBE_L = 1e-12


# ------------------------------------------------------------------- the controller's picture


def believed_model(sc: Any) -> tuple[Any, Any, list[Any]]:
    """The controller's picture of the plant at t = 0: its nominal robot, camera and points
    with ``estimate.initial`` applied (the quantities it treats as uncertain at their initial
    estimates). Points come back resolved, as ``FeaturePoint(link index, offset in the link)``.
    Nothing of the true plant is read (unless ``estimate`` is None: the controller then knows
    the truth)."""
    from .config.chain_estimate import ChainEstimate
    from .models.pinhole import FeaturePoint, _points_to_core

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


# ------------------------------------------------------------------------------- the design


@strict
@dataclasses.dataclass(frozen=True)
class LoopTiming:
    """What the design reads of the loop a scenario will run (all from ``scenario.sampling``,
    or, for the continuous-time loop, the reference controller of :data:`DESIGN_RATE_HZ` with
    ideal sensors): the control ``period`` T (s), the plant's integration step ``plant_step``
    (s), the camera's frame ``rate`` (Hz, None for exact measurements at every update), its
    ``latency`` (s) and velocity filter ``camera_cutoff`` (Hz), the encoders' velocity filter
    ``encoder_cutoff`` (Hz, None without encoders), the actuators' ``max_torque`` (N m, n, or
    None) and the image feedback's delay ``image_delay`` (s): latency, half a frame (the hold)
    and half a control period (the torque's hold)."""

    period: float
    plant_step: float
    sampled: bool
    rate: float | None
    latency: float
    camera_cutoff: float
    encoder_cutoff: float | None
    max_torque: NDArray[np.float64] | None
    noise_px: float | None = None

    @property
    def image_delay(self) -> float:
        d = 0.5 * self.period
        if self.rate is not None:
            d += self.latency + 0.5 / self.rate
        return d

    def describe(self) -> str:
        out = f"a {1.0 / self.period:g} Hz controller"
        if not self.sampled:
            out += f" (the reference rate for the continuous-time loop, RK4 at dt = {self.plant_step:g} s)"
        if self.rate is not None:
            out += (
                f" behind a {self.rate:g} frames/s camera with {self.latency * 1e3:.3g} ms of latency"
                f" and its velocity filtered at {self.camera_cutoff:g} Hz"
            )
        if self.encoder_cutoff is not None:
            out += f", encoders filtered at {self.encoder_cutoff:g} Hz"
        return out


def loop_timing(sc: Any, n: int) -> LoopTiming:
    """The :class:`LoopTiming` of scenario ``sc`` (a robot of ``n`` joints)."""
    smp = sc.sampling
    if smp is None:
        dt = cv.scalar(sc.dt, "dt", positive=True)
        return LoopTiming(1.0 / DESIGN_RATE_HZ, dt, False, None, 0.0, math.inf, None, None)
    core = smp._to_core()
    period = 1.0 / float(core["control_rate_hz"])
    cam = core["camera"]
    enc = core["encoders"]
    lim = np.broadcast_to(np.asarray(core["max_torque"], dtype=float), (n,)).copy()
    return LoopTiming(
        period=period,
        plant_step=period / int(core["substeps"]),
        sampled=True,
        rate=None if cam is None else float(cam["rate_hz"]),
        latency=0.0 if cam is None else float(cam["latency"]),
        camera_cutoff=math.inf if cam is None else float(cam["velocity_cutoff_hz"]),
        encoder_cutoff=None if enc is None else float(enc["velocity_cutoff_hz"]),
        max_torque=None if np.all(np.isinf(lim)) else lim,
        noise_px=None if cam is None else float(cam["noise_px"]),
    )


def _passive_modes(pic: _Picture, timing: LoopTiming) -> None:
    """Refuses a plant whose own passive mode (a joint's viscous friction, e.g. a URDF's
    ``<dynamics damping>``, over the inertia it moves) RK4 cannot integrate at the plant's step:
    no gain moves it. Names the joint and the fixes that work."""
    fric, mass = pic.friction, pic.mass
    if not np.any(fric > 0):
        return
    lam, vec = np.linalg.eig(np.linalg.solve(mass, np.diag(fric)))
    k = int(np.argmax(lam.real))
    rate = float(lam[k].real)
    h = timing.plant_step
    from .stiffness import RK4_REAL_LIMIT

    if rate * h <= PASSIVE_SHARE * RK4_REAL_LIMIT:
        return
    j = int(np.argmax(np.abs(vec[:, k])))
    name = pic.joint_names[j]
    # the armature on joint j that brings the fastest passive mode inside the share, by
    # bisection on max eig((M + a e_j e_j')^-1 F) (it falls as a grows); None when even a
    # large one leaves another joint's mode outside
    target = PASSIVE_SHARE * RK4_REAL_LIMIT / h

    def fastest(a: float) -> float:
        m = mass.copy()
        m[j, j] += a
        return float(np.linalg.eigvals(np.linalg.solve(m, np.diag(fric))).real.max())

    lo, hi = 0.0, max(float(mass[j, j]), 1e-6)
    while fastest(hi) > 0.9 * target and hi < 1e6:
        lo, hi = hi, 4.0 * hi
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if fastest(mid) > 0.9 * target else (lo, mid)
    arm = hi if fastest(hi) <= 0.9 * target else None
    h_ok = PASSIVE_SHARE * RK4_REAL_LIMIT / rate
    step = (
        f"sampling.substeps >= {math.ceil(timing.period / h_ok)}" if timing.sampled else f"dt <= {h_ok:.3g} s"
    )
    raise ConfigError(
        f"invalid robot.joints[{j}].friction: joint {name!r}'s viscous friction {fric[j]:g} N m s/rad "
        f"(a URDF's <dynamics damping>) over the inertia it moves makes a passive mode of "
        f"{rate:.4g} 1/s, which RK4 at the plant's step {h:g} s cannot integrate (no gain moves "
        f"it). To fix it: "
        + (
            f"add reflected rotor inertia at load, SerialChain.from_urdf(path, armature={{{name!r}: "
            f"{arm:.3g}}}) (kg m^2, or robot.joints[{j}].armature), or "
            if arm is not None
            else ""
        )
        + f"integrate finer: {step}",
        f"robot.joints[{j}].friction",
        "a passive mode the plant's integrator holds",
    )


def _torque_ratio(sc: Any, gains: Any, effort: NDArray[np.float64], gravity: Any) -> tuple[float, int]:
    """``max_i |u_i(0)| / (EFFORT_SHARE (effort_i - |g_i(q0)|))`` and its joint, for ``gains``."""
    probe = sc.copy()
    probe.gains = gains
    u = np.abs(torque_at_start(probe))
    budget = EFFORT_SHARE * (effort - np.abs(gravity))
    r = u / budget
    k = int(np.argmax(r))
    return float(r[k]), k


def _gravity_rates(pic: _Picture, omega2: float, nd: int) -> NDArray[np.float64]:
    """L_d for the gravity directions (rule 5 of :func:`design_gains`): each parameter with a
    gravity column ``y_j`` of ``Y_d(q0, 0, 0, 0)`` weighted by ``1 / (y_j' M^-1 y_j)`` and
    scaled so that the gravity loop's squared frequency ``lambda_max(M^-1 Y_g L Y_g')`` is
    ``omega2``. Zeros where the picture has no gravity regressor (then only the transient rule
    applies)."""
    out = np.zeros(nd)
    yg, mass = pic.gravity_columns, pic.mass
    if yg is None or yg.shape[1] != nd:
        return out
    gg = np.einsum("ij,ij->j", yg, np.linalg.solve(mass, yg))
    keep = gg > 1e-9 * max(float(gg.max()), 1e-300)
    if not keep.any():
        return out
    w2 = float(np.linalg.eigvals(np.linalg.solve(mass, (yg[:, keep] / gg[keep]) @ yg[:, keep].T)).real.max())
    out[keep] = omega2 / w2 / gg[keep]
    return out


def _rates_kz(out: Any) -> NDArray[np.float64]:
    return np.concatenate([out.theta_k_rate, out.theta_z_rate])


def _kinematic_grams(sc: Any, pic: Any, gains: Any) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The kinematic and depth laws' excitation along the nominal path (:func:`nominal_path`,
    the believed model following the desired path from q0, the controller at its initial
    estimates and ``gains``): ``(grams, unit)``, ``grams[k] = B_k B_k'`` at the path's samples
    and ``unit = max(|theta(0)|, 1e-3)^2`` (theta_k and theta_z stacked; the relative gains'
    unit, :meth:`_Picture.gains`).

    With s = 0, (28) gives ``Zhat (dxdot + alpha dx) = W theta~`` (``W = [-Y_k, xdot Y_z]``), so
    with ``K_p = alpha K_v`` the laws (22), (23) (and (42), (43)) are the gradient estimator
    ``theta~' = -k_v L B B' theta~`` with ``B = W' Zhat^-1``, read here from the laws' rates per
    unit of ``e = K_v dxdot + K_p dx``. ``gains`` carry the relative adaptation gain
    :data:`PROBE_L` (so that qdd_r carries no adaptation). The direction that scales every length
    and the depth together is never excited (a camera sees a larger arm farther away the same)."""
    from .stiffness import _loop

    probe = pic.believed.copy()
    # the depth regressor on the desired velocity: on the path the two agree, and the measured
    # one would add the probe's own image error times its perturbation
    probe.gains = dataclasses.replace(gains, depth_velocity="desired")
    lp = _loop(probe)
    t, qs, qds, _ = nominal_path(sc, EXCITATION_SAMPLES, pic)
    shift = np.asarray(lp.measure(pic.q0, np.zeros(pic.n))[0], dtype=float) - np.ravel(sc.initial_image())
    th = [np.asarray(lp.ctl.estimates[k], dtype=float) for k in ("theta_d", "theta_k", "theta_z")]
    unit = np.concatenate([np.maximum(np.abs(v), 1e-3) ** 2 for v in th[1:]])
    kv = float(np.asarray(gains.kv, dtype=float).ravel()[0])
    ev = lp.ctl.evaluate
    grams = np.zeros((len(t), len(unit), len(unit)))
    for k in range(len(t)):
        q, qd = np.array(qs[k], dtype=float), np.array(qds[k], dtype=float)
        x, xd = (np.array(v, dtype=float) for v in lp.measure(qs[k], qds[k]))
        x -= shift  # the path's own tracking error, not the shift
        r0 = _rates_kz(ev(float(t[k]), q, qd, x, xd, *th))
        b = np.empty((len(unit), len(xd)))
        for j in range(len(xd)):
            eps = 1e-6 * max(1.0, abs(float(xd[j])))
            v = xd.copy()
            v[j] += eps
            b[:, j] = (_rates_kz(ev(float(t[k]), q, qd, x, v, *th)) - r0) / (eps * kv * PROBE_L * unit)
        grams[k] = b @ b.T
    return grams, unit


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

    @property
    def n(self) -> int:
        return len(self.q0)

    def gains(self, kp: float, kv: float, alpha: float, l_d: Any, l_k: float, l_z: float, k_s: Any) -> Any:
        """The gains of the scenario's kind; ``l_k``, ``l_z`` relative (times theta(0)^2)."""
        ld = l_d if np.isscalar(l_d) else [float(v) for v in l_d]
        if self.chain:
            from .config.chain_gains import ChainGains

            return ChainGains(
                kp=kp, kv=kv, alpha=alpha, l_d=ld, l_k=l_k, l_z=l_z, k_s=k_s, scale_by_estimate=True
            )
        from .config.scenario import Gains

        def scaled(lv: float, th: NDArray[np.float64]) -> list[float]:
            return [float(lv * max(abs(t), 1e-3) ** 2) for t in th]

        return Gains(
            kp=kp, kv=kv, alpha=alpha, l_d=ld, l_k=scaled(l_k, self.theta_k0),
            l_z=scaled(l_z, self.theta_z0), k_s=k_s,
        )  # fmt: skip


def _picture(sc: Any) -> _Picture:
    """The :class:`_Picture` of scenario ``sc`` (a chain or the paper's arm)."""
    from .stiffness import _loop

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
        yg = None
        if sc.base_parameters:
            base = robot.base_parameters()
            if list(base.names) == list(sc.info()["theta_d_names"]):
                yg = robot.dynamics_regressor(q0, np.zeros(n), np.zeros(n), np.zeros(n))[:, base.independent]
    else:
        # the paper's arm: its nominal model is the scenario's arm with the estimated lengths and
        # camera (the paper's scenario carries no other description of the dynamics, as a
        # chain's nominal model in scenario_for is its plant's description)
        from .config.scenario import Estimate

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
        yg = robot.dynamics_regressor(q0, np.zeros(n), np.zeros(n), np.zeros(n))
    lp = _loop(believed)
    mass = np.asarray(lp.inertia(q0), dtype=float)
    mass = 0.5 * (mass + mass.T)
    # Zhat^-1 Jhat: the believed model's image velocity per joint velocity (a chain's refuses a
    # point behind the camera; the paper's camera keeps its depth positive by its validation)
    if sc.is_chain:
        p = image_jacobian(believed.robot, believed.camera, believed.points, q0)
    else:
        p = np.array([np.asarray(lp.measure(q0, e)[1], dtype=float) for e in np.eye(n)]).T
    est = lp.ctl.estimates
    return _Picture(
        q0=q0, mass=mass, p=p, friction=friction, gravity=np.asarray(robot.gravity(q0), dtype=float),
        gravity_columns=None if yg is None else np.asarray(yg, dtype=float), joint_names=names,
        believed=believed, start=start, chain=sc.is_chain, effort=effort,
        theta_k0=np.asarray(est["theta_k"], dtype=float), theta_z0=np.asarray(est["theta_z"], dtype=float),
    )  # fmt: skip


def _nominal_plant(sc: Any) -> Any:
    """``sc`` with its controller's nominal robot, camera and points (``estimate``, without the
    initial estimates applied) as the plant: the loop the design can know at its start."""
    p = sc.copy()
    est = sc.estimate
    if est is not None:
        p.robot, p.camera, p.points = (copy.deepcopy(v) for v in (est.robot, est.camera, est.points))
    return p


def _camera_modes(believed: Any, sampling: Any, pilot: bool = True) -> Any:
    """The worst fast mode of the believed loop behind its sensors, with the image feedback
    at :data:`GAIN_MARGIN` times its gain, at t = 0 and along a pilot run (see
    :func:`avservo.stiffness.loop_verdict`)."""
    from .stiffness import loop_verdict

    return loop_verdict(believed, sampling, image_gain=GAIN_MARGIN, pilot=pilot)


@single_threaded_blas
def design_gains(
    scenario: Any,
    safety: float = SAFETY,
    alpha: float | None = None,
    separation: float = SEPARATION,
    alpha_max: float = ALPHA_MAX,
    adaptation: float = ADAPTATION,
    split: float | None = None,
    dynamics: float = DYNAMICS,
) -> Any:
    """Gains for ``scenario`` designed for the loop it will run: an :class:`avservo.ChainGains`
    for a chain (also ``avservo.ChainGains.design(scenario, ...)``), an :class:`avservo.Gains`
    for the paper's arm (whose preset keeps its printed gains; this designs others).

    It reads the controller's picture at q0 (:class:`_Picture`: the nominal model's ``M(q0)``
    and gravity, ``Jhat`` and ``z_hat`` at the initial estimates, ``P = Zhat^-1 Jhat``, 2m x n
    px/rad; for a chain the nominal chain of :func:`believed_model`, for the paper's arm the
    scenario's arm with the estimated lengths and camera, the only description of its dynamics
    the scenario has) and the loop (:func:`loop_timing`): the control period T, the camera's
    rate, latency, noise and velocity filter, the encoders' filter, the loop's torque limits and
    the joints' friction and armature. The plant is never read. The continuous-time loop is designed as
    the :data:`DESIGN_RATE_HZ` controller with ideal sensors: its integrator's step ``dt`` is a
    check, never a bandwidth.

    1. **Passive modes.** A joint's viscous friction over the inertia it moves (a URDF's
       ``<dynamics damping>`` on a light wrist) is a mode no gain moves. Beyond
       :data:`PASSIVE_SHARE` of RK4's real limit at the plant's step the design refuses,
       naming the joint, the armature that fixes it and the step or substeps that do.
    2. **Damping, as a rate.** The total damping rate ``lambda_f`` is the smallest of
       ``safety * 2 / T`` (``safety`` 0.05 of the zero-order hold's real-axis limit: 100 1/s at
       1 kHz), :data:`ENCODER_SHARE` ``2 pi f_c`` of the encoders' velocity filter, and, behind
       a camera, ``separation`` times the camera's image bandwidth (rule 3). ``K_s = kappa_s
       M(q0)`` with ``kappa_s = (1 - split) lambda_f``, so every joint, a light wrist's
       included, is damped at the same rate; ``Kv = split lambda_f / lambda_max(P M^-1 P') I``.
       ``split`` is 0.3 with exact image measurements and :data:`CAMERA_SPLIT` behind a camera,
       whose image velocity is a delayed, filtered difference of frames: there the damping sits
       in the joints, on the encoders.
    3. **Tracking.** ``alpha = min(lambda_f / separation, alpha_max, PHASE / tau)`` (1/s), with
       ``tau`` the image feedback's delay (:attr:`LoopTiming.image_delay`: latency, half a frame
       and half a control period) and :data:`PHASE` 0.15 rad the phase the image loop may lose
       to it at its bandwidth. ``Kp = alpha Kv``, so the image error's linearised roots are
       ``-alpha`` and ``-(lambda_f - alpha)``.
    4. **Actuators.** Where the model carries efforts (:attr:`avservo.Joint.effort`) or the
       loop has torque limits (``sampling.actuators``), the smaller of the two, ``lambda_f``
       and ``alpha`` shrink together until
       ``|u_i(0)| <= EFFORT_SHARE (effort_i - |g_i(q0)|)`` (:data:`EFFORT_SHARE` 0.5 of what the
       nominal gravity leaves: the arm sags until the dynamics are learnt). A joint whose
       gravity torque already exceeds its effort is refused.
    5. **Adaptation.** ``scale_by_estimate`` is on, with scalar ``l_k`` and ``l_z`` chosen so
       that the largest relative rate of a kinematic (depth) estimate is ``adaptation *
       alpha`` half way through the initial transient, and at most what keeps the part of V
       (26)/(46) the initial error can move into the estimates within every parameter
       :data:`ENERGY_ERROR` off. Once the image error has decayed by ``exp(-SETTLE)`` (at
       :data:`SETTLE` / alpha) that energy is ``exp(-2 SETTLE)`` of it: the gains ramp up
       (:attr:`avservo.Gains.ramp`, which keeps V non-increasing) over the next SETTLE /
       alpha by up to ``exp(2 SETTLE)``, so that the kinematic loop's fastest mode along the
       nominal path (the gradient estimator ``k_v L B B'`` of :func:`_kinematic_grams`) is
       :data:`KINEMATIC_FAST` alpha. Behind a camera the depth law reads the desired image
       velocity (:attr:`avservo.Gains.depth_velocity`). ``L_d`` is diagonal, each parameter
       weighted by ``1 / (y_j' M^-1 y_j)``, scaled so that the dynamic adaptation loop's squared
       frequency is ``dynamics * alpha * kappa_s`` (``dynamics`` :data:`DYNAMICS`) along the
       transient; the gravity directions (the columns of ``Y_d(q0, 0, 0, 0)``) get their own
       rate, :data:`GRAVITY` ``kappa_s^2`` (the loop ``s'' + kappa_s s' + omega^2 s``
       critically damped: the integral action that holds the arm up is as fast as the joint
       damping allows), cut where the camera's noise mapped to the joints exceeds
       :data:`NOISE_QD`.
    6. **Check.** The loop with the nominal model as the plant (a continuous-time scenario as
       the reference controller's zero-order hold) is checked as :func:`avservo.simulate` will
       check it (:func:`avservo.stiffness.stiffness`), and behind a camera or encoders, at its
       start (the controller at its initial estimates) and learnt (at the nominal values), it
       is analysed as the discrete-time system it is
       (:func:`avservo.stiffness.loop_verdict`) with the image feedback at
       :data:`GAIN_MARGIN` times its gain, and the nominal loop's first seconds are run behind
       the camera's own noise, through the ramp and a second after, as the check before the
       run does (:data:`avservo.stiffness.FIRST_SECONDS`): while a fast mode grows or
       that run diverges, the gains of the loop it lives in shrink: the ramp's rise by 0.36 when
       only the ramped-up gains fail, ``L_d`` by 0.36 for a mode of the dynamic estimates, ``L_k``
       and ``L_z`` by 0.6 for one of the kinematic or depth estimates, else ``alpha`` and
       ``Kv`` by 0.6 (and ``K_s`` too when the mode lives in the joints or the noise drives
       it, and then ``L_d`` by 0.36); at most 8 rounds, then the design refuses, naming the
       loop. In every loop the
       integrator's stability region stays a check (:func:`avservo.stiffness.stiffness`, run by ``simulate``).

    Overrides: ``safety``, ``alpha`` (a fixed value instead of rule 3), ``separation``,
    ``alpha_max``, ``adaptation``, ``split``, ``dynamics``.
    """
    from .config.scenario import Scenario
    from .stiffness import _first_seconds, _loop, _own_run

    if not isinstance(scenario, Scenario):
        raise cv._fail("scenario", "an avservo.Scenario (the paper's arm or any chain)", scenario)
    safety = cv.scalar(safety, "safety", positive=True)
    separation = cv.scalar(separation, "separation", positive=True)
    alpha_max = cv.scalar(alpha_max, "alpha_max", positive=True)
    adaptation = cv.scalar(adaptation, "adaptation", positive=True)
    dynamics = cv.scalar(dynamics, "dynamics", positive=True)
    fixed_alpha = None if alpha is None else cv.scalar(alpha, "alpha", positive=True)

    pic = _picture(scenario)
    n, mass, p = pic.n, pic.mass, pic.p
    timing = loop_timing(scenario, n)
    if split is None:
        split = CAMERA_SPLIT if timing.rate is not None else SPLIT
    split = cv.scalar(split, "split", positive=True)
    if split >= 1:
        raise cv._fail("split", "a number in (0, 1) (the image share of the damping)", split)
    _passive_modes(pic, timing)

    # rules 2 and 3: the bandwidths the loop's hold, encoders and camera allow
    lam_f = safety * 2.0 / timing.period
    if timing.encoder_cutoff is not None and math.isfinite(timing.encoder_cutoff):
        lam_f = min(lam_f, ENCODER_SHARE * 2.0 * math.pi * timing.encoder_cutoff)
    alpha_cam = PHASE / timing.image_delay
    if timing.rate is not None:
        lam_f = min(lam_f, separation * alpha_cam)

    def rate_alpha(lf: float) -> float:
        return fixed_alpha if fixed_alpha is not None else min(lf / separation, alpha_max, alpha_cam)

    img_rate = float(np.linalg.eigvalsh(p @ np.linalg.solve(mass, p.T)).max())

    # behind a camera the depth law reads the desired image velocity (Gains.depth_velocity):
    # the measured one is a delayed, filtered difference of noisy frames, whose noise correlates
    # with the image error it multiplies and drives the depth estimates off
    depth_velocity = "desired" if timing.rate is not None else "measured"

    def make(lf: float, al: float, lk: float, lz: float, ld: Any, kv_scale: float = 1.0) -> Any:
        kv = kv_scale * split * lf / img_rate
        g = pic.gains(
            float(al * kv), float(kv), float(al), ld, float(lk), float(lz), ((1 - split) * lf * mass).tolist()
        )
        return dataclasses.replace(g, depth_velocity=depth_velocity)

    # rule 4: the actuators' authority at t = 0, with the nominal gravity at q0: the model's
    # efforts and the loop's torque limits, the smaller of the two
    effort = pic.effort.copy()
    if timing.max_torque is not None:
        effort = np.minimum(effort, timing.max_torque)
    al = rate_alpha(lam_f)
    if np.any(np.isfinite(effort)):
        grav = pic.gravity
        over = np.flatnonzero(np.abs(grav) >= effort)
        if len(over):
            j = int(over[0])
            raise ConfigError(
                f"invalid q0: joint {pic.joint_names[j]!r} needs {abs(grav[j]):.4g} N m to hold the "
                f"arm against gravity at q0, beyond its effort {effort[j]:.4g} N m; choose another q0",
                "q0",
                "a posture the actuators can hold",
            )
        for _ in range(12):
            r, _ = _torque_ratio(scenario, make(lam_f, al, 1e-12, 1e-12, 1e-12), effort, grav)
            if r <= 1.0:
                break
            c = 0.95 / math.sqrt(r)
            lam_f *= c
            al = rate_alpha(lam_f) if fixed_alpha is not None else al * c

    # rule 5: adaptation gains at the rates half way through the initial transient
    believed = pic.believed
    believed.duration = max(float(scenario.dt), 1e-6)
    believed.gains = make(lam_f, al, 1.0, 1.0, 1.0)
    loop = _loop(believed)
    q, qd, th = loop.split(loop.x0)
    x, xd = (np.array(v, dtype=float) for v in loop.measure(q, qd))
    out0 = loop.ctl.evaluate(0.0, q, qd, x, xd, *th)
    qd_r0 = out0.qd_r
    qd_half = 0.5 * qd_r0
    xh, xdh = (np.array(v, dtype=float) for v in loop.measure(q, qd_half))
    out = loop.ctl.evaluate(0.0, q, qd_half, xh, xdh, *th)

    def rel(rate: Any, theta: Any) -> float:
        rate, theta = np.asarray(rate, dtype=float), np.asarray(theta, dtype=float)
        if not len(rate):
            return 0.0
        return float(np.max(np.abs(rate) / np.maximum(np.abs(theta), 1e-3)))

    # (a) the largest relative rate at that state is `adaptation` alpha; (b) the parameter part
    # of V (46) for estimates 20 % off is at most the rest of V(0), the energy of the initial
    # error 1/2 s' M s + 1/2 dx' (Kp + alpha Kv) dx, which bounds how far the estimates can go
    target = adaptation * al
    kv1 = split * lam_f / img_rate
    dx0 = np.ravel(out0.dx)
    energy = 0.5 * qd_r0 @ mass @ qd_r0 + 0.5 * (2.0 * al * kv1) * dx0 @ dx0
    rk, rz = rel(out.theta_k_rate, th[1]), rel(out.theta_z_rate, th[2])
    lk = target / rk if rk > 0 else 1e-2
    lz = target / rz if rz > 0 else 1e-2
    if energy > 0:
        lk = min(lk, len(th[1]) * ENERGY_ERROR**2 / (2.0 * energy))
        lz = min(lz, len(th[2]) * ENERGY_ERROR**2 / (2.0 * energy))
    # Y_d (n x n_d) as d u / d theta_d (u is linear in theta_d), at rest and half way
    nd = len(th[0])
    g = np.zeros(nd)
    yd_half = np.empty((n, nd))
    for qq, xx, xxd, oo, keep in ((qd, x, xd, out0, False), (qd_half, xh, xdh, out, True)):
        u0 = oo.u
        for j in range(nd):
            tdj = th[0].copy()
            tdj[j] += 1.0
            o = loop.ctl.evaluate(0.0, q, qq, xx, xxd, tdj, th[1], th[2])
            col = o.u - u0
            g[j] = max(g[j], float(col @ np.linalg.solve(mass, col)))
            if keep:
                yd_half[:, j] = col
    # L_d diagonal: each parameter weighted by 1 / (y_j' M^-1 y_j) (the larger of the two
    # states, floored at 1 % of the largest), then scaled so that the dynamic adaptation loop's
    # squared frequency lambda_max(M^-1 Y_d L_d Y_d') is dynamics alpha kappa_s
    if nd:
        g = np.maximum(g, 1e-2 * max(float(g.max()), 1e-300))
        w2 = float(np.linalg.eigvals(np.linalg.solve(mass, (yd_half / g) @ yd_half.T)).real.max())
        # per unit alpha kappa_s (the transient) and per unit kappa_s^2 (gravity), so that both
        # follow the rates when rule 6 shrinks them
        ld_t = (dynamics / w2) / g if w2 > 0 else np.ones(nd)
        ld_g = _gravity_rates(pic, GRAVITY, nd)
    else:
        ld_t = ld_g = np.zeros(0)
    al_k = al  # lk, lz were sized for this alpha
    kin_grams, kin_unit = _kinematic_grams(scenario, pic, make(lam_f, al, PROBE_L, PROBE_L, PROBE_L))
    nk = len(th[1])

    shrink = {"kin": 1.0, "dyn": 1.0, "rise": 1.0}  # rule 6's factors on l_k, l_z, l_d, the ramp

    sigma_min = float(np.linalg.svd(p, compute_uv=False).min())
    noise = 0.0 if timing.noise_px is None else timing.noise_px

    def adapt(lf: float, a: float, kv: float) -> tuple[Any, Any, Any, Any]:
        """(l_k, l_z, l_d, ramp) at the damping rate lf, alpha a and image gain kv."""
        ks = (1 - split) * lf
        nu = a * noise / max(sigma_min, 1e-300)
        cut = min(1.0, NOISE_QD / nu) if nu > 0 else 1.0
        ld = shrink["dyn"] * np.maximum(ld_t * a * ks, cut * ld_g * ks * ks) if nd else 1.0
        k = shrink["kin"] * a / al_k
        # the ramp: once the image error has decayed by exp(-SETTLE) (at SETTLE / alpha), the
        # energy that bounded l_k and l_z is exp(-2 SETTLE) of V(0): the gains rise over the next
        # SETTLE / alpha by up to exp(2 SETTLE), the kinematic loop's fastest mode along the
        # path (k_v L B B') at most KINEMATIC_FAST alpha
        h = np.sqrt(
            kv * np.concatenate([np.full(nk, lk * k), np.full(len(kin_unit) - nk, lz * k)]) * kin_unit
        )
        peak = max(
            (float(np.linalg.eigvalsh(h[:, None] * g * h[None, :])[-1]) for g in kin_grams), default=0.0
        )
        rise = shrink["rise"] * (min(math.exp(2.0 * SETTLE), KINEMATIC_FAST * a / peak) if peak > 0 else 1.0)
        if rise <= 1.0:
            return lk * k, lz * k, ld, None
        return lk * k * rise, lz * k * rise, ld, (SETTLE / a, 2.0 * SETTLE / a, 1.0 / rise)

    # rule 6: the loop checked as it will run (a continuous-time scenario as the reference
    # controller's hold), at its start and learnt; shrink the gains of the loop that grows
    from .config.sampling import Sampling
    from .stiffness import stiffness

    ref = scenario.sampling if timing.sampled else Sampling(control_rate_hz=DESIGN_RATE_HZ, substeps=1)
    kv_scale = 1.0
    believed.duration = float(scenario.duration)  # the pilot runs' window (40 periods)
    believed.sampling = ref
    # the loop at its start: the nominal model as the plant, the controller at its initial
    # estimates (believed has them learnt)
    start = pic.start
    start.sampling = ref
    behind = timing.rate is not None or timing.encoder_cutoff is not None
    worst: Any = None
    for _ in range(10):
        kv = kv_scale * split * lam_f / img_rate
        *lkzd, ramp = adapt(lam_f, al, kv)
        # the loop at its start with the gains' ramp; learnt with the gains it ramps up to
        believed.gains = make(lam_f, al, *lkzd, kv_scale)
        start.gains = dataclasses.replace(believed.gains, ramp=ramp)
        seconds = _first_seconds(start)
        block, worst, ramped = None, None, False
        rep = stiffness(start)
        if rep.stiff:
            block = rep.block
        elif behind:
            # learnt: at t = 0 only (its pilot's transient, with the dynamics known from the
            # first instant, is not a state the run passes through)
            worst = _camera_modes(start, ref)
            if worst is None:
                worst = _camera_modes(believed, ref, pilot=False)
                ramped = worst is not None
            if worst is not None:
                block = worst.block
            elif timing.rate is not None:
                # the nominal loop's first seconds behind the camera's own noise
                gone = _own_run(start, "paper", seconds)
                if gone is not None:
                    block = "noise"
                    ramped = ramp is not None and gone.t > ramp[0]
        if block is None:
            return start.gains
        if ramp is not None and ramped:  # only with the gains the ramp rises to
            shrink["rise"] *= 0.36
            continue
        if block == "theta_d":  # the dynamic adaptation's own loop
            shrink["dyn"] *= 0.36
            continue
        if block in ("theta_k", "theta_z"):
            shrink["kin"] *= 0.6
            continue
        kv_scale *= 0.6
        if fixed_alpha is None:
            al *= 0.6
        if block in ("joints", "encoders", "noise"):
            lam_f *= 0.6
        if block == "noise":
            shrink["dyn"] *= 0.36
    what = (
        f"its mode {worst.rate:.4g} 1/s (mostly {worst.block}) grows with a gain margin of {GAIN_MARGIN:g}"
        if worst is not None
        else "its modes stay beyond the hold's limit"
        if block != "noise"
        else f"its first {seconds:g} s diverge behind the camera's noise"
    )
    raise ConfigError(
        f"invalid sampling: no gains of the design keep the loop stable behind {timing.describe()}: "
        f"{what}; raise the camera's rate, lower its latency or its noise, or the control period",
        "sampling",
        "a loop the design can stabilise",
    )


# ----------------------------------------------------------------------------- scenario_for


#: Keyword overrides of scenario_for (see its docstring).
SCENARIO_FOR_KEYS = (
    "name", "camera", "camera_distance", "camera_direction", "alpha_px", "image_size", "trajectory",
    "radius", "omega", "initial_error", "uncertain", "estimate", "estimate_error", "seed", "bounds",
    "gains", "design", "redundancy", "qd0", "dt", "duration", "sampling", "base_parameters",
    "theta_d", "limits", "path",
)  # fmt: skip

#: ``scenario_for(..., path="excite")``: the default circle as large as the image allows (its
#: radius at most EXCITE_SHARE of the image's height, EXCITE_MARGIN px from every edge) and the
#: joint ranges let the nominal arm follow, shrunk by EXCITE_SHRINK until they do, one turn over
#: the run: the path's extent, not its shape, is what excites the kinematic and depth estimates
#: (docs/loop-design.md).
EXCITE_SHARE = 0.25
EXCITE_MARGIN = 20.0
EXCITE_SHRINK = 0.75


def _exciting(robot: Any, points: Any, q0: Any, o: dict[str, Any]) -> Any:
    """:func:`scenario_for` with ``path="excite"`` (see :data:`EXCITE_SHARE`)."""
    for key in ("trajectory", "radius"):
        if key in o:
            raise cv._fail(key, f"no {key} with path='excite' (it sets the radius)", o[key])
    base = scenario_for(robot, points, q0, **o)
    cam = base.camera
    w, h = 2.0 * float(cam.u0), 2.0 * float(cam.v0)
    default = float(base.trajectory[0].radius)
    x0 = np.asarray(base.initial_image(), dtype=float).reshape(-1, 2)
    err = cv.scalar(o.get("initial_error", 40.0), "initial_error", nonneg=True)
    # the circle spans [x0 + err - 2R, x0 + err] x [x0 - R, x0 + R] for every point
    room = min(
        float(np.min(x0[:, 0] + err - EXCITE_MARGIN)) / 2.0,
        float(np.min(x0[:, 1] - EXCITE_MARGIN)),
        float(np.min(h - EXCITE_MARGIN - x0[:, 1])),
    )
    radius = min(EXCITE_SHARE * h, room)
    if float(np.max(x0[:, 0] + err)) > w - EXCITE_MARGIN:
        radius = 0.0
    turn = 2.0 * math.pi / float(base.duration)
    while radius > default:
        # one turn over the run unless omega is given (the default circle's speed in the image
        # would cover a short arc of it; a faster path lags further behind a camera's delay)
        om = o["omega"] if "omega" in o else math.copysign(turn, float(base.trajectory[0].omega))
        sc = scenario_for(robot, points, q0, radius=radius, **{**o, "omega": om})
        try:
            _within_ranges(sc, _picture(sc))
            return sc
        except ConfigError:
            radius *= EXCITE_SHRINK
    raise ConfigError(
        f"invalid path: no circle larger than the default {default:g} px fits the image "
        f"({w:g} x {h:g} px, {EXCITE_MARGIN:g} px from its edges) and the joint ranges from q0",
        "path",
        "'circle', or path='excite' from a q0 with room around it",
    )


#: ``scenario_for(..., limits=True)`` keeps the torque at t = 0 at most this fraction of each
#: joint's effort (the rest is headroom for the transient: see docs/limits.md).
LIMITS_MARGIN = 0.5


def _as_points(points: Any) -> list[Any]:
    from .models.pinhole import FeaturePoint

    if isinstance(points, (FeaturePoint, str)):
        points = [points]
    if not isinstance(points, Sequence) or not points:
        raise cv._fail("points", "a FeaturePoint, a link/frame name, or a non-empty list of them", points)
    out = []
    for i, p in enumerate(points):
        if isinstance(p, str):
            out.append(FeaturePoint(p, [0.0, 0.0, 0.0]))
        elif isinstance(p, FeaturePoint):
            out.append(copy.deepcopy(p))
        else:
            raise cv._fail(f"points[{i}]", "an avservo.FeaturePoint or a link, joint or frame name", p)
    return out


def _up(robot: Any) -> NDArray[np.float64]:
    g = np.asarray(robot.gravity_acceleration, dtype=float)
    return -g / np.linalg.norm(g) if np.linalg.norm(g) > 0 else np.array([0.0, 0.0, 1.0])


class _Posture:
    """Scores postures of a chain for :func:`default_posture` (one core dict, resolved points)."""

    def __init__(self, robot: Any, points: Sequence[Any]) -> None:
        from . import _core
        from .stiffness import _lists

        self.fk = lambda q: np.asarray(_core.chain_fk(self.core, [float(v) for v in q]))
        self.core = _lists(robot.to_core())
        self.pts = [robot.resolve_point(p.link, p.offset) for p in points]
        self.axes = [np.asarray(j.axis, dtype=float) / np.linalg.norm(j.axis) for j in robot.joints]
        self.up = _up(robot)
        self.n = robot.dof

    def score(self, q: NDArray[np.float64]) -> tuple[float, float]:
        """(inverse condition number of the last point link's 6 x n Jacobian with its linear
        rows divided by the reach, lowest height of a point above the base)."""
        fk = self.fk(q)
        link, off = self.pts[-1]
        tip = fk[link][:3, :3] @ off + fk[link][:3, 3]
        reach = max(float(np.linalg.norm(tip - fk[0][:3, 3])), 1e-3)
        jac = np.zeros((6, self.n))
        for i in range(link + 1):
            w = fk[i][:3, :3] @ self.axes[i]
            jac[:3, i] = w
            jac[3:, i] = np.cross(w, tip - fk[i][:3, 3]) / reach
        sv = np.linalg.svd(jac, compute_uv=False)[: min(6, self.n)]
        base = float(self.up @ fk[0][:3, 3])
        heights = [float(self.up @ (fk[k][:3, :3] @ o + fk[k][:3, 3])) - base for k, o in self.pts]
        return float(sv[-1] / max(sv[0], 1e-300)), min(heights)


def default_posture(robot: Any, points: Sequence[Any], seed: int = 0) -> NDArray[np.float64]:
    """The default q0 of :func:`scenario_for`: the middle of the joint ranges (0 for an
    unlimited joint; a range wider than 2 pi counts as unlimited) when the last point's link is
    well conditioned there (inverse condition number of its 6 x n Jacobian, linear rows over
    the reach, >= 0.1) and every point is at least 5 cm above the first joint's frame (along
    -gravity); otherwise the best of 400 seeded postures within 1 rad of it (and within the
    limits) by that number less 0.02 |q - mid|, among those with the points that high."""
    lim = robot.limits
    wide = ~np.isfinite(lim).all(axis=1) | (lim[:, 1] - lim[:, 0] > 2 * math.pi)
    mid = np.zeros(robot.dof)
    mid[~wide] = 0.5 * (lim[~wide, 0] + lim[~wide, 1])  # (inf - inf would warn)
    post = _Posture(robot, points)
    score, height = post.score(mid)
    if score >= 0.1 and height >= 0.05:
        return mid
    rng = np.random.default_rng(seed)
    best, best_q = -math.inf, mid
    for _ in range(400):
        q = np.clip(mid + rng.uniform(-1.0, 1.0, robot.dof), lim[:, 0], lim[:, 1])
        sc_, h = post.score(q)
        val = sc_ - 0.02 * float(np.linalg.norm(q - mid))
        if h >= 0.05 and val > best:
            best, best_q = val, q
    return best_q


def _camera_for(
    robot: Any,
    points: Sequence[Any],
    q0: NDArray[np.float64],
    distance: float,
    direction: Any,
    alpha: float,
    size: Any,
) -> Any:
    from .models.pinhole import PinholeCamera

    up = _up(robot)
    r = np.array([robot.point(q0, p.link, p.offset) for p in points])
    centre = r.mean(axis=0)
    if direction is None:
        base = robot.forward_kinematics(q0)[0][:3, 3]
        radial = centre - base
        radial -= (radial @ up) * up
        if np.linalg.norm(radial) < 1e-6:
            radial = np.array([1.0, 0.0, 0.0]) - up[0] * up
        radial /= np.linalg.norm(radial)
        side = np.cross(up, radial)
        c30, s30 = math.cos(math.pi / 6), math.sin(math.pi / 6)
        horiz = c30 * radial + s30 * side
        d = c30 * horiz + s30 * up
    else:
        d = np.asarray(cv.vector(direction, 3, "camera_direction"))
        if np.linalg.norm(d) < 1e-9:
            raise cv._fail(
                "camera_direction", "a nonzero direction (from the points to the camera)", direction
            )
        d = d / np.linalg.norm(d)
        if abs(d @ up) > 1 - 1e-9:
            raise cv._fail("camera_direction", "a direction not parallel to gravity", direction)
    w, h = cv.vector(size, 2, "image_size", positive=True)
    return PinholeCamera.look_at(centre + distance * d, centre, up, (alpha, alpha), (w / 2, h / 2))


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


def scenario_for(robot: Any, points: Any, q0: ArrayLike | None = None, **overrides: Any) -> Any:
    """A complete :class:`avservo.Scenario` for any :class:`avservo.SerialChain` and
    feature points (``FeaturePoint`` s, or link, joint or frame names for a point at that
    frame's origin; at most n/2 points for n joints), ready for :func:`avservo.simulate`:

        >>> import avservo
        >>> sc = avservo.scenario_for(avservo.ur5(), ["flange"])      # doctest: +SKIP
        >>> avservo.simulate(sc).max_error_after(10.0)               # doctest: +SKIP

    What it sets up, and the keyword that overrides it:

    - ``q0``: :func:`default_posture` (the middle of the joint ranges, or the nearest
      well-conditioned posture with the points above the base); ``qd0`` zeros;
    - ``camera`` (a :class:`avservo.PinholeCamera`), else one ``camera_distance`` = 1.5 m from
      the points' centroid looking at it, from ``camera_direction`` (default: 30 degrees above
      the horizontal, turned 30 degrees from the line from the base to the centroid), image
      v pointing down, ``alpha_px`` = 800 px, principal point at the centre of ``image_size`` =
      (640, 480);
    - ``trajectory`` (one :class:`avservo.Circle` per point), else a circle of ``radius`` = 20 px
      (3 % of the width) at ``omega`` = 0.5 rad/s whose x_d(0) is ``initial_error`` = 40 px
      (the paper's 40.9 px) to the right of the point's initial image, which lies on the circle;
      ``path`` = "excite" makes that circle as large as the image and the joint ranges allow
      (:data:`EXCITE_SHARE`), which excites more directions of the estimates
      (docs/loop-design.md);
    - ``uncertain`` = ["point_offsets", "camera_position", "intrinsics"] and the dynamics
      (``theta_d`` = "zero", ``base_parameters`` = True);
    - ``estimate`` (a :class:`avservo.ChainEstimate`), else the plant's chain, camera and points
      as the nominal model with every uncertain quantity off by ``estimate_error`` = 0.2 in a
      random direction (``seed`` = 0): a length, scale factor or principal point coordinate v
      starts at v (1 +- 0.2); the camera position at p + 0.2 D s / sqrt(3), D its distance from
      the centroid and s a vector of random signs (0.2 D away in all);
    - ``bounds``, else explicit ones around the truth: each theta_z between min(truth,
      estimate) - w and max(truth, estimate) + w, w = estimate_error |truth| (+ 1e-3), shrunk
      until every depth estimate over the box at q0 is at least half its true depth;
    - ``gains``, else :func:`design_gains` (``design`` = dict of its keyword arguments);
    - ``redundancy``: the rest posture q0 when n > 2m (else none), its gain (alpha / 5) and
      null-space speed limit by :func:`avservo.design_redundancy`;
    - ``dt`` = 1e-3 s, ``duration`` = 20 s, ``sampling`` = None, ``name`` = "<robot>-scenario";
    - ``limits`` = False. ``limits=True`` keeps the torque within the actuators' limits the
      model gives (:attr:`avservo.Joint.effort`; a joint without one is a
      :class:`avservo.ConfigError` naming ``robot.joints[i].effort``): the path starts at the
      initial image (the default circle, on which x0 lies, entered at x0 instead of 40 px
      away, unless ``initial_error`` or ``trajectory`` is given; the gains are the default
      design's), its
      speed ``omega`` is scaled down until the controller's torque at t = 0 and the nominal
      torque along the path with gravity (:func:`path_torque`) are at most
      :data:`LIMITS_MARGIN` of every effort, the path refused if the nominal arm leaves a
      joint's position range along it (:func:`nominal_path`), and a ``sampling`` without actuators gets
      ``Actuators.from_robot(robot)``. The default path's 40 px initial error asks the
      vendor UR5 for 27 times its shoulder's effort at t = 0; ``limits=True`` for half of it,
      and the peak over the run stays there (docs/limits.md).
    """
    from .config.chain_estimate import ChainEstimate
    from .config.redundancy import Redundancy
    from .config.scenario import Scenario
    from .models.chain import SerialChain

    unknown = sorted(set(overrides) - set(SCENARIO_FOR_KEYS))
    if unknown:
        raise ConfigError(
            f"invalid scenario_for keyword {unknown[0]!r}: expected one of {', '.join(SCENARIO_FOR_KEYS)}",
            unknown[0],
            "a keyword of scenario_for",
        )
    if not isinstance(robot, SerialChain):
        raise cv._fail(
            "robot", "an avservo.SerialChain (e.g. avservo.ur5() or SerialChain.from_urdf(...))", robot
        )
    o = dict(overrides)
    path = o.pop("path", "circle")
    if path not in ("circle", "excite"):
        raise cv._fail("path", "'circle' (the default) or 'excite' (the largest circle that fits)", path)
    if path == "excite":
        return _exciting(robot, points, q0, o)
    pts = _as_points(points)
    n, m = robot.dof, len(pts)
    if 2 * m > n:
        raise ConfigError(
            f"invalid points: expected at most {n // 2} feature points for a {n}-joint arm "
            f"(2m <= n), got {m}",
            "points",
            f"at most {n // 2} feature points",
        )
    for p in pts:  # names are checked here, with the chain's list of names
        robot.resolve_point(p.link, p.offset)
    limits = o.get("limits", False)
    if not isinstance(limits, (bool, np.bool_)):
        raise cv._fail("limits", "True or False", limits)
    effort = None
    if limits:
        from .limits import torque_limits

        effort = np.array(torque_limits(robot))
        smp = o.get("sampling")
        if smp is not None and getattr(smp, "actuators", None) is None:
            from .config.sampling import Actuators

            o["sampling"] = dataclasses.replace(smp, actuators=Actuators.from_robot(robot))
    seed = o.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise cv._fail("seed", "an integer >= 0", seed)
    q = default_posture(robot, pts, int(seed)) if q0 is None else np.asarray(cv.vector(q0, n, "q0"))
    cam = o.get("camera")
    if cam is None:
        cam = _camera_for(
            robot,
            pts,
            q,
            cv.scalar(o.get("camera_distance", 1.5), "camera_distance", positive=True),
            o.get("camera_direction"),
            cv.scalar(o.get("alpha_px", 800.0), "alpha_px", positive=True),
            o.get("image_size", (640.0, 480.0)),
        )
    cam = copy.deepcopy(cam)
    x0 = cam.project(np.array([robot.point(q, p.link, p.offset) for p in pts]))
    traj = o.get("trajectory")
    if traj is None:
        rad = cv.scalar(o.get("radius", 20.0), "radius", positive=True)
        err = cv.scalar(o.get("initial_error", 40.0), "initial_error", nonneg=True)
        om = cv.scalar(o.get("omega", 0.5), "omega")
        traj = [Circle([float(x[0] + err - rad), float(x[1])], rad, om, math.pi / 2) for x in x0]
    uncertain = list(o.get("uncertain", ["point_offsets", "camera_position", "intrinsics"]))
    sc = Scenario(
        name=str(o.get("name", f"{robot.name or 'robot'}-scenario")),
        robot=robot,
        camera=cam,
        points=pts,
        estimate=ChainEstimate(copy.deepcopy(robot), copy.deepcopy(cam), copy.deepcopy(pts)),
        uncertain=uncertain,
        base_parameters=o.get("base_parameters", True),
        trajectory=traj,
        q0=[float(v) for v in q],
        qd0=o.get("qd0"),
        dt=o.get("dt", 1e-3),
        duration=o.get("duration", 20.0),
        sampling=o.get("sampling"),
    )
    sc.estimate.theta_d = o.get("theta_d", "zero")
    est = o.get("estimate")
    if est is None:
        e = cv.scalar(o.get("estimate_error", 0.2), "estimate_error", nonneg=True)
        names = list(sc.info()["quantity_names"])
        rng = np.random.default_rng(int(seed))
        signs = rng.choice([-1.0, 1.0], size=max(len(names), 1))
        centre = np.array([robot.point(q, p.link, p.offset) for p in pts]).mean(axis=0)
        dist = float(np.linalg.norm(np.asarray(cam.position) - centre))
        resolved = believed_model(sc)[2]
        initial = {}
        for name, sgn in zip(names, signs, strict=False):
            v = _quantity_value(robot, cam, resolved, name)
            if name.startswith("camera.") and not name.startswith("camera.R"):
                initial[name] = v + sgn * e * dist / math.sqrt(3.0)
            else:
                initial[name] = v * (1.0 + sgn * e)
        sc.estimate.initial = initial
    else:
        sc.estimate = est
    bounds = o.get("bounds")
    if bounds is None:
        bounds = _bounds_around_truth(
            sc, cv.scalar(o.get("estimate_error", 0.2), "estimate_error", nonneg=True)
        )
    sc.bounds = bounds
    if "redundancy" in o:
        sc.redundancy = o["redundancy"]
    gains = o.get("gains")
    d = o.get("design") or {}
    if gains is None:
        if not isinstance(d, dict):
            raise cv._fail("design", "a dict of keyword arguments of avservo.design_gains", d)
        gains = design_gains(sc, **d)
        if "redundancy" not in o and n > 2 * m:
            # the null-space objective set below is part of the loop: design with it in place
            sc.redundancy = Redundancy.rest_posture(sc.q0, gain=float(gains.alpha) / 5.0)
            gains = design_gains(sc, **d)
    sc.gains = gains
    if effort is not None:
        if o.get("trajectory") is None and "initial_error" not in o:
            # the default circle (x0 lies on it), entered at x0 instead of 40 px away; the gains
            # are those designed for the default scenario, so only the path changes. (Another
            # circle, initial_error=0's centred 20 px to the left, drove 2 of 40 random arms
            # near singular postures: one diverged, one peaked at 18 times its limit.)
            sc.trajectory = [Circle([float(x[0] + rad), float(x[1])], rad, om, 1.5 * math.pi) for x in x0]

        _within_limits(sc, effort)
    if "redundancy" not in o:
        from .null_space import design_redundancy

        sc.redundancy = design_redundancy(sc, Redundancy.rest_posture(sc.q0)) if n > 2 * m else Redundancy()
    sc.info()  # validates everything (ranks, bounds, gains) now, naming the field
    return sc


def torque_at_start(sc: Any) -> NDArray[np.float64]:
    """The controller's torque u(0) (n,) of a chain scenario: (40) at q0, qd0, the true image
    and image velocity at t = 0 and the initial estimates."""
    from .control.controller import AdaptiveController

    ctl = AdaptiveController(sc)
    est = ctl.estimates
    q = np.asarray(sc.q0, dtype=float)
    qd = np.zeros(len(q)) if sc.qd0 is None else np.asarray(sc.qd0, dtype=float)
    x0 = sc.initial_image()
    xdot = np.zeros_like(x0)
    if np.any(qd != 0):  # the true image velocity J(q0) qd0, by central differences
        h = 1e-6
        ahead, back = sc.copy(), sc.copy()
        ahead.q0, back.q0 = [float(v) for v in q + h * qd], [float(v) for v in q - h * qd]
        xdot = (ahead.initial_image() - back.initial_image()) / (2 * h)
    out = ctl.evaluate(0.0, q, qd, x0, xdot, est["theta_d"], est["theta_k"], est["theta_z"])
    return out.u


#: path_torque's samples along the path.
PATH_SAMPLES = 100


def nominal_path(
    sc: Any, samples: int = PATH_SAMPLES, picture: Any = None
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """The believed arm along the desired path: ``(t, q, qd, qdd)`` (samples + 1 rows). The
    controller's nominal model (:class:`_Picture`, never the plant) follows the path by
    resolved rates, ``qd = P^+ (xd_d + alpha (x_d - x))`` (P the believed image Jacobian, its
    minimum-norm inverse; alpha the scenario's, at most 0.2 over the sampling step), from q0
    over ``min(duration, one turn of the slowest circle)``; the path is taken relative to the
    arm (shifted by where the believed image of q0 lies from the true one)."""
    from .stiffness import _loop

    pic = _picture(sc) if picture is None else picture
    lp = _loop(pic.believed)
    n = pic.n
    circles = list(sc.trajectory) if isinstance(sc.trajectory, (list, tuple)) else [sc.trajectory]
    slowest = min((c.slowest for c in circles), default=0.0)
    periodic = not any(c.harmonics for c in circles)  # a sum of circles need not repeat
    span = float(sc.duration)
    if slowest > 0 and periodic:
        span = min(span, 2 * math.pi / slowest)
    h = span / samples
    alpha = min(float(np.asarray(sc.gains.alpha, dtype=float)), 0.2 / h)
    shift = np.asarray(lp.measure(pic.q0, np.zeros(n))[0], dtype=float) - np.ravel(sc.initial_image())

    def desired(t: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        xs, vs = zip(*((c(t)[0], c(t)[1]) for c in circles), strict=True)
        return np.concatenate([np.ravel(v) for v in xs]) + shift, np.concatenate([np.ravel(v) for v in vs])

    def rate(t: float, q: NDArray[np.float64]) -> NDArray[np.float64]:
        x = np.asarray(lp.measure(q, np.zeros(n))[0], dtype=float)
        pj = np.array([np.asarray(lp.measure(q, e)[1], dtype=float) for e in np.eye(n)]).T
        xd, vd = desired(t)
        return np.linalg.pinv(pj) @ (vd + alpha * (xd - x))

    q = pic.q0.copy()
    qs, qds = [], []
    for k in range(samples + 1):  # Heun's method
        t = k * h
        v1 = rate(t, q)
        qs.append(q.copy())
        qds.append(v1)
        v2 = rate(t + h, q + h * v1)
        q = q + 0.5 * h * (v1 + v2)
    qs_a, qds_a = np.array(qs), np.array(qds)
    return h * np.arange(samples + 1), qs_a, qds_a, np.gradient(qds_a, h, axis=0)


def path_torque(sc: Any, samples: int = PATH_SAMPLES, picture: Any = None) -> NDArray[np.float64]:
    """The nominal model's torque along the desired path (samples + 1, n) (N m): the inverse
    dynamics ``M qdd + C qd + g + F qd`` of the believed arm along :func:`nominal_path`, what
    the actuators deliver once the dynamics are learnt, gravity included. ``limits=True`` of
    :func:`scenario_for` keeps it within the margin of the efforts."""
    pic = _picture(sc) if picture is None else picture
    _, qs, qds, qdds = nominal_path(sc, samples, pic)
    robot = pic.believed.robot
    out = np.empty_like(qs)
    for k in range(len(qs)):
        if pic.chain:
            out[k] = robot.slotine_li(qs[k], qds[k], qds[k], qdds[k])
        else:
            out[k] = robot.dynamics_regressor(qs[k], qds[k], qds[k], qdds[k]) @ robot.base_parameters()
    return out


def _within_ranges(sc: Any, pic: Any) -> None:
    """``scenario_for(limits=True)``: refuses a scenario whose nominal path
    (:func:`nominal_path`) leaves a joint's position range, naming the joint and the time."""
    if not pic.chain:
        return
    lim = np.asarray(sc.robot.limits, dtype=float)
    t, qs, _, _ = nominal_path(sc, picture=pic)
    out = (qs < lim[:, 0]) | (qs > lim[:, 1])
    if not out.any():
        return
    k, j = (int(v) for v in np.argwhere(out)[0])
    redundant = sc.robot.dof > 2 * len(sc.points)
    hint = (
        ", or keep it in range through the null space: redundancy=avservo.Redundancy.joint_limits(...)"
        if redundant
        else ""
    )
    raise ConfigError(
        f"invalid limits: joint {pic.joint_names[j]!r} leaves its range [{lim[j, 0]:.4g}, "
        f"{lim[j, 1]:.4g}] rad at t = {t[k]:.3g} s of the nominal path (q = {qs[k, j]:.4g} rad; "
        "limits=True keeps the path within robot.joints[i].lower and upper); choose another q0 "
        f"or a smaller or slower path (radius, omega, trajectory){hint}",
        "limits",
        "a path the arm follows within its joint ranges",
    )


def _within_limits(sc: Any, effort: NDArray[np.float64]) -> None:
    """``scenario_for(limits=True)``: scale the paths' speed ``omega`` by the largest k in [0, 1]
    with, for every joint, the controller's torque at t = 0 ``|u_i(0)|`` and the nominal
    torque along the path (:func:`path_torque`: what holds the arm up and moves it once the
    dynamics are learnt, gravity included) at most :data:`LIMITS_MARGIN` of the effort
    (bisection). The gains are kept: Kp, Kv and K_s
    do not depend on the path."""
    circles = [copy.deepcopy(c) for c in sc.trajectory]
    pic = _picture(sc)
    grav, names = np.abs(pic.gravity), pic.joint_names

    def ratio(k: float) -> tuple[float, int, str]:
        sc.trajectory = [c.scaled_speed(k) for c in circles]
        start = np.abs(torque_at_start(sc)) / effort
        path = np.abs(path_torque(sc, picture=pic)).max(axis=0) / effort
        j = int(np.argmax(np.maximum(start, path)))
        what = "at t = 0" if start[j] >= path[j] else "along the path (gravity included)"
        return float(max(start[j], path[j])), j, what

    _within_ranges(sc, pic)
    if ratio(1.0)[0] <= LIMITS_MARGIN:
        return
    r0, j, what = ratio(0.0)
    if r0 > LIMITS_MARGIN:
        raise ConfigError(
            f"invalid limits: joint {names[j]!r}'s torque {what} is {r0:.3g} times its effort even "
            f"for a path at rest (limits=True keeps it at most {LIMITS_MARGIN} of "
            f"robot.joints[{j}].effort; its gravity alone at q0 is {grav[j] / effort[j]:.3g} of it); "
            "choose a q0 the actuators hold with room to spare, lower initial_error, the gains "
            "(design={'safety': ...}) or qd0",
            "limits",
            f"a scenario whose torque can be at most {LIMITS_MARGIN} of the efforts",
        )
    lo, hi = 0.0, 1.0  # ratio(lo) within, ratio(hi) over
    for _ in range(14):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ratio(mid)[0] <= LIMITS_MARGIN else (lo, mid)
    sc.trajectory = [c.scaled_speed(lo) for c in circles]


def _bounds_around_truth(sc: Any, e: float) -> Any:
    """Explicit projection bounds holding the true theta_z and its initial estimate (see
    :func:`scenario_for`)."""
    from .config.chain_gains import ChainBounds
    from .control.controller import AdaptiveController

    truth_sc = sc.copy()
    truth_sc.estimate.initial = {}
    info = truth_sc.info()
    tz_true = np.asarray(info["theta_z_true"], dtype=float)
    if not len(tz_true):  # no depth parameter is adapted: nothing to bound
        return ChainBounds()
    # a parameter is a product of uncertain quantities (its name joins theirs with "*")
    robot, cam, pts = believed_model(truth_sc)
    initial = dict(sc.estimate.initial)

    def value(name: str) -> float:
        out = 1.0
        for qn in name.split("*"):
            out *= float(initial[qn]) if qn in initial else _quantity_value(robot, cam, pts, qn)
        return out

    tz0 = np.array([value(nm) for nm in info["theta_z_names"]])
    lo0, hi0 = np.minimum(tz_true, tz0), np.maximum(tz_true, tz0)
    # depths as an affine function of theta_z (the controller's z_hat at q0)
    probe = sc.copy()
    probe.bounds = ChainBounds.explicit(lo0 - 1e-9 * (1 + np.abs(lo0)), hi0 + 1e-9 * (1 + np.abs(hi0)))
    ctl = AdaptiveController(probe)
    est = ctl.estimates
    q = np.asarray(sc.q0, dtype=float)
    x0 = sc.initial_image()
    zero = np.zeros_like(x0)

    def zhat(tz: NDArray[np.float64]) -> NDArray[np.float64]:
        out = ctl.evaluate(0.0, q, np.zeros(len(q)), x0, zero, est["theta_d"], est["theta_k"], tz)
        return np.atleast_1d(out.z_hat)

    z0 = zhat(tz0)
    yz = np.column_stack([zhat(tz0 + np.eye(len(tz0))[j]) - z0 for j in range(len(tz0))])
    z_true = z0 + yz @ (tz_true - tz0)
    w = e * np.abs(tz_true) + 1e-3
    for _ in range(40):
        lo, hi = lo0 - w, hi0 + w
        dmin = z0 - yz @ tz0 + np.minimum(yz * lo, yz * hi).sum(axis=1)
        if np.all(dmin >= 0.5 * z_true):
            break
        w = 0.5 * w
    return ChainBounds.explicit(lo0 - w, hi0 + w)
