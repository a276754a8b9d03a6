"""The comparison presets (:func:`comparison_presets`): a scenario with its sampled-data loop
(sensors, actuators) and the controllers to compare on it; ``python -m avservo compare NAME
--out DIR`` runs one, ``python -m avservo run NAME`` runs its scenario with the paper's
controller."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from ..config.baselines import DEFAULT_CONTROLLERS
from ..config.sampling import Sampling
from ..config.scenario import Scenario, paper_scenario
from .realistic import realistic_paper_scenario, realistic_ur5_triangle_scenario

__all__ = ["ComparisonPreset", "comparison_presets", "ideal_paper_scenario"]


def ideal_paper_scenario() -> Scenario:
    """The paper scenario in the sampled-data loop with ideal sensors and no torque limits, at
    2 kHz (the paper's gains need at least 2 kHz with a zero-order hold; see docs/deviations.md)."""
    sc = paper_scenario()
    sc.sampling = Sampling(control_rate_hz=2000.0, substeps=2)
    return sc


@dataclass(frozen=True)
class ComparisonPreset:
    name: str
    description: str
    scenario: Callable[[], Scenario]
    controllers: tuple[str, ...] = DEFAULT_CONTROLLERS
    #: The settling band of the table (px): pixel noise keeps errors near 1 px behind a real camera.
    settle_px: float = 1.0


def comparison_presets() -> dict[str, ComparisonPreset]:
    """The comparison presets by name."""
    presets = [
        ComparisonPreset(
            "paper_ideal",
            "the paper scenario, ideal sensors, no torque limits, 2 kHz control",
            ideal_paper_scenario,
        ),
        ComparisonPreset(
            "paper_realistic",
            "the paper scenario behind a 60 Hz camera (1 frame latency, 0.3 px noise), encoders "
            "and torque limits, 1 kHz control",
            realistic_paper_scenario,
            settle_px=3.0,
        ),
        ComparisonPreset(
            "ur5-triangle-realistic",
            "the UR5 with three feature points behind a 60 Hz camera (1 frame latency, 0.3 px "
            "noise), encoders and the UR5's effort limits, 1 kHz control",
            realistic_ur5_triangle_scenario,
            settle_px=3.0,
        ),
    ]
    return {p.name: p for p in presets}
