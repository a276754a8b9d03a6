"""The paper's arm and camera as a MuJoCo model: an independent physics engine as the plant.

``mjcf(scenario)`` writes the MJCF of the true arm and camera of a scenario (from the fields of
``scenario.robot`` and ``scenario.camera`` only), and ``simulate_mujoco(scenario)`` runs the
sampled-data loop of the standalone :class:`avservo.AdaptiveController` against MuJoCo: at every
control instant it reads q, qd from MuJoCo, projects MuJoCo's feature-point site through MuJoCo's
camera pose, calls the controller, and holds the torque over the period while MuJoCo integrates
(RK4, an integer number of steps per period). The controller knows nothing of the plant.

The model:

- joint 1: hinge about the base's z axis; joint 2 at height l1, hinge about -y of link 1's frame,
  so that q2 is the elevation of link 2 above the horizontal; joint 3 at l2 along link 2, same
  axis. At q = 0 every link frame is aligned with the base and links 2 and 3 point along +x, so
  the tip is ``r = [c1 (l2 c2 + l3 c23), s1 (l2 c2 + l3 c23), l1 + l2 s2 + l3 s23]``;
- links 2 and 3: explicit ``<inertial>`` (mass, centre of mass at ``com`` along the link,
  ``diaginertia = (I_a, I_t, I_t)`` in the link frame, whose x axis is the link); link 1: a tiny
  mass on the z axis (it adds nothing to M or g) and ``I1`` about z;
- ``armature`` on each joint (MuJoCo adds it to M's diagonal, as avservo does), no damping, no
  friction, contacts disabled, gravity ``-g`` along z; a motor with gear 1 and no control limits
  on each joint;
- the feature point: the site ``feature`` at the tip of link 3 (and a massless sphere geom
  ``feature_marker`` there, for rendering);
- the camera ``camera`` at (d, 0, height), looking along -x of the base (MuJoCo cameras look
  along their -z axis, with x to the image's right and y up): ``xyaxes = "0 1 0 0 0 1"``, so
  image u runs along +y of the base and image v (down) along -z.

Intrinsics: a MuJoCo camera has a single vertical field of view ``fovy`` and square pixels, with
the principal point at the image centre. The focal length in pixels of an image ``H`` pixels
high is ``f = (H / 2) / tan(fovy / 2)``, so ``fovy = 2 atan(H / (2 alpha_y))`` and avservo's
image point (0, 0) is the image centre (column W/2, row H/2). That needs ``alpha_x == alpha_y``;
otherwise :class:`avservo.ConfigError` is raised. The image size (default 800 x 800, wide
enough for the paper's circle about (250, 250) px with alpha = 1000) only sets fovy and the
offscreen framebuffer; the projection itself is computed here from MuJoCo's camera pose
(``data.cam_xpos``, ``data.cam_xmat``) and that focal length.

MuJoCo is optional: this module imports without it, and its functions raise an ImportError
saying ``pip install mujoco`` when it is missing.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import _convert as cv
from ._errors import DivergenceError
from .result import SimResult
from .sampling import Sampling
from .scenario import Scenario
from .simulate import AdaptiveController, _result

__all__ = [
    "CAMERA_NAME",
    "MARKER_NAME",
    "SITE_NAME",
    "JOINT_NAMES",
    "fovy_degrees",
    "load_model",
    "mjcf",
    "project_site",
    "render_frame",
    "simulate_mujoco",
]

#: Names of the MuJoCo camera, the feature-point site and the joints in the MJCF.
CAMERA_NAME = "camera"
SITE_NAME = "feature"
#: A massless sphere geom on the feature point (sites do not appear in segmentation renders).
MARKER_NAME = "feature_marker"
JOINT_NAMES = ("joint1", "joint2", "joint3")

#: Mass of link 1 (kg), on the z axis: MuJoCo needs a positive mass, and a point mass on the axis
#: of joint 1 contributes nothing to M(q) or g(q).
LINK1_MASS = 1e-6

_IMAGE_SIZE = (800, 800)
_MJ_MINVAL = 1e-15  # MuJoCo's mjMINVAL


def _mujoco() -> Any:
    try:
        import mujoco
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError(
            "avservo.mujoco_plant needs MuJoCo, which is not installed: `pip install mujoco` "
            '(or `pip install "avservo[mujoco]"`)'
        ) from e
    return mujoco


def _sampling(scenario: Scenario) -> Sampling:
    s = scenario.sampling if scenario.sampling is not None else Sampling()
    if not isinstance(s, Sampling):
        raise cv._fail("sampling", "None or an avservo.Sampling", s)
    return s


def _period(scenario: Scenario) -> float:
    s = _sampling(scenario)
    return 1.0 / cv.scalar(s.control_rate_hz, "sampling.control_rate_hz", positive=True)


def fovy_degrees(alpha: float, image_height: int) -> float:
    """MuJoCo's vertical field of view (degrees) for a focal length of ``alpha`` px on an image
    ``image_height`` px high: ``2 atan(H / (2 alpha))``."""
    return math.degrees(2.0 * math.atan(image_height / (2.0 * alpha)))


def _fmt(v: Any) -> str:
    return " ".join(repr(float(x)) for x in np.atleast_1d(v))


def _image_size(image_size: Any) -> tuple[int, int]:
    expected = "a pair (width, height) of positive integers"
    if not isinstance(image_size, (tuple, list)) or len(image_size) != 2:
        raise cv._fail("image_size", expected, image_size)
    w, h = (cv.integer(v, "image_size", lo=1, hi=2**15, expected=expected) for v in image_size)
    return w, h


def mjcf(scenario: Scenario, timestep: float | None = None, image_size: tuple[int, int] = _IMAGE_SIZE) -> str:
    """The MJCF (XML string) of the scenario's true arm and camera.

    ``timestep`` (s) is MuJoCo's RK4 step; the default is half the control period
    (``scenario.sampling``, or ``avservo.Sampling()`` = 2 kHz if it is None). ``image_size``
    (width, height) in px sets the camera's fovy from ``alpha_y`` and the offscreen framebuffer.
    Raises :class:`avservo.ConfigError` for a bad value, or if ``alpha_x != alpha_y`` (a MuJoCo
    camera has a single fovy and square pixels).
    """
    if not isinstance(scenario, Scenario):
        raise cv._fail("scenario", "an avservo.Scenario (e.g. avservo.paper_scenario())", scenario)
    r = scenario.robot._to_core()
    c = scenario.camera._to_core()
    if timestep is None:
        timestep = _period(scenario) / 2.0
    h = cv.scalar(timestep, "timestep", positive=True)
    width, height = _image_size(image_size)
    ax, ay = c["alpha_x"], c["alpha_y"]
    if abs(ax - ay) > 1e-12 * max(ax, ay):
        raise cv._fail(
            "camera.alpha_x",
            "alpha_x == alpha_y for the MuJoCo plant (a MuJoCo camera has a single fovy and square "
            f"pixels; alpha_y = {ay!r})",
            ax,
        )
    for key in ("link1_inertia", "masses", "inertia_transverse", "inertia_axial"):
        if np.min(r[key]) <= _MJ_MINVAL:
            raise cv._fail(
                f"robot.{key}",
                f"values > {_MJ_MINVAL:g} for the MuJoCo plant (MuJoCo requires a positive mass and "
                "inertia for every moving body)",
                getattr(scenario.robot, key),
            )
    l1, l2, l3 = r["link_lengths"]
    m2, m3 = r["masses"]
    c2, c3 = r["com"]
    it2, it3 = r["inertia_transverse"]
    ia2, ia3 = r["inertia_axial"]
    a1, a2, a3 = r["armature"]
    i1 = r["link1_inertia"]
    g = r["gravity_acceleration"]
    fovy = fovy_degrees(ay, height)
    rad = 0.03
    return f"""<mujoco model="avservo_anthropomorphic3">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="{h!r}" integrator="RK4" gravity="0 0 {-g!r}">
    <flag contact="disable"/>
  </option>
  <visual>
    <global offwidth="{width}" offheight="{height}"/>
  </visual>
  <default>
    <joint type="hinge" damping="0" frictionloss="0" limited="false"/>
    <geom contype="0" conaffinity="0" rgba="0.7 0.7 0.75 1"/>
    <motor gear="1" ctrllimited="false"/>
  </default>
  <worldbody>
    <light pos="1 -1 3" dir="-0.3 0.3 -1"/>
    <geom name="floor" type="plane" size="2 2 0.01" pos="0 0 -0.01" rgba="0.9 0.9 0.9 1"/>
    <camera name="{CAMERA_NAME}" pos="{_fmt([c["distance"], 0.0, c["height"]])}" xyaxes="0 1 0 0 0 1"
            fovy="{fovy!r}"/>
    <body name="link1" pos="0 0 0">
      <joint name="{JOINT_NAMES[0]}" axis="0 0 1" armature="{a1!r}"/>
      <inertial pos="0 0 0" mass="{LINK1_MASS!r}" diaginertia="{_fmt([i1, i1, i1])}"/>
      <geom type="cylinder" fromto="0 0 0 0 0 {l1!r}" size="{rad!r}"/>
      <body name="link2" pos="0 0 {l1!r}">
        <joint name="{JOINT_NAMES[1]}" axis="0 -1 0" armature="{a2!r}"/>
        <inertial pos="{c2!r} 0 0" mass="{m2!r}" diaginertia="{_fmt([ia2, it2, it2])}"/>
        <geom type="capsule" fromto="0 0 0 {l2!r} 0 0" size="{rad!r}" rgba="0.2 0.4 0.8 1"/>
        <body name="link3" pos="{l2!r} 0 0">
          <joint name="{JOINT_NAMES[2]}" axis="0 -1 0" armature="{a3!r}"/>
          <inertial pos="{c3!r} 0 0" mass="{m3!r}" diaginertia="{_fmt([ia3, it3, it3])}"/>
          <geom type="capsule" fromto="0 0 0 {l3!r} 0 0" size="{rad!r}" rgba="0.8 0.4 0.2 1"/>
          <site name="{SITE_NAME}" pos="{l3!r} 0 0" size="0.02" rgba="1 0 0 1"/>
          <geom name="{MARKER_NAME}" type="sphere" pos="{l3!r} 0 0" size="0.04" rgba="1 0 0 1"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="motor1" joint="{JOINT_NAMES[0]}"/>
    <motor name="motor2" joint="{JOINT_NAMES[1]}"/>
    <motor name="motor3" joint="{JOINT_NAMES[2]}"/>
  </actuator>
