"""Where :func:`avservo.scenario_for` puts a chain and its camera: the default posture
(:func:`default_posture`) and a camera looking at the points (:func:`_camera_for`)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import _convert as cv
from .loop import _lists

__all__ = ["default_posture"]


def _up(robot: Any) -> NDArray[np.float64]:
    g = np.asarray(robot.gravity_acceleration, dtype=float)
    return -g / np.linalg.norm(g) if np.linalg.norm(g) > 0 else np.array([0.0, 0.0, 1.0])


class _Posture:
    """Scores postures of a chain for :func:`default_posture` (one core dict, resolved points)."""

    def __init__(self, robot: Any, points: Sequence[Any]) -> None:
        from .. import _core

        self.fk = lambda q: np.asarray(_core.chain_fk(self.core, [float(v) for v in q]))
        self.core = _lists(robot.to_core())
        self.pts = [robot.resolve_point(p.link, p.offset) for p in points]
        self.axes = [np.asarray(j.axis, dtype=float) / np.linalg.norm(j.axis) for j in robot.joints]
        self.up = _up(robot)
        self.n = robot.dof

    def score(self, q: NDArray[np.float64]) -> tuple[float, float]:
        """(inverse condition number of the last point link's 6 x n Jacobian with its linear
        rows divided by the reach, lowest height of a point above the base)."""
        fk = self.fk(q)
        link, off = self.pts[-1]
        tip = fk[link][:3, :3] @ off + fk[link][:3, 3]
        reach = max(float(np.linalg.norm(tip - fk[0][:3, 3])), 1e-3)
        jac = np.zeros((6, self.n))
        for i in range(link + 1):
            w = fk[i][:3, :3] @ self.axes[i]
            jac[:3, i] = w
            jac[3:, i] = np.cross(w, tip - fk[i][:3, 3]) / reach
        sv = np.linalg.svd(jac, compute_uv=False)[: min(6, self.n)]
        base = float(self.up @ fk[0][:3, 3])
        heights = [float(self.up @ (fk[k][:3, :3] @ o + fk[k][:3, 3])) - base for k, o in self.pts]
        return float(sv[-1] / max(sv[0], 1e-300)), min(heights)


def default_posture(robot: Any, points: Sequence[Any], seed: int = 0) -> NDArray[np.float64]:
    """The default q0 of :func:`scenario_for`: the middle of the joint ranges (0 for an
    unlimited joint; a range wider than 2 pi counts as unlimited) when the last point's link is
    well conditioned there (inverse condition number of its 6 x n Jacobian, linear rows over
    the reach, >= 0.1) and every point is at least 5 cm above the first joint's frame (along
    -gravity); otherwise the best of 400 seeded postures within 1 rad of it (and within the
    limits) by that number less 0.02 |q - mid|, among those with the points that high."""
    lim = robot.limits
    wide = ~np.isfinite(lim).all(axis=1) | (lim[:, 1] - lim[:, 0] > 2 * math.pi)
    mid = np.zeros(robot.dof)
    mid[~wide] = 0.5 * (lim[~wide, 0] + lim[~wide, 1])  # (inf - inf would warn)
    post = _Posture(robot, points)
    score, height = post.score(mid)
    if score >= 0.1 and height >= 0.05:
        return mid
    rng = np.random.default_rng(seed)
    best, best_q = -math.inf, mid
    for _ in range(400):
        q = np.clip(mid + rng.uniform(-1.0, 1.0, robot.dof), lim[:, 0], lim[:, 1])
        sc_, h = post.score(q)
        val = sc_ - 0.02 * float(np.linalg.norm(q - mid))
        if h >= 0.05 and val > best:
            best, best_q = val, q
    return best_q


def _camera_for(
    robot: Any,
    points: Sequence[Any],
    q0: NDArray[np.float64],
    distance: float,
    direction: Any,
    alpha: float,
    size: Any,
) -> Any:
    from ..models.pinhole import PinholeCamera

    up = _up(robot)
    r = np.array([robot.point(q0, p.link, p.offset) for p in points])
    centre = r.mean(axis=0)
    base = robot.forward_kinematics(q0)[0][:3, 3]
    radial = centre - base
    radial -= (radial @ up) * up
    if np.linalg.norm(radial) < 1e-6:
        radial = np.array([1.0, 0.0, 0.0]) - up[0] * up
    radial /= np.linalg.norm(radial)
    if direction is None:
        side = np.cross(up, radial)
        c30, s30 = math.cos(math.pi / 6), math.sin(math.pi / 6)
        horiz = c30 * radial + s30 * side
        d = c30 * horiz + s30 * up
    else:
        d = np.asarray(cv.vector(direction, 3, "camera_direction"))
        if np.linalg.norm(d) < 1e-9:
            raise cv._fail(
                "camera_direction", "a nonzero direction (from the points to the camera)", direction
            )
        d = d / np.linalg.norm(d)
        if abs(d @ up) > 1 - 1e-9:
            # straight above (or below) the points: the image's up is the arm's radial direction
            # (from its base to the points), gravity having no component across the view
            up = radial
    w, h = cv.vector(size, 2, "image_size", positive=True)
    return PinholeCamera.look_at(centre + distance * d, centre, up, (alpha, alpha), (w / 2, h / 2))
