"""The one validation pass of a run (:func:`avservo.simulate`, :func:`avservo.compare`): the
arguments, a validated copy of the scenario, and the controller and plant resolved against it,
before anything runs."""

from __future__ import annotations

import os
from typing import Any, NamedTuple

import numpy as np

from .. import _convert as cv
from ..config.baselines import ADAPTIVE_VARIANTS, BASELINE_NAMES, IBVS, ComputedTorque, baseline_by_name
from ..config.scenario import Scenario

__all__ = ["Controller", "PLANT_FORM", "check_plant", "is_avservo", "prepare"]


class Controller(NamedTuple):
    """A run's controller, resolved and checked against its scenario before anything runs."""

    #: What the caller passed (a variant's name reaches the stiffness check and the explanation
    #: of a divergence).
    given: Any
    #: The result's label.
    name: str
    #: The core's loop ("simulate_sampled", "simulate_ibvs", "simulate_computed_torque"), and
    #: its settings.
    fn: str
    arg: Any


def resolve_controller(controller: Any, sc: Scenario) -> Controller:
    """The controller of a run of ``sc`` (validated), every setting of a baseline object
    checked against it."""
    if sc.sampling is None:
        if not (isinstance(controller, str) and controller == "paper"):
            raise cv._fail(
                "controller",
                "'paper' in the continuous-time mode (set scenario.sampling for the variants)",
                controller,
            )
        return Controller(controller, "paper", "simulate", None)
    chain, c = sc.is_chain, controller
    if isinstance(c, str) and c in BASELINE_NAMES:
        c = baseline_by_name(c)
    if isinstance(c, (IBVS, ComputedTorque)):
        if not (isinstance(c.name, str) and c.name):
            raise cv._fail("baseline.name", "a non-empty string (the result's label)", c.name)
        fn = "simulate_ibvs" if isinstance(c, IBVS) else "simulate_computed_torque"
        if isinstance(c, IBVS):
            arg = c._to_core_chain(sc) if chain else c._to_core(sc)
        else:
            arg = c._to_core_chain(sc) if chain else c._to_core()
        return Controller(controller, c.name, fn, arg)
    if isinstance(c, str) and c in ADAPTIVE_VARIANTS:
        return Controller(c, c, "simulate_sampled", ADAPTIVE_VARIANTS[c])
    names = sorted([*ADAPTIVE_VARIANTS, *BASELINE_NAMES])
    expected = f"one of {names}, an avservo.IBVS or an avservo.ComputedTorque"
    raise cv._fail("controller", expected, controller)


#: The expected form of ``plant``, for the errors.
PLANT_FORM = "'avservo' (the built-in plant), 'mujoco', a mujoco.MjModel or an MJCF file path"


def is_avservo(plant: Any) -> bool:
    """Whether ``plant`` names avservo's own plant (any other accepted value is MuJoCo's)."""
    return isinstance(plant, str) and plant == "avservo"


def check_plant(plant: Any) -> None:
    """``plant``'s form: a name, an ``MjModel`` or an existing file (the model's fit to the
    scenario is checked when it is built, :class:`avservo.plants.mujoco.MujocoPlant`)."""
    if isinstance(plant, str) and plant in ("avservo", "mujoco") or type(plant).__name__ == "MjModel":
        return
    if isinstance(plant, (str, os.PathLike)) and os.path.isfile(plant):
        return
    raise cv._fail("plant", PLANT_FORM + " (of an existing file)", plant)


def prepare(
    scenario: Any, controller: Any, plant: Any, check_stiffness: Any
) -> tuple[Scenario, Controller, dict[str, Any]]:
    """The one validation pass of a run, before anything else (the stability check, the
    memory estimate, the run): the arguments, a copy of the scenario with every setting
    checked (:meth:`Scenario.validate`; with a MuJoCo plant its sampling first made), the
    controller resolved against it, and the copy's dict for the core as the validation made
    it (the check, the memory estimate and the run read it instead of converting the copy,
    which nothing changes, again)."""
    check_plant(plant)
    if not isinstance(scenario, Scenario):
        raise cv._fail("scenario", "an avservo.Scenario (e.g. avservo.paper_scenario())", scenario)
    if not isinstance(check_stiffness, (bool, np.bool_)):
        raise cv._fail("check_stiffness", "True or False", check_stiffness)
    sc = scenario.copy()
    if not is_avservo(plant):
        from ..plants.mujoco import mujoco_sampling

        sc.sampling = mujoco_sampling(sc)
    core, _ = sc._validated()
    return sc, resolve_controller(controller, sc), core