</mujoco>
"""


def load_model(
    scenario: Scenario, timestep: float | None = None, image_size: tuple[int, int] = _IMAGE_SIZE
) -> tuple[Any, Any]:
    """``(mujoco.MjModel, mujoco.MjData)`` of :func:`mjcf`, at the scenario's q0, qd0 (forward
    computed)."""
    mujoco = _mujoco()
    model = mujoco.MjModel.from_xml_string(mjcf(scenario, timestep, image_size))
    data = mujoco.MjData(model)
    data.qpos[:] = cv.vector(scenario.q0, 3, "q0")
    data.qvel[:] = cv.vector(scenario.qd0, 3, "qd0")
    mujoco.mj_forward(model, data)
    return model, data


def _focal_px(model: Any, cam_id: int, image_height: int) -> float:
    return (image_height / 2.0) / math.tan(math.radians(float(model.cam_fovy[cam_id])) / 2.0)


def project_site(
    model: Any, data: Any, image_height: int = _IMAGE_SIZE[1]
) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """MuJoCo's camera projection of the feature-point site at the current (forward-computed)
    state: ``(x, xdot, z)`` — the image point (px, relative to the image centre, u to the right,
    v down), its velocity (px/s, from the site's linear velocity ``mj_jacSite @ qvel`` through the
    same camera) and the depth (m, along the camera's -z axis). The focal length comes from the
    model's fovy and ``image_height`` (the one given to :func:`mjcf`)."""
    mujoco = _mujoco()
    cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, CAMERA_NAME)
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, SITE_NAME)
    f = _focal_px(model, cam, image_height)
    rot = data.cam_xmat[cam].reshape(3, 3)  # columns: camera x, y, z axes in the world
    p = rot.T @ (data.site_xpos[site] - data.cam_xpos[cam])
    jacp = np.zeros((3, model.nv))
    mujoco.mj_jacSite(model, data, jacp, None, site)
    pdot = rot.T @ (jacp @ data.qvel)
    z, zdot = -p[2], -pdot[2]
    # image coordinates: u = f p_x / z (right), v = -f p_y / z (down)
    x = np.array([f * p[0] / z, -f * p[1] / z])
    xdot = np.array([f * (pdot[0] * z - p[0] * zdot) / z**2, -f * (pdot[1] * z - p[1] * zdot) / z**2])
    return x, xdot, float(z)


