"""How stiff is a closed loop, and can its integrator (or its control period) hold it?

The paper's controller is a continuous-time law. Its fastest closed-loop mode comes from the
damping terms of (20)/(40), ``M^-1 (Jhat' Zhat^-1 Kv Z^-1 J + K_s)``. That mode is large when
a joint is light (a URDF wrist carries no rotor inertia) or the gains are high. Fast
adaptation makes a fast mode too, in the loop from the estimates to the joint velocities.
Classical RK4 at step h keeps a mode lambda only while ``h lambda`` lies in its stability
region: on the real axis ``|h lambda| < 2.785``, on the imaginary axis ``< 2.828``. A
zero-order hold with the explicit Euler adaptation of the sampled-data loop keeps it only
while roughly ``|T lambda| < 2``. Outside, the run diverges in its first steps, and the message
names whatever broke first (often a depth estimate).

:func:`stiffness` measures this before a run:

1. **Linearise.** The closed loop (the true plant, its camera, the scenario's controller) is
   linearised numerically at the initial state, by central differences of its vector field, in
   the core (``rust/linearise.rs``: the loop RK4 integrates, built once per check).
   The state is ``[q, qd, theta_d, theta_k, theta_z]``, so the adaptation loops count too. A
   depth parameter held on a bound by the projection (24) is differenced on the inside only.
2. **Compare.** Every eigenvalue is compared with the stability region. For RK4, ``h |lambda|``
   is measured against the region's boundary along lambda's direction (``ratio`` >= 1 is
   outside). For the sampled-data loop, it is the spectral radius of the linearised period
   map: the zero-order hold of the plant, explicit Euler of the estimates, and the encoders'
   velocity filter when set. Its critical period is found by bisection.
3. **Pilot runs,** when the ratio at t = 0 is below 100. A linear verdict at t = 0 is not
   the whole story: the dynamic estimates can stiffen the loop within milliseconds, and the
   projection can freeze an adaptation mode. So up to three short runs of the first 40 steps
   follow:
   - the scenario's own loop, at its own step;
   - when the ratio at t = 0 is at least 1/3, when those steps diverge, or behind a camera:
     the continuous-time loop at a step that puts the t = 0 mode at half the limit; the loop
     is also linearised at three of its states (2, 10 and 40 steps in) when the ratio is at
     least 1/3;
   - if that run diverges, a second one at a quarter of its step, to tell a divergence the
     step causes from one the loop has at any step.

The verdict (``StiffnessReport.stiff``) is that the step is too long. That holds when the
scenario's own first steps diverge and the finely integrated loop does not (or only more
than twice as late). It also holds when the ratio reaches 1 (0.95 for a zero-order hold)
and the finely integrated loop does not diverge. :func:`avservo.simulate` runs :func:`check_stiffness` first
(``check_stiffness=False`` skips it). A stiff verdict raises :class:`avservo.ConfigError`
naming the mode, the limit and the knobs. Behind a camera sensor the check goes on with the
sampled-data loop as the discrete-time system it is (:func:`loop_verdict`,
:mod:`avservo.loop_model`: frames in flight, the hold, the velocity filter, the encoders,
torque limits binding at t = 0), linearised at t = 0 and along the pilot run, and refuses a
loop with a growing fast mode, naming the camera's rate, latency and filter.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import _core
from ._blas import single_threaded_blas
from ._errors import ConfigError, DivergenceError
from ._strict import strict

__all__ = [
    "StiffnessReport",
    "stiffness",
    "check_stiffness",
    "explain_divergence",
    "RK4_REAL_LIMIT",
    "ZOH_REAL_LIMIT",
]

#: RK4 is stable for real negative h lambda down to -2.7853.
RK4_REAL_LIMIT = 2.785293563405282
#: A zero-order hold with explicit Euler keeps a real mode up to T lambda = 2.
ZOH_REAL_LIMIT = 2.0

#: The pilot run: this many steps of the scenario, integrated at 1 / PILOT_REFINE of its step.
PILOT_STEPS = 40
PILOT_REFINE = 8
#: The loop is linearised along the pilot runs when the mode at t = 0 is above this fraction
#: of the limit; the pilots run when it is below PILOT_MAX times it (beyond, the verdict
#: needs none).
PILOT_FROM = 1.0 / 3.0
PILOT_MAX = 100.0
#: The verdict: stiff when the ratio reaches this (RK4), resp. this (zero-order hold: a 5 %
#: margin, chosen on 200 random arms, scripts/stiffness_study.py; the paper's gains need 10 %).
RK4_VERDICT = 1.0
ZOH_VERDICT = 0.95


def _lists(d: dict[str, Any]) -> dict[str, Any]:
    return {k: (v.tolist() if hasattr(v, "tolist") else v) for k, v in d.items()}


# ------------------------------------------------------------------------- stability regions


def _rk4(z: Any) -> Any:
    return 1 + z + z * z / 2 + z**3 / 6 + z**4 / 24


@functools.lru_cache(maxsize=4096)
def rk4_boundary(angle: float) -> float:
    """Distance from 0 to the boundary of RK4's stability region along ``exp(i angle)`` (for a
    direction in the closed left half plane; on the imaginary axis 2 sqrt 2). Remembered per
    angle: every real mode has the angle pi."""
    d = complex(math.cos(angle), math.sin(angle))
    if d.real > 0:
        d = complex(0.0, math.copysign(1.0, d.imag) if d.imag else 1.0)
    rs = np.linspace(1e-3, 3.2, 801)
    out = np.abs(_rk4(rs * d)) > 1.0 + 1e-12
    if not out.any():  # pragma: no cover - the region is bounded
        return float("inf")
    k = int(np.argmax(out))
    lo, hi = (rs[k - 1] if k else 0.0), rs[k]
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        if abs(_rk4(mid * d)) > 1.0 + 1e-12:
            hi = mid
        else:
            lo = mid
    return float(lo)


def rk4_ratio(h_lambda: complex) -> float:
    """``|h lambda|`` relative to the RK4 boundary along its direction (>= 1: outside). A mode
    with a positive real part counts by its imaginary part only (the integrator's own
    instability, not the loop's)."""
    z = complex(h_lambda)
    if z.real >= 0:
        return abs(z.imag) / (2.0 * math.sqrt(2.0))
    return abs(z) / rk4_boundary(math.atan2(z.imag, z.real))


def _expm(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """Matrix exponential by scaling and squaring of a degree-16 Taylor series."""
    nrm = float(np.abs(a).sum(axis=1).max()) if a.size else 0.0
    s = max(0, int(math.ceil(math.log2(nrm))) + 1) if nrm > 0.5 else 0
    b = a / 2.0**s
    out = np.eye(a.shape[0])
    term = np.eye(a.shape[0])
    for k in range(1, 17):
        term = term @ b / k
        out = out + term
    for _ in range(s):
        out = out @ out
    return out


# ------------------------------------------------------------------------- closed-loop models


class _Loop:
    """A scenario's closed loop: its state layout, its initial state, the true measurement
    (``measure``: the camera's view of the true arm, which the design reads too) and its
    linearisation at a state (``linear``: the core's :class:`avservo._core.LinearLoop`, the
    loop built once and differentiated in Rust, see ``rust/linearise.rs``)."""

    n: int
    sizes: tuple[int, int, int]
    x0: NDArray[np.float64]
    adapt: tuple[bool, bool, bool] = (True, True, True)
    armature_field: str = "robot.joints[{i}].armature"
    kind: str = "chain"

    def measure(self, q: NDArray[np.float64], qd: NDArray[np.float64]) -> tuple[Any, Any]:
        raise NotImplementedError

    tz_bounds: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None

    def bound_side(self, s: NDArray[np.float64]) -> NDArray[np.float64]:
        """+1 for a theta_z component on its lower bound, -1 on its upper one, else 0."""
        side = np.zeros(len(s))
        if self.tz_bounds is None:
            return side
        lo, hi = self.tz_bounds
        k = len(s) - len(lo)
        tz = s[k:]
        tol = 1e-9 * np.maximum(1.0, np.abs(tz))
        side[k:][tz <= lo + tol] = 1.0
        side[k:][tz >= hi - tol] = -1.0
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
            from .control.controller import AdaptiveController

            self._ctl = AdaptiveController(self.scenario)
        return self._ctl

    def _from_core(self, controller: str) -> None:
        """Builds the loop in the core once (:class:`avservo._core.LinearLoop`), and reads its
        layout, initial state and depth bounds from it."""
        self._core_dict = _core_dict(self.scenario)
        self._core_loop = _core.LinearLoop(self.kind, self._core_dict)
        n, nd, nk, nz = self._core_loop.layout()
        self.n, self.sizes = n, (nd, nk, nz)
        self.x0 = np.asarray(self._core_loop.x0(), dtype=float)
        lo, hi = self._core_loop.theta_z_bounds()
        self.tz_bounds = (np.asarray(lo, dtype=float), np.asarray(hi, dtype=float))
        self.adapt = _ADAPT[controller]

    def core_dict(self, **changes: Any) -> dict[str, Any]:
        """The scenario's dict for the core (its sampling aside), with the top-level entries
        ``changes`` (``dt``, ``duration``) replaced: what converting a copy so changed gives."""
        return {**self._core_dict, **changes}

    def linear(self, s: NDArray[np.float64], t: float, sampled: bool) -> dict[str, Any]:
        """The loop linearised at state ``s`` and time ``t`` (``rust/linearise.rs``): ``a`` =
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


class _ChainLoop(_Loop):
    def __init__(self, sc: Any, controller: str = "paper") -> None:
        self.scenario = sc
        self._from_core(controller)

    def _measurement_model(self) -> None:
        """The chain, camera and points that :meth:`measure` reads (made on first use)."""
        from .models.pinhole import _points_to_core

        sc = self.scenario
        self.chain = _lists(sc.robot.to_core())
        cam = sc.camera
        self.rot = np.asarray(cam.rotation, dtype=float)
        self.pos = np.asarray(cam.position, dtype=float)
        self.cam = (float(cam.alpha_x), float(cam.alpha_y), float(cam.u0), float(cam.v0))
        self.pts = _points_to_core(sc.points, sc.robot, "points")

    def measure(self, q: Any, qd: Any) -> tuple[Any, Any]:
        if "pts" not in self.__dict__:
            self._measurement_model()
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
        if "pts" not in self.__dict__:
            self._measurement_model()
        return np.asarray(_core.chain_inertia(self.chain, list(q)))


class _PaperLoop(_Loop):
    armature_field = "robot.armature[{i}]"
    kind = "paper"

    def __init__(self, sc: Any, controller: str = "paper") -> None:
        self.scenario = sc
        self.robot = sc.robot._to_core()
        self.camera = sc.camera._to_core()
        self._from_core(controller)

    def measure(self, q: Any, qd: Any) -> tuple[Any, Any]:
        r = _core.arm3_model(self.robot, "forward_kinematics", q.tolist())
        jac = np.asarray(_core.arm3_model(self.robot, "jacobian", q.tolist()))
        rl = np.asarray(r).tolist()
        x = _core.camera_model(self.camera, "project", rl)
        xd = _core.camera_model(self.camera, "image_velocity", rl, (jac @ qd).tolist())
        return np.asarray(x).tolist(), np.asarray(xd).tolist()

    def inertia(self, q: Any) -> NDArray[np.float64]:
        return np.asarray(_core.arm3_model(self.robot, "inertia", list(q)))


_ADAPT = {
    "paper": (True, True, True),
    "no_adaptation": (False, False, False),
    "fixed_depth": (True, True, False),
}


def _core_dict(sc: Any) -> dict[str, Any]:
    """The scenario's dict for the core's continuous-time loop and its runs (the sampling is
    not part of it: a sampled run takes it separately)."""
    return sc._run_core()


def _loop(sc: Any, controller: str = "paper") -> _Loop:
    return _ChainLoop(sc, controller) if sc.is_chain else _PaperLoop(sc, controller)


# ------------------------------------------------------------------------------- the report


@dataclass
class StiffnessReport:
    """The verdict of :func:`stiffness`.

    ``mode`` is the closed-loop eigenvalue (1/s) nearest the limit (largest ``ratio``), found
    at time ``t`` (0, or a state of the pilot run); ``limit`` (1/s) is the largest ``|lambda|``
    the integrator (``kind`` "rk4", step ``step`` = dt) or the sampled-data loop (``kind``
    "zoh", ``step`` = the control period) keeps stable along that mode's direction; ``ratio`` =
    |mode| / limit (>= 1: the run will diverge). ``fastest`` is the largest |eigenvalue| at
    t = 0. ``critical_step`` is the largest dt (or control period) that keeps every examined
    mode stable. ``block`` says where the mode's eigenvector lives ("joints", "theta_d",
    "theta_k", "theta_z"), ``joint`` its dominant joint."""

    ratio: float
    mode: complex
    limit: float
    kind: str
    step: float
    t: float
    fastest: float
    critical_step: float
    block: str
    joint: int
    armature_field: str = "robot.joints[{i}].armature"
    chain: bool = True
    eigenvalues: NDArray[np.complex128] = field(default_factory=lambda: np.zeros(0, complex))
    pilot: str = "not run"
    #: The step of the fine pilot run (None when the pilots did not run), and whether the
    #: pilots showed that a step the linear analysis allows diverges (the suggested step is
    #: then at most ``pilot_step``).
    pilot_step: float | None = None
    pilot_proven: bool = False
    #: The time (s) the loop diverges at whatever the step: two pilot runs that resolve the
    #: fastest mode, the second at a quarter of the first one's step, diverge at about the
    #: same time. None otherwise.
    pilot_diverged: float | None = None
    #: The time (s) the scenario's own loop diverged at within its first PILOT_STEPS steps.
    first_steps_diverged: float | None = None

    @property
    def threshold(self) -> float:
        return RK4_VERDICT if self.kind == "rk4" else ZOH_VERDICT

    #: The sampled-data loop has a camera sensor (its frames, latency and filter are not part
    #: of the linear model, and they, not the period, may make the first steps diverge).
    camera: bool = False
    #: The check left the run of the scenario's own first seconds behind its camera to the
    #: caller (:func:`avservo.simulate` runs them anyway, see :func:`refuse_early_divergence`).
    early_run_deferred: bool = False

    @property
    def stiff(self) -> bool:
        """The run will diverge because its step (or control period) is too long for its
        fastest mode. When the pilots ran: the first steps at the scenario's step diverge and
        the loop itself does not (``pilot_diverged`` None) or only more than twice as late; or
        they do not diverge, ``ratio >= threshold`` and the loop itself does not diverge.
        Otherwise: ``ratio >= threshold``."""
        c, f = self.first_steps_diverged, self.pilot_diverged
        if c is not None and not self.camera:
            return f is None or c < 0.5 * f
        return self.ratio >= self.threshold and f is None

    def describe(self) -> str:
        lam = self.mode
        tau = 1e3 / abs(lam) if abs(lam) > 0 else float("inf")
        where = "t = 0" if self.t == 0 else f"t = {self.t:.4g} s of a pilot run"
        integ = (
            f"RK4 at dt = {self.step:g} s"
            if self.kind == "rk4"
            else f"a zero-order hold at a control period of {self.step:g} s"
        )
        out = (
            f"fastest closed-loop mode {abs(lam):.4g} 1/s (time constant {tau:.3g} ms, "
            f"lambda = {lam.real:.4g}{lam.imag:+.4g}i at {where}, mostly {self.block}, joint {self.joint}) "
            f"against a limit of {self.limit:.4g} 1/s for {integ} (ratio {self.ratio:.3g})"
        )
        if self.first_steps_diverged is not None and self.stiff:
            out += (
                f"; the first steps diverge at t = {self.first_steps_diverged:.4g} s, at dt = "
                f"{self.pilot_step:.3g} s they do not"
            )
        return out

    def suggested_step(self) -> float:
        """A step (or control period) the check passes: 0.8 (0.7 for the control period) of the
        critical one, and no longer than the fine pilot's when the linear analysis alone did
        not see the divergence."""
        h = (0.8 if self.kind == "rk4" else 0.7) * self.critical_step
        if self.pilot_proven and self.pilot_step is not None:
            h = min(h, self.pilot_step)
        return h

    def knobs(self) -> str:
        arm = self.armature_field.format(i=self.joint)
        if self.kind == "rk4":
            step = f"dt <= {self.suggested_step():.3g} s"
        else:
            step = f"sampling.control_rate_hz >= {1.0 / self.suggested_step():.4g}"
        gains = {
            "joints": "gains.kv, gains.k_s or gains.kp",
            "theta_d": "gains.l_d",
            "theta_k": "gains.l_k",
            "theta_z": "gains.l_z",
        }[self.block]
        design = " (avservo.design_gains(sc) designs them for the loop)"
        if self.block == "joints":
            fixes = f"add reflected rotor inertia ({arm}), lower {gains}{design}, or use {step}"
        else:
            fixes = f"lower {gains}{design}, add reflected rotor inertia ({arm}), or use {step}"
        return f"{fixes}; simulate(sc, check_stiffness=False) runs anyway"


def _blocks(lp: _Loop, v: NDArray[np.complex128]) -> tuple[str, int]:
    n = lp.n
    nd, nk, _ = lp.sizes
    a = np.abs(v) / max(float(np.abs(v).max()), 1e-300)
    parts = {
        "joints": a[: 2 * n],
        "theta_d": a[2 * n : 2 * n + nd],
        "theta_k": a[2 * n + nd : 2 * n + nd + nk],
        "theta_z": a[2 * n + nd + nk :],
    }
    block = max(parts, key=lambda k: float(parts[k].max()) if len(parts[k]) else -1.0)
    j = int(np.argmax(np.maximum(a[:n], a[n : 2 * n])))
    return block, j


class _Linear:
    """The linearised loop at one state: continuous A, and the pieces of the sampled one."""

    def __init__(self, lp: _Loop, s: NDArray[np.float64], t: float, sampled: bool, encoders: Any) -> None:
        self.lp, self.s, self.t = lp, s, t
        self.side = lp.bound_side(s)
        d = lp.linear(s, t, sampled)
        self.a = np.array(d["a"])
        self.frozen = np.flatnonzero((self.side != 0) & (d["f0"] == 0.0))
        self.a[self.frozen] = 0.0  # a depth parameter held on its bound by the projection
        self.ev, self.vec = np.linalg.eig(self.a)
        self.sampled = sampled
        if sampled:
            n = lp.n
            self.ap, self.bp = d["jp"][:, : 2 * n], d["jp"][:, 2 * n :]
            jc = np.array(d["jc"])
            jc[n + self.frozen - 2 * n] = 0.0
            self.ku, self.kr = jc[:n], jc[n:]
            self.filter = None
            if encoders is not None:
                self.filter = float(encoders.velocity_cutoff_hz)

    def zoh_radius(self, period: float) -> float:
        """Spectral radius of the linearised period map over its fast eigenvalues (> 1: the
        sampling destabilises the loop)."""
        n = self.lp.n
        nx = 2 * n
        ntheta = len(self.s) - nx
        m = np.zeros((nx + n, nx + n))
        m[:nx, :nx] = self.ap * period
        m[:nx, nx:] = self.bp * period
        e = _expm(m)
        phi, gam = e[:nx, :nx], e[:nx, nx:]
        kx, kt = self.ku[:, :nx], self.ku[:, nx:]
        rx, rt = self.kr[:, :nx], self.kr[:, nx:]
        if self.filter is None:
            big = np.zeros((nx + ntheta, nx + ntheta))
            big[:nx, :nx] = phi + gam @ kx
            big[:nx, nx:] = gam @ kt
            big[nx:, :nx] = period * rx
            big[nx:, nx:] = np.eye(ntheta) + period * rt
        else:
            # state [q, qd, theta, q_prev, v_prev]; measured qd = (1 - a) v_prev + a (q - q_prev) / T
            a = 1.0 if math.isinf(self.filter) else 1.0 - math.exp(-2 * math.pi * self.filter * period)
            dim = nx + ntheta + 2 * n
            meas = np.zeros((nx + ntheta, dim))  # [q, qd_meas, theta] as a function of the state
            meas[:n, :n] = np.eye(n)
            meas[n:nx, :n] = a / period * np.eye(n)
            meas[n:nx, nx + ntheta : nx + ntheta + n] = -a / period * np.eye(n)
            meas[n:nx, nx + ntheta + n :] = (1 - a) * np.eye(n)
            meas[nx:, nx : nx + ntheta] = np.eye(ntheta)
            ku = self.ku @ meas
            kr = self.kr @ meas
            big = np.zeros((dim, dim))
            big[:nx, :nx] = phi
            big[:nx] += gam @ ku
            big[nx : nx + ntheta, nx : nx + ntheta] = np.eye(ntheta)
            big[nx : nx + ntheta] += period * kr
            big[nx + ntheta : nx + ntheta + n, :n] = np.eye(n)
            big[nx + ntheta + n :] = meas[n:nx]
        # a slow mode (|mu - 1| < 1/2: |lambda T| small) that grows is the loop's own transient
        # (e.g. the arm sagging before the dynamics are learnt), not the sampling's doing
        mu = np.linalg.eigvals(big)
        fast = np.abs(mu - 1.0) >= 0.5
        return float(np.abs(mu[fast]).max()) if fast.any() else 0.0

    def zoh_critical(self, period: float) -> float:
        """The largest control period (s) that keeps the linearised period map stable."""
        tol = 1.0 + 1e-3
        if self.zoh_radius(period) <= tol:
            lo, hi = period, period
            while self.zoh_radius(hi) <= tol and hi < 1e3 * period:
                lo, hi = hi, hi * 2.0
        else:
            lo, hi = period, period
            while self.zoh_radius(lo) > tol and lo > 1e-6 * period:
                lo, hi = lo / 2.0, lo
        for _ in range(14):  # lo and hi are a factor 2 apart: 14 halvings give 4e-5 relative
            mid = math.sqrt(lo * hi)
            if self.zoh_radius(mid) <= tol:
                lo = mid
            else:
                hi = mid
        return lo


def _rk4_worst(ev: NDArray[np.complex128], h: float) -> tuple[float, int]:
    # only the largest eigenvalues can be outside; test those
    order = np.argsort(-np.abs(ev))[:12]
    best, k = -1.0, 0
    for i in order:
        r = rk4_ratio(h * ev[i])
        if r > best:
            best, k = r, int(i)
    return best, k


def _verdict(lin: _Linear, kind: str, step: float) -> tuple[float, int, float]:
    """(ratio, index of the limiting eigenvalue, critical step) at one linearisation."""
    if kind == "rk4":
        r, k = _rk4_worst(lin.ev, step)
        return r, k, step / r if r > 0 else float("inf")
    crit = lin.zoh_critical(step)
    k = int(np.argmax(np.abs(lin.ev)))
    return step / crit, k, crit


@single_threaded_blas
def stiffness(scenario: Any, controller: str = "paper", pilot: bool | None = None) -> StiffnessReport:
    """The stiffness verdict of a scenario (see the module docs): a :class:`StiffnessReport`.

    ``pilot`` None runs the pilot runs when the mode at t = 0 is below :data:`PILOT_MAX`
    times the limit, and linearises along them when it is above :data:`PILOT_FROM` of it;
    True always does both, False neither."""
    _checked(scenario)
    return _stiffness(scenario, controller, pilot, None)


def _stiffness(scenario: Any, controller: str, pilot: bool | None, lp: _Loop | None) -> StiffnessReport:
    """:func:`stiffness` of a validated scenario, on its loop ``lp`` when given (a check that
    goes on to :func:`loop_verdict` shares the loop, its linearisations and its pilot run)."""
    sampled = scenario.sampling is not None
    if sampled:
        kind, step = "zoh", 1.0 / float(scenario.sampling.control_rate_hz)
    else:
        kind, step = "rk4", float(scenario.dt)
    if controller not in _ADAPT:
        raise ConfigError(
            f"invalid controller: expected one of {sorted(_ADAPT)} (the stiffness check covers the "
            f"paper's controller and its variants), got {controller!r}",
            "controller",
        )
    chain = scenario.is_chain
    lp = _loop(scenario, controller) if lp is None else lp
    encoders = scenario.sampling.encoders if sampled else None
    lin0 = _Linear(lp, lp.x0, 0.0, sampled, encoders)
    fastest = float(np.abs(lin0.ev).max())
    best = (*_verdict(lin0, kind, step), lin0)
    ratio0 = best[0]
    threshold = RK4_VERDICT if kind == "rk4" else ZOH_VERDICT
    note, fine_div, coarse_div, fine, proven = "not run", None, None, None, False
    if pilot or (pilot is None and ratio0 < PILOT_MAX):
        camera = sampled and scenario.sampling.camera is not None
        coarse_div = _first_steps(scenario, controller, step, lp)
        # the fine pilot decides the verdict when the first steps diverge or the mode at t = 0
        # is near the limit (its states are then linearised); behind a camera the loop-aware
        # verdict reads its states. Otherwise it could not change the verdict.
        states: list[tuple[float, Any]] = []
        if pilot or ratio0 >= PILOT_FROM or coarse_div is not None or camera:
            # the fine pilot resolves the fastest mode at t = 0: at most half the limit at its step
            fine = step * min(1.0 / PILOT_REFINE, 0.5 / max(ratio0, 1e-300))
            window = min(float(scenario.duration), PILOT_STEPS * step)
            states, note, fine_div = _pilot(scenario, lp, fine, window, chain)
            if fine_div is not None:
                # does the divergence stay put when the step shrinks again? then the loop itself
                # diverges there, whatever the step
                finer = fine / 4.0
                again = min(window, 2.0 * fine_div + 2.0 * fine)
                states2, note2, f2 = _pilot(scenario, lp, finer, again, chain)
                note += "; " + note2
                if f2 is None or abs(f2 - fine_div) > 0.25 * fine_div + 2.0 * fine:
                    fine_div, fine, proven = None, finer, True
                    states = states2
                else:
                    fine_div = f2
        else:
            note = (
                f"not run: the fastest mode at t = 0 is below {PILOT_FROM:.2g} of the limit and the "
                f"first {PILOT_STEPS} steps do not diverge"
            )
        if coarse_div is not None:
            note += f"; the first {PILOT_STEPS} steps at {step:g} s diverge at t = {coarse_div:.4g} s"
            proven = proven or (ratio0 < threshold and not camera)
        # the loop can stiffen within milliseconds (the dynamic estimates): linearise along the
        # pilot too when the mode at t = 0 is already within a factor 1 / PILOT_FROM of the limit
        for t, st in states if (pilot or ratio0 >= PILOT_FROM) else []:
            lin = _Linear(lp, st, t, sampled, encoders)
            v = _verdict(lin, kind, step)
            if v[0] > best[0]:
                best = (*v, lin)
        if ratio0 >= threshold:  # the message names the mode at t = 0, the step the worst one
            worst = best[2]
            best = (*_verdict(lin0, kind, step)[:2], worst, lin0)
    ratio, k, crit, lin = best
    lam = complex(lin.ev[k])
    block, joint = _blocks(lp, lin.vec[:, k])
    return StiffnessReport(
        ratio=float(ratio),
        mode=lam,
        limit=abs(lam) / ratio if ratio > 0 else float("inf"),
        kind=kind,
        step=step,
        t=float(lin.t),
        fastest=fastest,
        critical_step=float(crit),
        block=block,
        joint=joint,
        armature_field=lp.armature_field,
        chain=chain,
        eigenvalues=lin0.ev,
        pilot=note,
        pilot_step=fine,
        pilot_proven=proven,
        pilot_diverged=fine_div,
        first_steps_diverged=coarse_div,
        camera=sampled and scenario.sampling.camera is not None,
    )


def _first_steps(sc: Any, controller: str, step: float, lp: _Loop | None = None) -> float | None:
    """The time the scenario's own loop diverges at within its first PILOT_STEPS steps (None
    if it does not)."""
    e = _own_run(sc, controller, PILOT_STEPS * step, lp)
    return None if e is None else float(e.t)


def _own_run(sc: Any, controller: str, duration: float, lp: _Loop | None = None) -> DivergenceError | None:
    """The divergence of the scenario's own loop (its loop, sensors, noise seed and actuators)
    within its first ``duration`` s, or None; from the core dict of ``lp`` (the loop of ``sc``)
    when given."""
    from .config.baselines import ADAPTIVE_VARIANTS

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


@single_threaded_blas
def check_stiffness(scenario: Any, controller: str = "paper") -> StiffnessReport:
    """Raises :class:`avservo.ConfigError` when :func:`stiffness` says the run will diverge
    because of its step (``StiffnessReport.stiff``), or, behind a camera sensor, when the
    sampled-data loop with its frames, latency and filters has a growing fast mode
    (:func:`loop_verdict`), or when the scenario's own first :data:`FIRST_SECONDS` behind the
    camera diverge; returns the report otherwise."""
    _checked(scenario)
    return _check(scenario, controller, own_run=True)


def _check(scenario: Any, controller: str, own_run: bool) -> StiffnessReport:
    """:func:`check_stiffness`; ``own_run`` False leaves the run of the scenario's own first
    seconds behind a camera to the caller, which runs the scenario anyway
    (:func:`avservo.simulate`: a divergence there is refused as this check would,
    :func:`refuse_early_divergence`), and marks the report so (``early_run_deferred``). The
    scenario is validated (:func:`_checked`)."""
    if controller not in _ADAPT:
        return stiffness(scenario, controller)  # refuses by field
    lp = _loop(scenario, controller)
    rep = _stiffness(scenario, controller, None, lp)
    if rep.stiff:
        fld = "dt" if rep.kind == "rk4" else "sampling.control_rate_hz"
        raise ConfigError(
            f"invalid {fld}: the closed loop is too stiff for it: {rep.describe()}. To fix it: {rep.knobs()}",
            fld,
            "a step inside the stability region of the fastest closed-loop mode",
        )
    if rep.camera and not _rendered(scenario):
        mode = _loop_verdict(scenario, None, 1.0, 0.0, controller, True, lp)
        early = None
        if mode is None and own_run:
            early = _own_run(scenario, controller, _first_seconds(scenario), lp)
        elif mode is None:
            rep.early_run_deferred = True
        if mode is not None or early is not None:
            raise ConfigError(
                f"invalid gains: {_camera_cause(scenario, mode, early)}",
                "gains",
                "gains whose image feedback the camera's rate, latency and noise can carry",
            )
    return rep


def refuse_early_divergence(error: DivergenceError, scenario: Any, report: Any) -> None:
    """Raises the :class:`avservo.ConfigError` :func:`check_stiffness` raises for a scenario
    whose own first seconds behind its camera diverge, when ``report`` left that run to the
    caller (``early_run_deferred``) and the run diverged within them (``error``): the check
    would have run exactly those seconds, bit for bit, and refused the scenario."""
    if report is None or not getattr(report, "early_run_deferred", False):
        return
    if not error.t <= _first_seconds(scenario):
        return
    raise ConfigError(
        f"invalid gains: {_camera_cause(scenario, None, error)}",
        "gains",
        "gains whose image feedback the camera's rate, latency and noise can carry",
    ) from None


def _checked(sc: Any) -> None:
    """Refuses what is not a valid :class:`avservo.Scenario` (every setting validated first, as
    :func:`avservo.simulate` does), by field."""
    from . import _convert as cv
    from .config.scenario import Scenario

    if not isinstance(sc, Scenario):
        raise cv._fail("scenario", "an avservo.Scenario (the paper's arm or any chain)", sc)
    sc.validate()


def _first_seconds(sc: Any) -> float:
    """How long the check runs the scenario's own loop: :data:`FIRST_SECONDS`, after the end of
    its gains' ramp (``gains.ramp``) when they have one."""
    ramp = getattr(sc.gains, "ramp", None)
    return FIRST_SECONDS + (0.0 if ramp is None else float(ramp[1]))


