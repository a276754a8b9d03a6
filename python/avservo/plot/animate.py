"""An animation of a run without OpenGL: matplotlib, written as GIF (Pillow) or MP4 (ffmpeg).

- :func:`animate`: writes the animation of a run (the :class:`avservo.SimResult` of the paper's arm or
  of any chain and m points) to ``.gif`` or ``.mp4``.
- :func:`frame`: one frame at time ``t`` as a ``Figure`` (for stills and tests).

Left panel, the scene in 3-D (base frame, m): the arm (base (0, 0, 0), shoulder (0, 0, l1),
elbow (0, 0, l1) + l2 e2 with e2 = [c1 c2, s1 c2, s2], tip = forward kinematics), the tip's
trail, the fixed camera as a small pyramid at (d, 0, height) looking along -x, its field of view
(a frustum drawn out to the plane x = 0 of the base) and the line of sight to the feature point.
The desired image point is drawn in 3-D too, back-projected to the current true depth.

Right panel, the image plane (u, v in px, v pointing down, equal scale): the desired path, the
actual path so far, the current point and the current desired point.

A chain run draws the chain as the polyline through the base and every link frame's origin
(``SerialChain.forward_kinematics``), every feature point's trail and line of sight, and the
scenario's :class:`avservo.PinholeCamera` (centre ``position``, axes the columns of
``rotation``) with its field of view out to 1.15 x the largest depth of the run; its default
sensor is ``(2 u0, 2 v0)`` px (the principal point at the centre) when u0, v0 > 0.

Field of view: the paper gives the camera's scale factors alpha_x, alpha_y but no image size.
The animation assumes a ``image_size`` = (W, H) px sensor centred at the principal point (0, 0),
so the half-angles are ``atan(W / (2 alpha_x))`` and ``atan(H / (2 alpha_y))``. The default
1024 x 768 px (half-angles 27.1 and 21.0 deg with alpha = 1000 px) holds the paper's path
(u, v in 220..281 px); a 640 x 480 px sensor would not (its v edge is at 240 px).

Speed: the figure is built once and its artists are updated in place each frame; frames are
decimated to at most ``max_frames``; for GIF the static part is drawn once and only the moving
artists are redrawn (blitting), with one palette for all frames. A 200-frame GIF of the 20 s
paper run (880 x 416 px, about 3 MB) takes about 2 s on a 2-core machine.
"""

from __future__ import annotations

import math
import shutil
from os import PathLike
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .. import _convert as cv
from .. import ranges as rg
from .style import _colour, _pyplot

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = ["animate", "frame", "field_of_view", "joint_positions", "DEFAULT_IMAGE_SIZE"]

#: Assumed sensor size (W, H) in px, centred at the principal point (0, 0).
DEFAULT_IMAGE_SIZE = (1024, 768)

_FIGSIZE = (11.0, 5.2)
_TRAIL_POINTS = 2000  # samples kept for the trails (the 1 kHz record is thinned to this)


# ----------------------------------------------------------------------------- geometry


def _scenario(res: Any) -> Any:
    sc = getattr(res, "scenario", None)
    if sc is None:
        from ..config.scenario import paper_scenario

        sc = paper_scenario()
    return sc


def joint_positions(robot: Any, q: Any) -> np.ndarray:
    """Base, shoulder, elbow and tip of the arm (m), shape (..., 4, 3), for q of shape (..., 3).

    base (0, 0, 0), shoulder (0, 0, l1), elbow = shoulder + l2 e2, tip = elbow + l3 e3, with
    e2 = [c1 c2, s1 c2, s2] and e3 = [c1 c23, s1 c23, s23]: the tip is the forward kinematics.
    """
    q = np.asarray(q, dtype=float)
    l1, l2, l3 = (float(v) for v in robot.link_lengths)
    q1, q2, q3 = q[..., 0], q[..., 1], q[..., 2]
    c1, s1 = np.cos(q1), np.sin(q1)
    e2 = np.stack([c1 * np.cos(q2), s1 * np.cos(q2), np.sin(q2)], axis=-1)
    e3 = np.stack([c1 * np.cos(q2 + q3), s1 * np.cos(q2 + q3), np.sin(q2 + q3)], axis=-1)
    base = np.zeros(q.shape[:-1] + (3,))
    shoulder = base.copy()
    shoulder[..., 2] = l1
    elbow = shoulder + l2 * e2
    tip = elbow + l3 * e3
    return np.stack([base, shoulder, elbow, tip], axis=-2)


