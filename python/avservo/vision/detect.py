"""The rendered camera's detector: one marker per colour in an RGB image, by hue (see
:mod:`avservo.vision`)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..config.rendered import _hue
from ._deps import _cv2

#: A marker's pixels are saturated and lit (OpenCV's S and V, 0-255); the arm, the floor and
#: the background are grey or black.
_S_MIN, _V_MIN = 90, 40


def detect(
    image: NDArray[np.uint8],
    colors: Any,
    hue_tolerance: float = 12.0,
    min_area_px: int = 4,
    image_edges: tuple[bool, bool, bool, bool] = (True, True, True, True),
) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.float64], list[str]]:
    """Finds one marker per colour in an RGB image: ``(centroids (m, 2), found (m,), areas (m,),
    reasons)``. A centroid is in continuous image coordinates (column, row; pixel (c, r) covers
    [c, c+1) x [r, r+1)); where a point is not found its centroid is 0 and ``reasons[i]`` says
    why ("not seen", "too small", "ambiguous", "at the image edge": a marker cut by the image
    border would put its centroid off its centre, so it is not a detection). ``image_edges``
    (left, top, right, bottom) says which sides of ``image`` are the camera image's border; a
    marker touching another side ("at the window edge") lies across the side of a window."""
    cv2 = _cv2()
    hsv = cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2HSV)
    m = len(colors)
    cen, found, area = np.zeros((m, 2)), np.zeros(m, dtype=bool), np.zeros(m)
    reasons = ["not seen"] * m
    # the coloured pixels (saturated and lit); each colour is then looked for in their bounding box
    pts = cv2.findNonZero(cv2.inRange(hsv, (0, _S_MIN, _V_MIN), (180, 255, 255)))
    if pts is None:
        return cen, found, area, reasons
    c0, r0, w, h = cv2.boundingRect(pts)
    roi = hsv[r0 : r0 + h, c0 : c0 + w]
    for i, c in enumerate(colors):
        hue = _hue(tuple(c))
        lo, hi = hue - hue_tolerance, hue + hue_tolerance
        ranges = [(max(lo, 0.0), min(hi, 180.0))]
        if lo < 0:
            ranges.append((180.0 + lo, 180.0))
        if hi > 180:
            ranges.append((0.0, hi - 180.0))
        mask = None
        for a, b in ranges:
            part = cv2.inRange(roi, (math.ceil(a), _S_MIN, _V_MIN), (math.floor(b), 255, 255))
            mask = part if mask is None else cv2.bitwise_or(mask, part)
        n, _, stats, cents = cv2.connectedComponentsWithStats(mask, connectivity=8)
        if n <= 1:
            continue
        areas = stats[1:, cv2.CC_STAT_AREA].astype(float)
        order = np.argsort(areas)[::-1]
        best = areas[order[0]]
        if best < min_area_px:
            reasons[i] = f"too small ({best:.0f} px)"
            continue
        if len(order) > 1 and areas[order[1]] >= 0.5 * best:
            reasons[i] = f"ambiguous (two blobs of {best:.0f} and {areas[order[1]]:.0f} px)"
            continue
        x0, y0, bw, bh = (int(v) for v in stats[1 + order[0], :4])
        x0, y0 = x0 + c0, y0 + r0
        sides = (x0 == 0, y0 == 0, x0 + bw == image.shape[1], y0 + bh == image.shape[0])
        if any(sides):
            edge = any(t and e for t, e in zip(sides, image_edges, strict=True))
            reasons[i] = "at the image edge" if edge else "at the window edge"
            continue
        # pixel centres are at index + 0.5
        cen[i] = cents[1 + order[0]] + np.array([c0 + 0.5, r0 + 0.5])
        found[i], area[i], reasons[i] = True, best, ""
    return cen, found, area, reasons
