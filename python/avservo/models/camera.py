"""The fixed pinhole camera of the paper scenario, and the parameterisations of Property 4."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _convert as cv
from .. import _core
from .. import ranges as rg
from .._strict import strict

__all__ = ["Camera", "THETA_K_NAMES", "THETA_Z_NAMES", "camera_regressors"]

#: Names of the kinematic parameters theta_k, eq. (7).
THETA_K_NAMES = ["alpha_x l2", "alpha_x l3", "alpha_y l2", "alpha_y l3", "l2", "l3"]
#: Names of the depth parameters theta_z, eq. (6).
THETA_Z_NAMES = ["d", "l2", "l3"]


@strict
@dataclass
class Camera:
    """Fixed pinhole camera: optical centre at (distance, 0, height) in the base frame,
    optical axis along -x of the base, image u along +y, v along -z, principal point (0, 0).
    Depth ``z = d - r_x``; image point ``x = [alpha_x r_y / z, alpha_y (height - r_z) / z]`` px.

    The spec puts the centre at the height of joint 2 (height = l1 = 0.5 m). The controller
    does not need the height: its parameterisation is the same for any height.
    """

    distance: float = 2.0
    alpha_x: float = 1000.0
    alpha_y: float = 1000.0
    height: float = 0.5

    def _to_core(self, prefix: str = "camera") -> dict[str, Any]:
        return {
            "distance": cv.scalar(self.distance, f"{prefix}.distance", positive=True, within=rg.LENGTH),
            "height": cv.scalar(self.height, f"{prefix}.height", within=rg.POSITION),
            "alpha_x": cv.scalar(self.alpha_x, f"{prefix}.alpha_x", positive=True, within=rg.FOCAL),
            "alpha_y": cv.scalar(self.alpha_y, f"{prefix}.alpha_y", positive=True, within=rg.FOCAL),
        }

    def project(self, r: ArrayLike) -> NDArray[np.float64]:
        """Image point (px) of a base-frame point r (m), eq. (2). A point at or behind the
        optical centre (depth <= 0), or one whose image overflows, raises
        :class:`avservo.ConfigError` (a ValueError) naming it."""
        cam, rv = self._to_core(), cv.vector(r, 3, "r")
        _in_front(self.depth(rv), rv)
        return _finite(_core.camera_model(cam, "project", rv), "r", rv)

    def depth(self, r: ArrayLike) -> float:
        """Depth z (m) of a base-frame point along the optical axis."""
        rv = cv.vector(r, 3, "r")
        return float(_finite(np.float64(_core.camera_model(self._to_core(), "depth", rv)), "r", rv))

    def image_velocity(self, r: ArrayLike, rdot: ArrayLike) -> NDArray[np.float64]:
        """True image velocity xdot = (1/z) L(x) rdot (px/s), eq. (4); refuses a point at or
        behind the optical centre, as :meth:`project` does."""
        cam, rv, vv = self._to_core(), cv.vector(r, 3, "r"), cv.vector(rdot, 3, "rdot")
        _in_front(self.depth(rv), rv)
        return _finite(_core.camera_model(cam, "image_velocity", rv, vv), "r", rv)


def _in_front(z: float, r: list[float], fld: str = "r") -> None:
    """Refuses a point at or behind the optical centre (depth z <= 0), naming it."""
    if not z > 0:
        raise cv._fail(
            fld, "a point in front of the camera (depth > 0 along the optical axis)", r, f"depth {z:.6g} m"
        )


def _finite(out: Any, fld: str, r: Any) -> Any:
    """``out`` if every entry is finite; otherwise a refusal of the point that made it overflow."""
    if not np.all(np.isfinite(out)):
        raise cv._fail(fld, "a point whose image is finite (not too close to the optical centre)", r)
    return out


def camera_regressors(
    q: ArrayLike, qd: ArrayLike, x: ArrayLike, theta_k: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """The parameter-free regressors of the paper's arm and camera at (q, qd, x):

    - ``Y_z`` (3,): ``z = Y_z(q) theta_z``, eq. (6);
    - ``Y_k`` (2, 6): ``z xdot = J(q) qd = Y_k(q, qd, x) theta_k``, eq. (7);
    - ``Jhat`` (2, 3) for the given theta_k: ``Jhat qd = Y_k theta_k``, eq. (8).
    """
    return _core.arm3_camera_regressors(
        cv.vector(q, 3, "q"), cv.vector(qd, 3, "qd"), cv.vector(x, 2, "x"), cv.vector(theta_k, 6, "theta_k")
    )
