"""The plants layer: physics engines other than avservo's own that the core's sampled-data loop
can drive, :mod:`avservo.plants.mujoco` (MuJoCo; the ``mujoco`` extra)."""