def _rendered(sc: Any) -> bool:
    from .config.rendered import RenderedCamera

    return isinstance(sc.sampling.camera, RenderedCamera)


def _camera_cause(sc: Any, mode: LoopMode | None, early: DivergenceError | None = None) -> str:
    """The refusal of a loop that grows behind its camera (``mode``), or whose own first
    seconds diverge there (``early``: the noise drives it where it grows), in the user's
    terms."""
    cam = sc.sampling.camera._to_core()
    behind = (
        f"behind {float(cam['rate_hz']):g} frames/s with {1e3 * float(cam['latency']):.3g} ms of "
        f"latency, {float(cam['noise_px']):g} px of noise and the image velocity filtered at "
        f"{float(cam['velocity_cutoff_hz']):g} Hz"
    )
    alpha = float(np.asarray(sc.gains.alpha))
    if mode is not None:
        lam = mode.mode
        where = "t = 0" if mode.t == 0 else f"t = {mode.t:.3g} s of a pilot run"
        msg = (
            f"the image feedback is too fast for the camera: {behind}, the sampled-data loop has a "
            f"mode {lam.real:.4g}{lam.imag:+.4g}i 1/s that grows (at {where}, mostly {mode.block}, "
            f"joint {mode.joint}; alpha = {alpha:g} 1/s). To fix it: "
        )
    else:
        assert early is not None
        msg = (
            f"the image feedback is too fast for the camera: {behind}, the loop itself is stable at "
            f"its start, but the scenario's own run diverges at t = {early.t:.4g} s, in its first "
            f"{_first_seconds(sc):g} s ({early.cause}; alpha = {alpha:g} 1/s): the camera's noise, "
            "amplified by the image gains, drives it to where it grows. To fix it: "
        )
    msg += (
        "sc.gains = avservo.design_gains(sc) designs gains for this loop (the image loop's "
        "bandwidth alpha within the camera's delay, the damping on the joints through gains.k_s "
        "and the encoders, a token gains.kv); simulate(sc, check_stiffness=False) runs anyway"
    )
    return msg


