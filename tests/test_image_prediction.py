"""The image predicted from the encoders behind a camera (``gains.image_prediction``,
rust/control/predict.rs): the held frame carried to the control instant by the estimated image
Jacobian times the joints' motion since its exposure, its loop model, its design and refusals."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import avservo
from avservo import CameraSensor, Encoders, Sampling
from avservo.design.stiffness import loop_verdict
from avservo.models.random_arm import random_arm

#: 30 frames/s with two frames of latency: 84 ms of delay in the image feedback.
SLOW = dict(rate_hz=30.0, latency_frames=2, noise_px=0.0, velocity_cutoff_hz=8.0)


def _behind(camera=None):
    return Sampling(control_rate_hz=1000.0, substeps=2, camera=camera, encoders=Encoders())


def test_with_an_exact_model_the_prediction_removes_the_cameras_delay():
    # the controller's model is the plant: the prediction is the image at the control instant,
    # and the run behind 84 ms of delay follows the run behind exact pixels
    arm = random_arm(0, variant="plain")
    sc = avservo.scenario_for(
        arm, ["flange"], duration=3.0, sampling=_behind(CameraSensor(**SLOW)), seed=0, uncertain=[]
    )
    assert sc.gains.image_prediction == "encoders"
    behind = avservo.simulate(sc, check_stiffness=False).image_error
    exact = sc.copy()
    exact.sampling = _behind(None)
    # (without a camera nothing to predict, nor frames to learn from)
    exact.gains = dataclasses.replace(sc.gains, image_prediction="none", composite=0.0)
    ideal = avservo.simulate(exact, check_stiffness=False).image_error
    assert np.abs(behind - ideal).max() < 0.025 * ideal.max()
    # the same gains on the delayed frames as they are
    raw = sc.copy()
    raw.gains = dataclasses.replace(sc.gains, image_prediction="none")
    delayed = avservo.simulate(raw, check_stiffness=False).image_error
    assert np.abs(delayed - ideal).max() > 10.0


def test_the_verdict_sees_the_prediction():
    # the designed gains behind 30 frames/s with two frames of latency: stable with the
    # prediction (the verdict and the run agree), growing without it (both again)
    arm = random_arm(1, variant="plain")
    sc = avservo.scenario_for(arm, ["flange"], duration=5.0, sampling=_behind(CameraSensor(**SLOW)), seed=1)
    assert loop_verdict(sc) is None
    err = avservo.simulate(sc, check_stiffness=False).image_error
    assert err[len(err) // 2 :].max() < 1.0
    raw = sc.copy()
    # the gradient laws alone: the loop the verdict linearises (the composite adaptation's
    # frames also rescue this loop, tests/test_composite.py)
    raw.gains = dataclasses.replace(sc.gains, image_prediction="none", composite=0.0)
    mode = loop_verdict(raw)
    assert mode is not None and mode.rate > 1.0
    with pytest.raises(avservo.DivergenceError):
        avservo.simulate(raw, check_stiffness=False)
    # the check refuses it, and names the prediction as a fix that works
    with pytest.raises(avservo.ConfigError, match="image_prediction = 'encoders'"):
        avservo.simulate(raw)
    raw.gains.image_prediction = "encoders"
    assert avservo.simulate(raw).image_error[-1] < 1.0


def test_the_design_predicts_behind_a_camera_and_its_bandwidth_follows():
    from avservo.design.gains import PHASE, PREDICTION_ERROR

    sc = avservo.scenario("ur5")
    sc.duration = 2.0
    sc.sampling = _behind(CameraSensor(rate_hz=60.0, latency_frames=1))
    delay = 1.0 / 60.0 + 0.5 / 60.0 + 0.5e-3
    g = avservo.design_gains(sc)
    assert g.image_prediction == "encoders"
    assert g.alpha <= PHASE / (PREDICTION_ERROR * delay) * (1 + 1e-12)
    g_raw = avservo.design_gains(sc, image_prediction="none")
    assert g_raw.image_prediction == "none"
    assert g_raw.alpha <= PHASE / delay * (1 + 1e-12) < g.alpha
    sc.sampling = _behind(None)
    assert avservo.design_gains(sc).image_prediction == "none"


def test_the_prediction_without_a_camera_is_refused_naming_the_field():
    sc = avservo.scenario("ur5")
    sc.duration = 0.05
    sc.gains = dataclasses.replace(sc.gains, image_prediction="encoders")
    for smp in (None, _behind(None)):
        sc.sampling = smp
        with pytest.raises(avservo.ConfigError, match="gains.image_prediction") as err:
            avservo.simulate(sc)
        assert err.value.field == "gains.image_prediction"
        with pytest.raises(avservo.ConfigError, match="image_prediction"):
            avservo.design_gains(sc, image_prediction="encoders")
    sc.gains = dataclasses.replace(sc.gains, image_prediction="yes")
    with pytest.raises(avservo.ConfigError, match="'none'.*'encoders'"):
        avservo.simulate(sc)


def _held_exposure(t, rate, latency, h, frames_before):
    """The exposure time of the frame a camera holds at control instant t (the sampled loop's
    timing: exposed at the grid point nearest k / rate, delivered latency later; the frames
    before t = 0 at -k / rate)."""
    held = -frames_before / rate
    for k in range(1, frames_before + 1):
        te = -(frames_before + 1 - k) / rate
        if te + latency <= t + 1e-12:
            held = te
    k = 0
    while True:
        te = math.ceil((k / rate - 0.5 * h) / h - 1e-9) * h
        if te + latency > t + 1e-12:
            return held
        held, k = te, k + 1


@pytest.mark.parametrize("name", ["paper_realistic", "ur5-triangle-realistic"])
def test_a_controller_stepped_by_hand_with_the_frames_times_is_the_loops(name):
    # AdaptiveController.step, given each held frame and its exposure time, commands the
    # torque the sampled loop commanded at every update (the same prediction, laws and
    # composite adaptation: one update of the loop's own controller)
    sc = avservo.scenario(name)
    sc.duration = 0.2
    assert sc.gains.composite > 0 and sc.gains.image_prediction == "encoders"
    res = avservo.simulate(sc, check_stiffness=False)
    assert res.x_pred is not None and np.abs(res.x_pred - res.x_meas).max() > 1e-6
    smp = sc.sampling
    cam = smp.camera._to_core()
    rate, latency = float(cam["rate_hz"]), float(cam["latency"])
    period = 1.0 / smp.control_rate_hz
    h = period / smp.substeps
    frames_before = round(latency * rate) + 1
    ctl = avservo.AdaptiveController(sc)
    m = sc.n_points
    for j, t in enumerate(res.t):
        x, xdot = res.x_meas[j], res.xdot_meas[j]
        if m == 1 and not sc.is_chain:
            x, xdot = x[0], xdot[0]
        te = _held_exposure(float(t), rate, latency, h, frames_before)
        out = ctl.step(float(t), res.q_meas[j], res.qd_meas[j], x, xdot, period, frame_time=te)
        np.testing.assert_allclose(out.u, res.u_cmd[j], rtol=1e-9, atol=1e-9 * np.abs(res.u_cmd).max())
    with pytest.raises(avservo.ConfigError, match="frame_time"):
        ctl.step(0.0, res.q_meas[0], res.qd_meas[0], x, xdot, period)
    with pytest.raises(avservo.ConfigError, match="frame_time"):
        ctl.step_into(ctl.new_output(), 0.0, res.q_meas[0], res.qd_meas[0], x, xdot, period)
    # a frame exposed after the step's time (the camera's clock ahead of the controller's) is
    # refused on both call paths (arrays as the core reads them, a list it converts first),
    # and the estimates stay as they were
    before = {k: v.copy() for k, v in ctl.estimates.items()}
    t = float(res.t[-1])
    for q in (res.q_meas[-1], list(res.q_meas[-1])):
        for call in (ctl.step, lambda *a, **k: ctl.step_into(ctl.new_output(), *a, **k)):
            with pytest.raises(avservo.ConfigError, match="at most t") as err:
                call(t, q, res.qd_meas[-1], x, xdot, period, frame_time=t + 0.5)
            assert err.value.field == "frame_time"
    for k, v in ctl.estimates.items():
        np.testing.assert_array_equal(v, before[k])
    ctl.step(t, res.q_meas[-1], res.qd_meas[-1], x, xdot, period, frame_time=t)  # zero latency: fine
