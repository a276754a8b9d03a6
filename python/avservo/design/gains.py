"""Gains designed for the loop a scenario will run: :func:`design_gains` reads the controller's
picture at q0 and the loop's timing, and sets the damping, the tracking bandwidth and the
actuators' authority (rules 1-4), the adaptation (rule 5, :mod:`avservo.design.adaptation`),
then checks the loop as it will run and shrinks the gains of whatever grows (rule 6) (docs/loop-
design.md)."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import _convert as cv
from .._blas import single_threaded_blas
from .._errors import ConfigError
from . import messages
from .adaptation import ADAPTATION, DYNAMICS, GRAVITY_FALLBACK, _Adaptation, composite_weight
from .loop import _first_seconds, _own_run
from .path import torque_at_start
from .picture import _Picture, _picture
from .regions import RK4_REAL_LIMIT
from .stiffness import loop_verdict, stiffness
from .timing import DESIGN_RATE_HZ, LoopTiming, loop_timing

__all__ = ["design_gains"]

#: Defaults of the design rule (see design_gains): the damping rate as a share of the zero-order
#: hold's real-axis limit 2 / T, the ratio of the damping rate to alpha and alpha's ceiling (1/s)
#: (the adaptation's relative rate per alpha: :data:`avservo.design.adaptation.ADAPTATION`).
SAFETY = 0.25
SEPARATION = 20.0
ALPHA_MAX = 20.0
#: The phase (rad) the image loop may lose to the camera's delay at its bandwidth alpha.
PHASE = 0.15
#: With the image predicted from the encoders (:attr:`avservo.Gains.image_prediction`), the
#: share of the image motion over the camera's delay that stays delayed: the estimated image
#: Jacobian's relative error, taken as 1/8 (rule 3; the check of rule 6 reads the loop's own
#: estimates, and shrinks alpha where they are farther off).
PREDICTION_ERROR = 0.125
#: The damping rate's ceiling as a share of 2 pi f_c of the encoders' velocity filter.
ENCODER_SHARE = 0.2
#: The image share of the damping with exact image measurements, and behind a camera.
SPLIT = 0.3
CAMERA_SPLIT = 0.01
#: The torque at t = 0 at most this share of what each effort leaves after the nominal gravity.
EFFORT_SHARE = 0.5
#: The gain margin at the camera the checked design keeps (rule 6 of design_gains).
GAIN_MARGIN = 1.5
#: A plant's passive mode (friction / inertia) at most this share of RK4's real limit.
PASSIVE_SHARE = 0.5
#: Rule 6's rounds of shrinking before the design refuses.
ROUNDS = 16


def _passive_modes(pic: _Picture, timing: LoopTiming) -> None:
    """Refuses a plant whose own passive mode (a joint's viscous friction, e.g. a URDF's
    ``<dynamics damping>``, over the inertia it moves) RK4 cannot integrate at the plant's step:
    no gain moves it. Names the joint and the fixes that work."""
    fric, mass = pic.friction, pic.mass
    if not np.any(fric > 0):
        return
    lam, vec = np.linalg.eig(np.linalg.solve(mass, np.diag(fric)))
    k = int(np.argmax(lam.real))
    rate = float(lam[k].real)
    h = timing.plant_step
    if rate * h <= PASSIVE_SHARE * RK4_REAL_LIMIT:
        return
    j = int(np.argmax(np.abs(vec[:, k])))
    name = pic.joint_names[j]
    # the armature on joint j that brings the fastest passive mode inside the share, by
    # bisection on max eig((M + a e_j e_j')^-1 F) (it falls as a grows); None when even a
    # large one leaves another joint's mode outside
    target = PASSIVE_SHARE * RK4_REAL_LIMIT / h

    def fastest(a: float) -> float:
        m = mass.copy()
        m[j, j] += a
        return float(np.linalg.eigvals(np.linalg.solve(m, np.diag(fric))).real.max())

    lo, hi = 0.0, max(float(mass[j, j]), 1e-6)
    while fastest(hi) > 0.9 * target and hi < 1e6:
        lo, hi = hi, 4.0 * hi
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if fastest(mid) > 0.9 * target else (lo, mid)
    arm = hi if fastest(hi) <= 0.9 * target else None
    h_ok = PASSIVE_SHARE * RK4_REAL_LIMIT / rate
    step = (
        f"sampling.substeps >= {math.ceil(timing.period / h_ok)}" if timing.sampled else f"dt <= {h_ok:.3g} s"
    )
    raise ConfigError(
        f"invalid robot.joints[{j}].friction: joint {name!r}'s viscous friction {fric[j]:g} N m s/rad "
        f"(a URDF's <dynamics damping>) over the inertia it moves makes a passive mode of "
        f"{rate:.4g} 1/s, which RK4 at the plant's step {h:g} s cannot integrate (no gain moves "
        f"it). To fix it: "
        + (
            f"add reflected rotor inertia at load, SerialChain.from_urdf(path, armature={{{name!r}: "
            f"{arm:.3g}}}) (kg m^2, or robot.joints[{j}].armature), or "
            if arm is not None
            else ""
        )
        + f"integrate finer: {step}",
        f"robot.joints[{j}].friction",
        "a passive mode the plant's integrator holds",
    )


def _torque_ratio(sc: Any, gains: Any, effort: NDArray[np.float64], gravity: Any) -> tuple[float, int]:
    """``max_i |u_i(0)| / (EFFORT_SHARE (effort_i - |g_i(q0)|))`` and its joint, for ``gains``."""
    probe = sc.copy()
    probe.gains = gains
    u = np.abs(torque_at_start(probe))
    budget = EFFORT_SHARE * (effort - np.abs(gravity))
    r = u / budget
    k = int(np.argmax(r))
    return float(r[k]), k


def _camera_modes(believed: Any, sampling: Any, pilot: bool = True) -> Any:
    """The worst fast mode of the believed loop behind its sensors, with the image feedback
    at :data:`GAIN_MARGIN` times its gain, at t = 0 and along a pilot run (see
    :func:`avservo.stiffness.loop_verdict`)."""
    return loop_verdict(believed, sampling, image_gain=GAIN_MARGIN, pilot=pilot)


@single_threaded_blas
def design_gains(
    scenario: Any,
    safety: float = SAFETY,
    alpha: float | None = None,
    separation: float = SEPARATION,
    alpha_max: float = ALPHA_MAX,
    adaptation: float = ADAPTATION,
    split: float | None = None,
    dynamics: float = DYNAMICS,
    image_prediction: str | None = None,
) -> Any:
    """Gains for ``scenario`` designed for the loop it will run: an :class:`avservo.ChainGains`
    for a chain, an :class:`avservo.Gains`
    for the paper's arm (whose preset keeps its printed gains; this designs others).

    It reads the controller's picture at q0 (:class:`_Picture`: the nominal model's ``M(q0)``
    and gravity, ``Jhat`` and ``z_hat`` at the initial estimates, ``P = Zhat^-1 Jhat``, 2m x n
    px/rad; for a chain the nominal chain of :func:`believed_model`, for the paper's arm the
    scenario's arm with the estimated lengths and camera, the only description of its dynamics
    the scenario has) and the loop (:func:`loop_timing`): the control period T, the camera's
    rate, latency, noise and velocity filter, the encoders' filter, the loop's torque limits and
    the joints' friction and armature. The plant is never read. The continuous-time loop is designed as
    the :data:`DESIGN_RATE_HZ` controller with ideal sensors: its integrator's step ``dt`` is a
    check, never a bandwidth.

    1. **Passive modes.** A joint's viscous friction over the inertia it moves (a URDF's
       ``<dynamics damping>`` on a light wrist) is a mode no gain moves. Beyond
       :data:`PASSIVE_SHARE` of RK4's real limit at the plant's step the design refuses,
       naming the joint, the armature that fixes it and the step or substeps that do.
    2. **Damping, as a rate.** The total damping rate ``lambda_f`` is the smallest of
       ``safety * 2 / T`` (``safety`` 0.05 of the zero-order hold's real-axis limit: 100 1/s at
       1 kHz), :data:`ENCODER_SHARE` ``2 pi f_c`` of the encoders' velocity filter, and, behind
       a camera, ``separation`` times the camera's image bandwidth (rule 3). ``K_s = kappa_s
       M(q0)`` with ``kappa_s = (1 - split) lambda_f``, so every joint, a light wrist's
       included, is damped at the same rate; ``Kv = split lambda_f / lambda_max(P M^-1 P') I``.
       ``split`` is 0.3 with exact image measurements and :data:`CAMERA_SPLIT` behind a camera,
       whose image velocity is a delayed, filtered difference of frames: there the damping sits
       in the joints, on the encoders.
    3. **Tracking.** ``alpha = min(lambda_f / separation, alpha_max, PHASE / (d tau))`` (1/s),
       with ``tau`` the image feedback's delay (:attr:`LoopTiming.image_delay`: latency, half a
       frame and half a control period) and :data:`PHASE` 0.15 rad the phase the image loop may
       lose to it at its bandwidth. Behind a camera the controller predicts the image to the
       control instant from the encoders (:attr:`avservo.Gains.image_prediction` "encoders"):
       what stays delayed is the prediction's error, the estimated image Jacobian's relative
       error ``d`` (:data:`PREDICTION_ERROR`) times the motion over the delay; without the
       prediction ``d = 1``. ``Kp = alpha Kv``, so with an exact model at rest the image error's
       linearised roots are ``-alpha`` and ``s = qd - qd_r``'s lie in ``[-lambda_f, -(1 - split)
       lambda_f]`` (tests/test_design.py asserts both against the linearised loop).
    4. **Actuators.** Where the model carries efforts (:attr:`avservo.Joint.effort`) or the
       loop has torque limits (``sampling.actuators``), the smaller of the two, ``lambda_f``
       and ``alpha`` shrink together until
       ``|u_i(0)| <= EFFORT_SHARE (effort_i - |g_i(q0)|)`` (:data:`EFFORT_SHARE` 0.5 of what the
       nominal gravity leaves: the arm sags until the dynamics are learnt). A joint whose
       gravity torque already exceeds its effort is refused.
    5. **Adaptation.** ``scale_by_estimate`` is on, with scalar ``l_k`` and ``l_z`` chosen so
       that the largest relative rate of a kinematic (depth) estimate is ``adaptation *
       alpha`` half way through the initial transient, and at most what keeps the part of V
       (26)/(46) the initial error can move into the estimates within every parameter
       :data:`ENERGY_ERROR` off. Once the image error has decayed by ``exp(-SETTLE)`` (at
       :data:`SETTLE` / alpha) that energy is ``exp(-2 SETTLE)`` of it: the gains ramp up
       (:attr:`avservo.Gains.ramp`, which keeps V non-increasing) over the next SETTLE /
       alpha by up to ``exp(2 SETTLE)``, so that the kinematic loop's fastest mode along the
       nominal path (the gradient estimator ``k_v L B B'`` of :func:`_kinematic_grams`) is
       :data:`KINEMATIC_FAST` alpha (with the image predicted, ``l_k``, ``l_z``, that mode and
       the transient's part of ``L_d`` are sized for ``alpha_l = min(alpha, PHASE / tau)`` and
       the damping ``min(kappa_s, (1 - split) separation alpha_l)``: the laws learn from the
       camera's frames, whose delay and noise the prediction leaves in them; gravity's part is
       sized for ``kappa_s``, lowered by rule 6). Behind a camera the depth law reads the
       desired image
       velocity (:attr:`avservo.Gains.depth_velocity`). ``L_d`` is diagonal, each parameter
       weighted by ``1 / (y_j' M^-1 y_j)``, scaled so that the dynamic adaptation loop's squared
       frequency is ``dynamics * alpha * kappa_s`` (``dynamics`` :data:`DYNAMICS`) along the
       transient; the gravity directions (the columns of ``Y_d(q0, 0, 0, 0)``) get their own
       rate, :data:`GRAVITY` ``kappa_s^2`` (the loop ``s'' + kappa_s s' + omega^2 s``
       critically damped: the integral action that holds the arm up is as fast as the joint
       damping allows) at q0 and at every posture of the nominal path, each weighted by the
       largest ``y_j' M^-1 y_j`` it takes there (``_gravity_rates``), cut where the camera's
       noise mapped to the joints exceeds :data:`NOISE_QD`.
    6. **Check.** The loop with the nominal model as the plant (a continuous-time scenario as
       the reference controller's zero-order hold) is checked as :func:`avservo.simulate` will
       check it (:func:`avservo.stiffness.stiffness`), and behind a camera or encoders, at its
       start (the controller at its initial estimates) and learnt (at the nominal values), it
       is analysed as the discrete-time system it is
       (:func:`avservo.stiffness.loop_verdict`) with the image feedback at
       :data:`GAIN_MARGIN` times its gain, and the nominal loop's first seconds are run behind
       the camera's own noise, through the ramp and a second after, as the check before the
       run does (:data:`avservo.design.loop.FIRST_SECONDS`): while a fast mode grows or
       that run diverges, gravity's adaptation is sized for a damping
       :data:`~avservo.design.adaptation.GRAVITY_FALLBACK` times lower while it is above the
       camera's (rule 5; whatever block the mode is read in; these rounds counted apart, at most
       :data:`ROUNDS`), else the gains of the loop it lives in shrink (a smaller alpha lowers
       the camera's damping, so gravity can fall back again after):
       the ramp's rise by 0.36 when
       only the ramped-up gains fail, ``L_d`` by 0.36 for a mode of the dynamic estimates, ``L_k``
       and ``L_z`` by 0.6 for one of the kinematic or depth estimates, else ``alpha`` and
       ``Kv`` by 0.6 (and ``K_s`` too when the mode lives in the joints or the noise drives
       it, and then ``L_d`` by 0.36). A mode of the estimates that a round's shrink did not
       slow by 2 % gives way to the next of these in turn (the ramp's rise, the estimates' own
       gains, the image's): by participation a mode can look like the estimates' while the
       image loop drives it. At most :data:`ROUNDS` rounds, then the design refuses, naming the
       loop. In every loop the
       integrator's stability region stays a check (:func:`avservo.stiffness.stiffness`, run by ``simulate``).

    Overrides: ``safety``, ``alpha`` (a fixed value instead of rule 3), ``separation``,
    ``alpha_max``, ``adaptation``, ``split``, ``dynamics``, ``image_prediction`` ("none" for
    the camera's frames as they are, behind a camera; "encoders" is the default there, and
    refused without one).
    """
    from ..config.scenario import Scenario

    if not isinstance(scenario, Scenario):
        raise cv._fail("scenario", "an avservo.Scenario (the paper's arm or any chain)", scenario)
    safety = cv.scalar(safety, "safety", positive=True)
    separation = cv.scalar(separation, "separation", positive=True)
    alpha_max = cv.scalar(alpha_max, "alpha_max", positive=True)
    adaptation = cv.scalar(adaptation, "adaptation", positive=True)
    dynamics = cv.scalar(dynamics, "dynamics", positive=True)
    fixed_alpha = None if alpha is None else cv.scalar(alpha, "alpha", positive=True)

    pic = _picture(scenario)
    n, mass, p = pic.n, pic.mass, pic.p
    timing = loop_timing(scenario, n)
    if split is None:
        split = CAMERA_SPLIT if timing.rate is not None else SPLIT
    split = cv.scalar(split, "split", positive=True)
    if split >= 1:
        raise cv._fail("split", "a number in (0, 1) (the image share of the damping)", split)
    _passive_modes(pic, timing)
    if image_prediction is None:
        image_prediction = "encoders" if timing.rate is not None else "none"
    cv.image_prediction(image_prediction, "image_prediction")
    if image_prediction == "encoders" and timing.rate is None:
        raise cv._fail(
            "image_prediction",
            "'none' for a scenario without a camera sensor (sampling.camera): no delay to compensate",
            image_prediction,
        )
    predicted = image_prediction == "encoders"

    # rules 2 and 3: the bandwidths the loop's hold, encoders and camera allow
    lam_f = safety * 2.0 / timing.period
    if timing.encoder_cutoff is not None and math.isfinite(timing.encoder_cutoff):
        lam_f = min(lam_f, ENCODER_SHARE * 2.0 * math.pi * timing.encoder_cutoff)
    alpha_cam = PHASE / (timing.image_delay * (PREDICTION_ERROR if predicted else 1.0))
    if timing.rate is not None:
        lam_f = min(lam_f, separation * alpha_cam)

    def rate_alpha(lf: float) -> float:
        return fixed_alpha if fixed_alpha is not None else min(lf / separation, alpha_max, alpha_cam)

    img_rate = float(np.linalg.eigvalsh(p @ np.linalg.solve(mass, p.T)).max())

    # behind a camera the depth law reads the desired image velocity (Gains.depth_velocity):
    # the measured one is a delayed, filtered difference of noisy frames, whose noise correlates
    # with the image error it multiplies and drives the depth estimates off
    depth_velocity = "desired" if timing.rate is not None else "measured"

    def make(lf: float, al: float, lk: float, lz: float, ld: Any, kv_scale: float = 1.0) -> Any:
        kv = kv_scale * split * lf / img_rate
        g = pic.gains(
            float(al * kv), float(kv), float(al), ld, float(lk), float(lz), ((1 - split) * lf * mass).tolist()
        )
        return dataclasses.replace(g, depth_velocity=depth_velocity, image_prediction=image_prediction)

    # rule 4: the actuators' authority at t = 0, with the nominal gravity at q0: the model's
    # efforts and the loop's torque limits, the smaller of the two
    effort = pic.effort.copy()
    if timing.max_torque is not None:
        effort = np.minimum(effort, timing.max_torque)
    al = rate_alpha(lam_f)
    if np.any(np.isfinite(effort)):
        grav = pic.gravity
        over = np.flatnonzero(np.abs(grav) >= effort)
        if len(over):
            j = int(over[0])
            raise ConfigError(
                f"invalid q0: joint {pic.joint_names[j]!r} needs {abs(grav[j]):.4g} N m to hold the "
                f"arm against gravity at q0, beyond its effort {effort[j]:.4g} N m; choose another q0",
                "q0",
                "a posture the actuators can hold",
            )
        for _ in range(12):
            r, _ = _torque_ratio(scenario, make(lam_f, al, 1e-12, 1e-12, 1e-12), effort, grav)
            if r <= 1.0:
                break
            c = 0.95 / math.sqrt(r)
            lam_f *= c
            al = rate_alpha(lam_f) if fixed_alpha is not None else al * c

    # rule 5: adaptation gains at the rates half way through the initial transient
    # the estimates learn from the camera's frames: their bandwidth stays within its own delay
    learn = PHASE / timing.image_delay if predicted else math.inf
    ad = _Adaptation(
        scenario,
        pic,
        make,
        lam_f,
        al,
        split,
        img_rate,
        adaptation,
        dynamics,
        timing.noise_px,
        learn,
        separation,
    )
    shrink, adapt = ad.shrink, ad.rates
    believed = pic.believed

    # rule 6: the loop checked as it will run (a continuous-time scenario as the reference
    # controller's hold), at its start and learnt; shrink the gains of the loop that grows
    from ..config.sampling import Sampling

    ref = scenario.sampling if timing.sampled else Sampling(control_rate_hz=DESIGN_RATE_HZ, substeps=1)
    kv_scale = 1.0
    believed.duration = float(scenario.duration)  # the pilot runs' window (40 periods)
    believed.sampling = ref
    # the loop at its start: the nominal model as the plant, the controller at its initial
    # estimates (believed has them learnt)
    start = pic.start
    start.sampling = ref
    behind = timing.rate is not None or timing.encoder_cutoff is not None
    worst: Any = None
    # the block, growth and action of the previous round's mode (an action that did not slow a
    # mode by 2 % gives way to the next: the ramp's rise, the block's own gains, the image's)
    last: tuple[str, float, int] | None = None
    rounds = fallbacks = 0
    while rounds < ROUNDS:  # (the gravity fallback's rounds counted apart)
        kv = kv_scale * split * lam_f / img_rate
        *lkzd, ramp = adapt(lam_f, al, kv)
        # the loop at its start with the gains' ramp; learnt with the gains it ramps up to
        believed.gains = make(lam_f, al, *lkzd, kv_scale)
        start.gains = dataclasses.replace(believed.gains, ramp=ramp)
        seconds = _first_seconds(start)
        block, worst, ramped = None, None, False
        rep = stiffness(start)
        if rep.stiff:
            block = rep.block
        elif behind:
            # learnt: at t = 0 only (its pilot's transient, with the dynamics known from the
            # first instant, is not a state the run passes through)
            worst = _camera_modes(start, ref)
            if worst is None:
                worst = _camera_modes(believed, ref, pilot=False)
                ramped = worst is not None
            if worst is not None:
                block = worst.block
            elif timing.rate is not None:
                # the nominal loop's first seconds behind the camera's own noise
                gone = _own_run(start, "paper", seconds)
                if gone is not None:
                    block = "noise"
                    ramped = ramp is not None and gone.t > ramp[0]
        if block is None:
            # rule 7: behind a camera the kinematic and depth estimates also learn from its
            # frames (the composite adaptation), weighed by the camera's noise
            if timing.rate is None:
                return start.gains
            return dataclasses.replace(start.gains, composite=composite_weight(lkzd[0], timing.noise_px))
        if ad.gravity_fast and fallbacks < ROUNDS:
            # the first fallback: gravity's adaptation at a lower damping, down to the one the
            # camera's frames allow (then the rounds below are those of that design alone)
            ad.gravity_share *= GRAVITY_FALLBACK
            last, fallbacks = None, fallbacks + 1
            continue
        rounds += 1
        actions = ["rise"] if ramp is not None and ramped else []  # only the gains the ramp rises to
        if block == "theta_d":  # the dynamic adaptation's own loop
            actions.append("dyn")
        elif block in ("theta_k", "theta_z"):
            actions.append("kin")
        actions.append("image")
        step = 0
        if worst is not None and last is not None and last[0] == block and worst.rate > 0.98 * last[1]:
            step = last[2] + 1
        action = actions[min(step, len(actions) - 1)]
        last = (block, worst.rate, step) if worst is not None else None
        if action == "rise":
            shrink["rise"] *= 0.36
            continue
        if action == "dyn":
            shrink["dyn"] *= 0.36
            continue
        if action == "kin":
            shrink["kin"] *= 0.6
            continue
        kv_scale *= 0.6
        if fixed_alpha is None:
            al *= 0.6
        if block in ("joints", "encoders", "noise"):
            lam_f *= 0.6
        if block == "noise":
            shrink["dyn"] *= 0.36
    what = (
        f"its mode {worst.rate:.4g} 1/s (mostly {worst.block}) grows with a gain margin of {GAIN_MARGIN:g}"
        if worst is not None
        else "its modes stay beyond the hold's limit"
        if block != "noise"
        else f"its first {seconds:g} s diverge behind the camera's noise"
    )
    raise ConfigError(
        f"invalid sampling: no gains of the design keep the loop stable behind {timing.describe()}: "
        f"{what}; raise the camera's rate, lower its latency or its noise, or the control period",
        "sampling",
        "a loop the design can stabilise",
    )


# the camera's refusal names the design's alpha (design/messages.py cannot import this module)
messages.DESIGN = design_gains
