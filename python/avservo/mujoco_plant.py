"""MuJoCo as the plant: the user's own MJCF model, or the scenario's arm rebuilt as one.

:class:`MujocoPlant` makes a MuJoCo model the plant of the core's one sampled-data loop:
``avservo.simulate(scenario, controller, plant="mujoco")`` runs the MJCF a chain was read from
(:meth:`avservo.SerialChain.from_mjcf`), or, for any other scenario, the model rebuilt from it
(:func:`rebuilt_model`: :func:`mjcf` for the paper's arm, :mod:`avservo.mujoco_chain` for a
chain); ``plant=`` a ``mujoco.MjModel`` or an MJCF path runs that one. The loop reads q, qd
from MuJoCo at every control instant (through the scenario's encoders), projects the feature
points through the camera (through its camera sensor), runs the controller, and holds the
torque (through the actuator limits) over the period while MuJoCo steps
(``sampling.substeps`` steps per period). The controller knows nothing of the plant. The core
calls MuJoCo's C API itself (``rust/mujoco.rs``), so no Python runs in the loop.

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
offscreen framebuffer; the projection itself is computed here from MuJoCo's camera pose
(``data.cam_xpos``, ``data.cam_xmat``) and that focal length.

MuJoCo is optional: this module imports without it, and its functions raise an ImportError
saying ``pip install mujoco`` when it is missing.
"""

from __future__ import annotations

import copy
import math
import os
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import _convert as cv
from ._errors import ConfigError
from .config.sampling import Sampling
from .config.scenario import Scenario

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
    "plant_model",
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
    """A MuJoCo model as the plant of the core's one sampled-data loop: :func:`avservo.simulate`
    with ``plant="mujoco"`` (or a model of your own) builds one and runs every controller,
    sensor, actuator model, V and record of the sampled loop against it, as against avservo's
    own plant. The core drives MuJoCo through its C API (``libmujoco``, shipped by the
    ``mujoco`` package; ``rust/mujoco.rs``): no Python runs during the run.

    The model (:func:`plant_model`) is, with ``plant="mujoco"``, the MJCF a chain was read from
    (:meth:`avservo.SerialChain.from_mjcf`), else the one rebuilt from the scenario
    (:func:`rebuilt_model`); or the ``mujoco.MjModel`` or MJCF file given as ``plant``. Each
    run steps a copy of it (``timestep`` set to the control period over ``sampling.substeps``;
    its integrator, solver, joint limits, friction and contacts as they are) at the scenario's
    q0, qd0. The loop reads q and qd at the chain's joints, the feature points (fixed to the
    bodies of their links, found and checked against the chain's kinematics in
    :func:`_layout`) through the scenario's true camera, MuJoCo's M(q) (armature included, for
    V (26)/(46)), and applies the held torque to the chain's joints through ``qfrc_applied``
    (the model's own actuators are switched off, ``mjDSBL_ACTUATION``: their force and control
    ranges do not act; set ``sampling.actuators`` for torque limits). An unstable MuJoCo
    state (MuJoCo would warn and reset it) ends the run with :class:`avservo.DivergenceError`
    at that control instant, with the rows recorded so far. ``label`` says which model ran
    (the result's ``plant``).
    """

    def __init__(self, scenario: Scenario, plant: Any = "mujoco") -> None:
        mujoco = _mujoco()
        s = mujoco_sampling(scenario)
        h = 1.0 / (float(s.control_rate_hz) * s.substeps)
        model, label = plant_model(scenario, plant)
        model = copy.copy(model)  # the run's own: the caller's model is never changed
        model.opt.timestep = h
        # the controller's torque is the only actuation: the model's own actuators (servos
        # included, which would pull the joints with no command) are switched off
        model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_ACTUATION)
        if scenario.is_chain:
            _set_chain_dynamics(model, scenario.robot, plant)
        data = mujoco.MjData(model)
        self.model, self.data, self.label = model, data, label
        self._binding = _layout(mujoco, model, data, scenario, plant)

    def binding(self) -> dict[str, Any]:
        """What the core's loop needs to drive the model (addresses of the live model, data
        and their arrays, the joints' and points' places in them, the camera); it holds the
        model and data alive."""
        return self._binding


