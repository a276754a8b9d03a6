"""Desired image paths."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _convert as cv
from .. import ranges as rg
from .._strict import strict

__all__ = ["Circle"]


@strict
@dataclass
class Circle:
    """Desired image path ``x_d(t) = center + radius [sin(omega t + phase), cos(omega t + phase)]``
    (px; omega in rad/s), plus its ``harmonics``: at most 3 further circles
    ``(radius_j, omega_j, phase_j)`` added the same way, a path with several frequencies that
    excites more of the estimates (``avservo.scenario_for(..., path="excite")``)."""

    center: list[float] = field(default_factory=lambda: [250.0, 250.0])
    radius: float = 30.0
    omega: float = 1.0
    phase: float = math.pi / 2
    harmonics: list[Any] = field(default_factory=list)

    def scaled_speed(self, k: float) -> Circle:
        """The same path run ``k`` times as fast (every term's omega times k)."""
        import dataclasses

        terms = [(r, w * k, p) for r, w, p in self._to_core()["harmonics"]]
        return dataclasses.replace(self, omega=self.omega * k, harmonics=terms)

    @property
    def slowest(self) -> float:
        """The smallest non-zero |omega| of its terms (rad/s; 0 for a still path)."""
        ws = [abs(float(self.omega))] + [abs(w) for _, w, _ in self._to_core()["harmonics"]]
        return min((w for w in ws if w > 0), default=0.0)

    def __call__(self, t: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """x_d, its velocity and its acceleration at the times t (arrays of shape (len(t), 2))."""
        expected = "a time or a vector of finite times (s)"
        t = np.atleast_1d(cv.real(t, "t", expected))
        if t.ndim != 1 or not np.isfinite(t).all():
            raise cv._fail("t", expected, f"shape {t.shape}" if t.ndim != 1 else "a time that is not finite")
        p = self._to_core()
        c = np.asarray(p["center"])
        r, w = p["radius"], p["omega"]
        x = np.broadcast_to(c, (len(t), 2)).copy()
        xd, xdd = np.zeros_like(x), np.zeros_like(x)
        with np.errstate(all="ignore"):
            for rj, wj, ph in [(r, w, p["phase"]), *p["harmonics"]]:
                a = wj * t + ph
                s, co = np.sin(a), np.cos(a)
                x += rj * np.stack([s, co], axis=1)
                xd += rj * wj * np.stack([co, -s], axis=1)
                xdd += -rj * wj * wj * np.stack([s, co], axis=1)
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
            "harmonics": _harmonics(self.harmonics, f"{prefix}.harmonics"),
        }


def _harmonics(value: Any, fld: str) -> list[list[float]]:
    expected = "a list of at most 3 (radius >= 0 px, omega rad/s, phase rad)"
    if value is None or isinstance(value, (str, bytes)) or not hasattr(value, "__len__"):
        raise cv._fail(fld, expected, value)
    a = cv.real(list(value), fld, expected) if len(value) else np.zeros((0, 3))
    if a.ndim != 2 or a.shape[1] != 3 or len(a) > 3 or not np.all(np.isfinite(a)) or np.any(a[:, 0] < 0):
        raise cv._fail(fld, expected, value)
    for j, (r, w, ph) in enumerate(a):
        cv.scalar(r, f"{fld}[{j}].radius", nonneg=True, within=rg.PIXEL_SIZE)
        cv.scalar(w, f"{fld}[{j}].omega", within=rg.SPEED)
        cv.scalar(ph, f"{fld}[{j}].phase", within=rg.ANGLE)
    return a.tolist()
