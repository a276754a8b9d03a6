"""Building the MJCF model of a scenario: the paper's arm (:func:`mjcf`) or any
:class:`avservo.SerialChain` (:func:`mjcf_chain`), as the MuJoCo plant rebuilds it
(:func:`rebuilt_model`) and as the rendered camera's scene starts from.

The rebuilt paper arm (:func:`mjcf`):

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
offscreen framebuffer; the projection itself is computed from MuJoCo's camera pose
(``data.cam_xpos``, ``data.cam_xmat``) and that focal length.

A chain (:func:`mjcf_chain`) is written as nested bodies, one per joint: the body sits at the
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

MuJoCo is optional: this module imports without it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ... import _convert as cv
from ..._errors import ConfigError
from ...config.sampling import Sampling
from ...config.scenario import Scenario
from ...models.pinhole import PinholeCamera

__all__ = [
    "CAMERA_NAME",
    "MARKER_NAME",
    "SITE_NAME",
    "JOINT_NAMES",
    "fovy_degrees",
    "load_model",
    "mjcf",
    "mjcf_chain",
    "mujoco_sampling",
    "rebuilt_model",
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
            "avservo.plants.mujoco needs MuJoCo, which is not installed: `pip install mujoco` "
            '(or `pip install "avservo[mujoco]"`)'
        ) from e
    return mujoco


def mujoco_sampling(scenario: Scenario) -> Sampling:
    """The sampled-data settings of a run with ``plant="mujoco"``: ``scenario.sampling``, or
    ``avservo.Sampling()`` (2 kHz, 2 MuJoCo steps per period) when it is None (MuJoCo is a
    discrete-time plant: there is no continuous-time mode)."""
    s = scenario.sampling if scenario.sampling is not None else Sampling()
    if not isinstance(s, Sampling):
        raise cv._fail("sampling", "None or an avservo.Sampling", s)
    return s


def _period(scenario: Scenario) -> float:
    s = mujoco_sampling(scenario)
    return 1.0 / cv.scalar(s.control_rate_hz, "sampling.control_rate_hz", positive=True)


def fovy_degrees(alpha: float, image_height: int) -> float:
    """MuJoCo's vertical field of view (degrees) for a focal length of ``alpha`` px on an image
    ``image_height`` px high: ``2 atan(H / (2 alpha))``."""
    return math.degrees(2.0 * math.atan(image_height / (2.0 * alpha)))


def _fmt(v: Any) -> str:
    return " ".join(repr(float(x)) for x in np.ravel(v))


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
        sites.setdefault(link, []).append(f'<site name="point{i}" pos="{_fmt(off)}" size="0.008"/>')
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
        quat = _fmt(_quat(np.asarray(j.origin_rotation, float)))
        body_open.append(
            f'<body name="{lk.name}" pos="{_fmt(j.origin_xyz)}" quat="{quat}">'
            f'<joint name="{j.name}" type="hinge" axis="{_fmt(j.axis)}" armature="{float(j.armature)!r}" '
            f'damping="{float(j.friction)!r}"{rng}/>'
            f'<inertial pos="{_fmt(com)}" mass="{mass!r}" fullinertia="{_fmt(full)}"/>'
            + "".join(sites.get(i, []))
        )
    bodies = "".join(body_open) + "</body>" * len(body_open)
    cam = ""
    if camera is not None:
        r = np.asarray(camera.rotation, dtype=float)
        fovy = math.degrees(2.0 * math.atan(0.5 * image_size[1] / float(camera.alpha_y)))
        cam = (
            f'<camera name="camera" pos="{_fmt(camera.position)}" '
            f'xyaxes="{_fmt(np.concatenate([r[:, 0], -r[:, 1]]))}" fovy="{fovy!r}"/>'
        )
    act = "".join(f'<motor joint="{j.name}" gear="1" ctrllimited="false"/>' for j in chain.joints)
    g = _fmt(chain.gravity_acceleration)
    return (
        f'<mujoco model="avservo_chain"><compiler angle="radian" autolimits="false"/>'
        f'<option timestep="{h!r}" integrator="RK4" gravity="{g}"><flag contact="disable"/></option>'
        f"<worldbody>{cam}{bodies}</worldbody><actuator>{act}</actuator></mujoco>"
    )


def rebuilt_model(scenario: Scenario) -> Any:
    """The ``mujoco.MjModel`` built from the scenario's true arm (:func:`mjcf`, or
    :func:`mjcf_chain` for a chain): RK4, no contacts, no joint limits, no ``frictionloss``,
    the same dynamics as avservo's own plant. ``plant="mujoco"`` runs it
    for a scenario not read from an MJCF file; pass it as ``plant=`` to run it for one that is
    (the reference of avservo's plant: both integrate the same equations with RK4)."""
    mujoco = _mujoco()
    if not isinstance(scenario, Scenario):
        raise cv._fail("scenario", "an avservo.Scenario (e.g. avservo.paper_scenario())", scenario)
    if scenario.is_chain:
        s = mujoco_sampling(scenario)
        h = 1.0 / (float(s.control_rate_hz) * s.substeps)
        return mujoco.MjModel.from_xml_string(mjcf_chain(scenario.robot, scenario.points, scenario.camera, h))
    return mujoco.MjModel.from_xml_string(mjcf(scenario))
