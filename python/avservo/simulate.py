"""Running a scenario, and the standalone controller for any other plant."""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _convert as cv
from . import _core
from ._errors import DivergenceError
from .result import SimResult
from .scenario import Scenario

__all__ = ["simulate", "AdaptiveController", "ControlOutput"]


def _result(arrays: dict[str, Any], sc: Scenario, wall: float, controller: str = "paper") -> SimResult:
    return SimResult._from_arrays(arrays, sc, wall, controller)


def _keep_partial(e: BaseException, sc: Scenario, t0: float, controller: str = "paper") -> None:
    """Makes the record dict the core attaches to a run it stopped (``partial`` of a
    DivergenceError, or of the KeyboardInterrupt of Ctrl-C) a :class:`SimResult`."""
    partial = getattr(e, "partial", None)
    if isinstance(partial, Mapping):
        e.partial = _result(dict(partial), sc, time.perf_counter() - t0, controller)  # type: ignore[attr-defined]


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


def _prepare(
    scenario: Any, controller: Any, plant: str, check_stiffness: Any
) -> tuple[Scenario, _Controller]:
    """The one validation pass of a run, before anything else (the stability check, the
    memory estimate, the run): the arguments, a copy of the scenario with every setting
    checked (:meth:`Scenario.validate`; with ``plant="mujoco"`` its sampling first made), and
    the controller resolved against it."""
    if not (isinstance(plant, str) and plant in ("avservo", "mujoco")):
        raise cv._fail("plant", "'avservo' (the built-in plant) or 'mujoco'", plant)
    if not isinstance(scenario, Scenario):
        raise cv._fail("scenario", "an avservo.Scenario (e.g. avservo.paper_scenario())", scenario)
    if not isinstance(check_stiffness, (bool, np.bool_)):
        raise cv._fail("check_stiffness", "True or False", check_stiffness)
    sc = scenario.copy()
    if plant == "mujoco":
        from .mujoco_plant import mujoco_sampling

        sc.sampling = mujoco_sampling(sc)
    sc.validate()
    return sc, _resolve_controller(controller, sc)


def _external_plant(sc: Scenario, plant: str) -> Any:
    """The plant object of ``plant`` for the core's sampled loop (None: avservo's own)."""
    if plant == "avservo":
        return None
    from .mujoco_plant import MujocoPlant

    s = sc.sampling
    assert s is not None
    return MujocoPlant(sc, 1.0 / (float(s.control_rate_hz) * s.substeps))


def _run_sampled(sc: Scenario, ctl: _Controller, plant: str = "avservo", report: Any = None) -> SimResult:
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
    ext = _external_plant(sc, plant)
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
            _explain(e, sc, ctl.given, report)
        _keep_partial(e, sc, t0, name)
        if rendered and isinstance(e, DivergenceError) and e.partial is not None:
            e.partial.detections = e.detections
        raise
    res = _result(arrays, sc, time.perf_counter() - t0, name)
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
    plant: str = "avservo",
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

    ``plant="mujoco"`` drives an independent MuJoCo model of the same arm (or chain) and camera
    instead of avservo's own plant (:class:`avservo.mujoco_plant.MujocoPlant`; needs
    ``pip install mujoco``): the same sampled-data loop, with every controller and every
    sensor and actuator setting of ``scenario.sampling`` (``avservo.Sampling()``, 2 kHz with 2
    MuJoCo steps per period, when it is None), MuJoCo taking ``sampling.substeps`` RK4 steps per
    control period. The stiffness check linearises avservo's own plant and is skipped.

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
    if plant == "mujoco":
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
    from .stiffness import _ADAPT, check_stiffness

    if not check or not (isinstance(controller, str) and controller in _ADAPT):
        return None
    from .memory import check_run

    check_run(sc, every)
    return check_stiffness(sc, controller)


def _explain(e: DivergenceError, sc: Any, controller: Any, report: Any) -> None:
    from .null_space import explain_singular
    from .stiffness import explain_divergence

    if isinstance(controller, str):
        explain_divergence(e, sc, controller, report)
    explain_singular(e, sc)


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
    z_hat: float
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
    a :class:`ControlOutput`.
    """

    def __init__(self, scenario: Any) -> None:
        if not isinstance(scenario, Scenario):
            raise cv._fail("scenario", "an avservo.Scenario", scenario)
        # the first exception of a redundancy callback, re-raised instead of the core's
        self._errors: list[BaseException] = []
        self._chain = scenario.is_chain
        if self._chain:
            from .chain_run import _run_dict
            from .multi import _core_fn

            d = _run_dict(scenario.copy(), self._errors)
            self._n, self._m = len(d["q0"]), len(d["points"])
            self._inner = _core_fn("ChainController")(d)
        else:
            self._n, self._m = 3, 1
            self._inner = _core.Controller(scenario._controller_core())
        est = self._inner.estimates()
        self._sizes = {k: len(est[k]) for k in ("theta_d", "theta_k", "theta_z")}
        m = self._m
        # the expected form of x and xdot, for the errors (built once, not at every call)
        self._image_form = (
            "one image point (2 numbers or 1 x 2, px)"
            if m == 1
            else f"{m} image points ({m} x 2 or {2 * m} numbers, px)"
        )

    def _image(self, v: ArrayLike, fld: str) -> list[float]:
        m, expected = self._m, self._image_form
        a = cv.real(v, fld, expected)
        if a.shape == (m, 2):
            a = a.reshape(-1)
        return cv.array(a, (2 * m,), fld, expected).tolist()

    def _output(self, f: Any, *args: Any) -> ControlOutput:
        try:
            d = f(*args)
        except BaseException as e:
            if self._errors and e is not self._errors[0]:
                raise self._errors.pop(0) from None
            raise
        if not self._chain:
            return ControlOutput(**d)
        img = {k: np.asarray(d[k], dtype=float).reshape(-1, 2) for k in ("x_d", "dx", "dxd")}
        rest = {k: np.asarray(d[k], dtype=float) for k in ControlOutput.__dataclass_fields__ if k not in img}
        return ControlOutput(**rest, **img)

    def _measurement(
        self, t: float, q: ArrayLike, qd: ArrayLike, x: ArrayLike, xdot: ArrayLike
    ) -> tuple[Any, ...]:
        return (
            cv.scalar(t, "t"),
            cv.vector(q, self._n, "q"),
            cv.vector(qd, self._n, "qd"),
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
        """Torque and estimate rates at the measurement and the given estimates."""
        th = {"theta_d": theta_d, "theta_k": theta_k, "theta_z": theta_z}
        return self._output(
            self._inner.evaluate,
            *self._measurement(t, q, qd, x, xdot),
            *(cv.vector(v, self._sizes[k], k) for k, v in th.items()),
        )

    def step(
        self, t: float, q: ArrayLike, qd: ArrayLike, x: ArrayLike, xdot: ArrayLike, dt: float
    ) -> ControlOutput:
        """Evaluates at the own estimates, then advances them by dt (s)."""
        return self._output(
            self._inner.step, *self._measurement(t, q, qd, x, xdot), cv.scalar(dt, "dt", positive=True)
        )
