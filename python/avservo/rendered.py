"""A camera that sees: the sampled loop closed on rendered images and detected features.

``scenario.sampling = avservo.Sampling(camera=avservo.RenderedCamera(rate_hz=60))`` makes the
controller run on pixels that a detector finds in images MuJoCo renders of the arm, instead of
the exact projection of the feature points (plus Gaussian noise) of :class:`avservo.CameraSensor`.

The seam (one loop, one recorder, one sensor timing). The sampled-data loop of the core
(``SampledSim``) keeps everything a camera does over time: a frame exposed on the plant's
integration grid at ``k / rate_hz``, delivered ``latency`` later, held until the next one, the
image velocity from the filtered difference of successive frames, the frames primed before
t = 0 with the robot at rest. Only the image formation is a seam: a *frame source* (the core's
``FrameSource`` trait) that maps the plant's joint angles at an exposure to the 2m pixels of
the frame. Its default copies the exact projection (:class:`avservo.CameraSensor` then adds
its noise and quantisation); a :class:`RenderedCamera` passes :class:`RenderedFrames`, which the
core calls back into Python at frame times only (60 calls per simulated second at 60 frames/s,
against 2,000 control steps and 4,000 plant steps): it renders the scene at q offscreen,
detects the markers with OpenCV, applies the lost-feature policy and logs the detection error.
The control step itself neither calls Python nor allocates.

The scene. The robot's true kinematics (the paper's arm from :func:`avservo.mujoco_plant.mjcf`,
a chain from :func:`avservo.mujoco_chain.mjcf_chain` with a grey capsule per link), one
coloured sphere of radius ``marker.radius`` per feature point at its link and offset, a grey
floor, and a MuJoCo camera at the scenario's camera pose with its intrinsics: focal lengths
``alpha_x``, ``alpha_y`` in pixels and the principal point (u0, v0) (MuJoCo's
``focalpixel``/``principalpixel``; MuJoCo measures the principal point from the image centre,
``principalpixel = (W/2 - u0, H/2 - v0)``), so no crop is needed. The image is ``image_size``:
by default (2 u0, 2 v0) for a :class:`avservo.PinholeCamera`, 1000 x 1000 for the paper's camera,
whose image point (0, 0) is the image centre.

The detector. Each point has its own hue (red, green, blue, yellow, magenta, cyan by default):
a pixel belongs to point i when its hue is within ``marker.hue_tolerance`` of point i's and its
saturation and value are high (the arm and floor are grey, the background black). The largest
8-connected component of that mask is the marker; its centroid (the first moments of the
component, sub-pixel) in continuous image coordinates (pixel (c, r) covers [c, c+1) x [r, r+1))
is the detection. Correspondence is by colour only, so a swap of two points is impossible; a
mask with two comparable blobs (the second at least half the area of the first: a marker split
by an occluder, or a colour seen twice) is ambiguous and counts as not detected, never guessed.

The lost-feature policy. A point not detected in a frame (occluded, out of the image, smaller
than ``marker.min_area_px``, ambiguous) keeps its last detection for at most
``max_lost_frames`` consecutive frames; the frame after that stops the run with a
:class:`avservo.DivergenceError` whose cause names the point, its link, the time and why it was
lost, and whose ``partial`` holds the rows before. A point not detected in the very first frame
(t = 0) stops the run at once. ``max_lost_frames = 0`` stops at the first loss.

The result carries ``detections``, a :class:`DetectionLog` of every frame: the true projection
of each marker's centre, the detection, whether it was found, its area in pixels.

Needs ``mujoco`` and ``opencv-python-headless`` (``pip install "avservo[vision]"``) and an
OpenGL backend for offscreen rendering: ``MUJOCO_GL=egl`` (or ``osmesa``) on a machine without a
display. ``import avservo`` needs neither; using a RenderedCamera without them raises an
ImportError naming the extra.
"""

from __future__ import annotations

import colorsys
import math
import os
import xml.etree.ElementTree as ET
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import _convert as cv
from . import ranges as rg
from ._errors import DivergenceError
from ._strict import strict

__all__ = ["DetectionLog", "Marker", "RenderedCamera", "RenderedFrames", "detect", "render_overlay"]

