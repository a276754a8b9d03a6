"""The chain presets of the Rust core: the paper's 3-joint arm, the PUMA 560 and the UR5 (with
the vendor's actuator limits)."""

from __future__ import annotations

import numpy as np

from .chain import SerialChain
from .parts import _call

__all__ = ["PRESET_LIMITS", "paper_arm", "paper_arm_chain", "puma560", "ur5"]


#: Vendor actuator limits of the presets, ``(effort N m, velocity rad/s)`` per joint.
#: UR5: ros-industrial/universal_robot, ur_description/urdf/ur5.urdf.xacro (the Kinetic-era file
#: of tests/data/ur5.urdf): effort 150, 150, 150, 28, 28, 28 N m, velocity 3.15, 3.15, 3.15, 3.2,
#: 3.2, 3.2 rad/s (Universal Robots' UR5 datasheet: 180 deg/s on every joint). The PUMA 560 and
#: the paper's arm get none: no vendor file at hand gives them (set ``Joint.effort`` yourself).
PRESET_LIMITS: dict[str, list[tuple[float, float]]] = {
    "ur5": [(150.0, 3.15), (150.0, 3.15), (150.0, 3.15), (28.0, 3.2), (28.0, 3.2), (28.0, 3.2)],
}


def _preset(name: str, label: str) -> SerialChain:
    d, flange = _call("chain_preset", name)
    chain = SerialChain.from_core(d, name=label)
    chain.frames["flange"] = (chain.dof - 1, np.asarray(flange, dtype=float).reshape(4, 4))
    for j, (effort, velocity) in zip(chain.joints, PRESET_LIMITS.get(name, []), strict=False):
        j.effort, j.velocity = effort, velocity
    return chain


def paper_arm() -> SerialChain:
    """The paper's 3-DOF anthropomorphic arm as a chain; ``"flange"`` is the feature point (the
    tip of link 3)."""
    return _preset("paper_arm", "paper_arm")


#: Alias of :func:`paper_arm` (exported as ``avservo.paper_arm_chain``).
paper_arm_chain = paper_arm


def puma560() -> SerialChain:
    """The PUMA 560 (6 joints); ``"flange"`` is the wrist flange."""
    return _preset("puma560", "puma560")


def ur5() -> SerialChain:
    """The UR5 (6 joints); ``"flange"`` is the tool flange; the vendor's effort and velocity
    limits (:data:`PRESET_LIMITS`)."""
    return _preset("ur5", "ur5")
