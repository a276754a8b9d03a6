"""The plants layer: physics engines other than avservo's own that the core's sampled-data loop
can drive, :mod:`avservo.plants.mujoco` (MuJoCo; the ``mujoco`` extra)."""

from . import mujoco as mujoco  # the one plant (it imports mujoco only when used)
