"""Paths with several frequencies: ``Circle.harmonics`` and ``scenario_for(..., path="excite")``."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import avservo
from avservo import design
from avservo.design.adaptation import _kinematic_grams
from avservo.design.arm_scenario import _conditioning
from avservo.design.path import _within_ranges, nominal_path
from avservo.design.picture import _picture

TERMS = [(10.0, -1.309, 0.0), (5.0, 2.118, 1.0)]


def test_a_circle_with_harmonics_is_the_path_the_core_follows():
    """The recorded desired path of a run equals Circle(t) (positions, velocities), for the
    paper's arm and a chain, and each term adds its own circle."""
    sc = avservo.paper_scenario()
    sc.duration = 2.0
    sc.trajectory = dataclasses.replace(sc.trajectory, harmonics=TERMS)
    res = avservo.simulate(sc)
    x, xd, _ = sc.trajectory(res.t)
    np.testing.assert_allclose(res.x_d[:, 0], x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(res.xd_d[:, 0], xd, rtol=0, atol=1e-9)
    plain = dataclasses.replace(sc.trajectory, harmonics=[])(res.t)[0]
    r, w, ph = TERMS[0]
    second = dataclasses.replace(sc.trajectory, harmonics=TERMS[1:])(res.t)[0]
    np.testing.assert_allclose(x - second, r * np.stack([np.sin(w * res.t + ph), np.cos(w * res.t + ph)], 1))
    assert not np.allclose(x, plain)
    chain = avservo.scenario("ur5-triangle")
    chain.duration = 1.0
    chain.trajectory = [dataclasses.replace(c, harmonics=TERMS) for c in chain.trajectory]
    cres = avservo.simulate(chain)
    for i, c in enumerate(chain.trajectory):
        np.testing.assert_allclose(cres.x_d[:, i], c(cres.t)[0], rtol=0, atol=1e-9)


@pytest.mark.parametrize(
    "bad", [[(1.0, 1.0)], [(-1.0, 1.0, 0.0)], [(1.0, float("inf"), 0.0)], [(1, 1, 0)] * 4, "x", 3]
)
def test_bad_harmonics_are_refused_by_field(bad):
    sc = avservo.paper_scenario()
    sc.trajectory = dataclasses.replace(sc.trajectory, harmonics=bad)
    with pytest.raises(avservo.ConfigError, match=r"trajectory\.harmonics"):
        avservo.simulate(sc)


def _kinematic_spectrum(sc):
    pic = _picture(sc)
    g = sc.gains
    probe = pic.gains(g.kp, g.kv, g.alpha, 1.0, design.PROBE_L, design.PROBE_L, g.k_s)
    grams, unit = _kinematic_grams(sc, pic, probe)
    mean = grams.mean(axis=0) * np.sqrt(unit)[:, None] * np.sqrt(unit)[None, :]  # relative units
    ev = np.sort(np.linalg.eigvalsh(mean))[::-1]
    return ev / ev[0]


def test_the_exciting_path_is_the_largest_circle_that_fits_and_excites_more(free_ur5):
    """``path="excite"``: x_d(0) is the default circle's (40 px from the point's image), the
    circle larger than the default and inside the image; the nominal arm stays in its joint
    ranges; the kinematic and depth laws' excitation along the nominal path (in relative units)
    has its smaller directions larger than the circle's."""
    circle = avservo.scenario_for(free_ur5(), ["flange"], duration=20.0)
    excite = avservo.scenario_for(free_ur5(), ["flange"], duration=20.0, path="excite")
    x0 = np.ravel(circle.initial_image())
    for sc in (circle, excite):
        xd0 = np.ravel(sc.trajectory[0](0.0)[0])
        assert np.linalg.norm(xd0 - x0) == pytest.approx(40.0, abs=1e-6)
    c = excite.trajectory[0]
    assert c.radius > 2 * circle.trajectory[0].radius
    xs = c(np.linspace(0, 2 * np.pi / abs(c.omega), 200))[0]
    w, h = 2 * excite.camera.u0, 2 * excite.camera.v0
    assert xs.min() >= design.EXCITE_MARGIN - 1e-9 and xs[:, 0].max() <= w and xs[:, 1].max() <= h
    _within_ranges(excite, _picture(excite))
    small_circle, small_excite = _kinematic_spectrum(circle)[5:8], _kinematic_spectrum(excite)[5:8]
    assert np.all(small_excite > 3 * small_circle), (small_circle, small_excite)
    res = avservo.simulate(excite)
    assert res.image_error[-1] < 1.0


def test_the_exciting_path_keeps_the_arm_away_from_singular_postures():
    """A larger circle that takes the nominal arm near a singular posture is shrunk: along the
    exciting path the believed image Jacobian keeps at least EXCITE_CONDITIONING of its smallest
    singular value at q0, and the run converges behind a 60 frames/s camera. (Random arm 18's
    largest circle that fits its ranges took that value to 0.014 of q0's: the run diverged at
    10.4 s, Jhat Jhat' losing rank.)"""
    arm = avservo.random_arm(18, variant="geared")
    camera = avservo.CameraSensor(rate_hz=60.0, latency_frames=1, noise_px=0.3, velocity_cutoff_hz=15.0)
    sampling = avservo.Sampling(
        control_rate_hz=1000.0, substeps=2, camera=camera, encoders=avservo.Encoders()
    )
    sc = avservo.scenario_for(arm, ["flange"], duration=20.0, sampling=sampling, seed=18, path="excite")
    circle = avservo.scenario_for(arm, ["flange"], duration=20.0, sampling=sampling, seed=18)
    assert sc.trajectory[0].radius > 2 * circle.trajectory[0].radius
    assert _conditioning(sc, nominal_path(sc)[1]) >= design.EXCITE_CONDITIONING
    res = avservo.simulate(sc)
    assert res.image_error[-1] < 1.0


def test_path_is_checked(free_ur5):
    with pytest.raises(avservo.ConfigError, match="path"):
        avservo.scenario_for(free_ur5(), ["flange"], path="wiggly")
    with pytest.raises(avservo.ConfigError, match="trajectory"):
        avservo.scenario_for(
            free_ur5(), ["flange"], path="excite", trajectory=[avservo.Circle([300.0, 200.0])]
        )
