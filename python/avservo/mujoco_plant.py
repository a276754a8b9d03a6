"""The paper's arm and camera as a MuJoCo model: an independent physics engine as the plant.

``mjcf(scenario)`` writes the MJCF of the true arm and camera of a scenario (from the fields of
``scenario.robot`` and ``scenario.camera`` only). :class:`MujocoPlant` makes it (or a chain's
model, :mod:`avservo.mujoco_chain`) the plant of the core's one sampled-data loop:
``avservo.simulate(scenario, controller, plant="mujoco")`` reads q, qd from MuJoCo at every
control instant (through the scenario's encoders), projects MuJoCo's feature-point sites
through the camera (through its camera sensor), runs the controller, and holds the torque
(through the actuator limits) over the period while MuJoCo integrates (RK4,
``sampling.substeps`` steps per period). The controller knows nothing of the plant.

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
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import _convert as cv
from ._errors import DivergenceError
from .sampling import Sampling
from .scenario import Scenario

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
    "MujocoPlant",
    "mujoco_sampling",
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


def _period(scenario: Scenario) -> float:
    s = mujoco_sampling(scenario)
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

    ``timestep`` (s) is MuJoCo's RK4 step; the default is the control period divided by
    ``sampling.substeps`` (of ``scenario.sampling``, or ``avservo.Sampling()`` if it is None). ``image_size``
    (width, height) in px sets the camera's fovy from ``alpha_y`` and the offscreen framebuffer.
    Raises :class:`avservo.ConfigError` for a bad value, or if ``alpha_x != alpha_y`` (a MuJoCo
    camera has a single fovy and square pixels).
    """
    if not isinstance(scenario, Scenario):
        raise cv._fail("scenario", "an avservo.Scenario (e.g. avservo.paper_scenario())", scenario)
    r = scenario.robot._to_core()
    c = scenario.camera._to_core()
    if timestep is None:
        timestep = _period(scenario) / mujoco_sampling(scenario).substeps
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


