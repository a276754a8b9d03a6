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
   the core (``rust/loops/linearise.rs``: the loop RK4 integrates, built once per check).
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
:mod:`avservo.design.loop_model`: frames in flight, the hold, the velocity filter, the encoders,
torque limits binding at t = 0), linearised at t = 0 and along the pilot run, and refuses a
loop with a growing fast mode, naming the camera's rate, latency and filter.

The pieces: the loop and its pilot runs in :mod:`avservo.design.loop`, the stability regions in
:mod:`avservo.design.regions`, the refusals and diagnoses in :mod:`avservo.design.messages`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._blas import single_threaded_blas
from .._errors import ConfigError
from .loop import (
    _ADAPT,
    PILOT_REFINE,
    PILOT_STEPS,
    _first_seconds,
    _first_steps,
    _Loop,
    _own_run,
    _pilot,
)
from .loop_model import LoopMode, linearise
from .messages import _camera_cause
from .regions import _blocks, _Linear, _verdict

__all__ = ["StiffnessReport", "stiffness", "check_stiffness", "loop_verdict"]

#: The loop is linearised along the pilot runs when the mode at t = 0 is above this fraction
#: of the limit; the pilots run when it is below PILOT_MAX times it (beyond, the verdict
#: needs none).
PILOT_FROM = 1.0 / 3.0
PILOT_MAX = 100.0
#: The verdict: stiff when the ratio reaches this (RK4), resp. this (zero-order hold: a 5 %
#: margin, chosen on 200 random arms, scripts/stiffness_study.py; the paper's gains need 10 %).
RK4_VERDICT = 1.0
ZOH_VERDICT = 0.95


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
    lp = _Loop(scenario, controller) if lp is None else lp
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
    block, joint = _blocks(lp, lin.vector(k))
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


@single_threaded_blas
def check_stiffness(scenario: Any, controller: str = "paper") -> StiffnessReport:
    """Raises :class:`avservo.ConfigError` when :func:`stiffness` says the run will diverge
    because of its step (``StiffnessReport.stiff``), or, behind a camera sensor, when the
    sampled-data loop with its frames, latency and filters has a growing fast mode
    (:func:`loop_verdict`), or when the scenario's own first :data:`FIRST_SECONDS` behind the
    camera diverge; returns the report otherwise."""
    _checked(scenario)
    return _check(scenario, controller, own_run=True)


def _check(scenario: Any, controller: str, own_run: bool, core: Any = None) -> StiffnessReport:
    """:func:`check_stiffness`; ``own_run`` False leaves the run of the scenario's own first
    seconds behind a camera to the caller, which runs the scenario anyway
    (:func:`avservo.simulate`: a divergence there is refused as this check would,
    :func:`refuse_early_divergence`), and marks the report so (``early_run_deferred``). The
    scenario is validated (:func:`_checked`)."""
    if controller not in _ADAPT:
        return stiffness(scenario, controller)  # refuses by field
    lp = _Loop(scenario, controller, core)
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


def _checked(sc: Any) -> None:
    """Refuses what is not a valid :class:`avservo.Scenario` (every setting validated first, as
    :func:`avservo.simulate` does), by field."""
    from .. import _convert as cv
    from ..config.scenario import Scenario

    if not isinstance(sc, Scenario):
        raise cv._fail("scenario", "an avservo.Scenario (the paper's arm or any chain)", sc)
    sc.validate()


def _rendered(sc: Any) -> bool:
    from ..config.rendered import RenderedCamera

    return isinstance(sc.sampling.camera, RenderedCamera)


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
    (:mod:`avservo.design.loop_model`: hold, plant substeps, camera frames in flight, its hold and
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
    smp = sc.sampling if sampling is None else sampling
    if smp is None:
        raise ConfigError("invalid sampling: loop_verdict needs a sampled-data loop", "sampling")
    if lp is None or sampling is not None:
        p = sc.copy()
        p.sampling = smp
        lp = _Loop(p, controller)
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
