"""MuJoCo as the plant: the user's own MJCF model, or the scenario's arm rebuilt as one.

:class:`MujocoPlant` makes a MuJoCo model the plant of the core's one sampled-data loop:
``avservo.simulate(scenario, controller, plant="mujoco")`` runs the MJCF a chain was read from
(:meth:`avservo.SerialChain.from_mjcf`), or, for any other scenario, the model rebuilt from it
(:func:`rebuilt_model`: :func:`mjcf` for the paper's arm, :func:`mjcf_chain` for a chain);
``plant=`` a ``mujoco.MjModel`` or an MJCF path runs that one. The loop reads q, qd from MuJoCo
at every control instant (through the scenario's encoders), projects the feature points through
the camera (through its camera sensor), runs the controller, and holds the torque (through the
actuator limits) over the period while MuJoCo steps (``sampling.substeps`` steps per period).
The controller knows nothing of the plant. The core calls MuJoCo's C API itself
(``rust/plants/mujoco.rs``), so no Python runs in the loop.

By job: :mod:`avservo.plants.mujoco.build` writes the MJCF of a scenario (the rebuilt paper
arm and its camera, any chain), :mod:`avservo.plants.mujoco.plant` is the plant handed to the
core, and :mod:`avservo.plants.mujoco.agreement` holds what checks MuJoCo against avservo's
own model (MuJoCo's projection of the feature point, offscreen frames; the camera's view of a
run is :func:`avservo.plot.camera_view`).

MuJoCo is optional: this package imports without it, and its functions raise an ImportError
saying ``pip install mujoco`` when it is missing.
"""

from .agreement import project_site, render_frame
from .build import (
    CAMERA_NAME,
    JOINT_NAMES,
    LINK1_MASS,
    MARKER_NAME,
    SITE_NAME,
    fovy_degrees,
    load_model,
    mjcf,
    mjcf_chain,
    mujoco_sampling,
    rebuilt_model,
)
from .plant import MujocoPlant, plant_model

__all__ = [
    "CAMERA_NAME",
    "MARKER_NAME",
    "SITE_NAME",
    "JOINT_NAMES",
    "LINK1_MASS",
    "fovy_degrees",
    "load_model",
    "mjcf",
    "mjcf_chain",
    "project_site",
    "render_frame",
    "MujocoPlant",
    "mujoco_sampling",
    "plant_model",
    "rebuilt_model",
]