def explain_divergence(error: DivergenceError, scenario: Any, controller: str, report: Any) -> None:
    """Adds the stiffness diagnosis to a :class:`avservo.DivergenceError` raised in the first
    :data:`PILOT_STEPS` steps of a run that passed :func:`check_stiffness` (``report``), in
    place (its message and ``cause``), when the fastest mode was at least half the limit: it,
    not whatever broke first, is then the likely cause."""
    if report is None or controller not in _ADAPT:
        return
    if not error.t <= PILOT_STEPS * report.step:
        return
    if report.ratio < 0.5 * report.threshold:
        return
    if report.camera:
        cam = scenario.sampling.camera
        note = (
            f"likely cause: the image feedback is too fast for the camera ({report.describe()}, "
            f"behind frames at {float(cam.rate_hz):g} Hz with {float(cam._to_core()['latency']):g} s "
            "of latency, which the check does not model); lower gains.kv and gains.kp, or damp the "
            "joints with gains.k_s (encoders) instead"
        )
    else:
        note = (
            f"likely cause: the loop is too stiff for its step ({report.describe()}); "
            f"to fix it: {report.knobs()}"
        )
    error.cause = f"{error.cause}; {note}"
    error.args = (f"{error.args[0] if error.args else ''}; {note}", *error.args[1:])


