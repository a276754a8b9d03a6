"""The rendered camera's frame source: :class:`RenderedFrames` renders the scene at each frame's
joint angles, detects the markers, applies the lost-feature policy and logs every frame
(:class:`DetectionLog`); :func:`run_with_frames` runs the core's sampled loop with it (see
:mod:`avservo.vision`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._errors import DivergenceError
from ..config.rendered import RenderedCamera
from ._deps import _cv2, _mujoco
from .detect import detect
from .render import _Renderer
from .scene import _chain_scene, _paper_scene

__all__ = ["DetectionLog", "RenderedFrames", "run_with_frames"]

#: The reference area of the area gate shrinks by this factor a frame.
_AREA_DECAY = 0.97


@dataclass(eq=False)
class DetectionLog:
    """Every frame of a rendered-camera run: exposure times ``t`` (F,), the true projection of
    each marker's centre ``true`` (F, m, 2) px, the pixels handed to the loop ``measured`` (F, m,
    2) (the detection, or the held one), ``found`` (F, m), the detected area ``area_px`` (F, m)
    (0 when not found)."""

    t: NDArray[np.float64]
    true: NDArray[np.float64]
    measured: NDArray[np.float64]
    found: NDArray[np.bool_]
    area_px: NDArray[np.float64]

    @property
    def error(self) -> NDArray[np.float64]:
        """Detection error measured - true (F, m, 2) px (held frames included)."""
        return self.measured - self.true

    def stats(self, t_min: float = 0.0) -> dict[str, Any]:
        """Bias (mean error, per coordinate), spread (standard deviation per coordinate), RMS and
        largest error norm (px) over the detected frames with t >= ``t_min``, and the fraction
        of point-frames lost."""
        sel = self.t >= t_min
        f = self.found[sel]
        e = self.error[sel][f]
        if e.size == 0:
            return {
                "frames": int(sel.sum()),
                "bias_px": np.zeros(2),
                "spread_px": np.zeros(2),
                "rms_px": 0.0,
                "max_px": 0.0,
                "lost_fraction": 1.0,
            }
        norm = np.linalg.norm(e, axis=1)
        return {
            "frames": int(sel.sum()),
            "bias_px": e.mean(axis=0),
            "spread_px": e.std(axis=0),
            "rms_px": float(np.sqrt(np.mean(norm**2))),
            "max_px": float(norm.max()),
            "lost_fraction": float(1.0 - f.mean()),
        }


class RenderedFrames:
    """The frame source of a :class:`RenderedCamera` for a scenario (the paper's or a chain's):
    ``source(t, q, qd, x)`` renders the scene at joint angles q (qd for the motion blur),
    detects the m markers and returns their 2m pixels (the core's frame-source callback; ``x``
    is the exact projection, used only for the log). Applies the lost-feature policy;
    ``log()`` gives the :class:`DetectionLog`."""

    def __init__(
        self, scenario: Any, camera: RenderedCamera, prefix: str = "sampling.camera", seed: int | None = None
    ) -> None:
        _cv2()
        _mujoco()
        camera._to_core(prefix)
        self.paper = not scenario.is_chain
        xml, view, n = (_paper_scene if self.paper else _chain_scene)(scenario, camera, prefix)
        self.m = 1 if self.paper else len(scenario.points)
        self.colors = camera.marker._check(self.m, f"{prefix}.marker")
        self.tol = float(camera.marker.hue_tolerance)
        self.min_area = int(camera.marker.min_area_px)
        self.max_lost = int(camera.max_lost_frames)
        self.area_gate = float(camera.marker.area_gate)
        self._ref_area = np.zeros(self.m)
        self.links = [3] if self.paper else [p.link for p in scenario.points]
        self.view = view
        self.n = n
        self.xml = xml
        self._renderer = _Renderer(xml, view)
        self.windowed = bool(camera.window)
        self.exposure = float(camera.exposure)
        self.blur_samples = int(camera.blur_samples)
        self.image_noise = float(camera.image_noise)
        samp = getattr(scenario, "sampling", None)
        if seed is None:
            seed = int(getattr(samp, "seed", 0) or 0)
        self._rng = np.random.default_rng(seed)
        self._radius_px = np.zeros(self.m)
        self._motion = 0.0
        self._all_found = False
        self.windows = 0  # frames detected in a window (the others in the full image)
        self._held = np.zeros((self.m, 2))
        self._lost = np.zeros(self.m, dtype=int)
        self._rows: list[tuple[float, Any, Any, Any, Any]] = []

    def image(
        self, q: Any, qd: Any = None, window: tuple[int, int, int, int] | None = None
    ) -> NDArray[np.uint8]:
        """The camera's RGB image (H, W, 3), or that of ``window``, at joint angles q (and
        velocities qd, for the motion blur of a nonzero ``exposure``), with its image noise."""
        q = np.asarray(q, dtype=float)
        if self.exposure > 0 and qd is not None:
            qd = np.asarray(qd, dtype=float)
            n = self.blur_samples
            acc = None
            for i in range(n):
                a = self._renderer.render(q - qd * (self.exposure * (i + 0.5) / n), window).astype(np.float32)
                acc = a if acc is None else acc + a
            img = acc / n  # type: ignore[operator]
        else:
            img = self._renderer.render(q, window)
        if self.image_noise > 0:
            img = img + self._rng.normal(0.0, self.image_noise, img.shape)
        if img.dtype != np.uint8:
            img = np.clip(np.rint(img), 0, 255).astype(np.uint8)
        return img

    def to_pixels(self, image_xy: NDArray[np.float64]) -> NDArray[np.float64]:
        """Continuous image coordinates to avservo's image coordinates."""
        return image_xy - np.asarray(self.view.offset)

    def _window(self) -> tuple[int, int, int, int] | None:
        """A window around the last detections (image coordinates), wide enough for every
        marker and twice the last frame's motion; None when not every point was found."""
        if not (self.windowed and self._all_found and self._rows):
            return None
        v = self.view
        p = self._held + np.asarray(v.offset)
        margin = 2.0 * float(self._radius_px.max()) + 2.0 * self._motion + 16.0
        c0 = max(int(math.floor(p[:, 0].min() - margin)), 0)
        r0 = max(int(math.floor(p[:, 1].min() - margin)), 0)
        c1 = min(int(math.ceil(p[:, 0].max() + margin)), v.width)
        r1 = min(int(math.ceil(p[:, 1].max() + margin)), v.height)
        if c1 - c0 < 8 or r1 - r0 < 8:
            return None
        return c0, r0, c1 - c0, r1 - r0

    def _detect(
        self, q: Any, qd: Any
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.float64], list[str]]:
        win = self._window()
        if win is not None:
            c0, r0, w, h = win
            edges = (c0 == 0, r0 == 0, c0 + w == self.view.width, r0 + h == self.view.height)
            cen, found, area, reasons = detect(
                self.image(q, qd, win), self.colors, self.tol, self.min_area, edges
            )
            if found.all():
                self.windows += 1
                return cen + np.array([c0, r0]), found, area, reasons
        return detect(self.image(q, qd), self.colors, self.tol, self.min_area)

    def __call__(self, t: float, q: Any, qd: Any, x: Any) -> list[float]:
        cen, found, area, reasons = self._detect(q, qd)
        # the area gate: a marker much smaller than its recent self is partly hidden
        ref = np.maximum(area, _AREA_DECAY * self._ref_area)
        for i in range(self.m):
            if found[i] and area[i] < self.area_gate * self._ref_area[i]:
                found[i] = False
                reasons[i] = f"partly hidden ({area[i]:.0f} px against {self._ref_area[i]:.0f})"
        self._ref_area = ref
        det = self.to_pixels(cen)
        prev = self._held.copy()
        for i in range(self.m):
            if found[i]:
                self._held[i] = det[i]
                self._lost[i] = 0
                continue
            self._lost[i] += 1
            first = not self._rows
            if first or self._lost[i] > self.max_lost:
                why = reasons[i]
                cause = (
                    f"feature point {i} (link {self.links[i]}) was not detected in the first frame ({why})"
                    if first
                    else f"feature point {i} (link {self.links[i]}) was not detected for {self._lost[i]} "
                    f"consecutive frames (at most {self.max_lost} are held; last: {why}) at t = {t:.4f} s"
                )
                raise DivergenceError(f"the run diverged at t = {t} s: {cause}", t, cause, None)
        self._all_found = bool(found.all())
        if self._all_found:
            self._radius_px = np.sqrt(area / np.pi)
            self._motion = float(np.abs(self._held - prev).max()) if self._rows else 0.0
        self._rows.append((t, np.asarray(x, float).reshape(self.m, 2), self._held.copy(), found, area))
        return self._held.ravel().tolist()

    def log(self) -> DetectionLog:
        r = self._rows
        if not r:
            z = np.zeros((0, self.m, 2))
            return DetectionLog(np.zeros(0), z, z.copy(), np.zeros((0, self.m), bool), np.zeros((0, self.m)))
        return DetectionLog(
            t=np.array([a[0] for a in r]),
            true=np.array([a[1] for a in r]),
            measured=np.array([a[2] for a in r]),
            found=np.array([a[3] for a in r]),
            area_px=np.array([a[4] for a in r]),
        )

    def close(self) -> None:
        self._renderer.close()


def run_with_frames(sc: Any, call: Any) -> Any:
    """Runs ``call(frames)`` (the core's sampled loop with a frame source) for a scenario whose
    ``sampling.camera`` is a :class:`RenderedCamera`; returns ``(arrays, log)``. A
    DivergenceError (a lost feature, or the controller's own) gets ``detections`` too."""
    src = RenderedFrames(sc, sc.sampling.camera)
    try:
        out = call(src)
    except DivergenceError as e:
        e.detections = src.log()  # type: ignore[attr-defined]
        raise
    finally:
        src.close()
    return out, src.log()
