"""The stiffness check (avservo.stiffness): the closed loop's fastest mode against the stability
limits of RK4 and of the zero-order hold, before the first step of avservo.simulate."""

from __future__ import annotations

import math

import numpy as np
import pytest

import avservo
from avservo.design import regions
from avservo.design import stiffness as st
from avservo.design.loop import _Loop


def _no_armature(sc: avservo.Scenario) -> avservo.Scenario:
    for robot in (sc.robot, sc.estimate.robot):
        for j in robot.joints:
            j.armature = 0.0
    return sc


# ----------------------------------------------------------------------------- stability regions


def test_rk4_region_edges():
    assert regions.rk4_boundary(math.pi) == pytest.approx(regions.RK4_REAL_LIMIT, rel=1e-9)
    assert regions.rk4_boundary(math.pi / 2) == pytest.approx(2 * math.sqrt(2), rel=1e-9)
    for angle in np.linspace(math.pi / 2, 3 * math.pi / 2, 13):
        r = regions.rk4_boundary(angle)
        z = r * complex(math.cos(angle), math.sin(angle))
        assert abs(regions._rk4(0.999 * z)) <= 1.0 + 1e-12 < abs(regions._rk4(1.001 * z))
    assert regions.rk4_ratio(-regions.RK4_REAL_LIMIT) == pytest.approx(1.0)
    assert regions.rk4_ratio(0.1 + 1.0j) == pytest.approx(1 / (2 * math.sqrt(2)))


def test_expm_matches_the_series_of_a_rotation():
    a = np.array([[0.0, -3.0], [3.0, 0.0]])
    np.testing.assert_allclose(
        regions._expm(a), [[math.cos(3), -math.sin(3)], [math.sin(3), math.cos(3)]], atol=1e-12
    )


# ---------------------------------------------------------------------------------- the check


def test_the_linearised_loop_is_the_cores_vector_field():
    """One RK4 step of the linearised loop's vector field equals the core's first step."""
    sc = avservo.scenario("ur5-triangle")
    sc.duration = 0.002
    res = avservo.simulate(sc)
    lp = _Loop(sc)

    def f(s, t):
        return lp.linear(s, t, False)["f0"]

    h, s = sc.dt, lp.x0
    k1 = f(s, 0.0)
    k2 = f(s + h / 2 * k1, h / 2)
    k3 = f(s + h / 2 * k2, h / 2)
    k4 = f(s + h * k3, h)
    q, qd, th = lp.split(s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4))
    np.testing.assert_allclose(q, res.q[1], atol=1e-13)
    np.testing.assert_allclose(qd, res.qd[1], atol=1e-12)
    np.testing.assert_allclose(th[1], res.theta_k[1], rtol=1e-12)


