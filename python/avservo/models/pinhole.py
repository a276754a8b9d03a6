"""The true camera and feature points of a chain scenario (Section IV, eqs. 32-46): a fixed
:class:`PinholeCamera` and the :class:`FeaturePoint` s on the robot."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _convert as cv
from .. import ranges as rg
from .._errors import ConfigError
from .._strict import strict

if TYPE_CHECKING:  # pragma: no cover
    pass


def _vec3(value: Any, fld: str, within: rg.Range | None = None) -> list[float]:
    return cv.vector(value, 3, fld, expected="3 numbers", within=within)


# ------------------------------------------------------------------------------------ camera


@strict
@dataclass
class PinholeCamera:
    """A fixed pinhole camera: ``rotation`` (3x3, its columns are the image u axis, the image v
    axis and the optical axis, in the base frame), optical centre ``position`` (m, base frame),
    scale factors ``alpha_x``, ``alpha_y`` (px) and principal point ``u0``, ``v0`` (px).

    A point r is seen at ``u = alpha_x (c_u . d) / z + u0``, ``v = alpha_y (c_v . d) / z + v0``
    with ``d = r - position`` and depth ``z = c_z . d``.
    """

    rotation: Any = field(default_factory=lambda: np.eye(3))
    position: Any = field(default_factory=lambda: np.zeros(3))
    alpha_x: float = 800.0
    alpha_y: float = 800.0
    u0: float = 0.0
    v0: float = 0.0

    @classmethod
    def look_at(
        cls,
        eye: ArrayLike,
        target: ArrayLike,
        up: ArrayLike = (0.0, 0.0, 1.0),
        alpha: ArrayLike = (800.0, 800.0),
        principal: ArrayLike = (320.0, 240.0),
    ) -> PinholeCamera:
        """A camera at ``eye`` looking at ``target``: optical axis z = normalize(target - eye),
        u axis x = normalize(z x up), v axis y = z x x (so v points away from ``up``)."""
        e = np.asarray(_vec3(eye, "eye"))
        t = np.asarray(_vec3(target, "target"))
        u = np.asarray(_vec3(up, "up"))
        a = cv.vector(alpha, 2, "alpha", positive=True)
        p = cv.vector(principal, 2, "principal")
        z = t - e
        if np.linalg.norm(z) < 1e-9:
            raise cv._fail("target", "a point distinct from the eye", target)
        z = z / np.linalg.norm(z)
        x = np.cross(z, u)
        if np.linalg.norm(x) < 1e-9:
            raise cv._fail("up", "a direction not parallel to the optical axis", up)
        x = x / np.linalg.norm(x)
        y = np.cross(z, x)
        return cls(np.column_stack([x, y, z]), e, a[0], a[1], p[0], p[1])

    def _points(self, points: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64], Any]:
        """The points (k, 3), finite, in the camera frame (k, 3), and how to name point i."""
        expected = "a point (3 numbers) or an array of shape (k, 3) of finite numbers"
        r = cv.real(points, "points", expected)
        one = r.ndim == 1
        r = np.atleast_2d(r)
        if r.ndim != 2 or r.shape[1] != 3:
            raise cv._fail("points", expected, f"shape {r.shape}")
        if not np.all(np.isfinite(r)):
            i = int(np.nonzero(~np.isfinite(r).all(axis=1))[0][0])
            raise cv._fail("points" if one else f"points[{i}]", expected, r[i].tolist())
        c = self.to_core()
        with np.errstate(all="ignore"):
            cam = (r - np.asarray(c["position"])) @ np.asarray(c["rotation"])
        return r, cam, (lambda i: "points" if one else f"points[{i}]")

    def depth(self, points: ArrayLike) -> NDArray[np.float64]:
        """Depths z (k,) (m) of points (k, 3) in the base frame."""
        r, c, name = self._points(points)
        bad = np.nonzero(~np.isfinite(c[:, 2]))[0]
        if bad.size:
            raise cv._fail(name(int(bad[0])), "a point whose depth is finite", r[bad[0]].tolist())
        return c[:, 2]

    def project(self, points: ArrayLike) -> NDArray[np.float64]:
        """Image coordinates (k, 2) (px) of points (k, 3) (m, base frame); a single 3-vector
        gives shape (1, 2). A point at or behind the optical centre (depth <= 0), or one whose
        image overflows, raises :class:`avservo.ConfigError` (a ValueError) naming it
        (``points[i]``)."""
        r, c, name = self._points(points)
        behind = np.nonzero(~(c[:, 2] > 0))[0]
        if behind.size:
            i = int(behind[0])
            raise cv._fail(
                name(i),
                "a point in front of the camera (depth > 0 along its optical axis)",
                r[i].tolist(),
                f"depth {c[i, 2]:.6g} m",
            )
        d = self.to_core()
        with np.errstate(all="ignore"):
            out = np.column_stack(
                [d["alpha_x"] * c[:, 0] / c[:, 2] + d["u0"], d["alpha_y"] * c[:, 1] / c[:, 2] + d["v0"]]
            )
        bad = np.nonzero(~np.isfinite(out).all(axis=1))[0]
        if bad.size:
            i = int(bad[0])
            expected = "a point whose image is finite (not too close to the optical centre)"
            raise cv._fail(name(i), expected, r[i].tolist())
        return out

    def to_core(self, fld: str = "camera") -> dict[str, Any]:
        rot = cv.array(self.rotation, (3, 3), f"{fld}.rotation", "a 3x3 rotation matrix")
        if (
            np.abs(rot).max() > 1 + 1e-9
            or np.abs(rot.T @ rot - np.eye(3)).max() > 1e-9
            or np.linalg.det(rot) < 0
        ):
            raise cv._fail(f"{fld}.rotation", "a rotation matrix (orthonormal, det +1)", rot.tolist())
        return {
            "rotation": rot.tolist(),
            "position": _vec3(self.position, f"{fld}.position", rg.POSITION),
            "alpha_x": cv.scalar(self.alpha_x, f"{fld}.alpha_x", positive=True, within=rg.FOCAL),
            "alpha_y": cv.scalar(self.alpha_y, f"{fld}.alpha_y", positive=True, within=rg.FOCAL),
            "u0": cv.scalar(self.u0, f"{fld}.u0", within=rg.PIXEL),
            "v0": cv.scalar(self.v0, f"{fld}.v0", within=rg.PIXEL),
        }

    @classmethod
    def from_core(cls, d: Mapping[str, Any]) -> PinholeCamera:
        return cls(
            np.array(d["rotation"], dtype=float),
            np.array(d["position"], dtype=float),
            float(d["alpha_x"]),
            float(d["alpha_y"]),
            float(d["u0"]),
            float(d["v0"]),
        )


# ---------------------------------------------------------------------------- feature points


@strict
@dataclass
class FeaturePoint:
    """A point fixed on the robot: ``offset`` (m) in the frame of ``link``, a link index
    (negative counts from the end) or a link, joint or frame name of the chain (see
    :meth:`avservo.SerialChain.resolve_point`)."""

    link: int | str = -1
    offset: Any = field(default_factory=lambda: [0.0, 0.0, 0.0])

    def to_core(self, chain: Any, fld: str) -> dict[str, Any]:
        off = _vec3(self.offset, f"{fld}.offset", rg.POSITION)
        link = self.link
        if isinstance(link, bool) or not isinstance(link, (int, np.integer, str)):
            raise cv._fail(f"{fld}.link", "a link index or a link, joint or frame name", link)
        n = len(chain.joints)
        if isinstance(link, str):
            try:
                i, o = chain.resolve_point(link, off)
            except ConfigError as e:
                raise ConfigError(
                    str(e).replace("invalid link", f"invalid {fld}.link", 1), f"{fld}.link", e.expected
                ) from None
            return {"link": int(i), "offset": [float(v) for v in o]}
        i = int(link)
        if not -n <= i < n:
            raise cv._fail(f"{fld}.link", f"a link index in [-{n}, {n}) of the {n}-joint chain", i)
        return {"link": i % n, "offset": off}

    @classmethod
    def from_core(cls, d: Mapping[str, Any]) -> FeaturePoint:
        return cls(int(d["link"]), [float(v) for v in d["offset"]])


def _points_to_core(points: Any, chain: Any, fld: str) -> list[dict[str, Any]]:
    if isinstance(points, FeaturePoint) or not isinstance(points, Sequence) or not points:
        raise cv._fail(fld, "a non-empty list of avservo.FeaturePoint", points)
    out = []
    for i, p in enumerate(points):
        if not isinstance(p, FeaturePoint):
            raise cv._fail(f"{fld}[{i}]", "an avservo.FeaturePoint(link, offset)", p)
        out.append(p.to_core(chain, f"{fld}[{i}]"))
    return out