#: One hue per point, in this order (RGB in [0, 1]).
DEFAULT_COLORS = (
    (1.0, 0.0, 0.0),
    (0.0, 1.0, 0.0),
    (0.0, 0.0, 1.0),
    (1.0, 1.0, 0.0),
    (1.0, 0.0, 1.0),
    (0.0, 1.0, 1.0),
)

#: The reference area of the area gate shrinks by this factor a frame.
_AREA_DECAY = 0.97

#: A marker's pixels are saturated and lit (OpenCV's S and V, 0-255); the arm, the floor and
#: the background are grey or black.
_S_MIN, _V_MIN = 90, 40

_EXTRA = 'pip install "avservo[vision]" (mujoco and opencv-python-headless)'


def _cv2() -> Any:
    try:
        import cv2
    except ImportError as e:
        raise ImportError(f"avservo.RenderedCamera needs OpenCV, which is not installed: {_EXTRA}") from e
    return cv2


def _mujoco() -> Any:
    try:
        import mujoco
    except ImportError as e:
        raise ImportError(f"avservo.RenderedCamera needs MuJoCo, which is not installed: {_EXTRA}") from e
    return mujoco


@strict
@dataclass
class Marker:
    """The visible marker of each feature point: a sphere of ``radius`` m centred on the point,
    one colour per point (``colors``: RGB triples in [0, 1], one per point; None for the
    default palette of six hues). A point is found in the pixels within ``hue_tolerance``
    (OpenCV hue units, 0-180 for the circle) of its colour's hue; a component smaller than
    ``min_area_px`` pixels is not a detection."""

    radius: float = 0.015
    colors: Any = None
    hue_tolerance: float = 12.0
    min_area_px: int = 4
    area_gate: float = 0.5

    def _check(self, m: int, prefix: str) -> list[tuple[float, float, float]]:
        cv.scalar(self.radius, f"{prefix}.radius", positive=True, within=rg.LENGTH)
        tol = cv.scalar(self.hue_tolerance, f"{prefix}.hue_tolerance", positive=True, within=rg.HUE)
        cv.integer(self.min_area_px, f"{prefix}.min_area_px", lo=1, hi=10**7)
        gate = cv.scalar(self.area_gate, f"{prefix}.area_gate", nonneg=True)
        if gate >= 1:
            raise cv._fail(f"{prefix}.area_gate", "a fraction in [0, 1)", self.area_gate)
        if self.colors is None:
            if m > len(DEFAULT_COLORS):
                raise cv._fail(
                    f"{prefix}.colors",
                    f"one RGB colour per point ({m} points; the default palette has {len(DEFAULT_COLORS)})",
                    None,
                )
            colors = [tuple(c) for c in DEFAULT_COLORS[:m]]
        else:
            expected = f"{m} RGB colours (one per point), each 3 numbers in [0, 1]"
            a = cv.real(self.colors, f"{prefix}.colors", expected)
            if a.shape != (m, 3) or np.any(a < 0) or np.any(a > 1):
                raise cv._fail(f"{prefix}.colors", expected, self.colors)
            colors = [tuple(float(v) for v in c) for c in a]
        hues = [_hue(c) for c in colors]
        for i, c in enumerate(colors):
            if colorsys.rgb_to_hsv(*c)[1] < 0.6 or max(c) < 0.5:
                raise cv._fail(
                    f"{prefix}.colors[{i}]", "a saturated, bright colour (HSV s >= 0.6, v >= 0.5)", c
                )
            for j in range(i):
                if _hue_distance(hues[i], hues[j]) < 2 * tol:
                    raise cv._fail(
                        f"{prefix}.colors[{i}]",
                        f"a hue at least 2 x hue_tolerance = {2 * tol:g} from colors[{j}]'s "
                        "(one colour per point, so that no two points can be confused)",
                        c,
                    )
        return colors


def _hue(rgb: tuple[float, float, float]) -> float:
    """OpenCV's hue (0-180) of an RGB colour."""
    return colorsys.rgb_to_hsv(*rgb)[0] * 180.0


def _hue_distance(a: float, b: float) -> float:
    d = abs(a - b) % 180.0
    return min(d, 180.0 - d)


