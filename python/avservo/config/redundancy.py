"""The secondary objective in the null space of the image Jacobian (psi of eq. (36)):
:class:`Redundancy`, and the checked wrapper of a user's callback."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _convert as cv
from .. import ranges as rg
from .._strict import strict
from ..models.pinhole import FeaturePoint, _vec3

if TYPE_CHECKING:  # pragma: no cover
    pass


#: The null-space objectives, and the fields of :class:`Redundancy` besides ``gain`` each reads
#: (the others must stay None: they would have no effect).
_REDUNDANCY_FIELDS = {
    "none": (),
    "rest_posture": ("q_rest",),
    "joint_limits": (),
    "manipulability": ("link", "offset"),
    "callback": ("psi", "jacobian"),
}
_REDUNDANCY_KINDS = tuple(_REDUNDANCY_FIELDS)


# -------------------------------------------------------------------------------- redundancy


@strict
@dataclass
class Redundancy:
    """The secondary objective in the null space of the image Jacobian (psi of eq. 36), used
    when the arm has more joints than the 2m image coordinates need.

    ``kind``: ``"none"`` (psi = 0), ``"rest_posture"`` (psi = -gain (q - q_rest)),
    ``"joint_limits"`` (gradient descent on the distance to the middle of the joint ranges),
    ``"manipulability"`` (ascent on sqrt(det(J J')) of the point ``offset`` on ``link``) or
    ``"callback"`` (``psi(q) -> (n,)`` given by the user, optionally its ``jacobian(q) ->
    (n, n)``; without it the core differentiates psi along qd numerically). A callback runs in
    the loop at every evaluation, so it slows the run down; an exception it raises ends the run
    and propagates to the caller. Use the constructors below.

    ``max_speed`` (rad/s, None: no limit) limits the null-space motion ``nu = (I - Jhat^+ Jhat)
    psi`` softly: qd_r's null-space term becomes ``nu / sqrt(1 + |nu|^2 / max_speed^2)``, whose
    norm stays below ``max_speed`` (psi is scaled by that factor, so the term stays in the null
    space of Jhat and qdd_r stays its exact derivative; V (46) decreases as without it).
    :func:`avservo.design_redundancy` designs ``gain`` and ``max_speed`` for a scenario.
    """

    kind: str = "none"
    gain: float = 1.0
    q_rest: list[float] | None = None
    link: int | str | None = None
    offset: Any = None
    psi: Callable[[NDArray[np.float64]], ArrayLike] | None = None
    jacobian: Callable[[NDArray[np.float64]], ArrayLike] | None = None
    max_speed: float | None = None

    @classmethod
    def rest_posture(cls, q: ArrayLike, gain: float = 1.0, max_speed: float | None = None) -> Redundancy:
        q_rest = cv.real(q, "q", "a vector of joint angles").tolist()
        return cls("rest_posture", gain, q_rest=q_rest, max_speed=max_speed)

    @classmethod
    def joint_limits(cls, gain: float = 1.0, max_speed: float | None = None) -> Redundancy:
        return cls("joint_limits", gain, max_speed=max_speed)

    @classmethod
    def manipulability(
        cls,
        gain: float = 1.0,
        link: int | str = -1,
        offset: ArrayLike = (0, 0, 0),
        max_speed: float | None = None,
    ) -> Redundancy:
        return cls("manipulability", gain, link=link, offset=_vec3(offset, "offset"), max_speed=max_speed)

    @classmethod
    def callback(
        cls,
        psi: Callable[[NDArray[np.float64]], ArrayLike],
        jacobian: Callable[[NDArray[np.float64]], ArrayLike] | None = None,
        max_speed: float | None = None,
    ) -> Redundancy:
        return cls("callback", psi=psi, jacobian=jacobian, max_speed=max_speed)

    def to_core(self, chain: Any, n: int, fld: str = "redundancy") -> dict[str, Any]:
        kind = self.kind
        if not isinstance(kind, str) or kind not in _REDUNDANCY_KINDS:
            raise cv._fail(f"{fld}.kind", f"one of {', '.join(_REDUNDANCY_KINDS)}", kind)
        gain = cv.scalar(self.gain, f"{fld}.gain", nonneg=True)  # checked even when unused
        if gain != 0 and not rg.GAIN.contains(np.float64(gain)):
            raise cv._fail(f"{fld}.gain", f"a number >= 0, 0 or {rg.GAIN.text()}", self.gain)
        for name in ("q_rest", "link", "offset", "psi", "jacobian"):
            v = getattr(self, name)
            if v is not None and name not in _REDUNDANCY_FIELDS[kind]:
                raise cv._fail(f"{fld}.{name}", "None", v, f"it has no effect with {fld}.kind = {kind!r}")
        speed = None
        if self.max_speed is not None:
            if kind == "none":  # it would limit nothing: refused rather than ignored
                raise cv._fail(
                    f"{fld}.max_speed", "None without a null-space objective (kind 'none')", self.max_speed
                )
            speed = cv.scalar(self.max_speed, f"{fld}.max_speed", positive=True, within=rg.SPEED)
        if kind == "none":
            return {"kind": "none"}
        if kind == "callback":
            if not callable(self.psi):
                raise cv._fail(f"{fld}.psi", "a callable q -> psi (n,)", self.psi)
            if self.jacobian is not None and not callable(self.jacobian):
                raise cv._fail(f"{fld}.jacobian", "None or a callable q -> d psi / dq (n, n)", self.jacobian)
            out: dict[str, Any] = {"kind": "callback", "psi": self.psi, "jacobian": self.jacobian}
        else:
            out = {"kind": kind, "gain": gain}
        if kind == "rest_posture":
            out["q_rest"] = cv.vector(self.q_rest, n, f"{fld}.q_rest", within=rg.ANGLE)
        elif kind == "manipulability":
            p = FeaturePoint(
                -1 if self.link is None else self.link, [0, 0, 0] if self.offset is None else self.offset
            )
            pt = p.to_core(chain, fld)
            out["link"], out["offset"] = pt["link"], pt["offset"]
        if speed is not None:  # absent: no limit (as the core writes it)
            out["max_speed"] = speed
        return out

    @classmethod
    def from_core(cls, d: Mapping[str, Any] | None) -> Redundancy:
        if not d:
            return cls()
        kind = str(d.get("kind", "none"))
        q_rest = d.get("q_rest")
        offset = d.get("offset")
        return cls(
            kind,
            float(d.get("gain", 1.0)),
            None if q_rest is None else [float(v) for v in q_rest],
            None if d.get("link") is None else int(d["link"]),
            None if offset is None else [float(v) for v in offset],
            d.get("psi"),
            d.get("jacobian"),
            None if d.get("max_speed") is None else float(d["max_speed"]),
        )


def _checked_callable(
    fn: Callable[..., Any], shape: tuple[int, ...], fld: str, errors: list[BaseException]
) -> Callable[..., Any]:
    """The user's callable, given q as a numpy array, its output checked for shape and
    finiteness; the first exception it raises is also kept in ``errors`` (so that it reaches
    the caller whatever the core makes of it)."""

    def wrapped(q: Any) -> NDArray[np.float64]:
        try:
            out = np.ascontiguousarray(
                cv.array(fn(np.array(q, dtype=float)), shape, f"{fld} (its return value)")
            )
        except BaseException as e:
            if not errors:
                errors.append(e)
            raise
        return out

    wrapped.__wrapped__ = fn  # type: ignore[attr-defined]
    return wrapped
