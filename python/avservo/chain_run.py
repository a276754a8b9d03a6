"""Running a chain scenario (Section IV, eqs. 32-46) in the core: the continuous-time and the
sampled-data loop, and the controller on its own. :func:`avservo.simulate` and
:class:`avservo.AdaptiveController` are the public entry points; they come here for a
:class:`avservo.Scenario` whose robot is a :class:`avservo.SerialChain`.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _convert as cv
from ._errors import DivergenceError
from .multi import _checked_callable, _core_fn
from .result import SimResult
from .scenario import Scenario

__all__ = ["ChainController", "simulate_chain"]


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

    Raises :class:`avservo.ConfigError` for a bad value (before running) and
    :class:`avservo.DivergenceError` if the run diverges (its ``partial`` is the
    :class:`SimResult` of the rows recorded before). An exception raised by a
    :meth:`Redundancy.callback` function propagates unchanged.
    """
    if not (isinstance(scenario, Scenario) and scenario.is_chain):
        raise cv._fail(
            "scenario", "an avservo.Scenario of a SerialChain (e.g. avservo.scenario('ur5'))", scenario
        )
    every = cv.integer(record_every, "record_every", lo=1, hi=cv.MAX_RECORD_EVERY)
    if not isinstance(check_stiffness, (bool, np.bool_)):
        raise cv._fail("check_stiffness", "True or False", check_stiffness)
    sc = scenario.copy()
    if sc.sampling is not None:
        return _simulate_chain_sampled(sc, record_every, controller, bool(check_stiffness))
    if controller != "paper":
        raise cv._fail(
            "controller",
            "'paper' in the continuous-time mode (set scenario.sampling for the variants)",
            controller,
        )
    callback_errors: list[BaseException] = []
    d = _run_dict(sc, callback_errors)
    report = _stiffness_first(sc, controller, bool(check_stiffness), every)
    run = _core_fn("chain_simulate")
    t0 = time.perf_counter()
    try:
        out = run(d, every)
    except BaseException as e:
        if callback_errors and e is not callback_errors[0]:
            raise callback_errors[0] from None  # the callback's own exception, not the core's
        if isinstance(e, DivergenceError):
            _explain(e, sc, controller, report)
            if isinstance(e.partial, Mapping):
                e.partial = SimResult._from_arrays(e.partial, sc, time.perf_counter() - t0)
        raise
    return SimResult._from_arrays(out, sc, time.perf_counter() - t0)


def _stiffness_first(sc: Scenario, controller: str, check: bool, every: int = 1) -> Any:
    from .simulate import _stiffness_first as first

    return first(sc, controller, check, every)


def _explain(e: DivergenceError, sc: Scenario, controller: str, report: Any) -> None:
    from .simulate import _explain as explain

    explain(e, sc, controller, report)


def _simulate_chain_sampled(
    sc: Scenario, record_every: int, controller: Any, check_stiffness: bool = True
) -> SimResult:
    from .sampling import Sampling
    from .simulate import _run_sampled

    if not isinstance(sc.sampling, Sampling):
        raise cv._fail("sampling", "None or an avservo.Sampling", sc.sampling)
    if record_every != 1:
        raise cv._fail(
            "record_every", "1 in the sampled-data mode (one row per control update)", record_every
        )
    report = _stiffness_first(sc, controller, check_stiffness)
    return _run_sampled(sc, controller, report=report)


class ChainController:
    """The Section IV controller on its own, for driving any plant (a physics engine, a real arm)
    at a fixed rate from measurements: joint angles and velocities, and the m image points and
    their velocities (``x``, ``xdot`` of shape (m, 2) or 2m numbers).

    It is built from a chain :class:`avservo.Scenario`'s controller side only (the estimate's nominal
    model, what is uncertain and its initial values, gains, bounds, paths, null-space objective);
    the scenario's plant fields are not used by it. ``evaluate`` is a pure function of the
    measurement and given estimates; ``step`` evaluates at the controller's own estimates and
    advances them by one explicit Euler step of length ``dt`` (then clips theta_z into its
    bounds): hold the returned torque over the period. Both return a dict with ``u``, the rates,
    ``qd_r``, ``qdd_r``, ``s``, ``z_hat``, ``x_d``, ``dx``, ``dxd``.
    """

    def __init__(self, scenario: Scenario) -> None:
        if not (isinstance(scenario, Scenario) and scenario.is_chain):
            raise cv._fail("scenario", "an avservo.Scenario of a SerialChain", scenario)
        self._errors: list[BaseException] = []
        d = _run_dict(scenario.copy(), self._errors)
        self._m = len(d["points"])
        self._n = len(d["q0"])
        self._inner = _core_fn("ChainController")(d)

    def _image(self, v: ArrayLike, fld: str) -> list[float]:
        expected = f"{self._m} image points ({self._m} x 2 or {2 * self._m} numbers, px)"
        a = cv.real(v, fld, expected)
        if a.shape == (self._m, 2):
            a = a.reshape(-1)
        return cv.array(a, (2 * self._m,), fld, expected).tolist()

    def _call(self, f: Callable[..., Any], *args: Any) -> dict[str, NDArray[np.float64]]:
        try:
            return f(*args)
        except BaseException as e:
            if self._errors and e is not self._errors[0]:
                raise self._errors.pop(0) from None
            raise

    @property
    def estimates(self) -> dict[str, NDArray[np.float64]]:
        """The current estimates theta_d, theta_k, theta_z."""
        return self._inner.estimates()

    def evaluate(
        self,
        t: float,
        q: ArrayLike,
        qd: ArrayLike,
        x: ArrayLike,
        xdot: ArrayLike,
        theta_d: ArrayLike,
        theta_k: ArrayLike,
        theta_z: ArrayLike,
    ) -> dict[str, NDArray[np.float64]]:
        """Torque and estimate rates at the measurement and the given estimates."""
        return self._call(
            self._inner.evaluate,
            cv.scalar(t, "t"),
            cv.vector(q, self._n, "q"),
            cv.vector(qd, self._n, "qd"),
            self._image(x, "x"),
            self._image(xdot, "xdot"),
            cv.vector(theta_d, None, "theta_d"),
            cv.vector(theta_k, None, "theta_k"),
            cv.vector(theta_z, None, "theta_z"),
        )

    def step(
        self, t: float, q: ArrayLike, qd: ArrayLike, x: ArrayLike, xdot: ArrayLike, dt: float
    ) -> dict[str, NDArray[np.float64]]:
        """Evaluates at the own estimates, then advances them by dt (s)."""
        return self._call(
            self._inner.step,
            cv.scalar(t, "t"),
            cv.vector(q, self._n, "q"),
            cv.vector(qd, self._n, "qd"),
            self._image(x, "x"),
            self._image(xdot, "xdot"),
            cv.scalar(dt, "dt", positive=True),
        )