# ------------------------------------------------------------- the loop behind its sensors

#: Which growing modes of the linearised sampled-data loop count. An oscillatory one (the
#: signature of a delay: the camera's latency, the hold) counts when it grows by more than
#: ZETA of its rate, ``Re lambda > ZETA |lambda|``: a frozen linearisation along a transient
#: shows lightly damped modes crossing zero by a little without the run diverging. A real one
#: counts when it grows faster than REAL_RATE / T (T the control period): slower real growth is
#: the arm's own transient (sagging before the dynamics are learnt, an estimate drifting), not
#: the sampling's doing.
#: Either counts only when it is at least FLOOR / tau fast, tau the image feedback's delay
#: (latency, half a frame and half a control period): a delay destabilises the loop near
#: 1 / tau, and much slower modes are the adaptation's transients.
ZETA = 0.1
REAL_RATE = 0.1
FLOOR = 0.1
#: Behind a camera the check also runs the scenario's own loop (its sensors, noise seed and
#: actuators: the run's own first seconds, bit for bit) over this many seconds.
FIRST_SECONDS = 1.0


@strict
@dataclass
class LoopMode:
    """A growing mode of the sampled-data loop behind its sensors (:func:`loop_verdict`):
    its continuous-equivalent eigenvalue ``mode`` (1/s), its growth ``rate`` (``Re mode``),
    where it lives (``block``, ``joint``) and the time ``t`` of the state it was found at."""

    mode: complex
    rate: float
    block: str
    joint: int
    t: float