def plant_model(scenario: Scenario, plant: Any = "mujoco") -> tuple[Any, str]:
    """``(mujoco.MjModel, label)`` of the plant a run of ``scenario`` with ``plant`` steps:
    ``"mujoco"``: the MJCF a chain came from (:meth:`avservo.SerialChain.from_mjcf`, label
    ``"mujoco (file.xml)"`` or ``"mujoco (MJCF)"``), else :func:`rebuilt_model` (``"mujoco
    (rebuilt)"``); an ``MjModel`` (``"mujoco (MjModel)"``) or an MJCF file path (``"mujoco
    (file.xml)"``) as it is."""
    mujoco = _mujoco()
    if isinstance(plant, str) and plant == "mujoco":
        origin = getattr(scenario.robot, "_mjcf_origin", None) if scenario.is_chain else None
        if origin is None:
            return rebuilt_model(scenario), "mujoco (rebuilt)"
        origin.check(scenario.robot)
        return origin.model, f"mujoco ({origin.label})"
    if not scenario.is_chain:
        raise cv._fail(
            "plant",
            "'avservo' or 'mujoco' for the paper's arm (a MuJoCo model of your own needs a chain "
            "scenario, e.g. avservo.Scenario(robot=avservo.SerialChain.from_mjcf(path), ...))",
            plant,
        )
    if isinstance(plant, mujoco.MjModel):
        return plant, "mujoco (MjModel)"
    from .models import mjcf as _mjcf

    try:
        model = _mjcf.load_model(mujoco, os.fspath(plant))
    except ConfigError as e:
        raise cv._fail("plant", "'avservo', 'mujoco', a mujoco.MjModel or an MJCF file path", e) from None
    return model, f"mujoco ({os.path.basename(os.fspath(plant))})"


def rebuilt_model(scenario: Scenario) -> Any:
    """The ``mujoco.MjModel`` built from the scenario's true arm (:func:`mjcf`, or
    :func:`avservo.mujoco_chain.mjcf_chain` for a chain): RK4, no contacts, no joint limits,
    no ``frictionloss``, the same dynamics as avservo's own plant. ``plant="mujoco"`` runs it
    for a scenario not read from an MJCF file; pass it as ``plant=`` to run it for one that is
    (the reference of avservo's plant: both integrate the same equations with RK4)."""
    mujoco = _mujoco()
    if not isinstance(scenario, Scenario):
        raise cv._fail("scenario", "an avservo.Scenario (e.g. avservo.paper_scenario())", scenario)
    if scenario.is_chain:
        from .mujoco_chain import mjcf_chain

        s = mujoco_sampling(scenario)
        h = 1.0 / (float(s.control_rate_hz) * s.substeps)
        return mujoco.MjModel.from_xml_string(mjcf_chain(scenario.robot, scenario.points, scenario.camera, h))
    return mujoco.MjModel.from_xml_string(mjcf(scenario))


def _set_chain_dynamics(model: Any, chain: Any, plant: Any) -> None:
    """The chain's armature and viscous friction on the model's joints (``dof_armature``,
    ``dof_damping``) when the model is the one the chain came from or was rebuilt from it (a
    model of the user's own keeps its own)."""
    if not (isinstance(plant, str) and plant == "mujoco"):
        return
    for j in chain.joints:
        d = int(model.jnt_dofadr[model.joint(j.name).id])
        model.dof_armature[d] = float(j.armature)
        model.dof_damping[d] = float(j.friction)


def _library(mujoco: Any) -> str:
    """The path of the MuJoCo shared library the ``mujoco`` package loaded."""
    import glob

    folder = os.path.dirname(mujoco.__file__)
    for pattern in ("libmujoco.so.*", "libmujoco*.dylib", "mujoco.dll", "libmujoco.so"):
        found = sorted(glob.glob(os.path.join(folder, pattern)))
        if found:
            return found[0]
    raise ImportError(  # pragma: no cover - a broken mujoco installation
        f"the mujoco package in {folder} ships no MuJoCo shared library (libmujoco): reinstall it "
        "(pip install --force-reinstall mujoco)"
    )


