"""The realistic comparison presets: ``paper_realistic`` (the paper's arm) and
``ur5-triangle-realistic`` (the UR5 with three feature points, ``avservo.scenario("ur5-triangle")``,
Section IV), each behind a 60 frames/s camera, encoders, torque limits and a 1 kHz controller,
with gains designed for that loop by :func:`avservo.design_gains` (the camera's delay sets the
image bandwidth, the damping sits in the joints on the encoders, the torque limits cap the
start)."""

from __future__ import annotations

from typing import Any

from ..config.sampling import Actuators, CameraSensor, Encoders, Sampling
from ..config.scenario import Scenario, paper_scenario
from ..design.gains import design_gains
from .chains import chain_preset

__all__ = ["UR5_EFFORT_LIMITS", "realistic_paper_scenario", "realistic_ur5_triangle_scenario"]

#: The UR5's joint torque limits (N m): Universal Robots' specification, also the ``effort``
#: of tests/data/ur5.urdf (base, shoulder, elbow: size 3 joints; the wrist: size 1).
UR5_EFFORT_LIMITS = (150.0, 150.0, 150.0, 28.0, 28.0, 28.0)


def realistic_paper_scenario() -> Scenario:
    """The paper scenario behind a realistic camera and actuators: 60 frames/s, one frame of
    latency, 0.3 px Gaussian noise (the image velocity low-passed at 20 Hz), 16-bit encoders,
    torque limits of 1500/1500/800 N m, a 1 kHz controller. The paper's printed gains cannot
    run behind such a camera (their velocity feedback acts on a 0.5 ms time scale, far faster
    than a 17 ms frame); the preset's gains are :func:`avservo.design_gains` for this loop."""
    sc = paper_scenario()
    sc.sampling = Sampling(
        control_rate_hz=1000.0,
        substeps=2,
        camera=CameraSensor(rate_hz=60.0, latency_frames=1, noise_px=0.3, velocity_cutoff_hz=20.0),
        encoders=Encoders(),
        actuators=Actuators(max_torque=[1500.0, 1500.0, 800.0]),
        seed=1,
    )
    sc.gains = design_gains(sc)
    return sc


def realistic_ur5_triangle_scenario() -> Any:
    """``avservo.scenario("ur5-triangle")`` (6 joints, 3 points) behind a realistic camera and
    actuators: 60 frames/s, one frame of latency, 0.3 px Gaussian noise (velocity estimate
    low-passed at 10 Hz), 16-bit encoders, the UR5's effort limits
    (:data:`UR5_EFFORT_LIMITS`), a 1 kHz controller, and gains designed for that loop
    (:func:`avservo.design_gains`)."""
    sc = chain_preset("ur5-triangle")
    sc.sampling = Sampling(
        control_rate_hz=1000.0,
        substeps=2,
        camera=CameraSensor(rate_hz=60.0, latency_frames=1, noise_px=0.3, velocity_cutoff_hz=10.0),
        encoders=Encoders(),
        actuators=Actuators(max_torque=list(UR5_EFFORT_LIMITS)),
        seed=1,
    )
    sc.gains = design_gains(sc)
    return sc
