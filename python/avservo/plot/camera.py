"""What the MuJoCo camera sees at a time of a run: MuJoCo's offscreen frame through the
scenario's camera (:func:`avservo.plants.mujoco.render_frame`) with the image paths drawn over it.
Needs mujoco, with an OpenGL backend (``MUJOCO_GL=egl`` or ``osmesa``), and matplotlib.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..plants.mujoco import load_model, render_frame
from ..plants.mujoco.build import _IMAGE_SIZE  # the plant's default frame size (no public name)
from .style import PALETTE, _new_figure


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
    sc = res.scenario
    model, data = load_model(sc, image_size=image_size)  # says how to install mujoco if missing
    import mujoco

    k = int(np.clip(np.searchsorted(res.t, t), 0, len(res.t) - 1))
    data.qpos[:] = res.q[k]
    data.qvel[:] = res.qd[k]
    mujoco.mj_forward(model, data)
    img = render_frame(model, data, image_size)
    height, width = img.shape[:2]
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
    fig = _new_figure(fig, (11.0, 5.2))
    ax, overview = fig.subplots(1, 2, width_ratios=(1.0, 1.25))
    colours = PALETTE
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