def _lyapunov_parts(sc: Scenario) -> dict[str, NDArray[np.float64]]:
    g = sc.gains._to_core()
    truth = sc.truth()
    return {
        "l_d_inv": np.linalg.inv(np.asarray(g["l_d"])),
        "l_k_inv": np.linalg.inv(np.asarray(g["l_k"])),
        "l_z_inv": np.linalg.inv(np.asarray(g["l_z"])),
        "kp_alpha_kv": np.asarray(g["kp"]) + g["alpha"] * np.asarray(g["kv"]),
        **truth,
    }


def _lyapunov(lp: dict[str, Any], m_q: NDArray[np.float64], est: dict[str, Any], s: Any, dx: Any) -> float:
    dd = lp["theta_d"] - est["theta_d"]
    dk = lp["theta_k"] - est["theta_k"]
    dz = lp["theta_z"] - est["theta_z"]
    return 0.5 * float(
        s @ m_q @ s + dd @ lp["l_d_inv"] @ dd + dk @ lp["l_k_inv"] @ dk + dz @ lp["l_z_inv"] @ dz
        + dx @ lp["kp_alpha_kv"] @ dx
    )  # fmt: skip


def simulate_mujoco(
    scenario: Scenario, timestep: float | None = None, image_size: tuple[int, int] = _IMAGE_SIZE
) -> SimResult:
    """Runs the paper's controller (:class:`avservo.AdaptiveController`) in the sampled-data
    loop against the MuJoCo model of :func:`mjcf`.

    The control period is ``1 / scenario.sampling.control_rate_hz`` (``avservo.Sampling()``,
    2 kHz, if ``scenario.sampling`` is None). Only ideal sensors and actuators are supported
    (``sampling.camera``, ``encoders``, ``actuators`` None; ``substeps`` is avservo's own plant
    setting and is not used here): at each instant t_j = j T, j = 0..round(duration / T), q and
    qd are read from MuJoCo, x, xdot and z from :func:`project_site`, the controller is stepped
    over T, the row is recorded, and the torque is applied through the motors while MuJoCo takes
    T / ``timestep`` RK4 steps (an integer; default ``timestep`` = T / 2). The rows are those of
    ``avservo.simulate`` in the sampled-data mode: the same fields, the estimates the controller
    used at each instant (before it advances them), ``lyapunov`` the function V (26) with the
    scenario's truth at that same state, and the ``*_meas``
    fields equal to the true values (ideal sensors).

    Raises :class:`avservo.ConfigError` for a bad or unsupported setting and
    :class:`avservo.DivergenceError` (with ``partial``) if the controller or MuJoCo's state
    leaves its domain.
    """
    _mujoco()  # the ImportError naming the extra before anything else
    if not isinstance(scenario, Scenario):
        raise cv._fail("scenario", "an avservo.Scenario (e.g. avservo.paper_scenario())", scenario)
    sc = scenario.copy()
    samp = _sampling(sc)
    for name in ("encoders", "actuators"):
        if getattr(samp, name) is not None:
            raise cv._fail(
                f"sampling.{name}",
                "None (the MuJoCo plant runs with ideal encoders and actuators)",
                getattr(samp, name),
            )
    period = _period(sc)
    if timestep is None:
        timestep = period / 2.0
    h = cv.scalar(timestep, "timestep", positive=True)
    k = round(period / h) if math.isfinite(period / h) else 0
    if k < 1 or abs(k * h - period) > 1e-9 * period:
        raise cv._fail("timestep", f"the control period ({period!r} s) divided by a positive integer", h)
    duration = cv.scalar(sc.duration, "duration", positive=True)
    n = round(duration / period)
    if n < 1:
        raise cv._fail("duration", "at least one control period", duration)
    model, data = load_model(sc, h, image_size)
    height = _image_size(image_size)[1]
    ctl = AdaptiveController(sc)
    lp = _lyapunov_parts(sc)
    rows = n + 1
    rec: dict[str, Any] = {
        "t": np.zeros(rows),
        "q": np.zeros((rows, 3)),
        "qd": np.zeros((rows, 3)),
        "x": np.zeros((rows, 2)),
        "xdot": np.zeros((rows, 2)),
        "x_d": np.zeros((rows, 2)),
        "u": np.zeros((rows, 3)),
        "theta_d": np.zeros((rows, 10)),
        "theta_k": np.zeros((rows, 6)),
        "theta_z": np.zeros((rows, 3)),
        "z": np.zeros(rows),
        "z_hat": np.zeros(rows),
        "s": np.zeros((rows, 3)),
        "lyapunov": np.zeros(rows),
        "x_meas": np.zeros((rows, 2)),
        "xdot_meas": np.zeros((rows, 2)),
    }
    cam = _loop_camera(sc, samp, h, model, data, height)

    def finish(count: int, wall: float) -> SimResult:
        arrays = {key: v[:count] for key, v in rec.items()}
        arrays.update(
            q_meas=arrays["q"].copy(),
            qd_meas=arrays["qd"].copy(),
            u_cmd=arrays["u"].copy(),
            saturation=np.zeros(3),
        )
        res = _result(arrays, sc, wall, "paper")
        if cam is not None and cam.frames is not None:
            res.detections = cam.log()
        return res

    try:
        return _run(sc, model, data, ctl, lp, rec, rows, n, k, h, period, height, cam, finish)
    finally:
        if cam is not None:
            cam.close()


