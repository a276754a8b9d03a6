"""The verdict's words to the user: the refusal of a loop that grows behind its camera
(:func:`_camera_cause`), that refusal for a run whose first seconds diverged after the check
left them to it (:func:`refuse_early_divergence`), the diagnosis a divergence in a run's
first steps gets (:func:`explain_divergence`), and the one of a loop that grew later
(:func:`explain_growth`)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._errors import ConfigError, DivergenceError
from .loop import _ADAPT, PILOT_STEPS, _first_seconds, _Loop
from .loop_model import LoopMode

__all__ = ["explain_divergence", "explain_growth", "refuse_early_divergence"]

#: The onset of a blow-up (:func:`blowup_onset`): the start of the final stretch in which the
#: largest joint speed over the last BLOWUP_WINDOW recorded samples exceeds BLOWUP_SPEED times
#: its median over the run.
BLOWUP_SPEED = 10.0
BLOWUP_WINDOW = 50


def add_note(error: DivergenceError, note: str) -> None:
    """Appends ``note`` (a diagnosis) to a divergence's ``cause`` and message, in place."""
    error.cause = f"{error.cause}; {note}"
    error.args = (f"{error.args[0] if error.args else ''}; {note}", *error.args[1:])


def _recorded(error: DivergenceError) -> tuple[Any, Any, Any] | None:
    """``(t, q, qd)`` of the steps a divergence recorded before it (None if too few)."""
    partial = error.partial
    if partial is None:
        return None
    get = partial.get if isinstance(partial, dict) else lambda k: getattr(partial, k, None)
    t, q, qd = get("t"), get("q"), get("qd")
    if t is None or q is None or qd is None or len(t) < 3:
        return None
    t = np.asarray(t, dtype=float)
    return t, np.asarray(q, dtype=float).reshape(len(t), -1), np.asarray(qd, dtype=float).reshape(len(t), -1)


def _speeds(qd: Any) -> tuple[NDArray[np.float64], float]:
    """Each recorded sample's largest joint speed, and their median before the last (at least
    1e-9): the reference of :func:`blowup_onset`."""
    speed = np.max(np.abs(np.asarray(qd, dtype=float)), axis=1)
    return speed, max(float(np.median(speed[:-1])), 1e-9)


def blowup_onset(qd: Any) -> int:
    """The index of the recorded sample where the final blow-up of the joint speeds starts: the
    final stretch in which the largest joint speed over the last :data:`BLOWUP_WINDOW` samples
    (an oscillation's envelope) exceeds :data:`BLOWUP_SPEED` times its median over the run (the
    last sample if only that one does). The postures before it are the arm's, those after it
    the blow-up's."""
    speed, ref = _speeds(qd)
    pad = np.concatenate([np.zeros(BLOWUP_WINDOW - 1), speed])
    envelope = np.lib.stride_tricks.sliding_window_view(pad, BLOWUP_WINDOW).max(axis=1)
    below = np.flatnonzero(envelope[:-1] <= BLOWUP_SPEED * ref)
    return int(below[-1]) + 1 if len(below) else 0


def explain_growth(error: DivergenceError, scenario: Any) -> None:
    """Adds, in place, to a :class:`avservo.DivergenceError` that no other diagnosis explained
    (its ``cause`` names no likely cause yet) what its recorded steps show when the joint
    speeds blew up (:func:`blowup_onset`) from a run that had been tracking (four times
    :data:`BLOWUP_WINDOW` samples or more before it): a mode of the closed loop that grew, when,
    and the joint that moved fastest as it started."""
    if "likely cause" in str(error.cause):
        return
    rec = _recorded(error)
    if rec is None:
        return
    t, _, qd = rec
    k = blowup_onset(qd)
    if k >= len(t) - 1 or k < 4 * BLOWUP_WINDOW:  # no blow-up, or no tracking before it
        return
    speed, ref = _speeds(qd)
    peak = float(speed[-1] if np.isfinite(speed[-1]) else speed[-2])
    j = int(np.argmax(np.abs(qd[k])))
    names = list(getattr(getattr(scenario, "robot", None), "joint_names", None) or [])
    joint = names[j] if j < len(names) else f"{j + 1}"
    note = (
        f"likely cause: a mode of the closed loop grew: the joint speeds, {ref:.3g} rad/s in the "
        f"run's median, passed {BLOWUP_SPEED * ref:.3g} rad/s at t = {t[k]:.4g} s and reached "
        f"{peak:.3g} rad/s by t = {t[-1]:.4g} s, fastest at joint {joint!r}; the check "
        "before the run analyses the loop's start only"
    )
    drift = _theta_d_drift(error, scenario, k)
    if drift:
        note += "; " + drift
    add_note(error, note)


