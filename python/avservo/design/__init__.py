"""A scenario for any arm, gains designed for its loop, and the check of that loop.

:func:`scenario_for` sets up a complete :class:`avservo.Scenario` for a
:class:`avservo.SerialChain` and a few feature points; :func:`design_gains` computes its gains
for the loop the scenario will run: its control period, its camera's rate, latency and filter,
its encoders, its actuators and the arm's own passive modes (docs/loop-design.md).

The modules, each importing only those above it in this list (and the layers below design):

- ``limits`` (``avservo.limits``), ``memory`` (``avservo.memory``): actuator limits and the
  memory a run needs;
- ``loop``: a scenario's closed loop (built once in the core) and its pilot runs;
- ``loop_model``: the sampled-data loop as a discrete-time system;
- ``regions``: the stability regions of RK4 and of the zero-order hold;
- ``messages``: the verdict's words to the user;
- ``stiffness``: the stability verdict (``avservo.stiffness``);
- ``picture``: the controller's picture of the plant (believed model, image Jacobian);
- ``timing``: what the design reads of the loop's timing;
- ``path``: the believed arm along the desired path and its torque;
- ``adaptation``: the adaptation gains;
- ``gains``: the gain design, :func:`design_gains`;
- ``null_space``: the null-space objective's design, :func:`avservo.design_redundancy`;
- ``posture``, ``arm_scenario``: :func:`scenario_for`.
"""

from __future__ import annotations

from .adaptation import ADAPTATION as ADAPTATION
from .adaptation import DYNAMICS as DYNAMICS
from .adaptation import ENERGY_ERROR as ENERGY_ERROR
from .adaptation import EXCITATION_SAMPLES as EXCITATION_SAMPLES
from .adaptation import GRAVITY as GRAVITY
from .adaptation import KINEMATIC_FAST as KINEMATIC_FAST
from .adaptation import NOISE_QD as NOISE_QD
from .adaptation import PROBE_L as PROBE_L
from .adaptation import SETTLE as SETTLE
from .arm_scenario import EXCITE_CONDITIONING as EXCITE_CONDITIONING
from .arm_scenario import EXCITE_MARGIN as EXCITE_MARGIN
from .arm_scenario import EXCITE_SHARE as EXCITE_SHARE
from .arm_scenario import EXCITE_SHRINK as EXCITE_SHRINK
from .arm_scenario import SCENARIO_FOR_KEYS as SCENARIO_FOR_KEYS
from .arm_scenario import scenario_for
from .gains import ALPHA_MAX as ALPHA_MAX
from .gains import CAMERA_SPLIT as CAMERA_SPLIT
from .gains import EFFORT_SHARE as EFFORT_SHARE
from .gains import ENCODER_SHARE as ENCODER_SHARE
from .gains import GAIN_MARGIN as GAIN_MARGIN
from .gains import PASSIVE_SHARE as PASSIVE_SHARE
from .gains import PHASE as PHASE
from .gains import SAFETY as SAFETY
from .gains import SEPARATION as SEPARATION
from .gains import SPLIT as SPLIT
from .gains import design_gains
from .path import LIMITS_MARGIN as LIMITS_MARGIN
from .path import PATH_SAMPLES as PATH_SAMPLES
from .path import nominal_path as nominal_path
from .path import path_torque as path_torque
from .path import torque_at_start as torque_at_start
from .picture import believed_model
from .picture import image_jacobian as image_jacobian
from .posture import default_posture as default_posture
from .timing import DESIGN_RATE_HZ as DESIGN_RATE_HZ
from .timing import LoopTiming, loop_timing

__all__ = ["design_gains", "scenario_for", "believed_model", "loop_timing", "LoopTiming"]