def _loop_camera(sc: Scenario, samp: Sampling, h: float, model: Any, data: Any, height: int) -> Any:
    """The camera sensor of ``sampling.camera`` on MuJoCo's grid (None: ideal), primed at q0."""
    if samp.camera is None:
        return None
    from .rendered import LoopCamera, RenderedCamera
    from .sampling import CameraSensor

    if not isinstance(samp.camera, (CameraSensor, RenderedCamera)):
        raise cv._fail(
            "sampling.camera", "None, an avservo.CameraSensor or an avservo.RenderedCamera", samp.camera
        )
    cam = LoopCamera(sc, samp.camera, 1, h, samp.seed)
    try:
        cam.prime(data.qpos.copy(), data.qvel.copy(), project_site(model, data, height)[0])
    except BaseException:
        cam.close()
        raise
    return cam


def _run(sc, model, data, ctl, lp, rec, rows, n, k, h, period, height, cam, finish):  # noqa: ANN001, ANN202
    mujoco = _mujoco()
    robot = sc.robot

    def x_now() -> NDArray[np.float64]:
        mujoco.mj_forward(model, data)
        return project_site(model, data, height)[0]

    t0 = time.perf_counter()
    for j in range(rows):
        t = j * period
        q, qd = data.qpos.copy(), data.qvel.copy()
        x, xdot, z = project_site(model, data, height)
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd)) and np.isfinite(z)):
            raise DivergenceError(
                f"the MuJoCo state is not finite at t = {t}", t, "non-finite MuJoCo state",
                finish(j, time.perf_counter() - t0),
            )  # fmt: skip
        # the estimates the controller uses at t (before it advances them over the period): with
        # s and the measurement they are one state, at which V is taken
        est = {key: np.array(v, dtype=float) for key, v in ctl.estimates.items()}
        xm, xdm = cam.read(t) if cam is not None else (x, xdot)
        rec["x_meas"][j], rec["xdot_meas"][j] = xm, xdm
        try:
            out = ctl.step(t, q, qd, xm, xdm, period)
        except DivergenceError as e:
            e.partial = finish(j, time.perf_counter() - t0)
            raise
        rec["t"][j] = t
        rec["q"][j], rec["qd"][j], rec["x"][j], rec["xdot"][j], rec["z"][j] = q, qd, x, xdot, z
        rec["x_d"][j], rec["u"][j], rec["z_hat"][j], rec["s"][j] = out.x_d, out.u, out.z_hat, out.s
        for key in ("theta_d", "theta_k", "theta_z"):
            rec[key][j] = est[key]
        rec["lyapunov"][j] = _lyapunov(lp, robot.inertia(q), est, out.s, x - out.x_d)
        if j == n:
            break
        data.ctrl[:] = out.u
        for i in range(k):
            if cam is not None:
                try:
                    cam.expose_due(t + i * h, data.qpos.copy(), data.qvel.copy(), x_now)
                except DivergenceError as e:
                    e.partial = finish(j + 1, time.perf_counter() - t0)
                    raise
            mujoco.mj_step(model, data)
        # MuJoCo does not stop on an unstable state: it warns and resets to qpos0. Stop here
        # and say so instead of handing the controller a teleported arm.
        bad = [w for w in _UNSTABLE if data.warning[int(getattr(mujoco.mjtWarning, w))].number > 0]
        if bad:
            cause = (
                "MuJoCo reported an unstable simulation (" + ", ".join(bad) + ") and reset its state; "
                "the torque was u = " + np.array2string(out.u, precision=4)
            )
            raise DivergenceError(
                f"the run diverged at t = {t} s: {cause}", t, cause, finish(j + 1, time.perf_counter() - t0)
            )
        mujoco.mj_forward(model, data)
    return finish(rows, time.perf_counter() - t0)


