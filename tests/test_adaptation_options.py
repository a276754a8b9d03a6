"""The gains' two adaptation options: the schedule of L_k and L_z (``ramp``) and the depth law's
regressor velocity (``depth_velocity``), for the paper's arm and a chain."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import avservo


def _short(sc: avservo.Scenario, seconds: float = 2.0) -> avservo.Scenario:
    sc = sc.copy()
    sc.duration = seconds
    return sc


@pytest.fixture(params=["paper", "ur5-triangle"])
def scenario(request: pytest.FixtureRequest) -> avservo.Scenario:
    return _short(avservo.paper_scenario() if request.param == "paper" else avservo.scenario(request.param))


@pytest.mark.parametrize(
    ("value", "fld"),
    [
        ((1.0, 0.5, 0.1), "gains.ramp"),  # ends before it starts
        ((0.0, 1.0, 0.0), "gains.ramp"),  # a zero share
        ((0.0, 1.0, 1.5), "gains.ramp"),  # a share beyond 1
        ((0.0, 1.0), "gains.ramp"),
        ("soon", "gains.ramp"),
        ((0.0, float("nan"), 0.5), "gains.ramp"),
    ],
)
def test_a_bad_ramp_is_refused_by_field(scenario: avservo.Scenario, value: object, fld: str) -> None:
    scenario.gains = dataclasses.replace(scenario.gains, ramp=value)
    with pytest.raises(avservo.ConfigError, match=fld.replace(".", r"\.")):
        avservo.simulate(scenario)


@pytest.mark.parametrize("value", ["estimated", 1, None, "Desired"])
def test_a_bad_depth_velocity_is_refused_by_field(scenario: avservo.Scenario, value: object) -> None:
    scenario.gains = dataclasses.replace(scenario.gains, depth_velocity=value)
    with pytest.raises(avservo.ConfigError, match=r"gains\.depth_velocity"):
        avservo.simulate(scenario)


def test_a_ramp_scales_the_kinematic_and_depth_rates_by_its_share(scenario: avservo.Scenario) -> None:
    """At one measurement and the same estimates, the controller's kinematic and depth rates are
    ``share`` of the unramped ones until ``start``, halfway between at the middle of the ramp, the
    same after ``end`` (the torque and the dynamic rates then too; before, they see the slower
    estimates through qdd_r (14), the derivative of qd_r along them)."""
    res = avservo.simulate(scenario)
    k = len(res.t) // 3
    full = avservo.AdaptiveController(scenario)
    ramped_sc = scenario.copy()
    share = 0.1
    ramped_sc.gains = dataclasses.replace(scenario.gains, ramp=(0.5, 1.5, share))
    ramped = avservo.AdaptiveController(ramped_sc)
    for t, rho in ((0.2, share), (1.0, 0.5 * (1 + share)), (1.5, 1.0), (4.0, 1.0)):
        args = (t, res.q[k], res.qd[k], res.x[k].ravel(), res.xdot[k].ravel(),
                res.theta_d[k], res.theta_k[k], res.theta_z[k])  # fmt: skip
        a, b = full.evaluate(*args), ramped.evaluate(*args)
        for name in ("theta_k_rate", "theta_z_rate"):
            want = rho * np.asarray(getattr(a, name))
            np.testing.assert_allclose(getattr(b, name), want, rtol=1e-12, atol=0)
        if rho == 1.0:
            np.testing.assert_array_equal(a.u, b.u)
            np.testing.assert_array_equal(a.theta_d_rate, b.theta_d_rate)
    ramped_res = avservo.simulate(ramped_sc)
    assert np.all(np.diff(ramped_res.lyapunov) <= 1e-9 * ramped_res.lyapunov[0])


def test_the_desired_depth_velocity_changes_only_the_depth_law(scenario: avservo.Scenario) -> None:
    """At one measurement: the kinematic rates are the same, the depth rates differ; with the
    measured velocity set to the desired one (dxd = 0 read back), both laws agree exactly."""
    res = avservo.simulate(scenario)
    k = len(res.t) // 3
    desired_sc = scenario.copy()
    desired_sc.gains = dataclasses.replace(scenario.gains, depth_velocity="desired")
    a_ctl, b_ctl = avservo.AdaptiveController(scenario), avservo.AdaptiveController(desired_sc)
    t = float(res.t[k])
    est = (res.theta_d[k], res.theta_k[k], res.theta_z[k])
    args = (t, res.q[k], res.qd[k], res.x[k].ravel(), res.xdot[k].ravel(), *est)
    a, b = a_ctl.evaluate(*args), b_ctl.evaluate(*args)
    np.testing.assert_array_equal(a.theta_k_rate, b.theta_k_rate)
    assert not np.allclose(a.theta_z_rate, b.theta_z_rate, rtol=1e-6, atol=0)
    xd_d = res.xdot[k].ravel() - np.ravel(a.dxd)
    on_path = (t, res.q[k], res.qd[k], res.x[k].ravel(), xd_d, *est)
    a, b = a_ctl.evaluate(*on_path), b_ctl.evaluate(*on_path)
    np.testing.assert_allclose(np.ravel(a.dxd), 0.0, atol=1e-9)
    np.testing.assert_allclose(b.theta_z_rate, a.theta_z_rate, rtol=1e-9, atol=0)
    desired = avservo.simulate(desired_sc)
    assert np.all(np.isfinite(desired.image_error))


def test_chain_gains_round_trip_both_options() -> None:
    sc = _short(avservo.scenario("ur5-triangle"))
    sc.gains = dataclasses.replace(sc.gains, ramp=(0.5, 1.5, 0.25), depth_velocity="desired")
    back = avservo.ChainGains.from_core(sc.gains.to_core(3, 6))
    assert back.ramp == (0.5, 1.5, 0.25)
    assert back.depth_velocity == "desired"
    plain = avservo.ChainGains.from_core(avservo.ChainGains().to_core(3, 6))
    assert plain.ramp is None and plain.depth_velocity == "measured"