@strict
@dataclass
class RenderedCamera:
    """A camera whose pixels are detected in rendered images (see :mod:`avservo.rendered`):
    ``rate_hz`` frames per second, each delivered ``latency`` s after exposure
    (``latency_frames``, if given, overrides it), the image velocity from successive
    detections through a first-order low-pass at ``velocity_cutoff_hz``; markers ``marker``;
    a point lost for more than ``max_lost_frames`` consecutive frames stops the run;
    ``image_size`` (width, height) px, None for the camera's default; the arm's links are
    grey capsules of ``arm_radius`` m (0: the arm is not drawn, so it occludes nothing);
    ``window``: once every point is found, render only a window around the last detections
    (the same pixels as the full image's, at a fraction of the cost), and the full image
    whenever a point is not found in it; ``exposure`` (s): the shutter is open over
    [t - exposure, t], the image the mean of ``blur_samples`` renderings along q - qd tau
    (motion blur; 0: an instant); ``image_noise``: Gaussian noise of that standard deviation
    (8-bit levels) on every pixel, from ``sampling.seed``. Use it as
    ``avservo.Sampling(camera=...)``."""

    rate_hz: float = 60.0
    latency: float = 1.0 / 60.0
    latency_frames: float | None = None
    velocity_cutoff_hz: float = 15.0
    marker: Marker = field(default_factory=Marker)
    max_lost_frames: int = 3
    image_size: Any = None
    arm_radius: float = 0.012
    window: bool = True
    exposure: float = 0.0
    blur_samples: int = 5
    image_noise: float = 0.0

    def _to_core(self, prefix: str = "sampling.camera") -> dict[str, Any]:
        """The camera's timing for the core (no noise, no quantisation: the detector's pixels
        are the frame)."""
        from .sampling import CameraSensor

        if not isinstance(self.marker, Marker):
            raise cv._fail(f"{prefix}.marker", "an avservo.Marker", self.marker)
        cv.integer(self.max_lost_frames, f"{prefix}.max_lost_frames", lo=0, hi=10**6)
        cv.boolean(self.window, f"{prefix}.window")
        cv.scalar(self.arm_radius, f"{prefix}.arm_radius", nonneg=True, within=rg.LENGTH)
        cv.scalar(self.exposure, f"{prefix}.exposure", nonneg=True, within=rg.LATENCY)
        cv.integer(self.blur_samples, f"{prefix}.blur_samples", lo=1, hi=1000)
        cv.scalar(self.image_noise, f"{prefix}.image_noise", nonneg=True, within=rg.LEVEL)
        timing = CameraSensor(
            rate_hz=self.rate_hz,
            latency=self.latency,
            noise_px=0.0,
            quantization_px=0.0,
            velocity_cutoff_hz=self.velocity_cutoff_hz,
            latency_frames=self.latency_frames,
        )
        return timing._to_core(prefix)

    def _check_scene(self, m: int, prefix: str = "sampling.camera") -> None:
        """What can be checked of the scene before it is built, for m points: the markers and
        the form of ``image_size``."""
        if not isinstance(self.marker, Marker):
            raise cv._fail(f"{prefix}.marker", "an avservo.Marker", self.marker)
        self.marker._check(m, f"{prefix}.marker")
        if self.image_size is not None:
            _image_size(self.image_size, None, prefix)


# --------------------------------------------------------------------------------------------
# the scene


def _fmt(v: Any) -> str:
    return " ".join(repr(float(x)) for x in np.ravel(v))


@dataclass
class _View:
    """A scene's camera: image size, intrinsics in avservo's pixel coordinates, and the offset
    from continuous image coordinates to avservo's (the paper's image point is relative to the
    image centre)."""

    width: int
    height: int
    alpha: tuple[float, float]
    principal: tuple[float, float]  # continuous image coordinates (px)
    offset: tuple[float, float]  # avservo x = image coordinates - offset


def _image_size(value: Any, default: tuple[int, int] | None, prefix: str) -> tuple[int, int]:
    expected = "None or (width, height), positive integers (px)"
    if value is None:
        if default is None:
            raise cv._fail(
                f"{prefix}.image_size", expected + " (the camera's principal point gives no default)", value
            )
        return default
    if not isinstance(value, (tuple, list)) or len(value) != 2:
        raise cv._fail(f"{prefix}.image_size", expected, value)
    w, h = (cv.integer(v, f"{prefix}.image_size", lo=8, hi=8192, expected=expected) for v in value)
    return w, h


#: The sensor's pixel pitch in MuJoCo's length units (any value: only ratios matter).
_PIXEL = 1e-3


