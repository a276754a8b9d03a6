"""Running a chain scenario (Section IV, eqs. 32-46) in the core: the continuous-time and the
sampled-data loop, and the controller on its own. :func:`avservo.simulate` and
:class:`avservo.AdaptiveController` are the public entry points; they come here for a
:class:`avservo.Scenario` whose robot is a :class:`avservo.SerialChain`
(:class:`avservo.AdaptiveController` builds its core controller with :func:`_run_dict`).
"""

from __future__ import annotations

import time
from typing import Any

from . import _convert as cv
from ._errors import DivergenceError
from .multi import _checked_callable, _core_fn
from .result import SimResult
from .scenario import Scenario

__all__ = ["simulate_chain"]


def _run_dict(sc: Scenario, errors: list[BaseException]) -> dict[str, Any]:
    d = sc.to_core()
    r = d["redundancy"]
    if r["kind"] == "callback":
        n = len(d["q0"])
        r["psi"] = _checked_callable(r["psi"], (n,), "redundancy.psi", errors)
        if r["jacobian"] is not None:
            r["jacobian"] = _checked_callable(r["jacobian"], (n, n), "redundancy.jacobian", errors)
    return d


def simulate_chain(
    scenario: Scenario, record_every: int = 1, controller: Any = "paper", check_stiffness: bool = True
) -> SimResult:
    """Runs a chain :class:`avservo.Scenario` in the Rust core (RK4 at ``scenario.dt``, the controller
    evaluated at every stage), recording the state at t = 0 and after every ``record_every``-th
    step. The GIL is released during the run (a callback re-acquires it).

    With ``scenario.sampling`` set, the sampled-data loop runs instead (one row per control
    update; ``record_every`` must then be 1), and ``controller`` may also be "no_adaptation",
    "fixed_depth" or a baseline by name ("ibvs", "ibvs_estimated_depth", "ibvs_fixed_depth",
    "ibvs_pd_gravity", "computed_torque") or as an object (:class:`avservo.IBVS`,
    :class:`avservo.ComputedTorque`), for m points (see :mod:`avservo.baselines`).

    ``check_stiffness``: see :func:`avservo.simulate` (the closed loop's fastest mode at t = 0
    against the integrator's or the control period's stability limit, before the first step).

    Every setting is validated first, as in :func:`avservo.simulate`: a bad value raises
    :class:`avservo.ConfigError` before anything runs. :class:`avservo.DivergenceError` is
    raised if the run diverges (its ``partial`` is the :class:`SimResult` of the rows recorded
    before). An exception raised by a :meth:`Redundancy.callback` function propagates
    unchanged.
    """
    from .simulate import _prepare

    if not (isinstance(scenario, Scenario) and scenario.is_chain):
        raise cv._fail(
            "scenario", "an avservo.Scenario of a SerialChain (e.g. avservo.scenario('ur5'))", scenario
        )
    every = cv.integer(record_every, "record_every", lo=1, hi=cv.MAX_RECORD_EVERY)
    if scenario.sampling is not None and every != 1:
        raise cv._fail("record_every", "1 in the sampled-data mode (one row per control update)", every)
    sc, ctl = _prepare(scenario, controller, "avservo", check_stiffness)
    return _simulate_chain_checked(sc, every, ctl, bool(check_stiffness))


def _simulate_chain_checked(sc: Scenario, every: int, ctl: Any, check_stiffness: bool) -> SimResult:
    """A chain run of a validated scenario and controller (:func:`avservo.simulate._prepare`)."""
    from .simulate import _run_sampled

    if sc.sampling is not None:
        report = _stiffness_first(sc, ctl.given, check_stiffness)
        return _run_sampled(sc, ctl, report=report)
    callback_errors: list[BaseException] = []
    d = _run_dict(sc, callback_errors)
    report = _stiffness_first(sc, ctl.given, check_stiffness, every)
    run = _core_fn("chain_simulate")
    t0 = time.perf_counter()
    try:
        out = run(d, every)
    except BaseException as e:
        if callback_errors and e is not callback_errors[0]:
            raise callback_errors[0] from None  # the callback's own exception, not the core's
        if isinstance(e, DivergenceError):
            _explain(e, sc, ctl.given, report)
        _keep_partial(e, sc, t0)
        raise
    return SimResult._from_arrays(out, sc, time.perf_counter() - t0)


def _stiffness_first(sc: Scenario, controller: Any, check: bool, every: int = 1) -> Any:
    from .simulate import _stiffness_first as first

    return first(sc, controller, check, every)


def _keep_partial(e: BaseException, sc: Scenario, t0: float) -> None:
    from .simulate import _keep_partial as keep

    keep(e, sc, t0)


def _explain(e: DivergenceError, sc: Scenario, controller: Any, report: Any) -> None:
    from .simulate import _explain as explain

    explain(e, sc, controller, report)
