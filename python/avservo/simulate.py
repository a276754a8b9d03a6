"""Running a scenario (the standalone controller for any other plant is in
:mod:`avservo.controller`)."""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any, NamedTuple

import numpy as np

from . import _convert as cv
from . import _core
from ._errors import DivergenceError
from .result import SimResult
from .scenario import Scenario

__all__ = ["simulate"]


def _result(
    arrays: dict[str, Any], sc: Scenario, wall: float, controller: str = "paper", plant: str = "avservo"
) -> SimResult:
    return SimResult._from_arrays(arrays, sc, wall, controller, plant=plant)


def _keep_partial(
    e: BaseException, sc: Scenario, t0: float, controller: str = "paper", plant: str = "avservo"
) -> None:
    """Makes the record dict the core attaches to a run it stopped (``partial`` of a
    DivergenceError, or of the KeyboardInterrupt of Ctrl-C) a :class:`SimResult`."""
    partial = getattr(e, "partial", None)
    if isinstance(partial, Mapping):
        e.partial = _result(dict(partial), sc, time.perf_counter() - t0, controller, plant)  # type: ignore[attr-defined]


#: The paper's controller and its variants, by name: which adaptation laws are on.
ADAPTIVE_VARIANTS = {
    "paper": {"dynamics": True, "kinematics": True, "depth": True},
    "no_adaptation": {"dynamics": False, "kinematics": False, "depth": False},
    "fixed_depth": {"dynamics": True, "kinematics": True, "depth": False},
}


class _Controller(NamedTuple):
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


def _resolve_controller(controller: Any, sc: Scenario) -> _Controller:
    """The controller of a run of ``sc`` (validated), every setting of a baseline object
    checked against it."""
    from .baselines import BASELINE_NAMES, IBVS, ComputedTorque, baseline_by_name

    if sc.sampling is None:
        if not (isinstance(controller, str) and controller == "paper"):
            raise cv._fail(
                "controller",
                "'paper' in the continuous-time mode (set scenario.sampling for the variants)",
                controller,
            )
        return _Controller(controller, "paper", "simulate", None)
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
        return _Controller(controller, c.name, fn, arg)
    if isinstance(c, str) and c in ADAPTIVE_VARIANTS:
        return _Controller(c, c, "simulate_sampled", ADAPTIVE_VARIANTS[c])
    names = sorted([*ADAPTIVE_VARIANTS, *BASELINE_NAMES])
    expected = f"one of {names}, an avservo.IBVS or an avservo.ComputedTorque"
    raise cv._fail("controller", expected, controller)


#: The expected form of ``plant``, for the errors.
PLANT_FORM = "'avservo' (the built-in plant), 'mujoco', a mujoco.MjModel or an MJCF file path"


def _is_avservo(plant: Any) -> bool:
    """Whether ``plant`` names avservo's own plant (any other accepted value is MuJoCo's)."""
    return isinstance(plant, str) and plant == "avservo"


def _check_plant(plant: Any) -> None:
    """``plant``'s form: a name, an ``MjModel`` or an existing file (the model's fit to the
    scenario is checked when it is built, :class:`avservo.mujoco_plant.MujocoPlant`)."""
    import os

    if isinstance(plant, str) and plant in ("avservo", "mujoco") or type(plant).__name__ == "MjModel":
        return
    if isinstance(plant, (str, os.PathLike)) and os.path.isfile(plant):
        return
    raise cv._fail("plant", PLANT_FORM + " (of an existing file)", plant)


def _prepare(
    scenario: Any, controller: Any, plant: Any, check_stiffness: Any
) -> tuple[Scenario, _Controller]:
    """The one validation pass of a run, before anything else (the stability check, the
    memory estimate, the run): the arguments, a copy of the scenario with every setting
    checked (:meth:`Scenario.validate`; with a MuJoCo plant its sampling first made), and
    the controller resolved against it."""
    _check_plant(plant)
    if not isinstance(scenario, Scenario):
        raise cv._fail("scenario", "an avservo.Scenario (e.g. avservo.paper_scenario())", scenario)
    if not isinstance(check_stiffness, (bool, np.bool_)):
        raise cv._fail("check_stiffness", "True or False", check_stiffness)
    sc = scenario.copy()
    if not _is_avservo(plant):
        from .mujoco_plant import mujoco_sampling

        sc.sampling = mujoco_sampling(sc)
    sc.validate()
    return sc, _resolve_controller(controller, sc)


def _external_plant(sc: Scenario, plant: Any) -> tuple[Any, str]:
    """The core's binding of ``plant`` for the sampled loop (None: avservo's own), and its
    label for the result."""
    if _is_avservo(plant):
        return None, "avservo"
    from .mujoco_plant import MujocoPlant

    p = MujocoPlant(sc, plant)
    return p.binding(), p.label