def _set_camera(root: ET.Element, view: _View) -> None:
    """Intrinsics on the MJCF's camera "camera": MuJoCo's sensor model with one unit per pixel
    scaled by 1e-3 (so that the sensor size stays physical-looking)."""
    cam = root.find(".//camera[@name='camera']")
    assert cam is not None
    for k in ("fovy",):
        cam.attrib.pop(k, None)
    s = _PIXEL
    cam.set("resolution", f"{view.width} {view.height}")
    cam.set("sensorsize", _fmt([view.width * s, view.height * s]))
    cam.set("focalpixel", _fmt(view.alpha))
    # MuJoCo's principal point is measured from the image centre, positive to the left and up
    cam.set("principalpixel", _fmt([view.width / 2 - view.principal[0], view.height / 2 - view.principal[1]]))
    vis = root.find("visual")
    if vis is None:
        vis = ET.SubElement(root, "visual")
    glob = vis.find("global")
    if glob is None:
        glob = ET.SubElement(vis, "global")
    glob.set("offwidth", str(view.width))
    glob.set("offheight", str(view.height))


def _add_materials(root: ET.Element, colors: list[tuple[float, float, float]]) -> None:
    asset = root.find("asset")
    if asset is None:
        asset = ET.Element("asset")
        root.insert(1, asset)
    for i, c in enumerate(colors):
        ET.SubElement(
            asset,
            "material",
            name=f"marker{i}",
            rgba=_fmt([*c, 1.0]),
            specular="0",
            shininess="0",
            emission="0.6",
        )
    ET.SubElement(asset, "material", name="arm", rgba="0.55 0.55 0.55 1", specular="0.2")


def _grey_geoms(root: ET.Element, radius: float) -> None:
    """The arm's geoms grey, of ``radius`` (removed if 0); the floor darker."""
    for parent in root.iter():
        for g in list(parent.findall("geom")):
            if g.get("name", "").startswith("marker"):
                continue
            g.attrib.pop("rgba", None)
            if g.get("type") == "plane":
                g.set("rgba", "0.35 0.35 0.35 1")
            elif radius == 0:
                parent.remove(g)
            else:
                g.set("material", "arm")
                g.set("size", repr(float(radius)))


def _paper_scene(sc: Any, cam: RenderedCamera, prefix: str) -> tuple[str, _View, int]:
    from . import mujoco_plant as mp

    colors = cam.marker._check(1, f"{prefix}.marker")
    w, h = _image_size(cam.image_size, (1000, 1000), prefix)
    c = sc.camera
    view = _View(w, h, (float(c.alpha_x), float(c.alpha_y)), (w / 2, h / 2), (w / 2, h / 2))
    root = ET.fromstring(mp.mjcf(sc, image_size=(w, h)))
    for parent in root.iter():
        for child in list(parent):
            if child.get("name") in (mp.SITE_NAME, mp.MARKER_NAME):
                parent.remove(child)
    l3 = float(sc.robot.link_lengths[2])
    link3 = root.find(".//body[@name='link3']")
    assert link3 is not None
    # link 3's capsule ends short of the tip, so that the marker on the tip is not inside it
    for g in link3.findall("geom"):
        if g.get("type") == "capsule":
            rad = float(cam.arm_radius)
            g.set("fromto", _fmt([0, 0, 0, max(l3 - 2 * rad - float(cam.marker.radius), 0.0), 0, 0]))
    ET.SubElement(
        link3,
        "geom",
        name="marker0",
        type="sphere",
        pos=_fmt([l3, 0, 0]),
        size=repr(float(cam.marker.radius)),
        material="marker0",
    )
    _add_materials(root, colors)
    _grey_geoms(root, float(cam.arm_radius))
    _set_camera(root, view)
    return ET.tostring(root, encoding="unicode"), view, 3


