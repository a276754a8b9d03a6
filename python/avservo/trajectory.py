"""Desired image paths."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _convert as cv
from . import ranges as rg
from ._strict import strict

__all__ = ["Circle"]


@strict
@dataclass
class Circle:
    """Desired image path ``x_d(t) = center + radius [sin(omega t + phase), cos(omega t + phase)]``
    (px; omega in rad/s)."""

    center: list[float] = field(default_factory=lambda: [250.0, 250.0])
    radius: float = 30.0
    omega: float = 1.0
    phase: float = math.pi / 2

    def __call__(self, t: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """x_d, its velocity and its acceleration at the times t (arrays of shape (len(t), 2))."""
        expected = "a time or a vector of finite times (s)"
        t = np.atleast_1d(cv.real(t, "t", expected))
        if t.ndim != 1 or not np.isfinite(t).all():
            raise cv._fail("t", expected, f"shape {t.shape}" if t.ndim != 1 else "a time that is not finite")
        p = self._to_core()
        c = np.asarray(p["center"])
        r, w = p["radius"], p["omega"]
        with np.errstate(all="ignore"):
            a = w * t + p["phase"]
            s, co = np.sin(a), np.cos(a)
            x = c + r * np.stack([s, co], axis=1)
            xd = r * w * np.stack([co, -s], axis=1)
            xdd = -r * w * w * np.stack([s, co], axis=1)
        if not (np.isfinite(x).all() and np.isfinite(xd).all() and np.isfinite(xdd).all()):
            raise cv._fail(
                "t", "times at which the path is finite (|omega t| below 1.8e308)", "a time too large"
            )
        return x, xd, xdd

    def _to_core(self, prefix: str = "trajectory") -> dict[str, Any]:
        return {
            "center": cv.vector(self.center, 2, f"{prefix}.center", within=rg.PIXEL),
            "radius": cv.scalar(self.radius, f"{prefix}.radius", nonneg=True, within=rg.PIXEL_SIZE),
            "omega": cv.scalar(self.omega, f"{prefix}.omega", within=rg.SPEED),
            "phase": cv.scalar(self.phase, f"{prefix}.phase", within=rg.ANGLE),
        }
