"""Running a scenario: :func:`simulate` (the standalone controller for any other plant is
:class:`avservo.AdaptiveController`)."""

from __future__ import annotations

from typing import Any

from .. import _convert as cv
from ..config.baselines import ADAPTIVE_VARIANTS
from ..config.scenario import Scenario
from ..design.memory import check_run
from ..design.stiffness import _check
from .loops import run_continuous, run_sampled
from .prepare import Controller, is_avservo, prepare
from .result import SimResult

__all__ = ["simulate"]


def simulate(
    scenario: Scenario,
    controller: Any = "paper",
    plant: Any = "avservo",
    check_stiffness: bool = True,
    record_every: int = 1,
) -> SimResult:
    """Runs the closed loop of ``scenario`` and returns the recorded arrays.

    Continuous-time mode (``scenario.sampling is None``): RK4 at ``scenario.dt``, the
    controller evaluated at every stage, one row per step. Sampled-data mode: see
    :mod:`avservo.config.sampling`; one row per control update. ``controller`` picks the paper's
    controller ("paper") or, in the sampled-data mode, a variant: "no_adaptation" (fixed, wrong
    estimates) or "fixed_depth" (kinematic and dynamic adaptation only, the depth held at its
    initial estimate), or a baseline of :mod:`avservo.config.baselines` by name ("ibvs",
    "ibvs_estimated_depth", "ibvs_fixed_depth", "ibvs_pd_gravity", "computed_torque") or as an
    object (:class:`avservo.IBVS`, :class:`avservo.ComputedTorque`).

    ``plant="mujoco"`` drives a MuJoCo model instead of avservo's own plant
    (:class:`avservo.plants.mujoco.MujocoPlant`; needs ``pip install mujoco``): for a chain read
    by :meth:`avservo.SerialChain.from_mjcf`, the MJCF it came from (its integrator, joint
    limits, friction and contacts; the chain's armature and friction), else a model rebuilt
    from the scenario (:func:`avservo.plants.mujoco.rebuilt_model`: RK4, the same dynamics as
    avservo's plant). ``plant`` may also be a ``mujoco.MjModel`` or an MJCF file path of a chain
    scenario's arm (its joints the chain's hinges, by name and in order, its kinematics the
    chain's). The same sampled-data loop runs, with every controller and every sensor and
    actuator setting of ``scenario.sampling`` (``avservo.Sampling()``, 2 kHz with 2 MuJoCo steps
    per period, when it is None), MuJoCo taking ``sampling.substeps`` steps per control period;
    the core calls MuJoCo's C API, with no Python in the loop. The result's ``plant`` says
    which model ran. The stiffness check linearises avservo's own plant and is skipped.

    Every setting is validated first (:meth:`avservo.Scenario.validate`, the controller's
    too): a bad value raises :class:`avservo.ConfigError` naming it before anything runs.
    :class:`avservo.DivergenceError` is raised if the run diverges; its ``partial`` attribute
    holds the steps recorded before. The GIL is released during the run; Ctrl-C stops it within
    milliseconds with a ``KeyboardInterrupt`` whose ``partial`` (a :class:`SimResult`, or None
    when the stop came before the run, e.g. in the stiffness check) holds the rows recorded
    before and ``t`` the time reached.

    ``record_every=k`` (continuous-time mode) keeps the state at t = 0 and after every k-th
    step, so that a long run's arrays stay small; the sampled-data mode records one row per
    control update and takes only 1.

    ``check_stiffness`` (with avservo's plant and the paper's controller or a variant): before
    the first step, :func:`avservo.stiffness.check_stiffness` linearises the closed loop at
    t = 0 and raises :class:`avservo.ConfigError` when its fastest mode is outside the stability
    region of RK4 at ``dt`` (or of the zero-order hold at the control period), naming the mode,
    the limit and the knobs. A run that passes it and still diverges in its first steps gets
    a :class:`avservo.DivergenceError` whose ``cause`` says when that mode (or, behind a camera
    sensor, the camera) was the likely cause. ``False`` skips both: the run is then exactly
    what :func:`avservo.simulate_many` runs.

    Every scenario runs here: the paper's arm and any :class:`avservo.SerialChain` with m
    feature points, with the same controllers, modes and plants. The
    result is a :class:`avservo.SimResult` with one layout for every scenario (image arrays
    (T, m, 2)).
    """
    every = cv.integer(record_every, "record_every", lo=1, hi=cv.MAX_RECORD_EVERY)
    sc, ctl, core = prepare(scenario, controller, plant, check_stiffness)
    if sc.sampling is not None and every != 1:
        raise cv._fail("record_every", "1 in the sampled-data mode (one row per control update)", every)
    report = stability_check(sc, ctl, plant, bool(check_stiffness), every, core)
    if sc.sampling is None:
        return run_continuous(sc, ctl, every, report, core)
    return run_sampled(sc, ctl, plant, report, core)


def stability_check(
    sc: Scenario, ctl: Controller, plant: Any, check: bool, every: int = 1, core: Any = None
) -> Any:
    """The stiffness check of :func:`simulate` (a report, or None when skipped or not
    applicable: the baselines have their own laws, MuJoCo's plant is not avservo's), on a
    validated scenario. The run's memory estimate is checked first (the pilot runs of the
    check would otherwise meet the limit under another name)."""
    given = ctl.given
    if not check or not is_avservo(plant) or not (isinstance(given, str) and given in ADAPTIVE_VARIANTS):
        return None
    check_run(sc, every, core)
    # the scenario's own first seconds behind a camera are the run's own: the run, not the
    # check, runs them (a divergence there is refused as the check would, in run_sampled)
    return _check(sc, given, own_run=False, core=core)
