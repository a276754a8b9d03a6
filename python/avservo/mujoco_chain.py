"""Any :class:`avservo.SerialChain` as a MuJoCo model, and the Section IV controller
(the chain controller of :class:`avservo.AdaptiveController`) driving it: an independent physics
engine as the plant of a chain :class:`avservo.Scenario`.

``mjcf_chain(chain, points, camera)`` writes nested bodies, one per joint: the body sits at the
joint's origin (``pos``, ``quat`` from ``origin_xyz``, ``origin_rotation``), carries a hinge about
the joint's axis with the joint's ``armature`` and viscous ``damping`` (= friction), and an
explicit ``<inertial>`` (mass, centre of mass, the full tensor about the centre of mass). Each
feature point is a site ``point{i}`` on its link; the camera (for rendering only) is a MuJoCo
camera at the pinhole's pose. Gravity is the chain's, contacts are disabled, the integrator is
RK4, and every joint has a motor with gear 1 and no limits. Joint limits are not enforced (as in
avservo's own plant; joint-limit avoidance is a null-space objective of the controller).

MuJoCo requires each body's principal moments to obey the triangle inequality and a positive
mass; a link that does not (the PUMA 560's link 1 of the classic tables is a lone 0.35 kg m^2
about its axis) raises :class:`avservo.ConfigError`. A massless link that carries inertia gets
a mass of 1e-9 kg at its frame origin.

``simulate_chain_mujoco(scenario)`` runs the sampled-data loop: at each control instant it reads
q and qd from MuJoCo, the points' positions and velocities from MuJoCo's sites (``site_xpos`` and
``mj_jacSite``), projects them through the scenario's true camera, steps the controller over the
period (explicit Euler adaptation) and holds its torque while MuJoCo integrates. The controller
knows only the scenario's estimate side. MuJoCo is optional: this module imports without it.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import _convert as cv
from ._errors import ConfigError, DivergenceError
from .chain_run import ChainController
from .multi import PinholeCamera
from .result import SimResult
from .scenario import Scenario

__all__ = ["mjcf_chain", "simulate_chain_mujoco"]


def _mujoco() -> Any:
    try:
        import mujoco
    except ImportError as e:  # pragma: no cover - exercised only without mujoco
        raise ImportError("the MuJoCo plant needs MuJoCo: pip install mujoco (or avservo[mujoco])") from e
    return mujoco


def _f(v: Any) -> str:
    return " ".join(repr(float(x)) for x in np.ravel(v))


def _quat(r: NDArray[np.float64]) -> NDArray[np.float64]:
    """Unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method)."""
    t = np.trace(r)
    if t > 0:
        s = 2.0 * math.sqrt(1.0 + t)
        q = [0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + r[i, i] - r[j, j] - r[k, k])
        q = [0.0] * 4
        q[0] = (r[k, j] - r[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (r[j, i] + r[i, j]) / s
        q[1 + k] = (r[k, i] + r[i, k]) / s
    q = np.array(q)
    return q / np.linalg.norm(q)


def _resolved(chain: Any, points: Any) -> list[tuple[int, NDArray[np.float64]]]:
    out = []
    for i, p in enumerate(points or ()):
        link, offset = (p.link, p.offset) if hasattr(p, "link") else p
        try:
            out.append(chain.resolve_point(link, offset))
        except ConfigError as e:
            raise cv._fail(f"points[{i}]", "a point on the chain (link, offset)", e) from None
    return out


def mjcf_chain(
    chain: Any,
    points: Any = (),
    camera: PinholeCamera | None = None,
    timestep: float = 5e-4,
    image_size: tuple[int, int] = (640, 480),
) -> str:
    """The MJCF of ``chain`` (an :class:`avservo.SerialChain`) with a site ``point{i}`` per
    feature point (``FeaturePoint`` or ``(link, offset)``) and, if given, the camera ``camera``
    (its ``fovy`` from alpha_y and the image height; rendering only)."""
    h = cv.scalar(timestep, "timestep", positive=True)
    sites: dict[int, list[str]] = {}
    for i, (link, off) in enumerate(_resolved(chain, points)):
        sites.setdefault(link, []).append(f'<site name="point{i}" pos="{_f(off)}" size="0.008"/>')
    body_open = []
    for i, (j, lk) in enumerate(zip(chain.joints, chain.links, strict=True)):
        mass = float(lk.mass)
        inertia = np.asarray(lk.inertia, dtype=float)
        ev = np.linalg.eigvalsh(0.5 * (inertia + inertia.T))
        tol = 1e-12 * max(1.0, float(ev.max()))
        if ev[0] + ev[1] < ev[2] - tol:
            raise cv._fail(
                f"robot.links[{i}] ({lk.name}).inertia",
                "principal moments obeying the triangle inequality (MuJoCo requires a physical body)",
                f"principal moments {ev[0]:.4g}, {ev[1]:.4g}, {ev[2]:.4g}",
            )
        com = np.asarray(lk.com, dtype=float)
        if mass <= 0.0:
            mass, com = 1e-9, np.zeros(3)
        full = [inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2]]
        rng = ' limited="false"'  # as avservo's own plant: limits are the null space's business
        quat = _f(_quat(np.asarray(j.origin_rotation, float)))
        body_open.append(
            f'<body name="{lk.name}" pos="{_f(j.origin_xyz)}" quat="{quat}">'
            f'<joint name="{j.name}" type="hinge" axis="{_f(j.axis)}" armature="{float(j.armature)!r}" '
            f'damping="{float(j.friction)!r}"{rng}/>'
            f'<inertial pos="{_f(com)}" mass="{mass!r}" fullinertia="{_f(full)}"/>'
            + "".join(sites.get(i, []))
        )
    bodies = "".join(body_open) + "</body>" * len(body_open)
    cam = ""
    if camera is not None:
        r = np.asarray(camera.rotation, dtype=float)
        fovy = math.degrees(2.0 * math.atan(0.5 * image_size[1] / float(camera.alpha_y)))
        cam = (
            f'<camera name="camera" pos="{_f(camera.position)}" '
            f'xyaxes="{_f(np.concatenate([r[:, 0], -r[:, 1]]))}" fovy="{fovy!r}"/>'
        )
    act = "".join(f'<motor joint="{j.name}" gear="1" ctrllimited="false"/>' for j in chain.joints)
    g = _f(chain.gravity_acceleration)
    return (
        f'<mujoco model="avservo_chain"><compiler angle="radian" autolimits="false"/>'
        f'<option timestep="{h!r}" integrator="RK4" gravity="{g}"><flag contact="disable"/></option>'
        f"<worldbody>{cam}{bodies}</worldbody><actuator>{act}</actuator></mujoco>"
    )


def _observe(
    mujoco: Any, model: Any, data: Any, camera: PinholeCamera, m: int
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """True depths (m,), image points and velocities (m, 2) of the sites point0..point{m-1}."""
    r_cam = np.asarray(camera.rotation, dtype=float)
    c = np.asarray(camera.position, dtype=float)
    jac = np.zeros((3, model.nv))
    z, x, xd = np.zeros(m), np.zeros((m, 2)), np.zeros((m, 2))
    for i in range(m):
        sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"point{i}")
        r = data.site_xpos[sid].copy()
        mujoco.mj_jacSite(model, data, jac, None, sid)
        rdot = jac @ data.qvel
        d = r - c
        zi = r_cam[:, 2] @ d
        u = camera.alpha_x * (r_cam[:, 0] @ d) / zi + camera.u0
        v = camera.alpha_y * (r_cam[:, 1] @ d) / zi + camera.v0
        zd = r_cam[:, 2] @ rdot
        z[i] = zi
        x[i] = (u, v)
        xd[i] = (
            (camera.alpha_x * (r_cam[:, 0] @ rdot) - (u - camera.u0) * zd) / zi,
            (camera.alpha_y * (r_cam[:, 1] @ rdot) - (v - camera.v0) * zd) / zi,
        )
    return z, x, xd


def simulate_chain_mujoco(
    scenario: Scenario, control_rate_hz: float = 1000.0, substeps: int = 2, camera: Any = None, seed: int = 0
) -> SimResult:
    """Runs the chain controller against the MuJoCo model of the scenario's true
    chain (:func:`mjcf_chain`) at ``control_rate_hz`` with a zero-order hold, MuJoCo taking
    ``substeps`` RK4 steps per period. Rows at every control instant t_j = j T: the measurement,
    the torque applied over [t_j, t_j + T), the estimates before the update, z_hat, and V (46)
    with the scenario's truth and MuJoCo's M(q). ``camera``: None (exact pixels), an
    :class:`avservo.CameraSensor` or an :class:`avservo.RenderedCamera` on MuJoCo's grid, with
    the core's camera timing (:class:`avservo.rendered.LoopCamera`), its noise from ``seed``.
    Raises :class:`avservo.DivergenceError` (with the partial :class:`avservo.SimResult`) if the
    controller or MuJoCo's state leaves its domain (or a rendered point is lost)."""
    mujoco = _mujoco()
    if not (isinstance(scenario, Scenario) and scenario.is_chain):
        raise cv._fail("scenario", "an avservo.Scenario of a SerialChain", scenario)
    sc = scenario.copy()
    d = sc.to_core()  # every field checked before MuJoCo reads one
    rate = cv.scalar(control_rate_hz, "control_rate_hz", positive=True)
    substeps = cv.integer(substeps, "substeps", lo=1, hi=10_000)
    period = 1.0 / rate
    if not math.isfinite(d["duration"] * rate):
        raise cv._fail("control_rate_hz", "a rate with a finite number of periods in the run", rate)
    n_steps = round(d["duration"] * rate)
    if n_steps < 1:
        raise cv._fail("duration", "at least one control period", sc.duration)
    model = mujoco.MjModel.from_xml_string(mjcf_chain(sc.robot, sc.points, sc.camera, period / substeps))
    data = mujoco.MjData(model)
    n, m = sc.dof, len(sc.points)
    data.qpos[:] = d["q0"]
    data.qvel[:] = d["qd0"]
    mujoco.mj_forward(model, data)
    ctl = ChainController(sc)
    info = sc.info()
    gains = info["gains"]
    inv = {k: np.linalg.inv(np.asarray(gains[k])) for k in ("l_d", "l_k", "l_z")}
    kpav = np.asarray(gains["kp"]) + float(info["alpha"]) * np.asarray(gains["kv"])
    truth = {k: np.asarray(info[f"{k}_true"]) for k in ("theta_d", "theta_k", "theta_z")}
    est0 = ctl.estimates
    rows = n_steps + 1
    rec: dict[str, Any] = {
        "t": np.zeros(rows),
        "q": np.zeros((rows, n)),
        "qd": np.zeros((rows, n)),
        "x": np.zeros((rows, m, 2)),
        "xdot": np.zeros((rows, m, 2)),
        "x_d": np.zeros((rows, m, 2)),
        "u": np.zeros((rows, n)),
        "z": np.zeros((rows, m)),
        "z_hat": np.zeros((rows, m)),
        "s": np.zeros((rows, n)),
        "theta_d": np.zeros((rows, len(est0["theta_d"]))),
        "theta_k": np.zeros((rows, len(est0["theta_k"]))),
        "theta_z": np.zeros((rows, len(est0["theta_z"]))),
        "lyapunov": np.zeros(rows),
    }
    mfull = np.zeros((model.nv, model.nv))
    cam = None
    if camera is not None:
        from .rendered import LoopCamera, RenderedCamera
        from .sampling import CameraSensor

        if not isinstance(camera, (CameraSensor, RenderedCamera)):
            raise cv._fail(
                "sampling.camera", "None, an avservo.CameraSensor or an avservo.RenderedCamera", camera
            )
        rec["x_meas"], rec["xdot_meas"] = np.zeros((rows, m, 2)), np.zeros((rows, m, 2))
        cam = LoopCamera(sc, camera, m, period / substeps, seed)
    t0 = time.perf_counter()

    def result(count: int) -> SimResult:
        d = {k: v[:count] for k, v in rec.items()}
        d.update(info)
        res = SimResult._from_arrays(d, sc, time.perf_counter() - t0)
        if cam is not None and cam.frames is not None:
            res.detections = cam.log()
        return res

    try:
        if cam is not None:
            cam.prime(data.qpos.copy(), data.qvel.copy(), _observe(mujoco, model, data, sc.camera, m)[1])
        loop = (
            mujoco,
            model,
            data,
            sc,
            ctl,
            rec,
            rows,
            n_steps,
            period,
            substeps,
            m,
            cam,
            mfull,
            kpav,
            truth,
            inv,
        )
        return _run(*loop, result)
    finally:
        if cam is not None:
            cam.close()