def _theta_d_drift(error: DivergenceError, scenario: Any, k: int) -> str | None:
    """What to add when a chain's dynamic estimates had left, at the blow-up's onset (sample
    ``k``), the box ``Scenario.theta_d_bounds = 1`` would keep them in: they drifted (the
    noise walks them along the directions the path does not excite), and the box stops it
    (docs/loop-design.md). None when the box is set already, does not apply, or holds them."""
    if not getattr(scenario, "is_chain", False) or getattr(scenario, "theta_d_bounds", None) is not None:
        return None
    partial = error.partial
    get = partial.get if isinstance(partial, dict) else lambda key: getattr(partial, key, None)
    td = get("theta_d")
    if td is None:
        return None
    boxed = scenario.copy()
    boxed.theta_d_bounds = 1.0
    try:
        lo, hi = _Loop(boxed).td_bounds
    except (ConfigError, TypeError, ValueError):  # the box does not hold theta_d(0), say
        return None
    th = np.asarray(td, dtype=float).reshape(len(np.asarray(get("t"))), -1)[k]
    half = 0.5 * (hi - lo)
    with np.errstate(invalid="ignore"):
        away = np.where(np.isfinite(half), np.abs(th - 0.5 * (hi + lo)) / half, 0.0)
    out = int(np.count_nonzero(away > 1.0))
    if not out:
        return None
    return (
        f"the dynamic estimates theta_d had drifted out of the box of plausible values ({out} of "
        f"{len(th)} parameters, up to {away.max():.3g} times its half-width from the nominal's): "
        "sc.theta_d_bounds = 1.0 keeps them in it"
    )


def refuse_early_divergence(error: DivergenceError, scenario: Any, report: Any) -> None:
    """Raises the :class:`avservo.ConfigError` :func:`avservo.check_stiffness` raises for a scenario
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
    if getattr(sc.gains, "image_prediction", "none") == "none":
        msg += (
            "sc.gains.image_prediction = 'encoders' predicts the image to each control instant "
            "from the encoders (the camera's delay then bounds the accuracy, not the bandwidth); "
        )
    msg += (
        "sc.gains = avservo.design_gains(sc) designs gains for this loop (the image loop's "
        "bandwidth alpha within the camera's delay, the damping on the joints through gains.k_s "
        "and the encoders, a token gains.kv); "
    )
    designed = _designed_alpha(sc)
    if designed is not None and alpha > designed * (1.0 + 1e-9):
        # a slower loop than the refused one could still be far above what the joints' damping
        # carries (alpha = 60 where the design gives 2.3: 20-30 px on a UR5): name the design's
        msg += (
            f"alpha = {alpha:g} 1/s is {alpha / designed:.3g} times the {designed:.3g} 1/s the design "
            "gives this loop; "
        )
    else:
        msg += (
            "where they are designed already (the design checks the nominal arm, this check the "
            "true one), a slower image loop: sc.gains = "
            f"avservo.design_gains(sc, alpha={_SLOWER * alpha:.3g}); "
        )
    return msg + "simulate(sc, check_stiffness=False) runs anyway"


#: The gain design, :func:`avservo.design_gains`, set by ``design/gains.py`` (which sits above
#: this module and imports it): the camera's refusal names the design's own alpha when the
#: refused one is above it. None: that part of the message is left out.
DESIGN: Callable[[Any], Any] | None = None


def _designed_alpha(sc: Any) -> float | None:
    """The image bandwidth :data:`DESIGN` gives ``sc`` (None if it is not set or fails: the
    refusal stands without it)."""
    if DESIGN is None:
        return None
    try:
        return float(np.asarray(DESIGN(sc).alpha))
    except Exception:  # noqa: BLE001 - a design that refuses (or fails) leaves the message as it was
        return None


#: The image bandwidth the refusal of designed gains suggests, per the refused alpha: one step of
#: the design's own shrink (rule 6 of :func:`avservo.design_gains`).
_SLOWER = 0.6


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
    add_note(error, note)
