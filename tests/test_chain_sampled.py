"""Chain scenarios (any arm, m points) in the sampled-data loop: the settings of
``scenario.sampling`` reach the run (actuator limits per joint, the camera of every point,
seeded noise), ideal sensors at a high rate follow the continuous-time loop, and what the
loop cannot run is refused with the field named."""

from __future__ import annotations

import numpy as np
import pytest

import avservo


def chain(duration: float = 0.5) -> avservo.Scenario:
    sc = avservo.scenario("ur5-triangle")
    sc.duration = duration
    return sc


def test_ideal_sampling_at_a_high_rate_follows_the_continuous_loop():
    sc = chain(0.3)
    cont = avservo.simulate(sc)
    sc.sampling = avservo.Sampling(control_rate_hz=8000, substeps=1)
    samp = avservo.simulate(sc)
    assert samp.x.shape == (2401, 3, 2) and samp.x_meas.shape == samp.x.shape
    assert samp.z_hat.shape == (2401, 3) and samp.s.shape == (2401, 6)
    # the continuous loop's rows at 1 ms are every 8th sampled row
    np.testing.assert_allclose(samp.q[::8], cont.q, atol=2e-3)
    assert np.isfinite(samp.lyapunov).all()
    # with ideal sensors the controller measures the truth
    np.testing.assert_array_equal(samp.x_meas, samp.x)


def test_actuator_limits_per_joint_are_applied_and_reported():
    sc = chain(0.3)
    limits = [150.0, 150.0, 150.0, 28.0, 28.0, 28.0]
    sc.sampling = avservo.Sampling(control_rate_hz=1000, actuators=avservo.Actuators(max_torque=limits))
    r = avservo.simulate(sc)
    peak = np.abs(r.u).max(axis=0)
    assert np.all(peak <= np.array(limits) + 1e-9)
    assert np.abs(r.u_cmd).max() > max(limits), "the unlimited command exceeds the limits"
    assert r.saturation.shape == (6,) and r.saturation.max() > 0.0
    # without limits the same run applies the command
    sc.sampling.actuators = None
    free = avservo.simulate(sc)
    np.testing.assert_array_equal(free.u, free.u_cmd)


def test_the_camera_of_every_point_is_noisy_delayed_and_seeded():
    sc = chain(0.2)
    # (this arm's light wrist needs a fast loop with the preset's gains: 2 kHz, 2 kHz frames)
    cam = avservo.CameraSensor(rate_hz=2000, latency_frames=1, noise_px=0.02, velocity_cutoff_hz=200)
    sc.sampling = avservo.Sampling(control_rate_hz=2000, camera=cam, seed=3)
    a, b = avservo.simulate(sc), avservo.simulate(sc)
    assert a == b
    err = a.x_meas - a.x
    assert np.all(np.abs(err).max(axis=(0, 2)) > 0.04), "every point sees noise"
    sc.sampling.seed = 4
    assert not np.array_equal(avservo.simulate(sc).x_meas, a.x_meas)


@pytest.mark.parametrize("controller", ["no_adaptation", "fixed_depth"])
def test_the_variants_run_on_a_chain(controller):
    sc = chain(0.2)
    sc.sampling = avservo.Sampling(control_rate_hz=2000)
    r = avservo.simulate(sc, controller=controller)
    assert r.controller == controller
    if controller == "no_adaptation":
        np.testing.assert_array_equal(r.theta_k, np.broadcast_to(r.theta_k[0], r.theta_k.shape))
    else:
        np.testing.assert_array_equal(r.theta_z, np.broadcast_to(r.theta_z[0], r.theta_z.shape))
        assert np.ptp(r.theta_k, axis=0).max() > 0


def test_what_the_chain_loop_cannot_run_is_refused():
    sc = chain(0.1)
    with pytest.raises(avservo.ConfigError, match="controller"):
        avservo.simulate(sc, controller="no_adaptation")  # variants need the sampled loop
    with pytest.raises(avservo.ConfigError, match="controller"):
        avservo.simulate(sc, controller="ibvs")  # so do the baselines
    sc.sampling = avservo.Sampling(control_rate_hz=1000)
    with pytest.raises(avservo.ConfigError, match="controller"):
        avservo.simulate(sc, controller="pid")
    sc.sampling = avservo.Sampling(control_rate_hz=1000, actuators=avservo.Actuators(max_torque=[1.0, 2.0]))
    with pytest.raises(avservo.ConfigError, match=r"sampling\.actuators\.max_torque"):
        avservo.simulate(sc)
    cam = avservo.CameraSensor(rate_hz=8000)
    sc.sampling = avservo.Sampling(control_rate_hz=1000, substeps=2, camera=cam)
    with pytest.raises(avservo.ConfigError, match=r"sampling\.camera\.rate_hz"):
        avservo.simulate(sc)
