"""A scenario's closed loop for the stability verdict and the gain design: :class:`_Loop` (the
loop built once in the core, ``rust/loops/linearise.rs``, and the camera's view of the true arm), and
its short runs: the pilot runs of the continuous-time loop (:func:`_pilot`) and the scenario's
own first steps or seconds (:func:`_own_run`)."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import _core
from .._errors import DivergenceError
from ..config.baselines import ADAPTIVE_VARIANTS

#: The pilot run: this many steps of the scenario, integrated at 1 / PILOT_REFINE of its step.
PILOT_STEPS = 40
PILOT_REFINE = 8
#: Behind a camera the check also runs the scenario's own loop (its sensors, noise seed and
#: actuators: the run's own first seconds, bit for bit) over this many seconds.
FIRST_SECONDS = 1.0


def _lists(d: dict[str, Any]) -> dict[str, Any]:
    return {k: (v.tolist() if hasattr(v, "tolist") else v) for k, v in d.items()}


class _Loop:
    """A scenario's closed loop, the paper's arm or a chain: its state layout, its initial
    state, the true measurement (``measure``: the camera's view of the true arm, which the
    design reads too), the true inertia and its linearisation at a state (``linear``: the
    core's :class:`avservo._core.LinearLoop`, the loop built once and differentiated in Rust,
    see ``rust/loops/linearise.rs``)."""

    n: int
    sizes: tuple[int, int, int]
    x0: NDArray[np.float64]
    adapt: tuple[bool, bool, bool] = (True, True, True)
    tz_bounds: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None
    td_bounds: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None

    def __init__(self, sc: Any, controller: str = "paper", core: Any = None) -> None:
        self.scenario = sc
        self.kind = "chain" if sc.is_chain else "paper"
        self.armature_field = "robot.joints[{i}].armature" if sc.is_chain else "robot.armature[{i}]"
        self._from_core(controller, core)

    def bound_side(self, s: NDArray[np.float64]) -> NDArray[np.float64]:
        """+1 for a theta_z (or, with ``Scenario.theta_d_bounds``, theta_d) component on its
        lower bound, -1 on its upper one, else 0."""
        side = np.zeros(len(s))
        boxes = []
        if self.tz_bounds is not None:
            boxes.append((len(s) - len(self.tz_bounds[0]), self.tz_bounds))
        if self.td_bounds is not None:
            boxes.append((2 * self.n, self.td_bounds))
        for k, (lo, hi) in boxes:
            th = s[k : k + len(lo)]
            tol = 1e-9 * np.maximum(1.0, np.abs(th))
            side[k : k + len(lo)][th <= lo + tol] = 1.0
            side[k : k + len(lo)][th >= hi - tol] = -1.0
        return side

    def split(self, s: NDArray[np.float64]) -> tuple[Any, Any, list[NDArray[np.float64]]]:
        n = self.n
        nd, nk, _ = self.sizes
        th = [s[2 * n : 2 * n + nd], s[2 * n + nd : 2 * n + nd + nk], s[2 * n + nd + nk :]]
        return s[:n], s[n : 2 * n], th

    @property
    def ctl(self) -> Any:
        """The scenario's :class:`avservo.AdaptiveController` (made on first use: the design
        evaluates it at states of its own)."""
        if "_ctl" not in self.__dict__:
            from ..control.controller import AdaptiveController

            self._ctl = AdaptiveController(self.scenario)
        return self._ctl

    def _from_core(self, controller: str, core: Any = None) -> None:
        """Builds the loop in the core once (:class:`avservo._core.LinearLoop`), and reads its
        layout, initial state and depth bounds from it; from ``core``, the scenario's dict as
        its validation made it, when given."""
        self._core_dict = _core_dict(self.scenario, core)
        self._core_loop = _core.LinearLoop(self.kind, self._core_dict)
        n, nd, nk, nz = self._core_loop.layout()
        self.n, self.sizes = n, (nd, nk, nz)
        self.x0 = np.asarray(self._core_loop.x0(), dtype=float)
        lo, hi = self._core_loop.theta_z_bounds()
        self.tz_bounds = (np.asarray(lo, dtype=float), np.asarray(hi, dtype=float))
        box_d = self._core_loop.theta_d_bounds()
        self.td_bounds = None if box_d is None else tuple(np.asarray(v, dtype=float) for v in box_d)
        self.adapt = _ADAPT[controller]

    def core_dict(self, **changes: Any) -> dict[str, Any]:
        """The scenario's dict for the core (its sampling aside), with the top-level entries
        ``changes`` (``dt``, ``duration``) replaced: what converting a copy so changed gives."""
        return {**self._core_dict, **changes}

    def linear(self, s: NDArray[np.float64], t: float, sampled: bool) -> dict[str, Any]:
        """The loop linearised at state ``s`` and time ``t`` (``rust/loops/linearise.rs``): ``a`` =
        df/ds of the vector field, ``jc`` = d[u, rates]/ds, and with ``sampled`` the plant's
        ``jp`` = d[qd, qdd]/d[q, qd, u], the measurement's ``jm`` = d[x, xdot]/d[q, qd] and the
        controller's ``g`` = d[u, rates]/d[q, qd, x, xdot, theta]; ``f0``, ``u0``, ``rates0``,
        ``x0``, ``xdot0`` at ``s``. Depth parameters on a projection bound (``bound_side``) are
        differenced on the inside only. Kept for the last few states asked."""
        s = np.ascontiguousarray(s, dtype=float)
        key = (float(t), s.tobytes(), bool(sampled))
        cache = self.__dict__.setdefault("_linear_cache", {})
        if key not in cache:
            if len(cache) >= 8:
                cache.pop(next(iter(cache)))
            cache[key] = self._core_loop.at(float(t), s, self.bound_side(s), self.adapt, bool(sampled))
        return cache[key]

    def _measurement_model(self) -> None:
        """The arm, camera and points that :meth:`measure` and :meth:`inertia` read (made on
        first use): the chain's core dict, or the paper arm's and camera's."""
        if "_measured" in self.__dict__:
            return
        self._measured = True
        sc = self.scenario
        if self.kind == "paper":
            self.robot = sc.robot._to_core()
            self.camera = sc.camera._to_core()
            return
        from ..models.pinhole import _points_to_core

        self.chain = _lists(sc.robot.to_core())
        cam = sc.camera
        self.rot = np.asarray(cam.rotation, dtype=float)
        self.pos = np.asarray(cam.position, dtype=float)
        self.cam = (float(cam.alpha_x), float(cam.alpha_y), float(cam.u0), float(cam.v0))
        self.pts = _points_to_core(sc.points, sc.robot, "points")

    def measure(self, q: Any, qd: Any) -> tuple[Any, Any]:
        """The true image ``x`` and image velocity ``xdot`` (lists, 2m) at ``q``, ``qd``."""
        self._measurement_model()
        if self.kind == "paper":
            r = _core.arm3_model(self.robot, "forward_kinematics", q.tolist())
            jac = np.asarray(_core.arm3_model(self.robot, "jacobian", q.tolist()))
            rl = np.asarray(r).tolist()
            x = _core.camera_model(self.camera, "project", rl)
            xd = _core.camera_model(self.camera, "image_velocity", rl, (jac @ qd).tolist())
            return np.asarray(x).tolist(), np.asarray(xd).tolist()
        ql = q.tolist()
        fk = np.asarray(_core.chain_fk(self.chain, ql))
        ax, ay, u0, v0 = self.cam
        x, xd = [], []
        for p in self.pts:
            t = fk[p["link"]]
            r = t[:3, :3] @ np.asarray(p["offset"]) + t[:3, 3]
            jac = np.asarray(_core.chain_point_jacobian(self.chain, ql, p["link"], p["offset"]))
            c = self.rot.T @ (r - self.pos)
            cd = self.rot.T @ (jac @ qd)
            x += [ax * c[0] / c[2] + u0, ay * c[1] / c[2] + v0]
            xd += [
                ax * (cd[0] * c[2] - c[0] * cd[2]) / c[2] ** 2,
                ay * (cd[1] * c[2] - c[1] * cd[2]) / c[2] ** 2,
            ]
        return x, xd

    def inertia(self, q: Any) -> NDArray[np.float64]:
        """The true arm's inertia matrix ``M(q)`` (n x n)."""
        self._measurement_model()
        if self.kind == "paper":
            return np.asarray(_core.arm3_model(self.robot, "inertia", list(q)))
        return np.asarray(_core.chain_inertia(self.chain, list(q)))


