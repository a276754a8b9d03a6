"""The gains of a chain scenario's controller (:class:`ChainGains`: (40)-(43)) and the
projection bounds of its depth parameters (:class:`ChainBounds`: (24))."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from .. import _convert as cv
from .. import ranges as rg
from .._strict import field_names, strict, suggestion

if TYPE_CHECKING:  # pragma: no cover
    pass


# ------------------------------------------------------------------------------------- gains


def _gain_to_core(
    value: Any, n: int | None, fld: str, zero_ok: bool = False
) -> float | list[float] | list[list[float]]:
    """A gain as a float (times I), a diagonal list or a matrix; ``n`` checks the size when
    known. Every nonzero entry is within :data:`avservo.ranges.GAIN` in magnitude, and so is
    the number (0 too when ``zero_ok``: off)."""
    size = f"{n} " if n is not None else ""
    nn = f"{n}x{n}" if n is not None else "square"
    expected = f"a number (times I), a list of {size}diagonal entries or a {nn} matrix"
    expected += f", its entries {rg.GAIN.text()} in magnitude" + (" (0: off)" if zero_ok else "")
    a = cv.real(value, fld, expected)
    if not np.all(np.isfinite(a)) or not rg.GAIN.contains_magnitudes(a):
        raise cv._fail(fld, expected, value)
    if a.ndim == 0 and not (rg.GAIN.contains(a) or zero_ok and float(a) == 0):
        raise cv._fail(fld, expected, value)
    if a.ndim == 0:
        return float(a)
    if a.ndim == 1 and (n is None or a.shape == (n,)) and a.size:
        return a.tolist()
    if a.ndim == 2 and a.shape[0] == a.shape[1] and (n is None or a.shape == (n, n)) and a.size:
        return a.tolist()
    raise cv._fail(fld, expected, f"shape {a.shape}")


@strict
@dataclass
class ChainGains:
    """Gains of the Section IV controller. ``kp``, ``kv`` (2m x 2m), ``l_d`` (dynamic
    parameters), ``l_k``, ``l_z`` (theta_k, theta_z) and ``k_s`` (n x n joint damping, 0 = off)
    are each a number (times I), a list of diagonal entries or a full symmetric positive definite
    matrix; ``alpha`` > 0 weighs the image velocity error in the sliding vector.

    ``scale_by_estimate`` multiplies L_k and L_z entrywise by ``|theta_i(0)| |theta_j(0)|``
    (at least 1e-3 each), so that a scalar gain adapts every parameter at the same relative rate
    whatever its units (px m, m, px). Defaults: those of the 6-joint presets.
    """

    kp: Any = 0.1
    kv: Any = 0.002
    alpha: float = 10.0
    l_d: Any = 1.0
    l_k: Any = 0.01
    l_z: Any = 0.01
    k_s: Any = 5.0
    scale_by_estimate: bool = True
    #: The schedule of L_k and L_z, as :attr:`avservo.Gains.ramp`.
    ramp: Any = None
    #: The depth law's regressor velocity, as :attr:`avservo.Gains.depth_velocity`.
    depth_velocity: str = "measured"
    #: The image measurement behind a camera sensor, as :attr:`avservo.Gains.image_prediction`.
    image_prediction: str = "none"
    #: The composite adaptation's frame weight, as :attr:`avservo.Gains.composite`.
    composite: float = 0.0

    def to_core(self, m: int, n: int, prefix: str = "gains") -> dict[str, Any]:
        scale = cv.boolean(self.scale_by_estimate, f"{prefix}.scale_by_estimate")
        return {
            "kp": _gain_to_core(self.kp, 2 * m, f"{prefix}.kp"),
            "kv": _gain_to_core(self.kv, 2 * m, f"{prefix}.kv"),
            "alpha": cv.scalar(self.alpha, f"{prefix}.alpha", positive=True, within=rg.GAIN),
            "l_d": _gain_to_core(self.l_d, None, f"{prefix}.l_d"),
            "l_k": _gain_to_core(self.l_k, None, f"{prefix}.l_k"),
            "l_z": _gain_to_core(self.l_z, None, f"{prefix}.l_z"),
            "k_s": _gain_to_core(self.k_s, n, f"{prefix}.k_s", zero_ok=True),
            "scale_by_estimate": scale,
            "ramp": cv.ramp(self.ramp, f"{prefix}.ramp"),
            "depth_desired": cv.depth_velocity(self.depth_velocity, f"{prefix}.depth_velocity"),
            "predict_image": cv.image_prediction(self.image_prediction, f"{prefix}.image_prediction"),
            "composite": cv.composite_weight(self.composite, f"{prefix}.composite"),
        }

    @classmethod
    def from_core(cls, d: Mapping[str, Any]) -> ChainGains:
        def g(v: Any) -> Any:
            a = np.asarray(v, dtype=float)
            return float(a) if a.ndim == 0 else a.tolist()

        return cls(
            g(d["kp"]),
            g(d["kv"]),
            float(d["alpha"]),
            g(d["l_d"]),
            g(d["l_k"]),
            g(d["l_z"]),
            g(d["k_s"]),
            bool(d.get("scale_by_estimate", False)),
            None if tuple(d.get("ramp", (0.0, 0.0, 1.0))) == (0.0, 0.0, 1.0) else tuple(d["ramp"]),
            "desired" if d.get("depth_desired", False) else "measured",
            "encoders" if d.get("predict_image", False) else "none",
            float(d.get("composite", 0.0)),
        )


@strict
@dataclass
class ChainBounds:
    """Projection bounds of theta_z (eq. 24 for every point): either relative to the initial
    estimate, ``theta_z(0) +- max(relative |theta_z(0)|, absolute)`` (``min``/``max`` None), or
    explicit ``min``, ``max`` lists (one entry per theta_z, see ``SimResult.parameter_names``). The
    core checks that every estimated depth stays > 0 over the box at q0."""

    relative: float | None = 0.3
    absolute: float | None = 0.1
    min: list[float] | None = None
    max: list[float] | None = None

    @classmethod
    def explicit(cls, min: ArrayLike, max: ArrayLike) -> ChainBounds:  # noqa: A002 - the field names
        form = "a list of numbers, one per theta_z"
        return cls(None, None, cv.real(min, "min", form).tolist(), cv.real(max, "max", form).tolist())

    def to_core(self, fld: str = "bounds") -> dict[str, Any]:
        if self.min is not None or self.max is not None:
            form = "a list of numbers, one per theta_z"
            for name in ("min", "max"):  # each given one's form first
                v = getattr(self, name)
                if v is not None and cv.real(v, f"{fld}.{name}", form).ndim != 1:
                    raise cv._fail(f"{fld}.{name}", form, v)
            for name in ("relative", "absolute"):  # a set one would be ignored: refuse it
                v = getattr(self, name)
                if v is not None:
                    raise cv._fail(f"{fld}.{name}", "None with explicit min and max (the box is min..max)", v)
            if self.min is None or self.max is None:
                raise cv._fail(fld, "both min and max (explicit bounds) or neither", self)
            lo = cv.real(self.min, f"{fld}.min", form)
            if lo.ndim != 1 or not lo.size:
                raise cv._fail(f"{fld}.min", form, self.min)
            hi = cv.real(self.max, f"{fld}.max", f"a list of {lo.size} numbers like min")
            if hi.shape != lo.shape:
                raise cv._fail(f"{fld}.max", f"a list of {lo.size} numbers like min", self.max)
            lo_l = cv.vector(lo, lo.size, f"{fld}.min", within=rg.PARAMETER)
            hi_l = cv.vector(hi, lo.size, f"{fld}.max", within=rg.PARAMETER)
            for i, (a, b) in enumerate(zip(lo_l, hi_l, strict=True)):
                if not a < b:
                    raise cv._fail(f"{fld}.min[{i}]", f"less than max[{i}] = {b}", a)
            return {"min": lo_l, "max": hi_l}
        r = (
            0.0
            if self.relative is None
            else cv.scalar(self.relative, f"{fld}.relative", nonneg=True, within=rg.PARAMETER)
        )
        a = (
            0.0
            if self.absolute is None
            else cv.scalar(self.absolute, f"{fld}.absolute", nonneg=True, within=rg.PARAMETER)
        )
        if r + a <= 0:
            raise cv._fail(fld, "relative > 0 or absolute > 0 (or explicit min and max)", self)
        return {"relative": r, "absolute": a}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], fld: str = "bounds") -> ChainBounds:
        """Bounds given as a dict of their fields: ``{"min": [...], "max": [...]}`` or
        ``{"relative": r, "absolute": a}`` (a missing one takes its default)."""
        names = field_names(cls)
        for k in d:
            if k not in names:
                hint = suggestion(cls, k) if isinstance(k, str) else f"; fields: {', '.join(names)}"
                raise cv._fail(fld, f"a dict of ChainBounds fields{hint}", k)
        if "min" in d or "max" in d:  # explicit bounds: no relative ones unless given (refused)
            return cls(**{"relative": None, "absolute": None, **d})
        return cls(**d)

    @classmethod
    def from_core(cls, d: Mapping[str, Any]) -> ChainBounds:
        if "min" in d:
            return cls.explicit(d["min"], d["max"])
        return cls(float(d["relative"]), float(d["absolute"]))
