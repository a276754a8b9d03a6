"""The MuJoCo plant handed to the core: :class:`MujocoPlant` makes a MuJoCo model the plant of
the core's one sampled-data loop and gives the core its binding (the live model and data, the
chain's joints and points in them, the camera). :func:`plant_model` picks the model a run steps.

MuJoCo is optional: this module imports without it.
"""

from __future__ import annotations

import copy
import os
from typing import Any

import numpy as np

from ... import _convert as cv
from ..._errors import ConfigError
from ...config.scenario import Scenario
from .build import (
    _IMAGE_SIZE,
    CAMERA_NAME,
    JOINT_NAMES,
    SITE_NAME,
    _focal_px,
    _mujoco,
    _resolved,
    mujoco_sampling,
    rebuilt_model,
)

__all__ = ["MujocoPlant", "plant_model"]


class MujocoPlant:
    """A MuJoCo model as the plant of the core's one sampled-data loop: :func:`avservo.simulate`
    with ``plant="mujoco"`` (or a model of your own) builds one and runs every controller,
    sensor, actuator model, V and record of the sampled loop against it, as against avservo's
    own plant. The core drives MuJoCo through its C API (``libmujoco``, shipped by the
    ``mujoco`` package; ``rust/plants/mujoco.rs``): no Python runs during the run.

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
    from ...models import mjcf as _mjcf

    try:
        model = _mjcf.load_model(mujoco, os.fspath(plant))
    except ConfigError as e:
        raise cv._fail("plant", "'avservo', 'mujoco', a mujoco.MjModel or an MJCF file path", e) from None
    return model, f"mujoco ({os.path.basename(os.fspath(plant))})"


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


#: MuJoCo's warnings that mean it found a NaN, inf or huge value and reset the simulation.
_UNSTABLE = ("mjWARN_BADQACC", "mjWARN_BADQVEL", "mjWARN_BADQPOS", "mjWARN_BADCTRL")
