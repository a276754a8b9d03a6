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
#: The cameras' default latency (s): one frame at their default 60 frames/s.
DEFAULT_LATENCY = 1.0 / 60.0


def _timing(cam: Any, prefix: str) -> dict[str, Any]:
    """The timing of a camera (a CameraSensor or an avservo.RenderedCamera): rate, latency
    (``latency_frames`` / rate when given; ``latency`` is validated all the same, so that a
    bad value is never accepted because another field wins, and refused when it is set to
    another latency than ``latency_frames``'s), the velocity filter's cut-off."""
    rate = cv.scalar(cam.rate_hz, f"{prefix}.rate_hz", positive=True, within=rg.RATE)
    lat = lat_s = cv.scalar(cam.latency, f"{prefix}.latency", nonneg=True, within=rg.LATENCY)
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
    # a latency set in seconds as well as in frames (not the default) must be the same one
    given = cam.latency_frames is not None and lat_s != DEFAULT_LATENCY
    if given and not math.isclose(lat_s * rate, frames, rel_tol=1e-9, abs_tol=1e-12):
        raise cv._fail(
            f"{prefix}.latency",
            f"the latency once: in seconds or in frames (latency_frames = {cam.latency_frames!r} "
            f"is {lat:.6g} s at {rate:g} Hz; leave latency at its default, or set "
            "latency_frames = None)",
            cam.latency,
        )
    return {
        "rate_hz": rate,
        "latency": lat,
        "velocity_cutoff_hz": _cutoff(cam.velocity_cutoff_hz, f"{prefix}.velocity_cutoff_hz"),
    }


def _cutoff(value: Any, field: str) -> float:
    """A velocity filter's cut-off (Hz; inf: the raw difference)."""
    return cv.scalar(value, field, positive=True, inf_ok=True, within=rg.CUTOFF)