def _run(
    mujoco,
    model,
    data,
    sc,
    ctl,
    rec,
    rows,
    n_steps,
    period,
    substeps,
    m,
    cam,
    mfull,
    kpav,
    truth,
    inv,
    result,
):  # noqa: ANN001, ANN202, E501
    h = period / substeps

    def x_now() -> NDArray[np.float64]:
        mujoco.mj_forward(model, data)
        return _observe(mujoco, model, data, sc.camera, m)[1]

    for j in range(rows):
        t = j * period
        q, qd = data.qpos.copy(), data.qvel.copy()
        z, x, xd = _observe(mujoco, model, data, sc.camera, m)
        est = ctl.estimates
        if cam is not None:
            xm, xdm = cam.read(t)
            xm, xdm = xm.reshape(m, 2), xdm.reshape(m, 2)
            rec["x_meas"][j], rec["xdot_meas"][j] = xm, xdm
        else:
            xm, xdm = x, xd
        try:
            out = ctl.step(t, q, qd, xm, xdm, period)
        except DivergenceError as e:
            e.partial = result(j)
            raise
        mujoco.mj_fullM(model, data, mfull)
        s = np.asarray(out["s"])
        dx = np.asarray(out["dx"])
        v = s @ mfull @ s + dx @ kpav @ dx
        for k in ("theta_d", "theta_k", "theta_z"):
            e_k = truth[k] - est[k]
            v += e_k @ inv[k.replace("theta", "l")] @ e_k
        rec["t"][j] = t
        rec["q"][j], rec["qd"][j] = q, qd
        rec["x"][j], rec["xdot"][j], rec["z"][j] = x, xd, z
        rec["x_d"][j] = np.asarray(out["x_d"]).reshape(m, 2)
        rec["u"][j], rec["s"][j], rec["z_hat"][j] = out["u"], s, out["z_hat"]
        for k in ("theta_d", "theta_k", "theta_z"):
            rec[k][j] = est[k]
        rec["lyapunov"][j] = 0.5 * v
        if j == n_steps:
            break
        data.ctrl[:] = out["u"]
        for i in range(substeps):
            if cam is not None:
                try:
                    cam.expose_due(t + i * h, data.qpos.copy(), data.qvel.copy(), x_now)
                except DivergenceError as e:
                    e.partial = result(j + 1)
                    raise
            mujoco.mj_step(model, data)
        if data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > 0 or not np.all(np.isfinite(data.qpos)):
            err = DivergenceError(
                f"the run diverged at t = {t + period} s: MuJoCo reported an unstable state",
                t + period,
                "MuJoCo reported an unstable state (bad qacc) and would reset it",
                None,
            )
            err.partial = result(j + 1)
            raise err
    return result(rows)