#: Which adaptation laws each variant runs, as (dynamics, kinematics, depth) flags for the core.
_ADAPT = {k: (v["dynamics"], v["kinematics"], v["depth"]) for k, v in ADAPTIVE_VARIANTS.items()}


def _core_dict(sc: Any, core: Any = None) -> dict[str, Any]:
    """The scenario's dict for the core's continuous-time loop and its runs (the sampling is
    not part of it: a sampled run takes it separately); a copy of ``core`` when given
    (:meth:`avservo.Scenario._run_core`)."""
    return sc._run_core(core=core)


def _first_steps(sc: Any, controller: str, step: float, lp: _Loop | None = None) -> float | None:
    """The time the scenario's own loop diverges at within its first PILOT_STEPS steps (None
    if it does not)."""
    e = _own_run(sc, controller, PILOT_STEPS * step, lp)
    return None if e is None else float(e.t)


def _own_run(sc: Any, controller: str, duration: float, lp: _Loop | None = None) -> DivergenceError | None:
    """The divergence of the scenario's own loop (its loop, sensors, noise seed and actuators)
    within its first ``duration`` s, or None; from the core dict of ``lp`` (the loop of ``sc``)
    when given."""
    from ..config.baselines import ADAPTIVE_VARIANTS

    span = min(float(sc.duration), duration)
    d = {**(_core_dict(sc) if lp is None else lp._core_dict), "duration": span}
    try:
        if sc.sampling is None:
            _core.chain_simulate(d, 1) if sc.is_chain else _core.simulate(d)
        else:
            run = _core.chain_simulate_sampled if sc.is_chain else _core.simulate_sampled
            run(d, sc.sampling._to_core(), ADAPTIVE_VARIANTS[controller])
    except DivergenceError as e:
        return e
    return None