def _states(sc: Any, lp: _Loop, step: float) -> list[tuple[float, Any]]:
    """The states the loop is linearised at: t = 0, and three states of a pilot run of the
    continuous-time loop (at 2, 10 and 40 control periods, integrated at an eighth of it)."""
    window = min(float(sc.duration), PILOT_STEPS * step)
    states, _, _ = _pilot(sc, lp, step / PILOT_REFINE, window, sc.is_chain)
    return [(0.0, lp.x0), *states]


@single_threaded_blas
def loop_verdict(
    sc: Any,
    sampling: Any = None,
    image_gain: float = 1.0,
    extra_latency: float = 0.0,
    controller: str = "paper",
    pilot: bool = True,
) -> LoopMode | None:
    """The worst growing fast mode of the sampled-data loop of ``sc`` behind ``sampling``
    (default ``sc.sampling``), or None when it has none: the loop linearised at t = 0 and
    along a pilot run (:func:`_states`) as the discrete-time system it is
    (:mod:`avservo.loop_model`: hold, plant substeps, camera frames in flight, its hold and
    velocity filter, the encoders' filter, torque limits binding at that state).
    ``image_gain`` scales the controller's response to the image measurements (a gain margin),
    ``extra_latency`` (s) adds to the camera's (a delay margin); ``pilot`` False linearises at
    t = 0 only. Which growing modes count:
    :data:`ZETA`, :data:`REAL_RATE`, :data:`FLOOR`."""
    _checked(sc)
    return _loop_verdict(sc, sampling, image_gain, extra_latency, controller, pilot, None)


