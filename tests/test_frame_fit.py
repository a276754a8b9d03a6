"""scripts/frame_fit.py: the least-squares fit of the kinematic and depth estimates to a run's
camera frames (docs/loop-design.md, "What the adaptation earns"), checked against the truth of
the plant it ran on."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scripts_dir import load

import avservo


@pytest.fixture(scope="module")
def modules():
    return load("frame_fit"), load("loop_corpus")


@pytest.fixture(scope="module")
def runs(modules):
    """A damped random arm on its exciting path behind the corpus's realistic camera (60
    frames/s, one frame of latency, 0.3 px), and behind the same camera without noise."""
    _, lc = modules
    sc, notes = lc._build("arm", (1, "damped"), "60 Hz, 1 frame, 0.3 px", 6.0, path="excite")
    assert sc is not None, notes
    noisy = avservo.simulate(sc)
    sc.sampling.camera.noise_px = 0.0
    return noisy, avservo.simulate(sc)


def test_the_exposures_are_the_cameras_grid_points(modules, runs):
    ff, _ = modules
    res = runs[0]
    rows, te = ff.exposures(res)
    cam = res.scenario.sampling.camera
    assert len(te) == pytest.approx(6.0 * cam.rate_hz, abs=2)
    # one frame per period, each delivered `latency` after it, at the next control instant
    np.testing.assert_allclose(np.diff(te), 1.0 / cam.rate_hz, atol=0.5e-3 + 1e-12)
    lag = np.asarray(res.t)[rows] - te
    assert np.all(lag >= cam.latency - 1e-9) and np.all(lag < cam.latency + 1e-3)


def test_noiseless_frames_teach_the_image_jacobian_and_the_depth(modules, runs):
    ff, _ = modules
    f = ff.fit(runs[1])
    # the identity is exact to second order in the motion between frames and to the encoders'
    # resolution: the fit leaves a hundredth of a pixel, and the estimates near the truth
    assert f["residual_px"] < 0.02, f
    assert f["jacobian_error_fit"] < 0.05 * f["jacobian_error_start"], f
    assert f["depth_error_fit_m"] < 0.2 * f["depth_error_start_m"], f


def test_noisy_frames_still_teach_the_image_jacobian(modules, runs):
    ff, _ = modules
    f = ff.fit(runs[0])
    noise = runs[0].scenario.sampling.camera.noise_px
    # the residual is the frame differences' own noise, sqrt(2) sigma
    assert f["residual_px"] == pytest.approx(np.sqrt(2.0) * noise, rel=0.1), f
    assert f["jacobian_error_fit"] < 0.5 * f["jacobian_error_start"], f
    # the designed run's composite adaptation learns what the frames can teach
    s = runs[0].summary()
    assert s["jacobian_error_end"] < 1.5 * f["jacobian_error_fit"], (f, s)


def test_the_gradient_laws_alone_learn_far_less_than_the_frames_teach(modules):
    ff, lc = modules
    sc, notes = lc._build("arm", (1, "damped"), "60 Hz, 1 frame, 0.3 px", 6.0, path="excite")
    assert sc is not None, notes
    sc.gains = dataclasses.replace(sc.gains, composite=0.0)
    res = avservo.simulate(sc)
    f, s = ff.fit(res), res.summary()
    assert f["jacobian_error_fit"] < 0.5 * s["jacobian_error_end"], (f, s)


def test_a_run_without_a_camera_is_refused(modules):
    ff, _ = modules
    sc = avservo.scenario("ur5")
    sc.duration = 0.2
    with pytest.raises(ValueError, match="camera sensor"):
        ff.fit(avservo.simulate(sc))