class MujocoPlant:
    """A scenario's true arm and camera as a MuJoCo model, driven by the core's one sampled-data
    loop as an external plant (the core's ``SteppedPlant`` seam): :func:`avservo.simulate` with
    ``plant="mujoco"`` builds one and runs every controller, sensor, actuator model, V and
    record of the sampled loop against it, as against avservo's own plant.

    The model is :func:`mjcf` for the paper's arm and :func:`avservo.mujoco_chain.mjcf_chain` for
    a chain, at the scenario's q0 and qd0, with MuJoCo's RK4 at ``timestep`` (the control period
    divided by ``sampling.substeps``). The loop calls ``state()``, ``observe()`` (the true depths,
    image points and velocities of the feature sites through the scenario's true camera),
    ``mass_matrix()`` (MuJoCo's M(q), armature included, for V (26)/(46)) and ``step(u, h)``
    (the torque through the motors, one ``mj_step``). An unstable MuJoCo state (MuJoCo would warn
    and reset it) raises :class:`avservo.DivergenceError`, which ends the run at that control
    instant with the rows recorded so far.
    """

    def __init__(
        self, scenario: Scenario, timestep: float, image_size: tuple[int, int] = _IMAGE_SIZE
    ) -> None:
        mujoco = _mujoco()
        self._mj = mujoco
        sc = scenario
        if sc.is_chain:
            from .mujoco_chain import _View, mjcf_chain

            d = sc.to_core()
            model = mujoco.MjModel.from_xml_string(mjcf_chain(sc.robot, sc.points, sc.camera, timestep))
            data = mujoco.MjData(model)
            data.qpos[:] = d["q0"]
            data.qvel[:] = d["qd0"]
            view = _View(mujoco, model, data, sc.camera, len(sc.points))
        else:
            model, data = load_model(sc, timestep, image_size)
            height = _image_size(image_size)[1]

            def view() -> tuple[Any, Any, Any]:
                x, xd, z = project_site(model, data, height)
                return np.array([z]), x, xd

        mujoco.mj_forward(model, data)
        self.model, self.data = model, data
        self.timestep = float(model.opt.timestep)
        self._view = view
        self._fresh = True
        self._m_full = np.zeros((model.nv, model.nv))
        self._warnings = [(w, int(getattr(mujoco.mjtWarning, w))) for w in _UNSTABLE]

    def state(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """q and qd now."""
        return self.data.qpos.copy(), self.data.qvel.copy()

    def _forward(self) -> None:
        if not self._fresh:
            self._mj.mj_forward(self.model, self.data)
            self._fresh = True

    def observe(self) -> tuple[Any, Any, Any]:
        """True depths (m,), image points and velocities (2m each) now."""
        self._forward()
        return self._view()

    def mass_matrix(self) -> NDArray[np.float64]:
        """MuJoCo's M(q) now, column-major (n * n numbers)."""
        self._forward()
        self._mj.mj_fullM(self.model, self.data, self._m_full)
        return self._m_full.ravel(order="F")

    def step(self, u: NDArray[np.float64], h: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Applies u through the motors for one MuJoCo step of ``h`` (= ``timestep``)."""
        if h != self.timestep:
            raise cv._fail(
                "sampling.substeps", f"a plant step equal to MuJoCo's timestep {self.timestep!r} s", h
            )
        mujoco, data = self._mj, self.data
        data.ctrl[:] = u
        mujoco.mj_step(self.model, data)
        self._fresh = False
        # MuJoCo does not stop on an unstable state: it warns and resets to qpos0. Stop here
        # and say so instead of handing the controller a teleported arm.
        bad = [w for w, i in self._warnings if data.warning[i].number > 0]
        if bad:
            what = ", ".join(bad)
            torque = np.array2string(np.asarray(u), precision=4)
            cause = f"MuJoCo reported an unstable simulation ({what}) and would reset its state; "
            cause += f"the torque was u = {torque}"
            raise DivergenceError(cause, float("nan"), cause)
        return data.qpos, data.qvel


def mujoco_sampling(scenario: Scenario) -> Sampling:
    """The sampled-data settings of a run with ``plant="mujoco"``: ``scenario.sampling``, or
    ``avservo.Sampling()`` (2 kHz, 2 MuJoCo steps per period) when it is None (MuJoCo is a
    discrete-time plant: there is no continuous-time mode)."""
    s = scenario.sampling if scenario.sampling is not None else Sampling()
    if not isinstance(s, Sampling):
        raise cv._fail("sampling", "None or an avservo.Sampling", s)
    return s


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


def camera_view(res: Any, t: float, image_size: tuple[int, int] = _IMAGE_SIZE, fig: Any = None) -> Any:
    """What the camera sees at time ``t`` of a run: MuJoCo's offscreen frame through the
    scenario's camera at the recorded state, with the desired path, the actual path so far and
    the current desired and actual points drawn over it (pixels). Returns the matplotlib Figure
    (``fig=``: drawn into that figure, cleared first).

    Two panels of the same frame: the first zooms on the image paths (their box, widened to
    three times its larger side and at least 120 px), where the tracking is seen; the second
    shows the scene, cropped to the rows and columns that differ from the background (the
    sky), with a rectangle marking the zoom.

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
    xd = np.asarray(res.x_d)[:, 0] + off
    xa = np.asarray(res.x)[: k + 1, 0] + off
    # the zoom: the paths' box, widened to 3x its larger side (at least 120 px), in the frame
    pts = np.vstack([xd, xa])
    centre = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
    half = 0.5 * max(3.0 * float(np.ptp(pts, axis=0).max()), 120.0)
    zoom = np.concatenate(
        [np.clip(centre - half, 0, [width, height]), np.clip(centre + half, 0, [width, height])]
    )
    # the scene: rows and columns that differ from the background (the top-left pixel)
    content = np.any(np.abs(img.astype(int) - img[0, 0].astype(int)) > 12, axis=2)
    rows, cols = np.nonzero(np.any(content, axis=1))[0], np.nonzero(np.any(content, axis=0))[0]
    r0, r1 = (int(rows[0]), int(rows[-1]) + 1) if rows.size else (0, height)
    c0, c1 = (int(cols[0]), int(cols[-1]) + 1) if cols.size else (0, width)
    r0 = max(min(r0, int(zoom[1])) - 20, 0)
    fig = _plot._new_figure(fig, (11.0, 5.2))
    ax, overview = fig.subplots(1, 2, width_ratios=(1.0, 1.25))
    colours = _plot.PALETTE
    for a in (ax, overview):
        a.imshow(img, extent=(0, width, height, 0))
    ax.plot(xd[:, 0], xd[:, 1], color=colours[5], lw=2.5, alpha=0.9, label="desired path $x_d$")
    ax.plot(xa[:, 0], xa[:, 1], color=colours[1], lw=1.2, label="actual path $x$")
    ax.plot(*xd[k], "s", mfc="none", mec=colours[5], ms=10, mew=1.5, label="desired point now")
    ax.plot(*xa[-1], "o", mfc="none", mec="white", ms=10, mew=1.5, label="feature point now")
    ax.set_xlim(zoom[0], zoom[2])
    ax.set_ylim(zoom[3], zoom[1])
    ax.set_xlabel("image column (px)")
    ax.set_ylabel("image row (px)")
    ax.set_title("the paths (zoom)", fontsize="medium")
    ax.legend(loc="lower left", fontsize="small", framealpha=0.85)
    from matplotlib.patches import Rectangle

    overview.add_patch(Rectangle((zoom[0], zoom[1]), zoom[2] - zoom[0], zoom[3] - zoom[1], fill=False,
                                 ec="white", lw=1.2, ls="--"))  # fmt: skip
    overview.set_xlim(c0, c1)
    overview.set_ylim(r1, r0)
    overview.set_xlabel("image column (px)")
    overview.set_title(f"the scene ({width} x {height} px frame, background cropped)", fontsize="medium")
    fig.suptitle(f"MuJoCo camera view at $t$ = {res.t[k]:.2f} s")
    return fig
