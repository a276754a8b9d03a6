"""The rendered camera's view of a run: the detected, true and desired points drawn over a
frame (:func:`render_overlay`) and the video of every camera frame (:func:`write_video`)."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import _convert as cv
from ._deps import _cv2
from .frames import DetectionLog, RenderedFrames

__all__ = ["render_overlay", "write_video"]


def render_overlay(
    image: NDArray[np.uint8],
    view_offset: tuple[float, float],
    detected: Any = None,
    true: Any = None,
    desired: Any = None,
) -> NDArray[np.uint8]:
    """The image with the detected (black crosses), true (white circles) and desired (yellow
    squares) points drawn over it (avservo pixels, (m, 2) each)."""
    cv2 = _cv2()
    img = np.ascontiguousarray(image).copy()
    off = np.asarray(view_offset, dtype=float)
    sh = 4  # fixed-point bits for sub-pixel drawing

    def pts(a: Any) -> NDArray[np.int64]:
        p = (np.asarray(a, dtype=float).reshape(-1, 2) + off) * (1 << sh)
        return np.round(p).astype(np.int64)

    if desired is not None:
        for u, v in pts(desired):
            r = 6 << sh
            cv2.rectangle(
                img, (int(u - r), int(v - r)), (int(u + r), int(v + r)), (255, 220, 0), 1, cv2.LINE_AA, sh
            )
    if true is not None:
        for u, v in pts(true):
            cv2.circle(img, (int(u), int(v)), 8 << sh, (255, 255, 255), 1, cv2.LINE_AA, sh)
    if detected is not None:
        for u, v in pts(detected):
            r = 5 << sh
            cv2.line(img, (int(u - r), int(v)), (int(u + r), int(v)), (0, 0, 0), 1, cv2.LINE_AA, sh)
            cv2.line(img, (int(u), int(v - r)), (int(u), int(v + r)), (0, 0, 0), 1, cv2.LINE_AA, sh)
    return img


def write_video(res: Any, path: Any, fps: float = 30.0) -> Any:
    """Writes the rendered camera's view of a run (``res.detections`` required) to ``path``:
    an .mp4 (OpenCV's writer) or a .gif (Pillow), one image per camera frame shown at ``fps``,
    with the detected (black crosses), true (white circles) and desired (yellow squares) points
    drawn over it. Returns the path."""
    from pathlib import Path

    log = getattr(res, "detections", None)
    if not isinstance(log, DetectionLog):
        raise cv._fail("res", "the result of a run with an avservo.RenderedCamera (res.detections)", res)
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".mp4", ".gif"):
        raise cv._fail("video", "a path ending in .mp4 or .gif", str(path))
    sc = res.scenario
    src = RenderedFrames(sc, sc.sampling.camera)
    t = np.asarray(res.t)
    xd = np.asarray(res.x_d).reshape(len(t), -1, 2)
    images = []
    try:
        for k, tk in enumerate(log.t):
            j = int(np.clip(np.searchsorted(t, tk - 1e-9), 0, len(t) - 1))
            img = src.image(res.q[j], res.qd[j])
            images.append(render_overlay(img, src.view.offset, log.measured[k], log.true[k], xd[j]))
    finally:
        src.close()
    if not images:
        raise cv._fail("res", "a run with at least one camera frame", res)
    if suffix == ".gif":
        from PIL import Image

        frames = [Image.fromarray(a) for a in images]
        frames[0].save(path, save_all=True, append_images=frames[1:], duration=round(1000 / fps), loop=0)
    else:
        cv2 = _cv2()
        h, w = images[0].shape[:2]
        out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), float(fps), (w, h))
        if not out.isOpened():
            raise RuntimeError(f"OpenCV cannot write {path} (no MP4 encoder here): write a .gif instead")
        try:
            for a in images:
                out.write(cv2.cvtColor(a, cv2.COLOR_RGB2BGR))
        finally:
            out.release()
    return path
