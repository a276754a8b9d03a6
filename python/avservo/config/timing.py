"""A camera's timing (frame rate, latency, the velocity filter's cut-off), validated and lowered
for the core: shared by :class:`avservo.CameraSensor` and :class:`avservo.RenderedCamera`, whose
frames follow the same timing."""

from __future__ import annotations

import math
from typing import Any

from .. import _convert as cv
from .. import ranges as rg

#: The most frames of latency a camera may have (the core's ring of frames in flight).
MAX_LATENCY_FRAMES = 62


def _timing(cam: Any, prefix: str) -> dict[str, Any]:
    """The timing of a camera (a CameraSensor or an avservo.RenderedCamera): rate, latency
    (``latency_frames`` / rate when given; ``latency`` is validated all the same, so that a
    bad value is never accepted because another field wins), the velocity filter's cut-off."""
    rate = cv.scalar(cam.rate_hz, f"{prefix}.rate_hz", positive=True, within=rg.RATE)
    lat = cv.scalar(cam.latency, f"{prefix}.latency", nonneg=True, within=rg.LATENCY)
    field, frames = f"{prefix}.latency", lat * rate
    if cam.latency_frames is not None:
        field = f"{prefix}.latency_frames"
        frames = cv.scalar(cam.latency_frames, field, nonneg=True)
        lat = frames / rate
    # the core counts whole frames (k / rate is k frames); refused here by the user's field
    if not math.ceil(frames - 1e-9 * max(frames, 1.0)) <= MAX_LATENCY_FRAMES:
        expected = (
            f"at most {MAX_LATENCY_FRAMES} frames of latency (latency x rate_hz <= {MAX_LATENCY_FRAMES})"
        )
        raise cv._fail(
            field,
            expected,
            cam.latency_frames if cam.latency_frames is not None else cam.latency,
            f"{frames:.6g} frames at {rate:g} Hz",
        )
    return {
        "rate_hz": rate,
        "latency": lat,
        "velocity_cutoff_hz": _cutoff(cam.velocity_cutoff_hz, f"{prefix}.velocity_cutoff_hz"),
    }


def _cutoff(value: Any, field: str) -> float:
    """A velocity filter's cut-off (Hz; inf: the raw difference)."""
    return cv.scalar(value, field, positive=True, inf_ok=True, within=rg.CUTOFF)
