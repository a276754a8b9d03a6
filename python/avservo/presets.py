"""The named scenarios: :func:`scenarios` lists them, :func:`scenario` makes a fresh one.

- ``"paper"``: the paper's Section V scenario (:func:`avservo.paper_scenario`);
- the chain presets of the core (``"paper-chain"``, ``"ur5"``, ``"ur5-triangle"``, ...): any
  arm, m feature points (Section IV);
- the comparison presets (:func:`comparison_presets`): a scenario with its sampled-data loop
  (sensors, actuators) and the controllers to compare on it; ``python -m avservo compare NAME
  --out DIR`` runs one, ``python -m avservo run NAME`` runs its scenario with the paper's
  controller.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from . import _convert as cv
from . import _core
from .config.baselines import DEFAULT_CONTROLLERS
from .config.sampling import Actuators, CameraSensor, Encoders, Sampling
from .config.scenario import Scenario, paper_scenario
from .realistic import realistic_ur5_triangle_scenario

__all__ = [
    "ComparisonPreset",
    "comparison_presets",
    "realistic_paper_scenario",
    "scenario",
    "scenarios",
]


def ideal_paper_scenario() -> Scenario:
    """The paper scenario in the sampled-data loop with ideal sensors and no torque limits, at
    2 kHz (the paper's gains need at least 2 kHz with a zero-order hold; see docs/deviations.md)."""
    sc = paper_scenario()
    sc.sampling = Sampling(control_rate_hz=2000.0, substeps=2)
    return sc


def realistic_paper_scenario() -> Scenario:
    """The paper scenario behind a realistic camera and actuators: 60 frames/s, one frame of
    latency, 0.3 px Gaussian noise (the image velocity low-passed at 20 Hz), 16-bit encoders,
    torque limits of 1500/1500/800 N m, a 1 kHz controller. The paper's printed gains cannot
    run behind such a camera (their velocity feedback acts on a 0.5 ms time scale, far faster
    than a 17 ms frame); the preset's gains are :func:`avservo.design_gains` for this loop."""
    from .design import design_gains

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


def scenarios() -> list[str]:
    """Names accepted by :func:`scenario`: ``"paper"``, the chain presets of the core, then the
    comparison presets."""
    chains = [str(n) for n in _core.chain_scenario_names()]
    return ["paper", *chains, *comparison_presets()]


def scenario(name: str) -> Scenario:
    """A fresh :class:`avservo.Scenario` by name (one of :func:`scenarios`); a comparison
    preset's comes with its ``sampling``."""
    names = scenarios()
    if not isinstance(name, str) or name not in names:
        raise cv._fail("name", f"one of {', '.join(names)}", name)
    if name == "paper":
        return paper_scenario()
    presets = comparison_presets()
    if name in presets:
        sc = presets[name].scenario()
        sc.name = name
        return sc
    sc = Scenario.from_core(_core.chain_scenario_preset(name))
    _name_frames(sc)
    return sc


def _name_frames(sc: Scenario) -> None:
    """Gives a preset's chains the named frames (``"flange"``) of the matching chain preset of
    :mod:`avservo.chain`, so that points can be named by frame."""
    from .models import arms as ch

    make: Any = {"paper": ch.paper_arm, "puma560": ch.puma560, "ur5": ch.ur5}.get(sc.name.split("-")[0])
    if make is None:
        return
    ref = make()
    for robot in (sc.robot, sc.estimate.robot if sc.estimate is not None else None):
        if robot is not None and robot.joint_names == ref.joint_names:
            robot.frames = copy.deepcopy(ref.frames)
            robot.name = ref.name
