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
its noise and quantisation); a :class:`avservo.RenderedCamera` passes :class:`RenderedFrames`, which the
core calls back into Python at frame times only (60 calls per simulated second at 60 frames/s,
against 2,000 control steps and 4,000 plant steps): it renders the scene at q offscreen,
detects the markers with OpenCV, applies the lost-feature policy and logs the detection error.
The control step itself neither calls Python nor allocates.

The scene. The robot's true kinematics (the paper's arm from :func:`avservo.plants.mujoco.mjcf`,
a chain from :func:`avservo.plants.mujoco.mjcf_chain` with a grey capsule per link), one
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

By job: :mod:`avservo.vision.scene` writes the scene's MJCF, :mod:`avservo.vision.render`
renders it offscreen, :mod:`avservo.vision.detect` finds the markers, :mod:`avservo.vision.frames`
is the frame source (the lost-feature policy, the log), :mod:`avservo.vision.video` draws and
writes the view, :mod:`avservo.vision.preset` puts a preset behind a rendered camera. The
camera's configuration (:class:`avservo.RenderedCamera`, :class:`avservo.Marker`) is
:mod:`avservo.config.rendered`.
"""

from .detect import detect
from .frames import DetectionLog, RenderedFrames, run_with_frames
from .preset import rendered_scenario
from .video import render_overlay, write_video

__all__ = [
    "DetectionLog",
    "RenderedFrames",
    "detect",
    "render_overlay",
    "rendered_scenario",
    "run_with_frames",
    "write_video",
]
