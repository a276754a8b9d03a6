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

from . import ranges as ranges  # the module: avservo.ranges.LENGTH, ...
from ._core import __version__
from ._errors import ConfigError, DivergenceError
from .config.baselines import IBVS, ComputedTorque
from .config.chain_estimate import ChainEstimate
from .config.chain_gains import ChainBounds, ChainGains
from .config.redundancy import Redundancy
from .config.rendered import Marker, RenderedCamera
from .config.sampling import Actuators, CameraSensor, Encoders, Sampling
from .config.scenario import Circle, Estimate, Gains, Scenario, paper_scenario
from .control.controller import AdaptiveController, ControlOutput
from .data import data_files, data_path  # the shipped robot description files
from .design import design_gains, scenario_for
from .design import limits as limits  # the module: avservo.limits.check, ...
from .design import memory as memory  # the module: avservo.memory.estimate, ...
from .design import stiffness as stiffness  # the module: avservo.stiffness.stiffness, ...
from .design.memory import memory_limit, set_memory_limit
from .design.null_space import design_redundancy
from .design.stiffness import StiffnessReport, check_stiffness
from .models.arms import paper_arm_chain, puma560, ur5
from .models.camera import THETA_K_NAMES, THETA_Z_NAMES, Camera, camera_regressors
from .models.chain import SerialChain
from .models.inertia import InertiaRepairWarning
from .models.parts import Joint, Link
from .models.pinhole import FeaturePoint, PinholeCamera
from .models.random_arm import random_arm
from .models.robot import THETA_D_NAMES, Anthropomorphic3
from .presets import scenario, scenarios
from .run import learning as learning  # the module: avservo.learning.DEFAULT_RTOL, ...
from .run.batch import SUMMARY_FIELDS, simulate_many, summarize_many
from .run.compare import Comparison, compare
from .run.learning import Excitation, Prediction
from .run.result import SimResult
from .run.simulate import simulate
from .run.sweep import Grid, Normal, Uniform, sweep

__all__ = [
    "__version__",
    "Actuators",
    "data_files",
    "data_path",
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


#: What ``import avservo`` leaves to first use, so that it needs neither matplotlib, MuJoCo nor
#: OpenCV and stays quick: the modules, and the one name of a module (its module) it exports.
_LAZY_MODULES = {"plot": ".plot", "animate": ".plot.animate", "vision": ".vision", "plants": ".plants"}
_LAZY_NAMES = {"DetectionLog": ".vision"}


def __getattr__(name: str):
    import importlib

    if name in _LAZY_MODULES:
        return importlib.import_module(_LAZY_MODULES[name], __name__)
    if name in _LAZY_NAMES:
        return getattr(importlib.import_module(_LAZY_NAMES[name], __name__), name)
    raise AttributeError(f"module 'avservo' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY_MODULES, *_LAZY_NAMES})
