"""The control layer: the paper's controller on its own (:class:`avservo.AdaptiveController`),
for a plant avservo does not simulate (a physics engine, a real arm at 1 kHz)."""