def _chain_scene(sc: Any, cam: RenderedCamera, prefix: str) -> tuple[str, _View, int]:
    from .mujoco_chain import _resolved, mjcf_chain

    m = len(sc.points)
    colors = cam.marker._check(m, f"{prefix}.marker")
    c = sc.camera
    u0, v0 = float(c.u0), float(c.v0)
    default = (round(2 * u0), round(2 * v0)) if u0 >= 4 and v0 >= 4 else None
    w, h = _image_size(cam.image_size, default, prefix)
    view = _View(w, h, (float(c.alpha_x), float(c.alpha_y)), (u0, v0), (0.0, 0.0))
    root = ET.fromstring(mjcf_chain(sc.robot, sc.points, c, image_size=(w, h)))
    bodies = list(root.find("worldbody").iter("body"))  # type: ignore[union-attr]
    for body in bodies:
        child = body.find("body")
        if child is not None:
            p = np.array([float(v) for v in child.get("pos", "0 0 0").split()])
            if np.linalg.norm(p) > 1e-6:
                ET.SubElement(body, "geom", type="capsule", fromto=_fmt([0, 0, 0, *p]), size="0.01")
    for i, (link, off) in enumerate(_resolved(sc.robot, sc.points)):
        ET.SubElement(
            bodies[link],
            "geom",
            name=f"marker{i}",
            type="sphere",
            pos=_fmt(off),
            size=repr(float(cam.marker.radius)),
            material=f"marker{i}",
        )
    for site in root.iter("site"):
        site.set("rgba", "0 0 0 0")  # the points' sites would hide a marker of their size
    world = root.find("worldbody")
    assert world is not None
    world.insert(0, ET.Element("light", pos="0 0 3", dir="0 0 -1", directional="true", diffuse="0.6 0.6 0.6"))
    world.insert(0, ET.Element("geom", name="floor", type="plane", size="3 3 0.01", pos="0 0 -0.002"))
    for g in root.iter("geom"):
        g.set("contype", "0")
        g.set("conaffinity", "0")
    _add_materials(root, colors)
    _grey_geoms(root, float(cam.arm_radius))
    _set_camera(root, view)
    return ET.tostring(root, encoding="unicode"), view, len(sc.robot.joints)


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


# --------------------------------------------------------------------------------------------
# the detector


def detect(
    image: NDArray[np.uint8],
    colors: Any,
    hue_tolerance: float = 12.0,
    min_area_px: int = 4,
    image_edges: tuple[bool, bool, bool, bool] = (True, True, True, True),
) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.float64], list[str]]:
    """Finds one marker per colour in an RGB image: ``(centroids (m, 2), found (m,), areas (m,),
    reasons)``. A centroid is in continuous image coordinates (column, row; pixel (c, r) covers
    [c, c+1) x [r, r+1)); where a point is not found its centroid is 0 and ``reasons[i]`` says
    why ("not seen", "too small", "ambiguous", "at the image edge": a marker cut by the image
    border would put its centroid off its centre, so it is not a detection). ``image_edges``
    (left, top, right, bottom) says which sides of ``image`` are the camera image's border; a
    marker touching another side ("at the window edge") lies across the side of a window."""
    cv2 = _cv2()
    hsv = cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2HSV)
    m = len(colors)
    cen, found, area = np.zeros((m, 2)), np.zeros(m, dtype=bool), np.zeros(m)
    reasons = ["not seen"] * m
    # the coloured pixels (saturated and lit); each colour is then looked for in their bounding box
    pts = cv2.findNonZero(cv2.inRange(hsv, (0, _S_MIN, _V_MIN), (180, 255, 255)))
    if pts is None:
        return cen, found, area, reasons
    c0, r0, w, h = cv2.boundingRect(pts)
    roi = hsv[r0 : r0 + h, c0 : c0 + w]
    for i, c in enumerate(colors):
        hue = _hue(tuple(c))
        lo, hi = hue - hue_tolerance, hue + hue_tolerance
        ranges = [(max(lo, 0.0), min(hi, 180.0))]
        if lo < 0:
            ranges.append((180.0 + lo, 180.0))
        if hi > 180:
            ranges.append((0.0, hi - 180.0))
        mask = None
        for a, b in ranges:
            part = cv2.inRange(roi, (math.ceil(a), _S_MIN, _V_MIN), (math.floor(b), 255, 255))
            mask = part if mask is None else cv2.bitwise_or(mask, part)
        n, _, stats, cents = cv2.connectedComponentsWithStats(mask, connectivity=8)
        if n <= 1:
            continue
        areas = stats[1:, cv2.CC_STAT_AREA].astype(float)
        order = np.argsort(areas)[::-1]
        best = areas[order[0]]
        if best < min_area_px:
            reasons[i] = f"too small ({best:.0f} px)"
            continue
        if len(order) > 1 and areas[order[1]] >= 0.5 * best:
            reasons[i] = f"ambiguous (two blobs of {best:.0f} and {areas[order[1]]:.0f} px)"
            continue
        x0, y0, bw, bh = (int(v) for v in stats[1 + order[0], :4])
        x0, y0 = x0 + c0, y0 + r0
        sides = (x0 == 0, y0 == 0, x0 + bw == image.shape[1], y0 + bh == image.shape[0])
        if any(sides):
            edge = any(t and e for t, e in zip(sides, image_edges, strict=True))
            reasons[i] = "at the image edge" if edge else "at the window edge"
            continue
        # pixel centres are at index + 0.5
        cen[i] = cents[1 + order[0]] + np.array([c0 + 0.5, r0 + 0.5])
        found[i], area[i], reasons[i] = True, best, ""
    return cen, found, area, reasons