def _loop_verdict(
    sc: Any,
    sampling: Any,
    image_gain: float,
    extra_latency: float,
    controller: str,
    pilot: bool,
    lp: _Loop | None,
) -> LoopMode | None:
    """:func:`loop_verdict` of a validated scenario, on the loop ``lp`` of ``sc`` when given
    (``sampling`` None: the scenario's own)."""
    from .loop_model import linearise

    smp = sc.sampling if sampling is None else sampling
    if smp is None:
        raise ConfigError("invalid sampling: loop_verdict needs a sampled-data loop", "sampling")
    if lp is None or sampling is not None:
        p = sc.copy()
        p.sampling = smp
        lp = _loop(p, controller)
    else:
        p = sc
    step = 1.0 / float(smp.control_rate_hz)
    delay = 0.5 * step
    if smp.camera is not None:
        cam = smp.camera._to_core()
        delay += float(cam["latency"]) + 0.5 / float(cam["rate_hz"])
    worst: LoopMode | None = None

    def growing(lam: Any) -> Any:
        real = np.abs(lam.imag) < 0.5 * lam.real
        grow = np.where(real, lam.real > REAL_RATE / step, lam.real > ZETA * np.abs(lam))
        return grow & (np.abs(lam) >= FLOOR / delay)

    for t, s in _states(p, lp, step) if pilot else [(0.0, lp.x0)]:
        lm = linearise(lp, s, t, smp)
        if not growing(lm.rates(smp, image_gain, extra_latency)).any():
            continue  # the eigenvalues say it: no eigenvectors needed
        md = lm.modes(smp, image_gain, extra_latency)
        grow = growing(md.rates)
        if not grow.any():
            continue
        k = int(np.flatnonzero(grow)[np.argmax(md.rates.real[grow])])
        lam = complex(md.rates[k])
        if worst is None or lam.real > worst.rate:
            worst = LoopMode(lam, lam.real, md.owners[k], md.joint, t)
    return worst