def _run_sampled(sc: Scenario, ctl: _Controller, plant: Any = "avservo", report: Any = None) -> SimResult:
    """The one sampled-data run of every scenario (the paper's arm or a chain), controller and
    plant, all validated (:func:`_prepare`): calls the core's loop (with the rendered camera's
    frame source and the external plant, if any) and makes the :class:`SimResult`; a
    divergence gets its stiffness ``report``'s explanation and its partial result."""
    callback_errors: list[BaseException] = []
    if sc.is_chain:
        from .chain_run import _run_dict
        from .multi import _core_fn

        cfg, run = _run_dict(sc, callback_errors), _core_fn("chain_" + ctl.fn)
    else:
        cfg, run = sc._to_core(), getattr(_core, ctl.fn)
    samp, arg, name = sc.sampling._to_core(), ctl.arg, ctl.name  # type: ignore[union-attr]
    rendered = _rendered(sc)
    ext, label = _external_plant(sc, plant)
    t0 = time.perf_counter()
    try:
        if rendered:
            from .rendered import run_with_frames

            arrays, log = run_with_frames(sc, lambda src: run(cfg, samp, arg, src, ext))
        else:
            arrays, log = run(cfg, samp, arg, None, ext), None
    except BaseException as e:
        if callback_errors and e is not callback_errors[0]:
            raise callback_errors[0] from None  # the callback's own exception, not the core's
        if isinstance(e, DivergenceError):
            from .design.messages import refuse_early_divergence

            refuse_early_divergence(e, sc, report)
            _explain(e, sc, ctl.given, report)
        _keep_partial(e, sc, t0, name, label)
        if rendered and isinstance(e, DivergenceError) and e.partial is not None:
            e.partial.detections = e.detections
        raise
    res = _result(arrays, sc, time.perf_counter() - t0, name, label)
    if rendered:
        res.detections = log
    return res


def _rendered(sc: Any) -> bool:
    """Whether the scenario's camera is an :class:`avservo.RenderedCamera`."""
    from .rendered import RenderedCamera

    return isinstance(sc.sampling.camera, RenderedCamera)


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
    :mod:`avservo.sampling`; one row per control update. ``controller`` picks the paper's
    controller ("paper") or, in the sampled-data mode, a variant: "no_adaptation" (fixed, wrong
    estimates) or "fixed_depth" (kinematic and dynamic adaptation only, the depth held at its
    initial estimate), or a baseline of :mod:`avservo.baselines` by name ("ibvs",
    "ibvs_estimated_depth", "ibvs_fixed_depth", "ibvs_pd_gravity", "computed_torque") or as an
    object (:class:`avservo.IBVS`, :class:`avservo.ComputedTorque`).

    ``plant="mujoco"`` drives a MuJoCo model instead of avservo's own plant
    (:class:`avservo.mujoco_plant.MujocoPlant`; needs ``pip install mujoco``): for a chain read
    by :meth:`avservo.SerialChain.from_mjcf`, the MJCF it came from (its integrator, joint
    limits, friction and contacts; the chain's armature and friction), else a model rebuilt
    from the scenario (:func:`avservo.mujoco_plant.rebuilt_model`: RK4, the same dynamics as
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
    feature points (:mod:`avservo.chain_run`), with the same controllers, modes and plants. The
    result is a :class:`avservo.SimResult` with one layout for every scenario (image arrays
    (T, m, 2)).
    """
    from .chain_run import _simulate_chain_checked

    every = cv.integer(record_every, "record_every", lo=1, hi=cv.MAX_RECORD_EVERY)
    sc, ctl = _prepare(scenario, controller, plant, check_stiffness)
    if sc.sampling is not None and every != 1:
        raise cv._fail("record_every", "1 in the sampled-data mode (one row per control update)", every)
    if not _is_avservo(plant):
        return _run_sampled(sc, ctl, plant)
    if sc.is_chain:
        return _simulate_chain_checked(sc, every, ctl, bool(check_stiffness))
    report = _stiffness_first(sc, ctl.given, bool(check_stiffness), every)
    if sc.sampling is not None:
        return _run_sampled(sc, ctl, report=report)
    cfg = sc._to_core()
    t0 = time.perf_counter()
    try:
        arrays = _core.simulate(cfg, every)
    except (DivergenceError, KeyboardInterrupt) as e:
        if isinstance(e, DivergenceError):
            _explain(e, sc, ctl.given, report)
        _keep_partial(e, sc, t0)
        raise
    return _result(arrays, sc, time.perf_counter() - t0)


def _stiffness_first(sc: Any, controller: Any, check: bool, every: int = 1) -> Any:
    """The stiffness check of :func:`simulate` (a report, or None when skipped or not
    applicable: the baselines have their own laws), on a validated scenario. The run's memory
    estimate is checked first (the pilot runs of the check would otherwise meet the limit
    under another name)."""
    from .design.loop import _ADAPT
    from .design.stiffness import _check

    if not check or not (isinstance(controller, str) and controller in _ADAPT):
        return None
    from .design.memory import check_run

    check_run(sc, every)
    # the scenario's own first seconds behind a camera are the run's own: the run, not the
    # check, runs them (a divergence there is refused as the check would, in _run_sampled)
    return _check(sc, controller, own_run=False)


def _explain(e: DivergenceError, sc: Any, controller: Any, report: Any) -> None:
    from .design.messages import explain_divergence
    from .design.null_space import explain_singular

    if isinstance(controller, str):
        explain_divergence(e, sc, controller, report)
    explain_singular(e, sc)
