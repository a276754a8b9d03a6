"""The rendered camera: scene intrinsics, the detector, the lost-feature policy, the closed loop."""

import os
import subprocess
import sys

import numpy as np
import pytest

import avservo

cv2 = pytest.importorskip("cv2")
mujoco = pytest.importorskip("mujoco")

from avservo.vision import RenderedFrames, detect  # noqa: E402


@pytest.fixture(scope="module")
def gl():
    """Skips when no offscreen OpenGL backend works here."""
    m = mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>")
    try:
        r = mujoco.Renderer(m, 8, 8)
    except Exception as e:  # pragma: no cover - depends on the machine
        pytest.skip(f"no offscreen OpenGL (MUJOCO_GL={os.environ.get('MUJOCO_GL')}): {e}")
    r.close()


def chain(u0=320.0, v0=240.0):
    sc = avservo.scenario("ur5-triangle")
    sc.camera.u0, sc.camera.v0 = u0, v0
    return sc


def test_import_needs_neither_mujoco_nor_opencv_and_use_names_the_extra():
    code = (
        "import sys; sys.modules['cv2'] = None; sys.modules['mujoco'] = None\n"
        "import avservo\n"
        "from avservo.vision import RenderedFrames\n"
        "try:\n"
        "    RenderedFrames(avservo.scenario('ur5-triangle'), avservo.RenderedCamera())\n"
        "except ImportError as e:\n"
        "    print(e)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert "avservo[vision]" in out


@pytest.mark.parametrize("u0, v0", [(320.0, 240.0), (290.0, 265.0)])
def test_markers_are_seen_where_the_pinhole_projects_them(gl, u0, v0):
    # an off-centre principal point must move the image exactly as the PinholeCamera says
    sc = chain(u0, v0)
    cam = avservo.RenderedCamera(marker=avservo.Marker(radius=0.006), arm_radius=0.0, image_size=(640, 480))
    src = RenderedFrames(sc, cam)
    try:
        q0 = np.asarray(sc.q0, float)
        exact = _exact(sc)
        got = np.array(src(0.0, q0, 0 * q0, exact.ravel())).reshape(-1, 2)
    finally:
        src.close()
    # a sphere 10 px across: centroid within half a pixel of its centre's projection
    assert np.abs(got - exact).max() < 0.5, (got, exact)


def _exact(sc):
    """The exact projection of the scenario's points at q0 (the first row of a short run)."""
    sc = sc.copy()
    sc.duration = 1e-3
    sc.sampling = avservo.Sampling(control_rate_hz=1000)
    return np.asarray(avservo.simulate(sc, check_stiffness=False).x[0])


def disc_image(centres, colors, radius=6.0, size=(120, 100)):
    """Discs in continuous image coordinates: pixel (c, r) is lit when its centre (c + 0.5,
    r + 0.5) lies within ``radius`` of the disc's centre."""
    img = np.zeros((size[1], size[0], 3), np.uint8)
    cc, rr = np.meshgrid(np.arange(size[0]) + 0.5, np.arange(size[1]) + 0.5)
    for (u, v), c in zip(centres, colors, strict=True):
        img[(cc - u) ** 2 + (rr - v) ** 2 <= radius**2] = [int(255 * k) for k in c]
    return img


def test_detector_finds_each_colour_at_its_subpixel_centre():
    colors = avservo.config.rendered.DEFAULT_COLORS[:3]
    centres = np.array([[30.3, 40.7], [70.5, 52.25], [50.0, 80.9]])
    cen, found, area, _ = detect(disc_image(centres * 4, colors, radius=20.0, size=(480, 400)), colors)
    assert found.all()
    assert np.all(area > 1000)
    # each point is found in its own colour, at its own centre (a swap would be 100+ px off);
    # a binary disc 40 px across puts its centroid within 0.05 px of its centre
    np.testing.assert_allclose(cen, centres * 4, atol=0.05)


def test_two_blobs_of_one_colour_are_ambiguous_never_guessed():
    red = avservo.config.rendered.DEFAULT_COLORS[0]
    img = disc_image([[30.0, 30.0], [80.0, 60.0]], [red, red])
    cen, found, _, reasons = detect(img, [red])
    assert not found[0] and reasons[0].startswith("ambiguous")
    # a speck of the same colour beside a marker is not ambiguous
    img = disc_image([[30.0, 30.0], [80.0, 60.0]], [red, red], radius=6.0)
    img[55:65, 75:85] = 0
    img[60, 80] = (255, 0, 0)
    cen, found, _, _ = detect(img, [red])
    assert found[0]
    np.testing.assert_allclose(cen[0], [30.0, 30.0], atol=0.1)


def test_colours_must_differ_by_twice_the_tolerance():
    with pytest.raises(avservo.ConfigError, match=r"sampling\.camera\.marker\.colors\[1\]"):
        avservo.Marker(colors=[(1, 0, 0), (1, 0.1, 0)])._check(2, "sampling.camera.marker")


def test_a_lost_point_is_held_k_frames_then_the_run_stops_naming_it(gl):
    sc = chain()
    cam = avservo.RenderedCamera(marker=avservo.Marker(radius=0.01), arm_radius=0.0, max_lost_frames=2)
    src = RenderedFrames(sc, cam)
    try:
        q0 = np.asarray(sc.q0, float)
        x0 = np.zeros(6)
        first = src(0.0, q0, 0 * q0, x0)
        away = q0.copy()
        away[0] += np.pi  # the wrist behind the camera's view: every marker leaves the image
        assert src(0.1, away, 0 * q0, x0) == first
        assert src(0.2, away, 0 * q0, x0) == first
        with pytest.raises(avservo.DivergenceError) as e:
            src(0.3, away, 0 * q0, x0)
        assert "feature point 0 (link 5)" in e.value.cause and "t = 0.3000 s" in e.value.cause
        assert e.value.t == pytest.approx(0.3)
        log = src.log()
        assert log.found.tolist() == [[True] * 3, [False] * 3, [False] * 3]
    finally:
        src.close()


def test_the_closed_loop_runs_on_the_detections_with_the_cameras_latency(gl):
    from avservo.presets import realistic_paper_scenario

    sc = realistic_paper_scenario()
    sc.duration = 0.5
    sc.sampling.camera = avservo.RenderedCamera(
        rate_hz=60, latency_frames=1, velocity_cutoff_hz=20, marker=avservo.Marker(radius=0.04)
    )
    res = avservo.simulate(sc)
    log = res.detections
    assert log.found.all()
    # what the controller saw are the detections, one frame late
    meas = np.asarray(res.x_meas).reshape(len(res.t), 2)
    frames = log.measured[:, 0, :]
    for k in (0, 100, 300, len(res.t) - 1):
        delivered = np.flatnonzero(log.t + 1 / 60 <= res.t[k] + 1e-9)
        j = delivered[-1] if len(delivered) else 0
        np.testing.assert_array_equal(meas[k], frames[j])
    # detection error of a 0.04 m sphere at ~1.5 m: a pixel or two
    assert log.stats()["rms_px"] < 3.0
    again = avservo.simulate(sc)
    assert np.array_equal(again.x_meas, res.x_meas), "deterministic"


def test_the_window_sees_the_pixels_of_the_full_image(gl):
    # the rendered window (principal point moved by its origin) must give the full image's
    # detections exactly, frame after frame
    sc = chain()
    sc.duration = 0.3
    sc.sampling = avservo.Sampling(control_rate_hz=1000)
    res = avservo.simulate(sc, check_stiffness=False)
    qs = res.q[::20]
    out = {}
    for window in (True, False):
        cam = avservo.RenderedCamera(marker=avservo.Marker(radius=0.01), arm_radius=0.0, window=window)
        src = RenderedFrames(sc, cam)
        try:
            out[window] = [src(0.01 * k, q, 0 * q, np.zeros(6)) for k, q in enumerate(qs)]
            if window:
                assert src.windows == len(qs) - 1, "every frame after the first in a window"
        finally:
            src.close()
    # the same pixels; the centroids differ only in the last bit (the window's origin is added
    # after the moments)
    np.testing.assert_allclose(out[True], out[False], rtol=0, atol=1e-9)


def test_a_marker_cut_by_the_image_border_is_not_a_detection():
    red = avservo.config.rendered.DEFAULT_COLORS[0]
    img = disc_image([[3.0, 50.0]], [red], radius=6.0)
    _, found, _, reasons = detect(img, [red])
    assert not found[0] and reasons[0] == "at the image edge"
    _, found, _, reasons = detect(img, [red], image_edges=(False, True, True, True))
    assert not found[0] and reasons[0] == "at the window edge"


def test_a_partly_hidden_marker_is_gated_by_its_area():
    sc = chain()
    cam = avservo.RenderedCamera(marker=avservo.Marker(radius=0.01, area_gate=0.5), arm_radius=0.0)
    src = RenderedFrames(sc, cam)
    try:
        calls = iter([np.array([100.0, 100.0]), np.array([40.0, 100.0]), np.array([45.0, 100.0])])

        def fake(q, qd, window=None):
            # one red disc of the given area (px) per frame, in the full image
            a = next(calls)
            img = np.zeros((480, 640, 3), np.uint8)
            r = np.sqrt(a[0] / np.pi)
            cc, rr = np.meshgrid(np.arange(640) + 0.5, np.arange(480) + 0.5)
            img[(cc - 200.5) ** 2 + (rr - 150.5) ** 2 <= r**2] = (255, 0, 0)
            return img

        src.image = fake  # type: ignore[method-assign]
        src.windowed = False
        src.m, src.colors, src.links = 1, src.colors[:1], src.links[:1]
        src._held, src._lost, src._ref_area = np.zeros((1, 2)), np.zeros(1, int), np.zeros(1)
        src(0.0, sc.q0, sc.q0, np.zeros(2))
        src(0.1, sc.q0, sc.q0, np.zeros(2))  # 40 % of the reference: partly hidden, held
        src(0.2, sc.q0, sc.q0, np.zeros(2))  # 45 % of 97 % of it: still hidden
        assert src.log().found[:, 0].tolist() == [True, False, False]
    finally:
        src.close()


def test_the_mujoco_plant_sees_through_the_same_camera(gl):
    # plant="mujoco" is the same loop (camera timing, frame source, encoders) with MuJoCo as
    # its plant: the rendered run agrees with avservo's own plant
    sc = avservo.vision.rendered_scenario("ur5-triangle", arm_radius=0.0)
    sc.duration = 0.3
    a = avservo.simulate(sc)
    b = avservo.simulate(sc, plant="mujoco")
    assert len(a.detections.t) == len(b.detections.t) == 19
    np.testing.assert_allclose(b.detections.true, a.detections.true, rtol=0, atol=1e-6)
    np.testing.assert_allclose(b.detections.measured, a.detections.measured, rtol=0, atol=0.05)
    np.testing.assert_allclose(b.x_meas, a.x_meas, rtol=0, atol=0.05)
    assert np.abs(b.x_meas - b.x).max() > 0.1, "the controller saw the camera, not the truth"


def test_the_cli_runs_a_preset_on_the_rendered_camera_and_writes_its_video(gl, tmp_path):
    from avservo.cli import main

    gif = tmp_path / "view.gif"
    code = main(
        [
            "run",
            "ur5-triangle",
            "--camera",
            "rendered",
            "--hide-arm",
            "--duration",
            "0.1",
            "--video",
            str(gif),
        ]
    )
    assert code == 0
    from PIL import Image

    with Image.open(gif) as im:
        assert im.size == (640, 480) and im.n_frames >= 2
    assert main(["run", "ur5-triangle", "--video", str(gif)]) == 2, "--video needs --camera rendered"


def test_a_baseline_sees_through_the_rendered_camera_too(gl):
    # every controller runs in the one sampled loop, whose camera is the frame source
    sc = avservo.vision.rendered_scenario("ur5-triangle", arm_radius=0.0)
    sc.duration = 0.2
    res = avservo.simulate(sc, controller="ibvs")
    assert res.controller == "ibvs" and len(res.detections.t) == 13
    assert res.detections.found.all()
    assert np.abs(res.x_meas - res.x).max() > 0.1, "the controller saw the camera, not the truth"
