"""avservo — adaptive visual tracking control of robot manipulators.

The controller of C. C. Cheah, C. Liu and J. J. E. Slotine, "Adaptive Vision based Tracking
Control of Robots with Uncertainty in Depth Information": a fixed camera watches a feature
point on the robot, the robot follows a path drawn in the image (pixels), and the kinematics,
the dynamics and the depth are estimated online. The real-time loop is Rust; this package
configures, runs and plots.

    >>> import avservo
    >>> sc = avservo.paper_scenario()
    >>> res = avservo.simulate(sc)
    >>> float(res.image_error[-1]) < 1.0
    True

Figures: ``avservo.plot`` (needs matplotlib); MuJoCo plant: ``avservo.plants.mujoco`` (needs
mujoco); the rendered camera: ``avservo.vision`` (needs mujoco and OpenCV). Command line:
``python -m avservo paper --out DIR``.
"""

from __future__ import annotations

from ._core import __version__
from ._errors import ConfigError, DivergenceError
from .config.baselines import IBVS, ComputedTorque
from .config.rendered import Marker, RenderedCamera
from .config.sampling import Actuators, CameraSensor, Encoders, Sampling
from .config.scenario import Circle, Estimate, Gains, Scenario, paper_scenario
from .control.controller import AdaptiveController, ControlOutput
from .design.memory import memory_limit, set_memory_limit
from .models.arms import paper_arm_chain, puma560, ur5
from .models.camera import THETA_K_NAMES, THETA_Z_NAMES, Camera, camera_regressors
from .models.chain import SerialChain
from .models.parts import Joint, Link
from .models.robot import THETA_D_NAMES, Anthropomorphic3
from .run.batch import SUMMARY_FIELDS, simulate_many, summarize_many
from .run.compare import Comparison, compare
from .run.learning import Excitation, Prediction
from .run.result import SimResult
from .run.simulate import simulate
from .run.sweep import Grid, Normal, Uniform, sweep
from .vision import DetectionLog

__all__ = [
    "__version__",
    "Actuators",
    "AdaptiveController",
    "CameraSensor",
    "DetectionLog",
    "Marker",
    "RenderedCamera",
    "Encoders",
    "Sampling",
    "Anthropomorphic3",
    "Camera",
    "Comparison",
    "ComputedTorque",
    "IBVS",
    "Circle",
    "ConfigError",
    "ControlOutput",
    "DivergenceError",
    "Estimate",
    "Excitation",
    "Gains",
    "Grid",
    "Normal",
    "SUMMARY_FIELDS",
    "Uniform",
    "Prediction",
    "Scenario",
    "SimResult",
    "THETA_D_NAMES",
    "THETA_K_NAMES",
    "THETA_Z_NAMES",
    "camera_regressors",
    "compare",
    "memory_limit",
    "set_memory_limit",
    "paper_scenario",
    "simulate",
    "simulate_many",
    "summarize_many",
    "sweep",
    "Joint",
    "Link",
    "SerialChain",
    "paper_arm_chain",
    "puma560",
    "ur5",
]


def __getattr__(name: str):  # lazy: `import avservo` must not need matplotlib
    if name in ("plot", "animate"):
        import importlib

        return importlib.import_module(".plot.animate" if name == "animate" else f".{name}", __name__)
    raise AttributeError(f"module 'avservo' has no attribute {name!r}")


# Section IV (several feature points on a generic chain): avservo.config, avservo.pinhole
from . import design as design  # noqa: E402  (the module: avservo.design.path_torque, ...)
from . import ranges as ranges  # noqa: E402  (the module: avservo.ranges.LENGTH, ...)
from .config.chain_estimate import ChainEstimate  # noqa: E402
from .config.chain_gains import ChainBounds, ChainGains  # noqa: E402
from .config.redundancy import Redundancy  # noqa: E402
from .design import design_gains, scenario_for  # noqa: E402
from .design import limits as limits  # noqa: E402  (the module: avservo.limits.check)
from .design import stiffness as stiffness  # noqa: E402  (the module, for avservo.stiffness.stiffness)
from .design.null_space import design_redundancy  # noqa: E402
from .design.stiffness import StiffnessReport, check_stiffness  # noqa: E402
from .models.inertia import InertiaRepairWarning  # noqa: E402
from .models.pinhole import FeaturePoint, PinholeCamera  # noqa: E402
from .models.random_arm import random_arm  # noqa: E402
from .presets import scenario, scenarios  # noqa: E402
from .run import learning as learning  # noqa: E402  (the module: avservo.learning.DEFAULT_RTOL, ...)

__all__ += [
    "ChainBounds",
    "ChainEstimate",
    "ChainGains",
    "FeaturePoint",
    "PinholeCamera",
    "Redundancy",
    "scenario",
    "scenarios",
    "StiffnessReport",
    "check_stiffness",
    "design_gains",
    "design_redundancy",
    "InertiaRepairWarning",
    "random_arm",
    "scenario_for",
]

# Robot description files shipped as package data (the tutorials' URDFs)
from .data import data_files, data_path  # noqa: E402

__all__ += ["data_files", "data_path"]
