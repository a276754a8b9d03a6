"""The named scenarios: :func:`scenarios` lists them, :func:`scenario` makes a fresh one.

- ``"paper"``: the paper's Section V scenario (:func:`avservo.paper_scenario`);
- the chain presets of the core (``"paper-chain"``, ``"ur5"``, ``"ur5-triangle"``, ...): any
  arm, m feature points (Section IV);
- the comparison presets (:func:`comparison_presets`): a scenario with its sampled-data loop
  (sensors, actuators) and the controllers to compare on it; ``python -m avservo compare NAME
  --out DIR`` runs one, ``python -m avservo run NAME`` runs its scenario with the paper's
  controller.

Modules: ``chains`` (the core's chain presets), ``realistic`` (the realistic loops),
``comparison`` (the comparison presets), ``catalogue`` (:func:`scenario`, :func:`scenarios`).
"""

from __future__ import annotations

from .catalogue import scenario, scenarios
from .comparison import ComparisonPreset, comparison_presets
from .comparison import ideal_paper_scenario as ideal_paper_scenario
from .realistic import UR5_EFFORT_LIMITS as UR5_EFFORT_LIMITS
from .realistic import realistic_paper_scenario
from .realistic import realistic_ur5_triangle_scenario as realistic_ur5_triangle_scenario

__all__ = [
    "ComparisonPreset",
    "comparison_presets",
    "realistic_paper_scenario",
    "scenario",
    "scenarios",
]
