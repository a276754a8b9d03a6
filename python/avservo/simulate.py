"""Running a scenario, and the standalone controller for any other plant."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _convert as cv
from . import _core
from ._errors import DivergenceError
from .result import SimResult
from .scenario import Scenario

__all__ = ["simulate", "AdaptiveController", "ControlOutput"]


def _result(arrays: dict[str, Any], sc: Scenario, wall: float) -> SimResult:
    return SimResult(**arrays, scenario=sc, wall_time=wall, truth=sc.truth())


def simulate(scenario: Scenario) -> SimResult:
    """Runs the closed loop of ``scenario`` (RK4 at ``scenario.dt``, the controller evaluated at
    every stage) and returns the recorded arrays.

    Raises :class:`avservo.ConfigError` for a bad value (before running) and
    :class:`avservo.DivergenceError` if the run diverges; its ``partial`` attribute holds the
    steps recorded before. The GIL is released during the run.
    """
    if not isinstance(scenario, Scenario):
        raise cv._fail("scenario", "an avservo.Scenario (e.g. avservo.paper_scenario())", scenario)
    sc = scenario.copy()
    cfg = sc._to_core()
    t0 = time.perf_counter()
    try:
        arrays = _core.simulate(cfg)
    except DivergenceError as e:
        if isinstance(e.partial, dict):
            e.partial = _result(e.partial, sc, time.perf_counter() - t0)
        raise
    return _result(arrays, sc, time.perf_counter() - t0)


@dataclass
class ControlOutput:
    """One evaluation of the controller: torque u of (20) (N m), the estimates' rates of (21),
    (22), (23)-(24), qd_r (13), qdd_r (14), s (15), z_hat (m), x_d (px), the errors dx (px) and
    dxd (px/s)."""

    u: NDArray[np.float64]
    theta_d_rate: NDArray[np.float64]
    theta_k_rate: NDArray[np.float64]
    theta_z_rate: NDArray[np.float64]
    qd_r: NDArray[np.float64]
    qdd_r: NDArray[np.float64]
    s: NDArray[np.float64]
    z_hat: float
    x_d: NDArray[np.float64]
    dx: NDArray[np.float64]
    dxd: NDArray[np.float64]


class AdaptiveController:
    """The paper's adaptive visual tracker, on its own, for driving any plant (a physics engine,
    a real arm) from measurements.

    It knows the gains, the projection bounds, the desired path and its own estimates, never
    the plant's true parameters. ``evaluate`` is a pure function of (t, q, qd, x, xdot) and
    given estimates; ``step`` evaluates at the controller's own estimates and advances them by
    one explicit Euler step of length dt (then clips theta_z_hat into its bounds) — hold the
    returned torque over the period (zero-order hold).
    """

    def __init__(self, scenario: Scenario) -> None:
        if not isinstance(scenario, Scenario):
            raise cv._fail("scenario", "an avservo.Scenario", scenario)
        self._inner = _core.Controller(scenario._controller_core())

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
    ) -> ControlOutput:
        """Torque and estimate rates at the measurement and the given estimates."""
        d = self._inner.evaluate(
            cv.scalar(t, "t"),
            cv.vector(q, 3, "q"),
            cv.vector(qd, 3, "qd"),
            cv.vector(x, 2, "x"),
            cv.vector(xdot, 2, "xdot"),
            cv.vector(theta_d, 10, "theta_d"),
            cv.vector(theta_k, 6, "theta_k"),
            cv.vector(theta_z, 3, "theta_z"),
        )
        return ControlOutput(**d)

    def step(
        self, t: float, q: ArrayLike, qd: ArrayLike, x: ArrayLike, xdot: ArrayLike, dt: float
    ) -> ControlOutput:
        """Evaluates at the own estimates, then advances them by dt (s)."""
        d = self._inner.step(
            cv.scalar(t, "t"),
            cv.vector(q, 3, "q"),
            cv.vector(qd, 3, "qd"),
            cv.vector(x, 2, "x"),
            cv.vector(xdot, 2, "xdot"),
            cv.scalar(dt, "dt", positive=True),
        )
        return ControlOutput(**d)
