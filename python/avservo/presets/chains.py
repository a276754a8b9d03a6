"""The chain presets of the core (``"paper-chain"``, ``"ur5"``, ``"ur5-triangle"``, ...): any arm,
m feature points (Section IV), with the named frames of the matching chain of
:mod:`avservo.models.arms`."""

from __future__ import annotations

import copy
from typing import Any

from .. import _core
from ..config.scenario import Scenario

__all__ = ["chain_preset", "chain_preset_names"]


def chain_preset_names() -> list[str]:
    """The names of the core's chain presets."""
    return [str(n) for n in _core.chain_scenario_names()]


def chain_preset(name: str) -> Scenario:
    """A fresh chain preset of the core by name (one of :func:`chain_preset_names`), its chains
    given their named frames."""
    sc = Scenario.from_core(_core.chain_scenario_preset(name))
    _name_frames(sc)
    return sc


def _name_frames(sc: Scenario) -> None:
    """Gives a preset's chains the named frames (``"flange"``) of the matching chain preset of
    :mod:`avservo.models.arms`, so that points can be named by frame."""
    from ..models import arms as ch

    make: Any = {"paper": ch.paper_arm, "puma560": ch.puma560, "ur5": ch.ur5}.get(sc.name.split("-")[0])
    if make is None:
        return
    ref = make()
    for robot in (sc.robot, sc.estimate.robot if sc.estimate is not None else None):
        if robot is not None and robot.joint_names == ref.joint_names:
            robot.frames = copy.deepcopy(ref.frames)
            robot.name = ref.name
