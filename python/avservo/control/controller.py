"""The paper's controller on its own, for driving any plant at a fixed rate
(:class:`AdaptiveController`), and what one call returns (:class:`ControlOutput`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _convert as cv
from .. import _core
from .._errors import ConfigError
from ..config.scenario import Scenario

__all__ = ["AdaptiveController", "ControlOutput"]


@dataclass
class ControlOutput:
    """One evaluation of the controller: torque u of (20)/(40) (N m), the estimates' rates of
    (21)/(41), (22)/(42), (23)-(24)/(43), qd_r (13)/(36), qdd_r (14), s (15)/(37), z_hat (m), x_d
    (px), the errors dx (px) and dxd (px/s). For the paper's scenario z_hat is a number and the
    image arrays have 2 entries; for a chain scenario of m points z_hat has m entries and the
    image arrays are (m, 2)."""

    u: NDArray[np.float64]
    theta_d_rate: NDArray[np.float64]
    theta_k_rate: NDArray[np.float64]
    theta_z_rate: NDArray[np.float64]
    qd_r: NDArray[np.float64]
    qdd_r: NDArray[np.float64]
    s: NDArray[np.float64]
    z_hat: float | NDArray[np.float64]
    x_d: NDArray[np.float64]
    dx: NDArray[np.float64]
    dxd: NDArray[np.float64]


class AdaptiveController:
    """The paper's adaptive visual tracker, on its own, for driving any plant (a physics engine,
    a real arm) at a fixed rate from measurements: joint angles and velocities, and the m image
    points and their velocities (``x``, ``xdot`` as 2m numbers or (m, 2); the paper's one point
    also as (1, 2), a row of a result's image array).

    It is built from the controller side of a :class:`avservo.Scenario` only (the paper's, or a
    chain's: its nominal model, what is uncertain and its initial values, gains, bounds, paths,
    null-space objective), never the plant's true parameters. ``evaluate`` is a pure function of
    (t, q, qd, x, xdot) and given estimates; ``step`` evaluates at the controller's own
    estimates and advances them by one explicit Euler step of length dt (then clips theta_z_hat
    into its bounds) — hold the returned torque over the period (zero-order hold). Both return
    a :class:`ControlOutput`; ``step_into`` writes the same outputs into the arrays of one made
    once (:meth:`new_output`).

    The arguments go to the core as they are when they are float64 NumPy arrays of the expected
    shape (any strides) with finite entries, and t and dt Python floats (or ``numpy.float64``,
    or ints): a call then does no work in Python (a few microseconds, see
    docs/performance.md). Anything else the package accepts (lists, tuples, integer arrays)
    is converted first, at the cost of a conversion in Python; what it refuses (a wrong shape,
    NaN, a bool, a string, ...) raises :class:`avservo.ConfigError` naming the argument, and
    the estimates stay as they were.
    """

    def __init__(self, scenario: Any) -> None:
        if not isinstance(scenario, Scenario):
            raise cv._fail("scenario", "an avservo.Scenario", scenario)
        # behind a camera (scenario.sampling.camera) the core sizes the image prediction and
        # the composite adaptation for its latency and frame rate at the control period, as the
        # sampled loop does; without one it refuses either setting, naming the gain
        smp = scenario.sampling
        core = None if smp is None else smp._to_core()
        cam = None if core is None else core["camera"]
        timing = None if cam is None else (float(cam["latency"]), float(cam["rate_hz"]))
        period = float("nan") if core is None else 1.0 / float(core["control_rate_hz"])
        self._chain = scenario.is_chain
        if self._chain:
            # a redundancy callback's own exception is re-raised by the core itself
            d = scenario.copy()._run_core()
            self._n, self._m = len(d["q0"]), len(d["points"])
            self._inner = _core.Controller.chain(d, timing, period)
        else:
            self._n, self._m = 3, 1
            self._inner = _core.Controller.paper(scenario._controller_core(), timing, period)
        #: step() reads the held frame's exposure time (the image prediction or the composite
        #: adaptation is on)
        self._frames = bool(self._inner.reads_frame_time)
        est = self._inner.estimates()
        self._sizes = {k: len(est[k]) for k in ("theta_d", "theta_k", "theta_z")}
        m = self._m
        # the expected form of x and xdot, for the errors (built once, not at every call)
        self._image_form = (
            "one image point (2 numbers or 1 x 2, px)"
            if m == 1
            else f"{m} image points ({m} x 2 or {2 * m} numbers, px)"
        )

    # --- the slow path: arguments the core does not read as they are (lists, integer arrays)
    # or refuses (the error names them); the one rule of avservo._convert, then float64 arrays

    def _image(self, v: ArrayLike, fld: str) -> NDArray[np.float64]:
        m, expected = self._m, self._image_form
        a = cv.real(v, fld, expected)
        if a.shape == (m, 2):
            a = a.reshape(-1)
        return np.array(cv.array(a, (2 * m,), fld, expected), dtype=float)

    def _vector(self, v: ArrayLike, n: int, fld: str) -> NDArray[np.float64]:
        return np.array(cv.vector(v, n, fld), dtype=float)

    def _measurement(
        self, t: float, q: ArrayLike, qd: ArrayLike, x: ArrayLike, xdot: ArrayLike
    ) -> tuple[Any, ...]:
        return (
            cv.scalar(t, "t"),
            self._vector(q, self._n, "q"),
            self._vector(qd, self._n, "qd"),
            self._image(x, "x"),
            self._image(xdot, "xdot"),
        )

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
        """Torque and estimate rates at the measurement and the given estimates. With
        ``gains.composite > 0``, the laws (22)-(23) at the composite adaptation's initial gain,
        ``rho(t) diag(L_k, L_z)`` (before it has learnt from a frame)."""
        try:
            return ControlOutput(*self._inner.evaluate(t, q, qd, x, xdot, theta_d, theta_k, theta_z))
        except _core.Unconverted:
            pass
        th = {"theta_d": theta_d, "theta_k": theta_k, "theta_z": theta_z}
        args = (
            *self._measurement(t, q, qd, x, xdot),
            *(self._vector(v, self._sizes[k], k) for k, v in th.items()),
        )
        return ControlOutput(*self._inner.evaluate(*args))

    def step(
        self,
        t: float,
        q: ArrayLike,
        qd: ArrayLike,
        x: ArrayLike,
        xdot: ArrayLike,
        dt: float,
        frame_time: float | None = None,
    ) -> ControlOutput:
        """Evaluates at the own estimates, then advances them by dt (s): one update of the
        controller of :func:`avservo.simulate`'s sampled-data loop, with the same bits.

        Behind a camera (``scenario.sampling.camera``, with ``gains.image_prediction =
        "encoders"`` or ``gains.composite > 0``, what :func:`avservo.design_gains` sets there),
        ``x`` is the camera's held frame, ``frame_time`` (s, required, at most ``t``: the
        controller's clock) the time it was exposed,
        and ``xdot`` the camera's image-velocity estimate. The image prediction carries the
        frame to ``t`` by the estimated image Jacobian times the joints' motion since
        ``frame_time`` (from the ``q`` of earlier calls); the composite adaptation learns from
        each new frame (a new ``frame_time``) and the one before it (docs/loop-design.md).
        Otherwise ``frame_time`` is ignored: ``x`` is the image at ``t``.

        The returned rates are those the step applied (with the composite adaptation, the laws
        with its gain matrix; a new frame's own update of theta_k and theta_z is not a rate).
        """
        if self._frames and frame_time is None:
            raise self._no_frame_time()
        try:
            return ControlOutput(*self._inner.step(t, q, qd, x, xdot, dt, frame_time))
        except _core.Unconverted:
            pass
        args = (*self._measurement(t, q, qd, x, xdot), cv.scalar(dt, "dt", positive=True))
        return ControlOutput(*self._inner.step(*args, self._frame_time(frame_time, args[0])))

    def step_into(
        self,
        out: ControlOutput,
        t: float,
        q: ArrayLike,
        qd: ArrayLike,
        x: ArrayLike,
        xdot: ArrayLike,
        dt: float,
        frame_time: float | None = None,
    ) -> None:
        """:meth:`step`, writing the outputs into ``out`` instead of new arrays: no array is
        made, and nothing is allocated in the core (the call path of a driver at 1 kHz).

        ``out`` is a :class:`ControlOutput` whose arrays have this controller's shapes, float64,
        C-contiguous, writeable and each its own: one from :meth:`new_output` (or from an
        earlier :meth:`step`). Its arrays are overwritten in place at every call (views of them
        see the new values; copy what you keep); the paper's ``z_hat``, a number, is replaced.
        ``out`` is checked before the controller runs: a refused one raises
        :class:`avservo.ConfigError` naming the field (e.g. "out.u"), and, as for every error
        of :meth:`step`, the estimates and ``out`` stay as they were.
        """
        if self._frames and frame_time is None:
            raise self._no_frame_time()
        try:
            self._inner.step_into(out, t, q, qd, x, xdot, dt, frame_time)
            return
        except _core.Unconverted:
            pass
        args = (*self._measurement(t, q, qd, x, xdot), cv.scalar(dt, "dt", positive=True))
        self._inner.step_into(out, *args, self._frame_time(frame_time, args[0]))

    @staticmethod
    def _no_frame_time() -> ConfigError:
        return cv._fail(
            "frame_time",
            "the exposure time (s) of the frame x (the image prediction carries it to t, the "
            "composite adaptation learns from each new frame)",
            None,
        )

    def _frame_time(self, frame_time: Any, t: float) -> float | None:
        if not self._frames:
            return None
        ft = cv.scalar(frame_time, "frame_time")
        if not ft <= t:  # exposed after the step's time: the two clocks disagree
            raise cv._fail(
                "frame_time",
                f"the exposure time (s) of the frame x on the controller's clock, at most t = {t!r}",
                ft,
            )
        return ft

    def new_output(self) -> ControlOutput:
        """A :class:`ControlOutput` of zeros with this controller's shapes, for
        :meth:`step_into`."""
        n, m, sizes = self._n, self._m, self._sizes
        image = (m, 2) if self._chain else (2,)
        return ControlOutput(
            u=np.zeros(n),
            theta_d_rate=np.zeros(sizes["theta_d"]),
            theta_k_rate=np.zeros(sizes["theta_k"]),
            theta_z_rate=np.zeros(sizes["theta_z"]),
            qd_r=np.zeros(n),
            qdd_r=np.zeros(n),
            s=np.zeros(n),
            z_hat=np.zeros(m) if self._chain else 0.0,
            x_d=np.zeros(image),
            dx=np.zeros(image),
            dxd=np.zeros(image),
        )
