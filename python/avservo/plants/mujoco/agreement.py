"""The agreement helpers of the MuJoCo plant: MuJoCo's own camera projection of the paper
arm's feature point (:func:`project_site`) and an offscreen frame through the scenario's camera
(:func:`render_frame`; :func:`avservo.plot.camera_view` draws the image paths over one).

MuJoCo is optional: this module imports without it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from .build import _IMAGE_SIZE, CAMERA_NAME, SITE_NAME, _focal_px, _image_size, _mujoco

__all__ = ["project_site", "render_frame"]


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