def _pilot(
    sc: Any, lp: _Loop, fine: float, duration: float, chain: bool
) -> tuple[list[tuple[float, Any]], str, float | None]:
    """States along ``duration`` s of the continuous-time loop integrated at step ``fine`` (a
    few of them, spread out), a note, and the time it diverged at (or None). Kept on ``lp``:
    the stiffness verdict and the loop-aware verdict read the same pilot."""
    memo = lp.__dict__.setdefault("_pilots", {})
    key = (float(fine), float(duration))
    if key not in memo:
        memo[key] = _pilot_run(sc, lp, fine, duration, chain)
    return memo[key]


def _pilot_run(
    sc: Any, lp: _Loop, fine: float, duration: float, chain: bool
) -> tuple[list[tuple[float, Any]], str, float | None]:
    d = lp.core_dict(dt=float(fine), duration=float(duration))
    note = f"a pilot run of {float(duration):g} s at dt = {fine:.3g} s"
    diverged = None
    try:
        out = _core.chain_simulate(d, 1) if chain else _core.simulate(d)
    except DivergenceError as e:
        out = e.partial if isinstance(e.partial, dict) else None
        note += f" diverges at t = {e.t:.4g} s ({e.cause})"
        diverged = float(e.t)
        if out is None:
            return [], note, diverged
    t = np.asarray(out["t"], dtype=float)
    rows = len(t)
    if rows < 2:
        return [], note, diverged
    if diverged is not None:  # states near the blow-up say nothing about the step
        rows = int(np.searchsorted(t, 0.5 * diverged, side="right"))
        if rows < 2:
            return [], note, diverged
    pick = sorted({int(round(f * (rows - 1))) for f in (0.05, 0.25, 1.0)} - {0})
    keys = ("q", "qd", "theta_d", "theta_k", "theta_z")
    states = []
    for i in pick:
        st = np.concatenate([np.asarray(out[k][i], dtype=float).ravel() for k in keys])
        if len(st) == len(lp.x0) and np.all(np.isfinite(st)):
            states.append((float(t[i]), st))
    return states, note, diverged


def _first_seconds(sc: Any) -> float:
    """How long the check runs the scenario's own loop: :data:`FIRST_SECONDS`, after the end of
    its gains' ramp (``gains.ramp``) when they have one."""
    ramp = getattr(sc.gains, "ramp", None)
    return FIRST_SECONDS + (0.0 if ramp is None else float(ramp[1]))
