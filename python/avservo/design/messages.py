"""The verdict's words to the user: the refusal of a loop that grows behind its camera
(:func:`_camera_cause`), that refusal for a run whose first seconds diverged after the check
left them to it (:func:`refuse_early_divergence`), and the diagnosis a divergence in a run's
first steps gets (:func:`explain_divergence`)."""

from __future__ import annotations

from typing import Any

import numpy as np

from .._errors import ConfigError, DivergenceError
from .loop import _ADAPT, PILOT_STEPS, _first_seconds
from .loop_model import LoopMode

__all__ = ["explain_divergence", "refuse_early_divergence"]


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
        "and the encoders, a token gains.kv); where they are designed already (the design checks "
        "the nominal arm, this check the true one), a slower image loop: sc.gains = "
        f"avservo.design_gains(sc, alpha={_SLOWER * alpha:.3g}); "
        "simulate(sc, check_stiffness=False) runs anyway"
    )
    return msg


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
    error.cause = f"{error.cause}; {note}"
    error.args = (f"{error.args[0] if error.args else ''}; {note}", *error.args[1:])