#: MuJoCo's warnings that mean it found a NaN, inf or huge value and reset the simulation.
_UNSTABLE = ("mjWARN_BADQACC", "mjWARN_BADQVEL", "mjWARN_BADQPOS", "mjWARN_BADCTRL")


def render_frame(
    model: Any, data: Any, image_size: tuple[int, int] = _IMAGE_SIZE, segmentation: bool = False
) -> NDArray[Any]:
    """An offscreen frame of the current state through the scenario's camera (``mujoco.Renderer``):
    an RGB image (H, W, 3) uint8, or with ``segmentation`` the (H, W, 2) object ids and types.
    Row 0 is the top of the image; avservo's image point x is at (column, row) =
    ``x + (W / 2, H / 2)`` in continuous pixel coordinates (pixel i covers [i, i + 1)).

    Needs an OpenGL backend: set ``MUJOCO_GL=egl`` (or ``osmesa``) before importing mujoco on a
    machine without a display. ``image_size`` must not exceed the one given to :func:`mjcf`."""
    mujoco = _mujoco()
    width, height = _image_size(image_size)
    renderer = mujoco.Renderer(model, height, width)
    try:
        if segmentation:
            renderer.enable_segmentation_rendering()
        renderer.update_scene(data, camera=CAMERA_NAME)
        return renderer.render().copy()
    finally:
        renderer.close()