# --------------------------------------------------------------------------------------------
# the frame source and its log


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


def rendered_scenario(name: str, arm_radius: float = 0.012) -> Any:
    """The scenario ``name`` (one of :func:`avservo.scenarios`) behind a 60 frames/s rendered
    camera with one frame of latency and gains designed for that loop
    (:func:`avservo.design_gains`): the paper's realistic preset's loop
    (:func:`avservo.presets.realistic_paper_scenario`, a 0.04 m marker) for "paper", a 1 kHz
    controller with 16-bit encoders (0.01 m markers) for a chain; the paper's marker may be
    lost for 10 frames (link 3 hides it for about 0.1 s). It runs on either plant
    (``avservo.simulate(sc, plant="mujoco")``)."""
    import avservo

    timing = {"rate_hz": 60.0, "latency_frames": 1, "velocity_cutoff_hz": 20.0, "arm_radius": arm_radius}
    if name == "paper":
        from .presets.realistic import realistic_paper_scenario

        sc = realistic_paper_scenario()
        # link 3 passes in front of the tip's marker for about 0.1 s of the transient
        cam = RenderedCamera(marker=Marker(radius=0.04), max_lost_frames=10, **timing)
        sc.sampling.camera = cam  # type: ignore[union-attr]
    else:
        sc = avservo.scenario(name)
        cam = RenderedCamera(marker=Marker(radius=0.01), **timing)
        sc.sampling = avservo.Sampling(
            control_rate_hz=1000.0, camera=cam, encoders=avservo.Encoders(), seed=1
        )
    sc.gains = avservo.design_gains(sc)
    return sc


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


def cli_run(
    name: str, duration: float | None, video: Any, arm_radius: float, quiet: bool, plant: str = "avservo"
) -> int:
    """``python -m avservo run NAME --camera rendered [--video out.mp4]``: 0 on success, 1 if
    the run stopped (a lost feature or a divergence; the video shows the frames before)."""
    import sys

    sc = rendered_scenario(name, arm_radius)
    if duration is not None:
        sc.duration = duration
    code = 0
    try:
        res = avservo_simulate(sc, plant)
    except DivergenceError as e:
        print(f"error: the run diverged at t = {e.t:g} s: {e.cause}", file=sys.stderr)
        res, code = e.partial, 1
        if res is None:
            return 1
    e = np.linalg.norm((np.asarray(res.x) - np.asarray(res.x_d)).reshape(len(res.t), -1, 2), axis=2)
    s = res.detections.stats()
    if not quiet:
        print(f"avservo '{name}' on a rendered camera (60 frames/s, one frame of latency)")
        print(f"  simulated {res.t[-1]:g} s, {len(res.detections.t)} frames, wall {res.wall_time:.2f} s")
        print(f"  final image error (worst point) {e[-1].max():.3f} px")
        print(
            f"  detection error: bias {s['bias_px'][0]:+.3f}, {s['bias_px'][1]:+.3f} px, spread "
            f"{s['spread_px'][0]:.3f}, {s['spread_px'][1]:.3f} px, lost {100 * s['lost_fraction']:.2f} %"
        )
    if video is not None:
        write_video(res, video)
        if not quiet:
            print(f"  wrote {video}")
    return code


def avservo_simulate(sc: Any, plant: str = "avservo") -> Any:
    from .simulate import simulate

    return simulate(sc, plant=plant)
