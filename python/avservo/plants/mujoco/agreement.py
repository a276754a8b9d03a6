"""The agreement helpers of the MuJoCo plant: MuJoCo's own camera projection of the paper
arm's feature point (:func:`project_site`), an offscreen frame through the scenario's camera
(:func:`render_frame`) and what the camera sees during a run (:func:`camera_view`).

MuJoCo is optional: this module imports without it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from .build import _IMAGE_SIZE, CAMERA_NAME, SITE_NAME, _focal_px, _image_size, _mujoco, load_model

__all__ = ["camera_view", "project_site", "render_frame"]


def project_site(
    model: Any, data: Any, image_height: int = _IMAGE_SIZE[1]
) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """MuJoCo's camera projection of the feature-point site at the current (forward-computed)
    state: ``(x, xdot, z)`` — the image point (px, relative to the image centre, u to the right,
    v down), its velocity (px/s, from the site's linear velocity ``mj_jacSite @ qvel`` through the
    same camera) and the depth (m, along the camera's -z axis). The focal length comes from the
    model's fovy and ``image_height`` (the one given to :func:`mjcf`)."""
    mujoco = _mujoco()
    cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, CAMERA_NAME)
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, SITE_NAME)
    f = _focal_px(model, cam, image_height)
    rot = data.cam_xmat[cam].reshape(3, 3)  # columns: camera x, y, z axes in the world
    p = rot.T @ (data.site_xpos[site] - data.cam_xpos[cam])
    jacp = np.zeros((3, model.nv))
    mujoco.mj_jacSite(model, data, jacp, None, site)
    pdot = rot.T @ (jacp @ data.qvel)
    z, zdot = -p[2], -pdot[2]
    # image coordinates: u = f p_x / z (right), v = -f p_y / z (down)
    x = np.array([f * p[0] / z, -f * p[1] / z])
    xdot = np.array([f * (pdot[0] * z - p[0] * zdot) / z**2, -f * (pdot[1] * z - p[1] * zdot) / z**2])
    return x, xdot, float(z)


def render_frame(
    model: Any, data: Any, image_size: tuple[int, int] = _IMAGE_SIZE, segmentation: bool = False
) -> NDArray[Any]:
    """An offscreen frame of the current state through the scenario's camera (``mujoco.Renderer``):
    an RGB image (H, W, 3) uint8, or with ``segmentation`` the (H, W, 2) object ids and types.
    Row 0 is the top of the image; avservo's image point x is at (column, row) =
    ``x + (W / 2, H / 2)`` in continuous pixel coordinates (pixel i covers [i, i + 1)).

    Needs an OpenGL backend: set ``MUJOCO_GL=egl`` (or ``osmesa``) before importing mujoco on a
    machine without a display. ``image_size`` must not exceed the one given to :func:`mjcf`."""
    mujoco = _mujoco()
    width, height = _image_size(image_size)
    renderer = mujoco.Renderer(model, height, width)
    try:
        if segmentation:
            renderer.enable_segmentation_rendering()
        renderer.update_scene(data, camera=CAMERA_NAME)
        return renderer.render().copy()
    finally:
        renderer.close()


def camera_view(res: Any, t: float, image_size: tuple[int, int] = _IMAGE_SIZE, fig: Any = None) -> Any:
    """What the camera sees at time ``t`` of a run: MuJoCo's offscreen frame through the
    scenario's camera at the recorded state, with the desired path, the actual path so far and
    the current desired and actual points drawn over it (pixels). Returns the matplotlib Figure
    (``fig=``: drawn into that figure, cleared first).

    Two panels of the same frame: the first zooms on the image paths (their box, widened to
    three times its larger side and at least 120 px), where the tracking is seen; the second
    shows the scene, cropped to the rows and columns that differ from the background (the
    sky), with a rectangle marking the zoom.

    Needs mujoco with an OpenGL backend (``MUJOCO_GL=egl`` or ``osmesa``) and matplotlib."""
    from ... import plot as _plot

    mujoco = _mujoco()
    sc = res.scenario
    model, data = load_model(sc, image_size=image_size)
    k = int(np.clip(np.searchsorted(res.t, t), 0, len(res.t) - 1))
    data.qpos[:] = res.q[k]
    data.qvel[:] = res.qd[k]
    mujoco.mj_forward(model, data)
    img = render_frame(model, data, image_size)
    width, height = _image_size(image_size)
    off = np.array([width / 2, height / 2])
    xd = np.asarray(res.x_d)[:, 0] + off
    xa = np.asarray(res.x)[: k + 1, 0] + off
    # the zoom: the paths' box, widened to 3x its larger side (at least 120 px), in the frame
    pts = np.vstack([xd, xa])
    centre = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
    half = 0.5 * max(3.0 * float(np.ptp(pts, axis=0).max()), 120.0)
    zoom = np.concatenate(
        [np.clip(centre - half, 0, [width, height]), np.clip(centre + half, 0, [width, height])]
    )
    # the scene: rows and columns that differ from the background (the top-left pixel)
    content = np.any(np.abs(img.astype(int) - img[0, 0].astype(int)) > 12, axis=2)
    rows, cols = np.nonzero(np.any(content, axis=1))[0], np.nonzero(np.any(content, axis=0))[0]
    r0, r1 = (int(rows[0]), int(rows[-1]) + 1) if rows.size else (0, height)
    c0, c1 = (int(cols[0]), int(cols[-1]) + 1) if cols.size else (0, width)
    r0 = max(min(r0, int(zoom[1])) - 20, 0)
    fig = _plot._new_figure(fig, (11.0, 5.2))
    ax, overview = fig.subplots(1, 2, width_ratios=(1.0, 1.25))
    colours = _plot.PALETTE
    for a in (ax, overview):
        a.imshow(img, extent=(0, width, height, 0))
    ax.plot(xd[:, 0], xd[:, 1], color=colours[5], lw=2.5, alpha=0.9, label="desired path $x_d$")
    ax.plot(xa[:, 0], xa[:, 1], color=colours[1], lw=1.2, label="actual path $x$")
    ax.plot(*xd[k], "s", mfc="none", mec=colours[5], ms=10, mew=1.5, label="desired point now")
    ax.plot(*xa[-1], "o", mfc="none", mec="white", ms=10, mew=1.5, label="feature point now")
    ax.set_xlim(zoom[0], zoom[2])
    ax.set_ylim(zoom[3], zoom[1])
    ax.set_xlabel("image column (px)")
    ax.set_ylabel("image row (px)")
    ax.set_title("the paths (zoom)", fontsize="medium")
    ax.legend(loc="lower left", fontsize="small", framealpha=0.85)
    from matplotlib.patches import Rectangle

    overview.add_patch(Rectangle((zoom[0], zoom[1]), zoom[2] - zoom[0], zoom[3] - zoom[1], fill=False,
                                 ec="white", lw=1.2, ls="--"))  # fmt: skip
    overview.set_xlim(c0, c1)
    overview.set_ylim(r1, r0)
    overview.set_xlabel("image column (px)")
    overview.set_title(f"the scene ({width} x {height} px frame, background cropped)", fontsize="medium")
    fig.suptitle(f"MuJoCo camera view at $t$ = {res.t[k]:.2f} s")
    return fig
