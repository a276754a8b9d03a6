"""The core's loops, called for a validated scenario and controller (:mod:`.prepare`): the
continuous-time RK4 loop and the sampled-data loop (with the rendered camera's frame source
and an external plant, if any), for the paper's arm and every chain alike; a stop (a
divergence, Ctrl-C) gets its explanation and its partial :class:`avservo.SimResult`."""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from typing import Any

from .. import _core
from .._errors import DivergenceError
from ..config.rendered import RenderedCamera
from ..config.scenario import Scenario
from ..design.messages import explain_divergence, explain_growth, refuse_early_divergence
from ..design.null_space import explain_singular
from .prepare import Controller, is_avservo
from .result import SimResult

__all__ = ["run_continuous", "run_sampled"]


def result(
    arrays: dict[str, Any], sc: Scenario, wall: float, controller: str = "paper", plant: str = "avservo"
) -> SimResult:
    """The :class:`SimResult` of a run's arrays."""
    return SimResult._from_arrays(arrays, sc, wall, controller, plant=plant)


def keep_partial(
    e: BaseException, sc: Scenario, t0: float, controller: str = "paper", plant: str = "avservo"
) -> None:
    """Makes the record dict the core attaches to a run it stopped (``partial`` of a
    DivergenceError, or of the KeyboardInterrupt of Ctrl-C) a :class:`SimResult`."""
    partial = getattr(e, "partial", None)
    if isinstance(partial, Mapping):
        e.partial = result(dict(partial), sc, time.perf_counter() - t0, controller, plant)  # type: ignore[attr-defined]


def explain(e: DivergenceError, sc: Scenario, controller: Any, report: Any) -> None:
    """Adds to a divergence's ``cause`` what the stability check, the null-space analysis and
    the recorded steps make of it."""
    if isinstance(controller, str):
        explain_divergence(e, sc, controller, report)
    explain_singular(e, sc)
    explain_growth(e, sc)


def _call(
    run: Callable[[], Any],
    sc: Scenario,
    ctl: Controller,
    report: Any,
    errors: list[BaseException],
    label: str,
) -> tuple[Any, float]:
    """Runs ``run()``; a stop is explained and keeps its partial result, a redundancy
    callback's own exception propagates unchanged."""
    t0 = time.perf_counter()
    try:
        return run(), t0
    except BaseException as e:
        if errors and e is not errors[0]:
            raise errors[0] from None  # the callback's own exception, not the core's
        if isinstance(e, DivergenceError):
            if sc.sampling is not None:
                refuse_early_divergence(e, sc, report)
            explain(e, sc, ctl.given, report)
        keep_partial(e, sc, t0, ctl.name, label)
        raise


def run_continuous(sc: Scenario, ctl: Controller, every: int, report: Any, core: Any = None) -> SimResult:
    """The continuous-time loop (RK4 at ``sc.dt``, the controller at every stage), recording
    t = 0 and every ``every``-th step."""
    errors: list[BaseException] = []
    cfg = sc._run_core(errors, core)
    run = _core.chain_simulate if sc.is_chain else _core.simulate
    arrays, t0 = _call(lambda: run(cfg, every), sc, ctl, report, errors, "avservo")
    return result(arrays, sc, time.perf_counter() - t0)


def run_sampled(sc: Scenario, ctl: Controller, plant: Any, report: Any, core: Any = None) -> SimResult:
    """The sampled-data loop of any controller and plant: the core's loop, with the rendered
    camera's frame source and the external plant, if any."""
    errors: list[BaseException] = []
    cfg = sc._run_core(errors, core)
    run = getattr(_core, ("chain_" if sc.is_chain else "") + ctl.fn)
    samp, arg = sc.sampling._to_core(), ctl.arg  # type: ignore[union-attr]
    ext, label = _external_plant(sc, plant)
    if _rendered(sc):
        from ..vision import run_with_frames

        try:
            (arrays, log), t0 = _call(
                lambda: run_with_frames(sc, lambda src: run(cfg, samp, arg, src, ext)),
                sc,
                ctl,
                report,
                errors,
                label,
            )
        except DivergenceError as e:
            if e.partial is not None:
                e.partial.detections = e.detections  # type: ignore[attr-defined]
            raise
    else:
        arrays, t0 = _call(lambda: run(cfg, samp, arg, None, ext), sc, ctl, report, errors, label)
        log = None
    res = result(arrays, sc, time.perf_counter() - t0, ctl.name, label)
    if log is not None:
        res.detections = log
    return res


def _external_plant(sc: Scenario, plant: Any) -> tuple[Any, str]:
    """The core's binding of ``plant`` for the sampled loop (None: avservo's own), and its
    label for the result."""
    if is_avservo(plant):
        return None, "avservo"
    from ..plants.mujoco import MujocoPlant

    p = MujocoPlant(sc, plant)
    return p.binding(), p.label


def _rendered(sc: Any) -> bool:
    """Whether the scenario's camera is an :class:`avservo.RenderedCamera`."""
    return isinstance(sc.sampling.camera, RenderedCamera)