def field_of_view(camera: Any, image_size: tuple[float, float] = DEFAULT_IMAGE_SIZE) -> tuple[float, float]:
    """Half-angles (rad) of the camera's field of view, horizontal (u) and vertical (v), for
    a sensor of ``image_size`` = (W, H) px centred at the principal point."""
    w, h = image_size
    return math.atan(0.5 * w / float(camera.alpha_x)), math.atan(0.5 * h / float(camera.alpha_y))


def _back_project(camera: Any, x: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Base-frame point (m) seen at image point x (px) at depth z (m)."""
    x = np.asarray(x, dtype=float)
    z = np.asarray(z, dtype=float)
    return np.stack(
        [
            float(camera.distance) - z,
            x[..., 0] * z / float(camera.alpha_x),
            float(camera.height) - x[..., 1] * z / float(camera.alpha_y),
        ],
        axis=-1,
    )


def _frustum(camera: Any, image_size: tuple[float, float], depth: float) -> np.ndarray:
    """The 4 corners (m) of the field of view at ``depth`` in front of the camera, (4, 3)."""
    w, h = image_size
    corners = np.array([[-w / 2, -h / 2], [w / 2, -h / 2], [w / 2, h / 2], [-w / 2, h / 2]])
    return _back_project(camera, corners, np.full(4, depth))


# ------------------------------------------------------------------------------- geometry


class _PaperGeometry:
    """The paper's 3-joint arm (joints by :func:`joint_positions`, the tip its one feature
    point) and its camera at (d, 0, height) looking along -x."""

    def __init__(self, sc: Any) -> None:
        self.robot, self.cam = sc.robot, sc.camera
        self.centre = np.array([float(self.cam.distance), 0.0, float(self.cam.height)])
        self.alpha = (float(self.cam.alpha_x), float(self.cam.alpha_y))
        self.camera_label = "camera (looks along -x)"
        self.default_image_size = DEFAULT_IMAGE_SIZE

    def joints(self, q: np.ndarray) -> np.ndarray:
        return joint_positions(self.robot, q)

    def points(self, joints: np.ndarray) -> np.ndarray:
        return joints[..., 3:4, :]

    def back_project(self, x: np.ndarray, z: np.ndarray) -> np.ndarray:
        return _back_project(self.cam, x, z)

    def frustum(self, image_size: tuple[float, float], depth: float) -> np.ndarray:
        return _frustum(self.cam, image_size, depth)

    def far_depth(self, z: np.ndarray) -> float:
        return float(self.cam.distance)  # out to the base's plane x = 0

    def limits(self, far: np.ndarray, extra: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        l1, l2, l3 = (float(v) for v in self.robot.link_lengths)
        reach, d = l2 + l3, float(self.cam.distance)
        lo = np.array([-0.25, -max(reach, far[:, 1].max()), 0.0])
        hi = np.array([d + 0.25, max(reach, far[:, 1].max()), max(l1 + reach, far[:, 2].max())])
        lo[2] = min(0.0, far[:, 2].min())
        return lo, hi


class _ChainGeometry:
    """Any :class:`avservo.SerialChain` (joints: the base and every link frame's origin, by its
    forward kinematics; the scenario's m feature points) and a :class:`avservo.PinholeCamera`."""

    def __init__(self, sc: Any) -> None:
        self.robot, self.cam = sc.robot, sc.camera
        self.where = [self.robot.resolve_point(p.link, p.offset) for p in sc.points]
        self.rot = np.asarray(self.cam.rotation, dtype=float)
        self.centre = np.asarray(self.cam.position, dtype=float)
        self.alpha = (float(self.cam.alpha_x), float(self.cam.alpha_y))
        self.principal = (float(self.cam.u0), float(self.cam.v0))
        self.camera_label = "camera"
        u0, v0 = self.principal
        self.default_image_size = (2 * u0, 2 * v0) if u0 > 0 and v0 > 0 else DEFAULT_IMAGE_SIZE
        self._poses: dict[bytes, np.ndarray] = {}

    def _fk(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        flat = q.reshape(-1, q.shape[-1])
        poses = np.stack([np.asarray(self.robot.forward_kinematics(qk), dtype=float) for qk in flat])
        return poses.reshape(q.shape[:-1] + poses.shape[1:])  # (..., n, 4, 4)

    def joints(self, q: np.ndarray) -> np.ndarray:
        poses = self._fk(q)
        base = np.zeros(poses.shape[:-3] + (1, 3))
        return np.concatenate([base, poses[..., :3, 3], self._points(poses)], axis=-2)

    def _points(self, poses: np.ndarray) -> np.ndarray:
        pts = [poses[..., i, :3, :3] @ off + poses[..., i, :3, 3] for i, off in self.where]
        return np.stack(pts, axis=-2)

    def points(self, joints: np.ndarray) -> np.ndarray:
        return joints[..., -len(self.where) :, :]

    def back_project(self, x: np.ndarray, z: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        z = np.asarray(z, dtype=float)
        ray = np.stack(
            [
                (x[..., 0] - self.principal[0]) / self.alpha[0],
                (x[..., 1] - self.principal[1]) / self.alpha[1],
                np.ones(x.shape[:-1]),
            ],
            axis=-1,
        )
        return self.centre + (z[..., None] * ray) @ self.rot.T

    def frustum(self, image_size: tuple[float, float], depth: float) -> np.ndarray:
        w, h = image_size
        u0, v0 = self.principal
        corners = np.array([[u0 - w / 2, v0 - h / 2], [u0 + w / 2, v0 - h / 2], [u0 + w / 2, v0 + h / 2],
                            [u0 - w / 2, v0 + h / 2]])  # fmt: skip
        return self.back_project(corners, np.full(4, depth))

    def far_depth(self, z: np.ndarray) -> float:
        finite = z[np.isfinite(z)]
        return 1.15 * float(finite.max()) if finite.size and finite.max() > 0 else 1.0

    def limits(self, far: np.ndarray, extra: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        pts = np.vstack([far, self.centre[None], extra.reshape(-1, 3), np.zeros((1, 3))])
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        lo, hi = pts.min(axis=0) - 0.15, pts.max(axis=0) + 0.15
        return lo, hi


def _geometry(sc: Any) -> _PaperGeometry | _ChainGeometry:
    return _PaperGeometry(sc) if hasattr(sc.robot, "link_lengths") else _ChainGeometry(sc)


# ------------------------------------------------------------------------------- scene


class _Scene:
    """The figure of the animation, built once; :meth:`update` moves its artists to step k."""

    def __init__(
        self,
        res: Any,
        image_size: tuple[float, float] | None = None,
        speed: float | None = None,
    ) -> None:
        plt = _pyplot()
        self.res = res
        sc = _scenario(res)
        geo = _geometry(sc)
        self.geo = geo
        image_size = geo.default_image_size if image_size is None else image_size
        self.t = np.asarray(res.t, dtype=float)
        if len(self.t) == 0:
            raise ValueError("cannot animate an empty run (no recorded steps)")
        self.q = np.asarray(res.q, dtype=float)
        self.x = np.asarray(res.x, dtype=float)  # (T, m, 2), the one result layout
        self.xd = np.asarray(res.x_d, dtype=float)
        self.z = np.asarray(res.z, dtype=float)  # (T, m)
        self.m = self.x.shape[1]
        self.speed = speed
        stride = max(1, math.ceil(len(self.t) / _TRAIL_POINTS))
        self.trail_idx = np.arange(0, len(self.t), stride)
        self.trail_joints = geo.joints(self.q[self.trail_idx])  # (K, J, 3)
        self.trail_pts = geo.points(self.trail_joints)  # (K, m, 3)

        fig = plt.figure(figsize=_FIGSIZE, layout="constrained")
        self.fig = fig
        gs = fig.add_gridspec(1, 2, width_ratios=(1.3, 1.0))
        ax3 = fig.add_subplot(gs[0, 0], projection="3d")
        ax2 = fig.add_subplot(gs[0, 1])
        self.ax3, self.ax2 = ax3, ax2

        # --- 3-D scene: static parts
        cam_c = geo.centre
        hx, hy = (math.atan(0.5 * s / a) for s, a in zip(image_size, geo.alpha, strict=True))
        far = geo.frustum(image_size, geo.far_depth(self.z))
        for c in far:
            ax3.plot(*np.c_[cam_c, c], color="0.55", lw=0.7, ls="--")
        from mpl_toolkits.mplot3d.art3d import Poly3DCollection

        ax3.add_collection3d(
            Poly3DCollection([far], facecolor=_colour(1), alpha=0.08, edgecolor="0.55", lw=0.7)
        )
        ring = np.vstack([far, far[:1]])
        ax3.plot(
            ring[:, 0],
            ring[:, 1],
            ring[:, 2],
            color="0.55",
            lw=0.7,
            ls="--",
            label=f"field of view ({image_size[0]:g}x{image_size[1]:g} px: "
            f"{math.degrees(2 * hx):.0f} x {math.degrees(2 * hy):.0f} deg)",
        )
        body = geo.frustum(image_size, 0.18)
        for c in body:
            ax3.plot(*np.c_[cam_c, c], color="k", lw=1.2)
        ring = np.vstack([body, body[:1]])
        ax3.plot(ring[:, 0], ring[:, 1], ring[:, 2], color="k", lw=1.2, label=geo.camera_label)
        ax3.plot(*cam_c, "ks", ms=4)
        # the desired paths at the true depth (faint)
        for i in range(self.m):
            xd3 = geo.back_project(self.xd[self.trail_idx, i], self.z[self.trail_idx, i])
            ax3.plot(
                xd3[:, 0],
                xd3[:, 1],
                xd3[:, 2],
                color=_colour(0) if self.m == 1 else _colour(i),
                lw=3.0,
                alpha=0.3,
            )

        # --- 3-D scene: moving parts
        (self.arm,) = ax3.plot(
            [], [], [], "-o", color=_colour(2), lw=3.0, ms=5, mfc="k", mec="k", label="arm"
        )
        self.arm.set_gid("arm")
        self.trails3 = []
        self.sights = []
        for i in range(self.m):
            color = _colour(3) if self.m == 1 else _colour(i)
            what = "tip (feature point) trail" if self.m == 1 else f"point {i} trail"
            (trail,) = ax3.plot([], [], [], "-", color=color, lw=1.0, label=what)
            trail.set_gid("tip_trail" if self.m == 1 else f"trail_{i}")
            (sight,) = ax3.plot(
                [], [], [], ":", color=color, lw=1.0, label="line of sight" if i == 0 else None
            )
            self.trails3.append(trail)
            self.sights.append(sight)
        (self.goal3,) = ax3.plot(
            [], [], [], "o", color=_colour(0), ms=6, mfc="none", mew=1.6, ls="none",
            label="desired point" + ("s" if self.m > 1 else "") + " (at true depth)",
        )  # fmt: skip
        self.goal3.set_gid("desired_3d")

        lo, hi = geo.limits(far, np.vstack([self.trail_joints.reshape(-1, 3), cam_c[None]]))
        ax3.set_xlim(lo[0], hi[0])
        ax3.set_ylim(lo[1], hi[1])
        ax3.set_zlim(lo[2], hi[2])
        ax3.set_box_aspect(tuple(hi - lo), zoom=1.15)  # equal scale on the three axes
        from matplotlib.ticker import MaxNLocator, MultipleLocator

        for axis in (ax3.xaxis, ax3.yaxis, ax3.zaxis):
            if float((hi - lo).max()) <= 6.0:
                axis.set_major_locator(MultipleLocator(0.5))
            else:
                axis.set_major_locator(MaxNLocator(6))
        ax3.view_init(elev=20, azim=-58)
        ax3.set_xlabel("x (m)")
        ax3.set_ylabel("y (m)")
        ax3.set_zlabel("z (m)")
        ax3.set_title("Arm and camera (base frame)")
        ax3.legend(loc="upper center", bbox_to_anchor=(0.5, -0.02), ncols=2, fontsize="small", frameon=False)

        # --- image plane
        self.paths2 = []
        one = self.m == 1
        desired = "desired path $x_d(t)$" if one else "desired paths"
        actual = "actual path $x(t)$ so far" if one else "actual paths so far"
        for i in range(self.m):
            first = i == 0
            xd_i = self.xd[:, i]
            color = _colour(0) if one else _colour(i)
            ax2.plot(
                xd_i[:, 0], xd_i[:, 1], "-", color=color, lw=4.0, alpha=0.35, label=desired if first else None
            )
            color = _colour(3) if one else _colour(i)
            (path,) = ax2.plot([], [], "-", color=color, lw=1.0, label=actual if first else None)
            self.paths2.append(path)
        (self.point2,) = ax2.plot(
            [],
            [],
            "o",
            color=_colour(3),
            ms=7,
            ls="none",
            label="current point" + ("s" if self.m > 1 else "") + " $x(t)$",
        )
        self.point2.set_gid("current")
        (self.goal2,) = ax2.plot(
            [],
            [],
            "o",
            color=_colour(0),
            ms=9,
            mfc="none",
            mew=1.8,
            ls="none",
            label="current desired $x_d(t)$",
        )
        self.goal2.set_gid("desired")
        pts = np.vstack([self.x.reshape(-1, 2), self.xd.reshape(-1, 2)])
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        pmin, pmax = pts.min(axis=0), pts.max(axis=0)
        centre, half = 0.5 * (pmin + pmax), 0.5 * float((pmax - pmin).max()) * 1.12 + 2.0
        ax2.set_xlim(centre[0] - half, centre[0] + half)
        ax2.set_ylim(centre[1] + half, centre[1] - half)  # v points down
        ax2.set_aspect("equal", adjustable="box")
        ax2.set_xlabel("image coordinate u (px)")
        ax2.set_ylabel("image coordinate v (px, pointing down)")
        ax2.grid(True, alpha=0.3)
        ax2.set_title("Image plane (zoomed on the path)")
        ax2.legend(loc="upper center", bbox_to_anchor=(0.5, -0.13), ncols=2, fontsize="small", frameon=False)
        self.label = ax2.text(
            0.02, 0.97, "", transform=ax2.transAxes, va="top", ha="left", family="monospace", fontsize=9,
            bbox={"boxstyle": "round", "fc": "w", "ec": "0.7", "alpha": 0.85},
        )  # fmt: skip
        ctl = getattr(res, "controller", "paper")
        fig.suptitle(
            f"Adaptive visual tracking (Cheah, Liu, Slotine), controller '{ctl}': "
            f"t = {self.t[0]:g} to {self.t[-1]:g} s"
        )

    def index(self, t: float) -> int:
        """The recorded step nearest to time t (clipped to the run)."""
        k = int(np.searchsorted(self.t, t))
        k = min(max(k, 0), len(self.t) - 1)
        if k > 0 and abs(self.t[k - 1] - t) <= abs(self.t[k] - t):
            k -= 1
        return k

    def update(self, k: int) -> list[Any]:
        j = self.geo.joints(self.q[k])  # (J, 3)
        pts_k = self.geo.points(j)  # (m, 3)
        arm = j[: len(j) - self.m] if isinstance(self.geo, _ChainGeometry) else j
        self.arm.set_data_3d(arm[:, 0], arm[:, 1], arm[:, 2])
        sel = self.trail_idx <= k
        tr = self.trail_idx[sel]
        cam_c = self.geo.centre
        for i in range(self.m):
            tips = np.vstack([self.trail_pts[sel, i], pts_k[i : i + 1]])
            self.trails3[i].set_data_3d(tips[:, 0], tips[:, 1], tips[:, 2])
            p = pts_k[i]
            self.sights[i].set_data_3d([cam_c[0], p[0]], [cam_c[1], p[1]], [cam_c[2], p[2]])
            xs = self.x[np.r_[tr, k], i]
            self.paths2[i].set_data(xs[:, 0], xs[:, 1])
        g = self.geo.back_project(self.xd[k], self.z[k])  # (m, 3)
        self.goal3.set_data_3d(g[:, 0], g[:, 1], g[:, 2])
        self.point2.set_data(self.x[k, :, 0], self.x[k, :, 1])
        self.goal2.set_data(self.xd[k, :, 0], self.xd[k, :, 1])
        err = float(np.linalg.norm(self.x[k] - self.xd[k], axis=1).max())
        speed = f"  (x{self.speed:.3g} speed)" if self.speed else ""
        what = "|x - x_d|" if self.m == 1 else "max |x_i - x_d,i|"
        self.label.set_text(f"t = {self.t[k]:6.2f} s{speed}\n{what} = {err:7.2f} px")
        return [
            self.arm,
            *self.trails3,
            *self.sights,
            self.goal3,
            *self.paths2,
            self.point2,
            self.goal2,
            self.label,
        ]


# --------------------------------------------------------------------------------- API


def frame(res: Any, t: float, image_size: tuple[float, float] | None = None) -> Figure:
    """One frame of the animation: the run at the recorded step nearest to time ``t`` (s).

    The artists carry gids: ``"arm"`` (3-D line base-shoulder-elbow-tip), ``"tip_trail"``,
    ``"desired_3d"``, and in the image ``"current"`` (x(t)) and ``"desired"`` (x_d(t)).
    """
    scene = _Scene(res, image_size)
    scene.update(scene.index(t))
    return scene.fig


def _frame_indices(t: np.ndarray, n: int) -> np.ndarray:
    """n recorded steps evenly spaced in time over the run (distinct, in order)."""
    times = np.linspace(t[0], t[-1], n)
    k = np.clip(np.searchsorted(t, times), 0, len(t) - 1)
    return np.unique(k)


def _n_frames(t: np.ndarray, fps: float, duration: float | None, max_frames: int) -> int:
    span = float(t[-1] - t[0]) if len(t) else 0.0
    playback = float(duration) if duration is not None else span
    return max(1, min(int(max_frames), int(round(fps * playback)), len(t)))


def animate(
    res: Any,
    path: str | PathLike[str],
    fps: float = 20,
    duration: float | None = None,
    max_frames: int = 200,
    dpi: int = 80,
    image_size: tuple[float, float] | None = None,
) -> Path:
    """Writes the animation of ``res`` to ``path`` (``.gif`` with Pillow, ``.mp4`` with ffmpeg).

    ``duration`` is the playback length in seconds (default: the simulated time, i.e. real
    time); the animation has ``min(max_frames, round(fps * duration), len(res))`` frames (at
    least 1), evenly spaced in simulated time over the whole run and played at ``fps``, so a
    20 s run with the defaults gives 200 frames played in 10 s (twice real speed, shown in
    the time label). ``dpi`` sets the size: the figure is 11 x 5.2 in (880 x 416 px at the
    default 80). ``image_size`` is the assumed sensor size (px) for the field of view.

    GIF: the static part of the figure is drawn once and each frame redraws only the moving
    artists onto a copy of it (blitting); the frames go to Pillow (what matplotlib's
    ``PillowWriter`` does, without its full redraw per frame). MP4: matplotlib's
    ``FFMpegWriter`` (H.264, yuv420p), fed the same blitted frames. Returns the path written.
    Raises ValueError for another suffix, :class:`avservo.ConfigError` (a ValueError) naming
    ``fps``, ``max_frames``, ``duration`` or ``dpi`` for a value that is not a positive number
    (an integer for ``max_frames`` and ``dpi``) in its range, and RuntimeError for ``.mp4``
    when ffmpeg is not on the PATH.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise ValueError(f"unsupported animation format {path.suffix!r}: expected .gif or .mp4")
    if suffix == ".mp4" and shutil.which("ffmpeg") is None:
        raise RuntimeError("writing .mp4 needs ffmpeg on the PATH, which was not found; write a .gif instead")
    # checked before the float-to-integer conversions of the frame count and the frame time
    fps = cv.scalar(fps, "fps", positive=True, within=rg.RATE)
    max_frames = cv.integer(max_frames, "max_frames", lo=1, hi=100_000)
    dpi = cv.integer(dpi, "dpi", lo=1, hi=10_000)
    if duration is not None:
        duration = cv.scalar(duration, "duration", positive=True, within=rg.TIME)
    t = np.asarray(res.t, dtype=float)
    if len(t) == 0:
        raise ValueError("cannot animate an empty run (no recorded steps)")
    n = _n_frames(t, fps, duration, max_frames)
    span = float(t[-1] - t[0])
    scene = _Scene(res, image_size, speed=span / (n / fps) if span > 0 else None)
    frames = _frame_indices(scene.t, n)
    plt = _pyplot()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        scene.fig.set_dpi(dpi)
        render = _blitter(scene, frames)
        if suffix == ".gif":
            _write_gif(render, frames, path, fps)
        else:
            _write_mp4(scene, render, frames, path, fps, dpi)
    finally:
        plt.close(scene.fig)
    return path


def _blitter(scene: _Scene, frames: np.ndarray) -> Any:
    """``render(k) -> (H, W, 4) uint8`` RGBA image of step k: the static part of the figure is
    drawn once (laid out once), then each call redraws only the moving artists onto it."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig = scene.fig
    canvas = FigureCanvasAgg(fig)  # blitting and the RGBA buffer, whatever the backend
    moving = scene.update(int(frames[0]))
    for a in moving:
        a.set_visible(False)
    canvas.draw()
    fig.set_layout_engine("none")  # keep this layout for every frame
    background = canvas.copy_from_bbox(fig.bbox)
    for a in moving:
        a.set_visible(True)

    def render(k: int) -> np.ndarray:
        canvas.restore_region(background)
        for a in scene.update(int(k)):
            a.axes.draw_artist(a)
        return np.asarray(canvas.buffer_rgba())

    return render


def _write_gif(render: Any, frames: np.ndarray, path: Path, fps: float) -> None:
    from PIL import Image

    def image(k: int) -> Any:
        return Image.fromarray(render(k)[:, :, :3].copy(), "RGB")

    # One palette for every frame, from the last one (it holds every colour, trails included):
    # no colour flicker between frames, smaller files, and quicker than a palette per frame.
    palette = image(int(frames[-1])).quantize(colors=255, method=Image.Quantize.MEDIANCUT)
    images = [image(int(k)).quantize(palette=palette, dither=Image.Dither.NONE) for k in frames]
    images[0].save(
        path,
        save_all=True,
        append_images=images[1:],
        duration=max(1, int(round(1000 / fps))),
        loop=0,
        optimize=False,
    )


def _write_mp4(scene: _Scene, render: Any, frames: np.ndarray, path: Path, fps: float, dpi: int) -> None:
    from matplotlib.animation import FFMpegWriter

    writer = FFMpegWriter(fps=fps, codec="libx264", extra_args=["-pix_fmt", "yuv420p"])
    writer.frame_format = "rgba"
    with writer.saving(scene.fig, str(path), dpi):
        stdin = getattr(getattr(writer, "_proc", None), "stdin", None)
        for k in frames:
            if stdin is not None:  # the blitted RGBA frame straight into ffmpeg's pipe
                stdin.write(render(int(k)).tobytes())
            else:  # pragma: no cover - a matplotlib without the pipe: one full redraw a frame
                scene.update(int(k))
                writer.grab_frame()
