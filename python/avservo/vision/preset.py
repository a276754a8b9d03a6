"""A preset behind the rendered camera: :func:`rendered_scenario` (the scenario of the command
line's ``--camera rendered``)."""

from __future__ import annotations

from typing import Any

from ..config.rendered import Marker, RenderedCamera
from ..config.sampling import Encoders, Sampling
from ..design import design_gains
from ..presets import realistic_paper_scenario, scenario

__all__ = ["rendered_scenario"]


def rendered_scenario(name: str, arm_radius: float = 0.012) -> Any:
    """The scenario ``name`` (one of :func:`avservo.scenarios`) behind a 60 frames/s rendered
    camera with one frame of latency and gains designed for that loop
    (:func:`avservo.design_gains`): the paper's realistic preset's loop
    (:func:`avservo.presets.realistic_paper_scenario`, a 0.04 m marker) for "paper", a 1 kHz
    controller with 16-bit encoders (0.01 m markers) for a chain; the paper's marker may be
    lost for 10 frames (link 3 hides it for about 0.1 s). It runs on either plant
    (``avservo.simulate(sc, plant="mujoco")``)."""
    timing = {"rate_hz": 60.0, "latency_frames": 1, "velocity_cutoff_hz": 20.0, "arm_radius": arm_radius}
    if name == "paper":
        sc = realistic_paper_scenario()
        # link 3 passes in front of the tip's marker for about 0.1 s of the transient
        cam = RenderedCamera(marker=Marker(radius=0.04), max_lost_frames=10, **timing)
        sc.sampling.camera = cam  # type: ignore[union-attr]
    else:
        sc = scenario(name)
        cam = RenderedCamera(marker=Marker(radius=0.01), **timing)
        sc.sampling = Sampling(control_rate_hz=1000.0, camera=cam, encoders=Encoders(), seed=1)
    sc.gains = design_gains(sc)
    return sc
