"""The rendered camera's configuration: :class:`RenderedCamera` (a camera whose pixels are
detected in rendered images; its timing, markers, lost-feature policy and image) and
:class:`Marker` (the visible marker of each feature point), with their validation. The
machinery that renders, detects and feeds the loop is :mod:`avservo.vision`; this module needs
neither MuJoCo nor OpenCV.
"""

from __future__ import annotations

import colorsys
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .. import _convert as cv
from .. import ranges as rg
from .._strict import strict
from .timing import DEFAULT_LATENCY, _timing

__all__ = ["DEFAULT_COLORS", "Marker", "RenderedCamera"]

#: One hue per point, in this order (RGB in [0, 1]).
DEFAULT_COLORS = (
    (1.0, 0.0, 0.0),
    (0.0, 1.0, 0.0),
    (0.0, 0.0, 1.0),
    (1.0, 1.0, 0.0),
    (1.0, 0.0, 1.0),
    (0.0, 1.0, 1.0),
)


@strict
@dataclass
class Marker:
    """The visible marker of each feature point: a sphere of ``radius`` m centred on the point,
    one colour per point (``colors``: RGB triples in [0, 1], one per point; None for the
    default palette of six hues). A point is found in the pixels within ``hue_tolerance``
    (OpenCV hue units, 0-180 for the circle) of its colour's hue; a component smaller than
    ``min_area_px`` pixels is not a detection."""

    radius: float = 0.015
    colors: Any = None
    hue_tolerance: float = 12.0
    min_area_px: int = 4
    area_gate: float = 0.5

    def _check(self, m: int, prefix: str) -> list[tuple[float, float, float]]:
        cv.scalar(self.radius, f"{prefix}.radius", positive=True, within=rg.LENGTH)
        tol = cv.scalar(self.hue_tolerance, f"{prefix}.hue_tolerance", positive=True, within=rg.HUE)
        cv.integer(self.min_area_px, f"{prefix}.min_area_px", lo=1, hi=10**7)
        gate = cv.scalar(self.area_gate, f"{prefix}.area_gate", nonneg=True)
        if gate >= 1:
            raise cv._fail(f"{prefix}.area_gate", "a fraction in [0, 1)", self.area_gate)
        if self.colors is None:
            if m > len(DEFAULT_COLORS):
                raise cv._fail(
                    f"{prefix}.colors",
                    f"one RGB colour per point ({m} points; the default palette has {len(DEFAULT_COLORS)})",
                    None,
                )
            colors = [tuple(c) for c in DEFAULT_COLORS[:m]]
        else:
            expected = f"{m} RGB colours (one per point), each 3 numbers in [0, 1]"
            a = cv.real(self.colors, f"{prefix}.colors", expected)
            if a.shape != (m, 3) or np.any(a < 0) or np.any(a > 1):
                raise cv._fail(f"{prefix}.colors", expected, self.colors)
            colors = [tuple(float(v) for v in c) for c in a]
        hues = [_hue(c) for c in colors]
        for i, c in enumerate(colors):
            if colorsys.rgb_to_hsv(*c)[1] < 0.6 or max(c) < 0.5:
                raise cv._fail(
                    f"{prefix}.colors[{i}]", "a saturated, bright colour (HSV s >= 0.6, v >= 0.5)", c
                )
            for j in range(i):
                if _hue_distance(hues[i], hues[j]) < 2 * tol:
                    raise cv._fail(
                        f"{prefix}.colors[{i}]",
                        f"a hue at least 2 x hue_tolerance = {2 * tol:g} from colors[{j}]'s "
                        "(one colour per point, so that no two points can be confused)",
                        c,
                    )
        return colors


def _hue(rgb: tuple[float, float, float]) -> float:
    """OpenCV's hue (0-180) of an RGB colour."""
    return colorsys.rgb_to_hsv(*rgb)[0] * 180.0


def _hue_distance(a: float, b: float) -> float:
    d = abs(a - b) % 180.0
    return min(d, 180.0 - d)


@strict
@dataclass
class RenderedCamera:
    """A camera whose pixels are detected in rendered images (see :mod:`avservo.vision`):
    ``rate_hz`` frames per second, each delivered ``latency`` s after exposure (or
    ``latency_frames`` frames; a latency given both ways must agree), the image velocity from
    successive detections through a first-order low-pass at ``velocity_cutoff_hz``; markers
    ``marker``; a point lost for more than ``max_lost_frames`` consecutive frames stops the run;
    ``image_size`` (width, height) px, None for the camera's default; the arm's links are
    grey capsules of ``arm_radius`` m (0: the arm is not drawn, so it occludes nothing);
    ``window``: once every point is found, render only a window around the last detections
    (the same pixels as the full image's, at a fraction of the cost), and the full image
    whenever a point is not found in it; ``exposure`` (s): the shutter is open over
    [t - exposure, t], the image the mean of ``blur_samples`` renderings along q - qd tau
    (motion blur; 0: an instant); ``image_noise``: Gaussian noise of that standard deviation
    (8-bit levels) on every pixel, from ``sampling.seed``. Use it as
    ``avservo.Sampling(camera=...)``."""

    rate_hz: float = 60.0
    latency: float = DEFAULT_LATENCY
    latency_frames: float | None = None
    velocity_cutoff_hz: float = 15.0
    marker: Marker = field(default_factory=Marker)
    max_lost_frames: int = 3
    image_size: Any = None
    arm_radius: float = 0.012
    window: bool = True
    exposure: float = 0.0
    blur_samples: int = 5
    image_noise: float = 0.0

    def _to_core(self, prefix: str = "sampling.camera") -> dict[str, Any]:
        """The camera's timing for the core (no noise, no quantisation: the detector's pixels
        are the frame)."""
        if not isinstance(self.marker, Marker):
            raise cv._fail(f"{prefix}.marker", "an avservo.Marker", self.marker)
        cv.integer(self.max_lost_frames, f"{prefix}.max_lost_frames", lo=0, hi=10**6)
        cv.boolean(self.window, f"{prefix}.window")
        cv.scalar(self.arm_radius, f"{prefix}.arm_radius", nonneg=True, within=rg.LENGTH)
        cv.scalar(self.exposure, f"{prefix}.exposure", nonneg=True, within=rg.LATENCY)
        cv.integer(self.blur_samples, f"{prefix}.blur_samples", lo=1, hi=1000)
        cv.scalar(self.image_noise, f"{prefix}.image_noise", nonneg=True, within=rg.LEVEL)
        return {**_timing(self, prefix), "noise_px": 0.0, "quantization_px": 0.0}

    def _check_scene(self, m: int, prefix: str = "sampling.camera") -> None:
        """What can be checked of the scene before it is built, for m points: the markers and
        the form of ``image_size``."""
        if not isinstance(self.marker, Marker):
            raise cv._fail(f"{prefix}.marker", "an avservo.Marker", self.marker)
        self.marker._check(m, f"{prefix}.marker")
        if self.image_size is not None:
            _image_size(self.image_size, None, prefix)


def _image_size(value: Any, default: tuple[int, int] | None, prefix: str) -> tuple[int, int]:
    expected = "None or (width, height), positive integers (px)"
    if value is None:
        if default is None:
            raise cv._fail(
                f"{prefix}.image_size", expected + " (the camera's principal point gives no default)", value
            )
        return default
    if not isinstance(value, (tuple, list)) or len(value) != 2:
        raise cv._fail(f"{prefix}.image_size", expected, value)
    w, h = (cv.integer(v, f"{prefix}.image_size", lo=8, hi=8192, expected=expected) for v in value)
    return w, h
