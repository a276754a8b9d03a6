"""The composite adaptation (gains.composite, docs/loop-design.md "The adaptation's three
options"): the design's rule 7, what it learns behind the realistic camera, the variants that
switch it off, and the entry points that refuse it."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import avservo
from avservo.design.adaptation import COMPOSITE_FLOOR_PX, ENERGY_ERROR, composite_weight

REALISTIC = avservo.Sampling(
    control_rate_hz=1000.0,
    camera=avservo.CameraSensor(rate_hz=60.0, latency=1 / 60, noise_px=0.3, velocity_cutoff_hz=15.0),
    encoders=avservo.Encoders(),
)


@pytest.fixture(scope="module")
def ur5():
    sc = avservo.scenario("ur5")
    sc.duration = 20.0
    sc.sampling = dataclasses.replace(REALISTIC)
    sc.gains = avservo.design_gains(sc)
    return sc


def test_the_design_weighs_the_frames_by_the_cameras_noise_and_the_prior(ur5):
    g = ur5.gains
    lk = float(np.ravel(g.l_k)[0])
    assert g.composite == pytest.approx(ENERGY_ERROR**2 / (2 * 0.3**2 * lk), rel=1e-12)
    assert composite_weight(lk, 0.0) == pytest.approx(ENERGY_ERROR**2 / (2 * COMPOSITE_FLOOR_PX**2 * lk))
    # without a camera there are no frames: the design leaves it off
    sc = avservo.scenario("ur5")
    assert avservo.design_gains(sc).composite == 0.0
    sc.sampling = avservo.Sampling(control_rate_hz=1000.0)
    assert avservo.design_gains(sc).composite == 0.0


def test_behind_a_camera_the_frames_teach_the_image_jacobian(ur5):
    res = avservo.simulate(ur5)
    gradient = ur5.copy()
    gradient.gains = dataclasses.replace(ur5.gains, composite=0.0)
    old = avservo.simulate(gradient)
    s, s0 = res.summary(), old.summary()
    assert s["jacobian_error_end"] < 0.5 * s["jacobian_error_start"], s
    assert s0["jacobian_error_end"] > 0.8 * s0["jacobian_error_start"], s0
    assert res.image_error[-1] < old.image_error[-1] < 1.0
    assert np.all(np.isfinite(res.lyapunov))
    # the same scenario, the same bits
    assert avservo.simulate(ur5) == res


def test_the_variants_switch_it_off_with_the_laws_it_belongs_to(ur5):
    sc = ur5.copy()
    sc.duration = 1.0
    none = avservo.simulate(sc, controller="no_adaptation")
    for k in ("theta_k", "theta_z"):
        a = np.asarray(getattr(none, k))
        assert np.array_equal(a[0], a[-1]), k
    fixed = avservo.simulate(sc, controller="fixed_depth")
    tz = np.asarray(fixed.theta_z)
    assert np.array_equal(tz[0], tz[-1])
    # fixed_depth's kinematic law is the gradient one: the same as the gains without it
    off = sc.copy()
    off.gains = dataclasses.replace(sc.gains, composite=0.0)
    assert avservo.simulate(off, controller="fixed_depth") == fixed


def test_a_bad_weight_and_the_entry_points_without_frames_are_refused(ur5):
    bad = ur5.copy()
    bad.gains = dataclasses.replace(ur5.gains, composite=-1.0)
    with pytest.raises(avservo.ConfigError, match="gains.composite"):
        avservo.simulate(bad)
    for sampling in (None, avservo.Sampling(control_rate_hz=1000.0)):
        blind = ur5.copy()
        blind.sampling = sampling
        blind.gains = dataclasses.replace(ur5.gains, image_prediction="none")
        with pytest.raises(avservo.ConfigError, match=r"gains\.composite.*without a camera sensor"):
            avservo.simulate(blind)
            avservo.AdaptiveController(blind)
    ctl = avservo.AdaptiveController(ur5)
    n = len(ur5.q0)
    q, qd = np.asarray(ur5.q0, dtype=float), np.zeros(n)
    x, xdot = ur5.initial_image(), np.zeros(2 * ur5.n_points)
    est = ctl.estimates
    # evaluate: the laws at the composite adaptation's initial gain, as without it
    off = ur5.copy()
    off.gains = dataclasses.replace(ur5.gains, composite=0.0)
    a = ctl.evaluate(0.0, q, qd, x, xdot, est["theta_d"], est["theta_k"], est["theta_z"])
    b = avservo.AdaptiveController(off).evaluate(
        0.0, q, qd, x, xdot, est["theta_d"], est["theta_k"], est["theta_z"]
    )
    np.testing.assert_array_equal(a.theta_k_rate, b.theta_k_rate)
    # step learns from the frames it is told of: the composite adaptation needs their times
    for call in (ctl.step, lambda *a: ctl.step_into(ctl.new_output(), *a)):
        with pytest.raises(avservo.ConfigError, match="frame_time"):
            call(0.0, q, qd, x, xdot, 1e-3)
