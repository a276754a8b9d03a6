"""The named scenarios: :func:`scenarios` lists them, :func:`scenario` makes a fresh one.

- ``"paper"``: the paper's Section V scenario (:func:`avservo.paper_scenario`);
- the chain presets of the core (``"paper-chain"``, ``"ur5"``, ``"ur5-triangle"``, ...): any
  arm, m feature points (Section IV);
- the comparison presets (:func:`avservo.presets.comparison_presets`).
"""

from __future__ import annotations

from .. import _convert as cv
from ..config.scenario import Scenario, paper_scenario
from .chains import chain_preset, chain_preset_names
from .comparison import comparison_presets

__all__ = ["scenario", "scenarios"]


def scenarios() -> list[str]:
    """Names accepted by :func:`scenario`: ``"paper"``, the chain presets of the core, then the
    comparison presets."""
    return ["paper", *chain_preset_names(), *comparison_presets()]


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
    return chain_preset(name)
