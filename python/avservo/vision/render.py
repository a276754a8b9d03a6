"""The rendered camera's renderer: MuJoCo's offscreen rendering of a scene
(:mod:`avservo.vision.scene`) at joint angles q, the full image or a window of it."""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from numpy.typing import NDArray

from ._deps import _mujoco
from .scene import _PIXEL, _View


class _Renderer:
    """MuJoCo's offscreen renderer (its low-level API: one GL context, an offscreen buffer of
    the full image) on a thread of its own: the OpenGL context stays current on that one
    thread (the core runs the loop on a worker thread, and EGL refuses a context current on
    another thread).

    ``render(q, window)`` draws only ``window`` = (c0, r0, w, h), a rectangle of the full image
    (columns c0..c0+w, rows r0..r0+h), by shifting the principal point: the same pixels as the
    full image's, at the cost of the window's area."""

    def __init__(self, xml: str, view: _View) -> None:
        mujoco = _mujoco()
        self._mj = mujoco
        self.model = mujoco.MjModel.from_xml_string(xml)
        # no shadow maps and no multisampling: a software rasteriser spends 95 % of a frame on
        # the shadow map (0.24 s against 0.014 s at 640 x 480 here)
        self.model.vis.quality.shadowsize = 0
        self.model.vis.quality.offsamples = 0
        self.data = mujoco.MjData(self.model)
        self.view = view
        self._cam = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, "camera")
        self._intrinsic = self.model.cam_intrinsic[self._cam].copy()
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="avservo-render")
        try:
            self._pool.submit(self._open).result()
        except Exception as e:
            self._pool.shutdown()
            backend = os.environ.get("MUJOCO_GL", "(unset)")
            raise RuntimeError(
                f"avservo.RenderedCamera could not create an offscreen OpenGL context (MUJOCO_GL={backend}): "
                f"{e}; set MUJOCO_GL=egl or MUJOCO_GL=osmesa before importing mujoco"
            ) from e

    def _open(self) -> None:
        mj = self._mj
        from mujoco import gl_context

        self._gl = gl_context.GLContext(self.view.width, self.view.height)
        self._gl.make_current()
        self._ctx = mj.MjrContext(self.model, mj.mjtFontScale.mjFONTSCALE_150)
        mj.mjr_setBuffer(mj.mjtFramebuffer.mjFB_OFFSCREEN, self._ctx)
        self._scene = mj.MjvScene(self.model, maxgeom=10_000)
        self._scene.flags[mj.mjtRndFlag.mjRND_SHADOW] = 0
        self._scene.flags[mj.mjtRndFlag.mjRND_REFLECTION] = 0
        self._opt = mj.MjvOption()
        self._pert = mj.MjvPerturb()
        self._camera = mj.MjvCamera()
        self._camera.type = mj.mjtCamera.mjCAMERA_FIXED
        self._camera.fixedcamid = self._cam

    def _render(self, q: NDArray[np.float64], window: tuple[int, int, int, int]) -> NDArray[np.uint8]:
        mj, m, v = self._mj, self.model, self.view
        c0, r0, w, h = window
        self.data.qpos[:] = q
        mj.mj_kinematics(m, self.data)
        mj.mj_camlight(m, self.data)
        # the window as a camera of its own: the same focal lengths, the principal point moved
        # by the window's origin (MuJoCo measures it from the image centre, see _set_camera)
        s = _PIXEL
        m.cam_sensorsize[self._cam] = [w * s, h * s]
        fx, fy = self._intrinsic[0], self._intrinsic[1]
        m.cam_intrinsic[self._cam] = [
            fx,
            fy,
            (w / 2 - (v.principal[0] - c0)) * s,
            (h / 2 - (v.principal[1] - r0)) * s,
        ]
        mj.mjv_updateScene(
            m, self.data, self._opt, self._pert, self._camera, mj.mjtCatBit.mjCAT_ALL, self._scene
        )
        rect = mj.MjrRect(0, 0, w, h)
        mj.mjr_render(rect, self._scene, self._ctx)
        img = np.empty((h, w, 3), np.uint8)
        mj.mjr_readPixels(img, None, rect, self._ctx)
        return np.ascontiguousarray(img[::-1])  # OpenGL's row 0 is the bottom

    def render(
        self, q: NDArray[np.float64], window: tuple[int, int, int, int] | None = None
    ) -> NDArray[np.uint8]:
        """The RGB image at joint angles q, (H, W, 3) or the window's (h, w, 3); row 0 is the top."""
        win = (0, 0, self.view.width, self.view.height) if window is None else window
        return self._pool.submit(self._render, q, win).result()

    def _close(self) -> None:
        self._ctx.free()
        self._gl.free()

    def close(self) -> None:
        try:
            self._pool.submit(self._close).result()
        finally:
            self._pool.shutdown()