def camera_view(res: Any, t: float, image_size: tuple[int, int] = _IMAGE_SIZE, ax: Any = None) -> Any:
    """What the camera sees at time ``t`` of a run: MuJoCo's offscreen frame through the
    scenario's camera at the recorded state, with the desired path, the actual path so far and
    the current desired and actual points drawn over it (pixels). Returns the matplotlib Figure.

    Needs mujoco with an OpenGL backend (``MUJOCO_GL=egl`` or ``osmesa``) and matplotlib."""
    from . import plot as _plot

    mujoco = _mujoco()
    sc = res.scenario
    model, data = load_model(sc, image_size=image_size)
    k = int(np.clip(np.searchsorted(res.t, t), 0, len(res.t) - 1))
    data.qpos[:] = res.q[k]
    data.qvel[:] = res.qd[k]
    mujoco.mj_forward(model, data)
    img = render_frame(model, data, image_size)
    width, height = _image_size(image_size)
    off = np.array([width / 2, height / 2])
    if ax is None:
        fig, ax = _plot._new_axes(None, (7.0, 7.0 * height / width))
    else:
        fig = ax.figure
    ax.imshow(img, extent=(0, width, height, 0))
    xd = res.x_d[:, 0] + off
    xa = res.x[: k + 1, 0] + off
    ax.plot(xd[:, 0], xd[:, 1], color="tab:blue", lw=2, alpha=0.8, label="desired path $x_d$")
    ax.plot(xa[:, 0], xa[:, 1], color="tab:red", lw=1.2, label="actual path $x$")
    ax.plot(*xd[k], "s", mfc="none", mec="tab:blue", ms=9, label="desired point now")
    ax.plot(*xa[-1], "o", mfc="none", mec="yellow", ms=9, label="feature point now")
    ax.set_xlim(0, width)
    ax.set_ylim(height, 0)
    ax.set_xlabel("image column (px)")
    ax.set_ylabel("image row (px)")
    ax.set_title(f"MuJoCo camera view at t = {res.t[k]:.2f} s")
    ax.legend(loc="lower left", fontsize=8)
    return fig
