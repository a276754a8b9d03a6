"""An animation of a run without OpenGL: matplotlib, written as GIF (Pillow) or MP4 (ffmpeg).

- :func:`animate`: writes the animation of a :class:`avservo.SimResult` to ``.gif`` or ``.mp4``.
- :func:`frame`: one frame at time ``t`` as a ``Figure`` (for stills and tests).

Left panel, the scene in 3-D (base frame, m): the arm (base (0, 0, 0), shoulder (0, 0, l1),
elbow (0, 0, l1) + l2 e2 with e2 = [c1 c2, s1 c2, s2], tip = forward kinematics), the tip's
trail, the fixed camera as a small pyramid at (d, 0, height) looking along -x, its field of view
(a frustum drawn out to the plane x = 0 of the base) and the line of sight to the feature point.
The desired image point is drawn in 3-D too, back-projected to the current true depth.

Right panel, the image plane (u, v in px, v pointing down, equal scale): the desired path, the
actual path so far, the current point and the current desired point.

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

from .plot import _pyplot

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
        from .scenario import paper_scenario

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


# ------------------------------------------------------------------------------- scene


class _Scene:
    """The figure of the animation, built once; :meth:`update` moves its artists to step k."""

    def __init__(
        self,
        res: Any,
        image_size: tuple[float, float] = DEFAULT_IMAGE_SIZE,
        speed: float | None = None,
    ) -> None:
        plt = _pyplot()
        self.res = res
        sc = _scenario(res)
        robot, cam = sc.robot, sc.camera
        self.t = np.asarray(res.t, dtype=float)
        if len(self.t) == 0:
            raise ValueError("cannot animate an empty run (no recorded steps)")
        self.q = np.asarray(res.q, dtype=float)
        self.x = np.asarray(res.x, dtype=float)
        self.xd = np.asarray(res.x_d, dtype=float)
        self.z = np.asarray(res.z, dtype=float)
        self.cam = cam
        self.speed = speed
        self.joints = joint_positions(robot, self.q)  # (N, 4, 3)
        stride = max(1, math.ceil(len(self.t) / _TRAIL_POINTS))
        self.trail_idx = np.arange(0, len(self.t), stride)

        fig = plt.figure(figsize=_FIGSIZE, layout="constrained")
        self.fig = fig
        gs = fig.add_gridspec(1, 2, width_ratios=(1.3, 1.0))
        ax3 = fig.add_subplot(gs[0, 0], projection="3d")
        ax2 = fig.add_subplot(gs[0, 1])
        self.ax3, self.ax2 = ax3, ax2

        # --- 3-D scene: static parts
        d, hgt = float(cam.distance), float(cam.height)
        cam_c = np.array([d, 0.0, hgt])
        hx, hy = field_of_view(cam, image_size)
        far = _frustum(cam, image_size, d)  # out to the base's plane x = 0
        for c in far:
            ax3.plot(*np.c_[cam_c, c], color="0.55", lw=0.7, ls="--")
        from mpl_toolkits.mplot3d.art3d import Poly3DCollection

        ax3.add_collection3d(Poly3DCollection([far], facecolor="C1", alpha=0.08, edgecolor="0.55", lw=0.7))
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
        body = _frustum(cam, image_size, 0.18)
        for c in body:
            ax3.plot(*np.c_[cam_c, c], color="k", lw=1.2)
        ring = np.vstack([body, body[:1]])
        ax3.plot(ring[:, 0], ring[:, 1], ring[:, 2], color="k", lw=1.2, label="camera (looks along -x)")
        ax3.plot(*cam_c, "ks", ms=4)
        # floor outline and the desired path at the true depth (faint)
        xd3 = _back_project(cam, self.xd[self.trail_idx], self.z[self.trail_idx])
        ax3.plot(xd3[:, 0], xd3[:, 1], xd3[:, 2], color="C0", lw=3.0, alpha=0.3)

        # --- 3-D scene: moving parts
        (self.arm,) = ax3.plot([], [], [], "-o", color="C2", lw=3.0, ms=5, mfc="k", mec="k", label="arm")
        self.arm.set_gid("arm")
        (self.trail3,) = ax3.plot([], [], [], "-", color="C3", lw=1.0, label="tip (feature point) trail")
        self.trail3.set_gid("tip_trail")
        (self.sight,) = ax3.plot([], [], [], ":", color="C3", lw=1.0, label="line of sight")
        (self.goal3,) = ax3.plot(
            [], [], [], "o", color="C0", ms=6, mfc="none", mew=1.6, label="desired point (at true depth)"
        )
        self.goal3.set_gid("desired_3d")

        l1, l2, l3 = (float(v) for v in robot.link_lengths)
        reach = l2 + l3
        lo = np.array([-0.25, -max(reach, far[:, 1].max()), 0.0])
        hi = np.array([d + 0.25, max(reach, far[:, 1].max()), max(l1 + reach, far[:, 2].max())])
        lo[2] = min(0.0, far[:, 2].min())
        ax3.set_xlim(lo[0], hi[0])
        ax3.set_ylim(lo[1], hi[1])
        ax3.set_zlim(lo[2], hi[2])
        ax3.set_box_aspect(tuple(hi - lo), zoom=1.15)  # equal scale on the three axes
        from matplotlib.ticker import MultipleLocator

        for axis in (ax3.xaxis, ax3.yaxis, ax3.zaxis):
            axis.set_major_locator(MultipleLocator(0.5))
        ax3.view_init(elev=20, azim=-58)
        ax3.set_xlabel("x (m)")
        ax3.set_ylabel("y (m)")
        ax3.set_zlabel("z (m)")
        ax3.set_title("Arm and camera (base frame)")
        ax3.legend(loc="upper center", bbox_to_anchor=(0.5, -0.02), ncols=2, fontsize="small", frameon=False)

        # --- image plane
        ax2.plot(
            self.xd[:, 0], self.xd[:, 1], "-", color="C0", lw=4.0, alpha=0.35, label="desired path $x_d(t)$"
        )
        (self.path2,) = ax2.plot([], [], "-", color="C3", lw=1.0, label="actual path $x(t)$ so far")
        (self.point2,) = ax2.plot([], [], "o", color="C3", ms=7, label="current point $x(t)$")
        self.point2.set_gid("current")
        (self.goal2,) = ax2.plot(
            [], [], "o", color="C0", ms=9, mfc="none", mew=1.8, label="current desired $x_d(t)$"
        )
        self.goal2.set_gid("desired")
        pts = np.vstack([self.x, self.xd])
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
        j = self.joints[k]
        self.arm.set_data_3d(j[:, 0], j[:, 1], j[:, 2])
        tr = self.trail_idx[self.trail_idx <= k]
        tips = self.joints[np.r_[tr, k], 3]
        self.trail3.set_data_3d(tips[:, 0], tips[:, 1], tips[:, 2])
        cam_c = np.array([float(self.cam.distance), 0.0, float(self.cam.height)])
        self.sight.set_data_3d([cam_c[0], j[3, 0]], [cam_c[1], j[3, 1]], [cam_c[2], j[3, 2]])
        g = _back_project(self.cam, self.xd[k], self.z[k])
        self.goal3.set_data_3d([g[0]], [g[1]], [g[2]])
        xs = self.x[np.r_[tr, k]]
        self.path2.set_data(xs[:, 0], xs[:, 1])
        self.point2.set_data([self.x[k, 0]], [self.x[k, 1]])
        self.goal2.set_data([self.xd[k, 0]], [self.xd[k, 1]])
        err = float(np.hypot(*(self.x[k] - self.xd[k])))
        speed = f"  (x{self.speed:.3g} speed)" if self.speed else ""
        self.label.set_text(f"t = {self.t[k]:6.2f} s{speed}\n|x - x_d| = {err:7.2f} px")
        return [
            self.arm,
            self.trail3,
            self.sight,
            self.goal3,
            self.path2,
            self.point2,
            self.goal2,
            self.label,
        ]


# --------------------------------------------------------------------------------- API


def frame(res: Any, t: float, image_size: tuple[float, float] = DEFAULT_IMAGE_SIZE) -> Figure:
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
    image_size: tuple[float, float] = DEFAULT_IMAGE_SIZE,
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
    Raises ValueError for another suffix or a non-positive fps, max_frames or duration, and
    RuntimeError for ``.mp4`` when ffmpeg is not on the PATH.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise ValueError(f"unsupported animation format {path.suffix!r}: expected .gif or .mp4")
    if suffix == ".mp4" and shutil.which("ffmpeg") is None:
        raise RuntimeError("writing .mp4 needs ffmpeg on the PATH, which was not found; write a .gif instead")
    if not fps > 0 or int(max_frames) <= 0 or (duration is not None and not duration > 0):
        raise ValueError(
            f"fps, max_frames and duration must be positive, got {fps}, {max_frames}, {duration}"
        )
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