@pytest.mark.parametrize("name", ["paper", "ur5-triangle"])
def test_the_linearised_pieces_match_the_public_models(name):
    """The core's Jacobians of the measurement and of the controller against central differences
    of the Python measurement (forward kinematics and projection in numpy) and of the public
    AdaptiveController.evaluate."""
    sc = avservo.scenario(name)
    lp = _Loop(sc)
    n = lp.n
    s = lp.x0.copy()
    s[n : 2 * n] = 0.1 * np.arange(1, n + 1)
    d = lp.linear(s, 0.01, True)
    x0, xd0 = (np.asarray(v, dtype=float) for v in lp.measure(s[:n], s[n : 2 * n]))
    np.testing.assert_allclose(d["x0"], x0, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(d["xdot0"], xd0, rtol=1e-12, atol=1e-9)
    m2 = len(x0)

    def seen(z):
        return np.concatenate([np.asarray(v, dtype=float) for v in lp.measure(z[:n], z[n:])])

    jm = np.empty((2 * m2, 2 * n))
    for j in range(2 * n):
        e = np.zeros(2 * n)
        e[j] = 1e-6
        jm[:, j] = (seen(s[: 2 * n] + e) - seen(s[: 2 * n] - e)) / 2e-6
    np.testing.assert_allclose(d["jm"], jm, rtol=0, atol=1e-6 * np.abs(jm).max())
    ctl = avservo.AdaptiveController(sc)
    q, qd, th = lp.split(s)
    w0 = np.concatenate([q, qd, x0, xd0, *th])
    sizes = [len(v) for v in th]

    def out(w):
        parts = np.split(w[2 * n + 2 * m2 :], np.cumsum(sizes)[:-1])
        xs = w[2 * n : 2 * n + m2].reshape(-1, 2)
        xds = w[2 * n + m2 : 2 * n + 2 * m2].reshape(-1, 2)
        if not sc.is_chain:
            xs, xds = xs[0], xds[0]
        o = ctl.evaluate(0.01, w[:n], w[n : 2 * n], xs, xds, *parts)
        return np.concatenate([o.u, o.theta_d_rate, o.theta_k_rate, o.theta_z_rate])

    g = np.empty((len(out(w0)), len(w0)))
    for j in range(len(w0)):
        hh = 1e-6 * max(abs(w0[j]), 1.0)
        e = np.zeros(len(w0))
        e[j] = hh
        g[:, j] = (out(w0 + e) - out(w0 - e)) / (2 * hh)
    np.testing.assert_allclose(d["g"], g, rtol=0, atol=1e-6 * np.abs(g).max())


def test_paper_scenario_passes_and_its_mode_is_the_documented_one():
    rep = st.stiffness(avservo.paper_scenario())
    assert not rep.stiff and rep.kind == "rk4"
    # README: the fastest mode at t = 0 has a time constant of 0.50 ms
    assert 1e3 / abs(rep.mode) == pytest.approx(0.51, abs=0.02)
    assert 0.6 < rep.ratio < 0.8
    assert avservo.paper_scenario().gains == avservo.Gains()  # the paper's gains, untouched


def test_presets_pass():
    for name in avservo.scenarios()[1:]:
        assert not st.stiffness(avservo.scenario(name)).stiff, name


def test_a_light_wrist_is_refused_before_the_first_step_naming_the_knobs():
    sc = _no_armature(avservo.scenario("ur5"))
    with pytest.raises(avservo.ConfigError) as info:
        avservo.simulate(sc)
    msg = str(info.value)
    assert info.value.field == "dt"
    for word in ("1/s", "limit", "robot.joints[", "].armature", "gains.kv", "dt <=", "check_stiffness=False"):
        assert word in msg, word
    # the suggested step works
    rep = st.stiffness(sc)
    fixed = sc.copy()
    fixed.dt = rep.suggested_step()
    fixed.duration = 0.2
    assert not st.stiffness(fixed).stiff
    avservo.simulate(fixed)


def test_a_loop_too_fast_for_its_camera_is_refused_naming_the_camera():
    """The paper's 0.5 ms mode behind a 1 kHz camera with 1 ms latency: it passes the hold's
    check (0.49 of the 2 kHz hold's limit) and diverges within 20 ms; the sampled-data loop's
    verdict refuses it before the run, in the camera's terms. With the check off, the run and
    its error are the raw ones."""
    sc = avservo.paper_scenario()
    sc.duration = 0.5
    cam = avservo.CameraSensor(rate_hz=1000.0, latency=0.001, noise_px=0.0, velocity_cutoff_hz=math.inf)
    sc.sampling = avservo.Sampling(control_rate_hz=2000.0, camera=cam)
    assert not st.stiffness(sc).stiff
    with pytest.raises(avservo.ConfigError) as info:
        avservo.simulate(sc)
    msg = str(info.value)
    assert info.value.field == "gains"
    assert "too fast for the camera" in msg and "1000 frames/s with 1 ms of latency" in msg
    assert "gains.k_s" in msg
    with pytest.raises(avservo.DivergenceError) as raw:
        avservo.simulate(sc, check_stiffness=False)
    assert "likely cause" not in raw.value.cause and raw.value.t < 0.02
    # a stiff loop run anyway diverges in its first steps, blaming a depth estimate
    stiff = _no_armature(avservo.scenario("ur5"))
    stiff.duration = 0.5
    with pytest.raises(avservo.DivergenceError) as info:
        avservo.simulate(stiff, check_stiffness=False)
    assert info.value.t < 0.01 and isinstance(info.value.partial, avservo.SimResult)


def test_sampled_check_uses_the_control_period():
    from avservo.presets import ideal_paper_scenario

    sc = ideal_paper_scenario()  # 2 kHz: runs
    assert not st.stiffness(sc).stiff
    sc.sampling.control_rate_hz = 1000.0  # README: diverges within 15 ms
    rep = st.stiffness(sc)
    assert rep.stiff and rep.kind == "zoh"
    with pytest.raises(avservo.ConfigError, match="sampling.control_rate_hz >= "):
        avservo.simulate(sc)
    assert 1.0 / rep.suggested_step() > 1000.0
    sc.sampling.control_rate_hz = 1.0 / rep.suggested_step()
    sc.duration = 0.3
    avservo.simulate(sc)


def test_check_stiffness_is_a_bool():
    with pytest.raises(avservo.ConfigError, match="check_stiffness"):
        avservo.simulate(avservo.paper_scenario(), check_stiffness="no")


@pytest.mark.parametrize("bad", [5, None, "ur5", [1.0]])
def test_the_check_refuses_what_is_not_a_scenario(bad):
    for check in (
        avservo.stiffness.check_stiffness,
        avservo.stiffness.stiffness,
        avservo.stiffness.loop_verdict,
    ):
        with pytest.raises(avservo.ConfigError, match="scenario"):
            check(bad)


def test_the_check_validates_the_scenario_first():
    sc = avservo.scenario("ur5-triangle-realistic")
    sc.sampling.camera.noise_px = float("nan")
    with pytest.raises(avservo.ConfigError, match=r"sampling\.camera\.noise_px"):
        avservo.stiffness.check_stiffness(sc)
