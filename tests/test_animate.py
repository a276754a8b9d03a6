"""The matplotlib animation of a run (avservo.animate) and `paper --animate`."""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("matplotlib")
PIL_Image = pytest.importorskip("PIL.Image")

import avservo  # noqa: E402
from avservo import animate  # noqa: E402


@pytest.fixture(scope="module")
def short_run() -> avservo.SimResult:
    sc = avservo.paper_scenario()
    sc.duration = 2.0
    return avservo.simulate(sc)


def _artist(fig, gid):
    found = [a for ax in fig.axes for a in ax.lines if a.get_gid() == gid]
    assert len(found) == 1, gid
    return found[0]


def test_gif_has_the_expected_number_of_frames(short_run, tmp_path):
    path = animate.animate(short_run, tmp_path / "run.gif", fps=10, max_frames=12, dpi=40)
    assert path == tmp_path / "run.gif"
    with PIL_Image.open(path) as im:
        assert im.n_frames == 12
        assert im.size == (round(11.0 * 40), round(5.2 * 40))


def test_frame_count_follows_fps_and_duration(short_run, tmp_path):
    # 2 s of playback at 4 fps: 8 frames, below max_frames.
    path = animate.animate(short_run, tmp_path / "run.gif", fps=4, duration=2.0, max_frames=50, dpi=30)
    with PIL_Image.open(path) as im:
        assert im.n_frames == 8


def test_frame_draws_the_arm_and_the_image_point(short_run):
    plt = avservo.plot._pyplot()
    t = 1.234
    k = int(np.argmin(np.abs(short_run.t - t)))
    fig = animate.frame(short_run, t)
    try:
        robot = short_run.scenario.robot
        xs, ys, zs = _artist(fig, "arm").get_data_3d()
        joints = np.c_[xs, ys, zs]
        q = short_run.q[k]
        np.testing.assert_allclose(joints[-1], robot.forward_kinematics(q), atol=1e-12)
        np.testing.assert_allclose(joints[0], [0, 0, 0])
        l1, l2, _ = robot.link_lengths
        np.testing.assert_allclose(joints[1], [0, 0, l1])
        e2 = [math.cos(q[0]) * math.cos(q[1]), math.sin(q[0]) * math.cos(q[1]), math.sin(q[1])]
        np.testing.assert_allclose(joints[2], np.array([0, 0, l1]) + l2 * np.array(e2), atol=1e-12)
        u, v = _artist(fig, "current").get_data()
        np.testing.assert_allclose([u[0], v[0]], short_run.x[k, 0])
        u, v = _artist(fig, "desired").get_data()
        np.testing.assert_allclose([u[0], v[0]], short_run.x_d[k, 0])
        # The desired point drawn in 3-D projects back onto x_d through the camera.
        xs, ys, zs = _artist(fig, "desired_3d").get_data_3d()
        cam = short_run.scenario.camera
        np.testing.assert_allclose(cam.project([xs[0], ys[0], zs[0]]), short_run.x_d[k, 0], atol=1e-9)
        # the image v axis points down
        lo, hi = fig.axes[1].get_ylim()
        assert lo > hi
    finally:
        plt.close(fig)


def test_field_of_view_half_angles():
    cam = avservo.paper_scenario().camera
    hx, hy = animate.field_of_view(cam, (640, 480))
    assert hx == pytest.approx(math.atan(320 / cam.alpha_x))
    assert hy == pytest.approx(math.atan(240 / cam.alpha_y))


def test_bad_format_and_missing_ffmpeg(short_run, tmp_path, monkeypatch):
    with pytest.raises(ValueError, match="gif or .mp4"):
        animate.animate(short_run, tmp_path / "run.avi")
    monkeypatch.setattr(animate.shutil, "which", lambda name: None)
    with pytest.raises(RuntimeError, match="gif"):
        animate.animate(short_run, tmp_path / "run.mp4")


def test_cli_animate_writes_the_gif(tmp_path):
    env = {**os.environ, "MPLBACKEND": "Agg"}
    p = subprocess.run(
        [sys.executable, "-m", "avservo", "paper", "--out", str(tmp_path), "--duration", "2",
         "--no-figures", "--animate", "--frames", "10"],
        capture_output=True, text=True, env=env, timeout=300,
    )  # fmt: skip
    assert p.returncode == 0, p.stderr
    gif = tmp_path / "paper.gif"
    assert "paper.gif" in p.stdout
    with PIL_Image.open(gif) as im:
        assert im.n_frames == 10


@pytest.mark.skipif(shutil.which("ffmpeg") is None, reason="ffmpeg is not on the PATH")
def test_mp4_is_written(short_run, tmp_path):
    path = animate.animate(short_run, tmp_path / "run.mp4", fps=10, max_frames=6, dpi=40)
    assert path.is_file() and path.stat().st_size > 1000


def test_cli_mp4_without_ffmpeg_is_a_usage_error(tmp_path, monkeypatch, capsys):
    from avservo import cli

    monkeypatch.setattr(shutil, "which", lambda name: None)
    code = cli.main(["paper", "--out", str(tmp_path), "--animate", "--animation-format", "mp4"])
    assert code == 2
    assert "ffmpeg" in capsys.readouterr().err
    assert not (tmp_path / "paper.mp4").exists()


def test_frame_of_a_chain_run_draws_every_point():
    plt = avservo.plot._pyplot()
    sc = avservo.scenario("ur5-triangle")
    sc.duration = 0.3
    res = avservo.simulate(sc)
    t = 0.2
    k = int(np.argmin(np.abs(res.t - t)))
    fig = animate.frame(res, t)
    try:
        m = len(sc.points)
        u, v = _artist(fig, "current").get_data()
        assert len(u) == m
        np.testing.assert_allclose(np.c_[u, v], res.x[k])
        u, v = _artist(fig, "desired").get_data()
        np.testing.assert_allclose(np.c_[u, v], res.x_d[k])
        # The arm is the base and every link frame's origin, by the chain's forward kinematics.
        xs, ys, zs = _artist(fig, "arm").get_data_3d()
        poses = sc.robot.forward_kinematics(res.q[k])
        np.testing.assert_allclose(np.c_[xs, ys, zs], np.vstack([np.zeros(3), poses[:, :3, 3]]), atol=1e-12)
        # Every point has its trail, ending at the point, which the camera sees at x.
        for i, p in enumerate(sc.points):
            xs, ys, zs = _artist(fig, f"trail_{i}").get_data_3d()
            tip = np.array([xs[-1], ys[-1], zs[-1]])
            np.testing.assert_allclose(tip, sc.robot.point(res.q[k], p.link, p.offset), atol=1e-12)
            np.testing.assert_allclose(sc.camera.project(tip)[0], res.x[k, i], atol=1e-6)
        # The desired points drawn in 3-D project back onto x_d through the chain's camera.
        xs, ys, zs = _artist(fig, "desired_3d").get_data_3d()
        np.testing.assert_allclose(sc.camera.project(np.c_[xs, ys, zs]), res.x_d[k], atol=1e-9)
        lo, hi = fig.axes[1].get_ylim()
        assert lo > hi
    finally:
        plt.close(fig)


def test_gif_of_a_chain_run(tmp_path):
    sc = avservo.scenario("ur5-triangle")
    sc.duration = 0.2
    path = animate.animate(avservo.simulate(sc), tmp_path / "chain.gif", fps=10, max_frames=3, dpi=30)
    with PIL_Image.open(path) as im:
        assert im.n_frames == 2