def _layout(mujoco: Any, model: Any, data: Any, sc: Scenario, plant: Any) -> dict[str, Any]:
    """The core's binding of a run's model and data (see :meth:`MujocoPlant.binding`): the
    chain's joints found by name (every joint of the model must be one, a hinge, in the
    chain's order), each feature point fixed to the body of its link's joint, at the offset
    that puts it where the chain has it at q0, checked at two more postures (the model's
    kinematics must be the chain's). Sets q0, qd0."""
    d = sc.to_core()
    q0, qd0 = np.asarray(d["q0"], float), np.asarray(d["qd0"], float)
    names = list(JOINT_NAMES) if not sc.is_chain else list(sc.robot.joint_names)
    n = len(names)
    theirs = [model.joint(j).name for j in range(model.njnt)]
    if theirs != names or model.nq != n or model.nv != n:
        raise cv._fail(
            "plant",
            f"a MuJoCo model whose joints are the chain's {n} hinges {names}, in that order (any "
            "other joint would move freely: remove it from the model)",
            f"joints {theirs} (nq {model.nq}, nv {model.nv})",
        )
    hinge = int(mujoco.mjtJoint.mjJNT_HINGE)
    jids = list(range(n))
    for j in jids:
        if int(model.jnt_type[j]) != hinge:
            raise cv._fail(
                "plant", "hinge joints only", f"joint {names[j]!r} of type {int(model.jnt_type[j])}"
            )
    qadr = [int(model.jnt_qposadr[j]) for j in jids]
    dadr = [int(model.jnt_dofadr[j]) for j in jids]
    data.qpos[qadr] = q0
    data.qvel[dadr] = qd0
    mujoco.mj_forward(model, data)
    if sc.is_chain:
        points, camera = _chain_points(mujoco, model, data, sc, q0, qadr), _pinhole(sc.camera)
    else:
        site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, SITE_NAME)
        points = [(int(model.site_bodyid[site]), [float(v) for v in model.site_pos[site]])]
        cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, CAMERA_NAME)
        f = _focal_px(model, cam, _IMAGE_SIZE[1])
        rot = data.cam_xmat[cam].reshape(3, 3)  # columns: camera x, y, z axes in the world
        camera = (
            np.stack([rot[:, 0], -rot[:, 1], -rot[:, 2]], axis=1),
            data.cam_xpos[cam].copy(),
            [f, f],
            [0.0, 0.0],
        )
    rotation, position, alpha, principal = camera
    warn = data.warning.number
    return {
        "library": _library(mujoco),
        "model": int(model._address),
        "data": int(data._address),
        "qpos": int(data.qpos.ctypes.data),
        "qvel": int(data.qvel.ctypes.data),
        "qfrc_applied": int(data.qfrc_applied.ctypes.data),
        "xpos": int(data.xpos.ctypes.data),
        "xmat": int(data.xmat.ctypes.data),
        "warning_number": int(warn.ctypes.data),
        "warning_stride": int(warn.strides[0]),
        "unstable": [int(getattr(mujoco.mjtWarning, w)) for w in _UNSTABLE],
        "nq": int(model.nq),
        "nv": int(model.nv),
        "nbody": int(model.nbody),
        "qpos_adr": qadr,
        "dof_adr": dadr,
        "points": points,
        "camera_rotation": np.asarray(rotation, float).tolist(),
        "camera_position": [float(v) for v in position],
        "camera_alpha": [float(v) for v in alpha],
        "camera_principal": [float(v) for v in principal],
        "rk4": int(model.opt.integrator) == int(mujoco.mjtIntegrator.mjINT_RK4),
        "keep": (model, data),
    }


def _pinhole(camera: Any) -> tuple[Any, Any, list[float], list[float]]:
    """A chain scenario's :class:`avservo.PinholeCamera` as (rotation: columns the u, v and
    optical axes in the world; centre; focal lengths; principal point)."""
    rotation = np.asarray(camera.rotation, dtype=float)
    alpha = [float(camera.alpha_x), float(camera.alpha_y)]
    return rotation, np.asarray(camera.position, float), alpha, [float(camera.u0), float(camera.v0)]


#: The postures (besides q0) at which a model's kinematics is checked against the chain's, and
#: the largest distance (m) allowed between a feature point of the two.
_CHECK_POSTURES, _KINEMATICS_TOL = 2, 1e-9


def _chain_points(mujoco: Any, model: Any, data: Any, sc: Scenario, q0: Any, qadr: list[int]) -> list[Any]:
    """Each feature point of a chain scenario as (body, offset in the body's frame): the body of
    its link's joint, the offset that puts it where the chain has it at q0 (``data`` forward
    computed there); then, at postures of a fixed seed, the model's point must be the chain's
    within :data:`_KINEMATICS_TOL` (else :class:`avservo.ConfigError` naming the point)."""
    from .mujoco_chain import _resolved

    chain = sc.robot
    resolved = _resolved(chain, sc.points)
    out = []
    for k, (link, off) in enumerate(resolved):
        b = int(model.jnt_bodyid[link])
        if link + 1 < chain.dof and int(model.jnt_bodyid[link + 1]) == b:
            raise cv._fail(
                f"points[{k}]",
                "a point on a link that is a MuJoCo body (a link between two hinges of one body has "
                f"no frame in MuJoCo: put it on link {chain.links[link + 1].name!r})",
                f"a point on link {chain.links[link].name!r}",
            )
        r = data.xmat[b].reshape(3, 3)
        out.append((b, r.T @ (chain.point(q0, link, off) - data.xpos[b])))
    check = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    for _ in range(_CHECK_POSTURES):
        q = q0 + rng.uniform(-1.0, 1.0, len(q0))
        check.qpos[qadr] = q
        mujoco.mj_kinematics(model, check)
        for k, ((link, off), (b, o)) in enumerate(zip(resolved, out, strict=True)):
            theirs = check.xpos[b] + check.xmat[b].reshape(3, 3) @ o
            gap = float(np.abs(theirs - chain.point(q, link, off)).max())
            if not gap <= _KINEMATICS_TOL:
                raise cv._fail(
                    "plant",
                    f"a MuJoCo model with the chain's kinematics (feature point {k} on link {link} "
                    f"within {_KINEMATICS_TOL:g} m of the chain's at every posture)",
                    f"a model whose point {k} is {gap:.3g} m away from the chain's at q = {q.tolist()}",
                )
    return [(b, [float(v) for v in o]) for b, o in out]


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
