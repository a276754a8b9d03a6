"""The baselines on chain scenarios (any arm, m points) in the sampled-data loop: every
controller name runs on the multi-point presets and ends with a small image error, the objects'
settings reach the run (per-coordinate gains, per-point depths, the nominal model), bad settings
are refused with the field named, and ``compare`` takes a chain scenario."""

from __future__ import annotations

import numpy as np
import pytest

import avservo

PRESETS = ["ur5-triangle", "puma560-two-points"]
BASELINES = ["ibvs", "ibvs_estimated_depth", "ibvs_fixed_depth", "ibvs_pd_gravity", "computed_torque"]


def chain(name: str = "ur5-triangle", duration: float = 4.0, rate: float = 1000.0) -> avservo.Scenario:
    sc = avservo.scenario(name)
    sc.duration = duration
    sc.sampling = avservo.Sampling(control_rate_hz=rate)
    return sc


@pytest.mark.parametrize("name", PRESETS)
@pytest.mark.parametrize("controller", [*BASELINES, "no_adaptation", "fixed_depth", "paper"])
def test_every_controller_name_runs_on_a_chain_preset(name, controller):
    sc = chain(name)
    m, n = len(sc.points), sc.dof
    r = avservo.simulate(sc, controller=controller)
    assert isinstance(r, avservo.SimResult) and r.controller == controller
    assert len(r) == 4001 and r.x.shape == (4001, m, 2) and r.u.shape == (4001, n)
    assert r.z_hat.shape == (4001, m) and r.saturation.shape == (n,)
    e = r.point_errors
    assert e.shape == (4001, m) and np.isfinite(e).all()
    np.testing.assert_allclose(e[0], 25.0, atol=0.05)  # the preset's initial offset
    # measured at 4 s: computed torque ~1e-4 px, IBVS ~0.1-0.25 px, the paper's law ~0.1-1.2 px
    bound = 1e-2 if controller == "computed_torque" else 2.0
    assert e[-1].max() < bound, f"final error {e[-1]} px"
    if controller in BASELINES:
        assert r.theta_d.shape == (4001, 0) and r.lyapunov.shape == (0,) and r.s.shape == (4001, 0)


def test_ibvs_on_the_exact_model_converges_and_uses_the_true_depths():
    sc = chain("puma560-two-points")
    exact = avservo.IBVS(
        depth="true", nominal_robot=sc.robot, nominal_camera=sc.camera, nominal_points=sc.points, name="exact"
    )
    r = avservo.simulate(sc, controller=exact)
    assert r.controller == "exact"
    assert r.point_errors[r.t >= 3.0].max() < 1e-2
    np.testing.assert_allclose(r.z_hat, r.z, rtol=1e-12)
    # the default nominal model is the controller's initial estimate: camera 5 cm off, offsets
    # and intrinsics wrong; its depth estimate is then not the true depth
    est = avservo.simulate(sc, controller="ibvs_estimated_depth")
    assert 1e-3 < np.abs(est.z_hat - est.z).max() < 0.2
    late = est.point_errors[est.t >= 3.0].max()
    assert 0.02 < late < 1.0
    # with the estimate equal to the plant (estimate=None) the nominal depth is the true one
    sc.estimate = None
    same = avservo.simulate(sc, controller="ibvs_estimated_depth")
    np.testing.assert_allclose(same.z_hat, same.z, rtol=1e-12)


def test_fixed_depths_are_held_and_settings_reach_the_run():
    sc = chain("ur5-triangle", duration=1.0)
    r = avservo.simulate(sc, controller="ibvs_fixed_depth")
    np.testing.assert_array_equal(r.z_hat, np.broadcast_to(r.z_hat[0], r.z_hat.shape))
    given = avservo.simulate(sc, controller=avservo.IBVS(fixed_depth=[1.5, 1.6, 1.7]))
    np.testing.assert_array_equal(given.z_hat, np.broadcast_to([1.5, 1.6, 1.7], given.z_hat.shape))
    one = avservo.simulate(sc, controller=avservo.IBVS(fixed_depth=1.6))
    assert np.all(one.z_hat == 1.6)
    # per-coordinate lambda: a slower u than v on every point
    lam = [2.0, 20.0] * 3
    slow = avservo.simulate(sc, controller=avservo.IBVS(lam=lam))
    du = np.abs(slow.x[:, :, 0] - slow.x_d[:, :, 0])[slow.t >= 0.5].max()
    dv = np.abs(slow.x[:, :, 1] - slow.x_d[:, :, 1])[slow.t >= 0.5].max()
    assert du > 3 * dv, (du, dv)
    # kd and the feed-forward reach the inner loop
    a = avservo.simulate(sc, controller=avservo.IBVS(kd=[40.0] * 6, feedforward_cutoff_hz=None))
    b = avservo.simulate(sc, controller=avservo.IBVS(kd=40.0))
    assert not np.array_equal(a.u, b.u)
    # computed torque with per-coordinate gains
    ct = avservo.simulate(sc, controller=avservo.ComputedTorque(kp=[100.0] * 6, kv=np.diag([20.0] * 6)))
    default = avservo.simulate(sc, controller="computed_torque")
    np.testing.assert_allclose(ct.x, default.x, atol=1e-9)


@pytest.mark.parametrize(
    ("controller", "field"),
    [
        (avservo.IBVS(lam=[1.0, 2.0]), "baseline.lam"),
        (avservo.IBVS(lam=-1.0), "baseline.lam"),
        (avservo.IBVS(fixed_depth=[1.0, 2.0]), "baseline.fixed_depth"),
        (avservo.IBVS(fixed_depth=[1.0, -2.0, 1.0]), "baseline.fixed_depth"),
        (avservo.IBVS(kd=[1.0, 2.0, 3.0]), "baseline.kd"),
        (avservo.IBVS(inner="pid"), "baseline.inner"),
        (avservo.IBVS(depth="guess"), "baseline.depth"),
        (avservo.IBVS(feedforward_cutoff_hz=-1.0), "baseline.feedforward_cutoff_hz"),
        (avservo.IBVS(nominal_robot=avservo.Anthropomorphic3()), "baseline.nominal_robot"),
        (avservo.IBVS(nominal_robot="ur5"), "baseline.nominal_robot"),
        (avservo.IBVS(nominal_robot=avservo.scenario("paper-chain").robot), "baseline.nominal_robot"),
        (avservo.IBVS(nominal_camera=avservo.Camera()), "baseline.nominal_camera"),
        (avservo.IBVS(nominal_points=[avservo.FeaturePoint(-1, [0, 0, 0])]), "baseline.nominal_points"),
        (avservo.ComputedTorque(kp=[[1, 2], [0, 1]]), "baseline.kp"),
        (avservo.ComputedTorque(kv=[1.0] * 4), "baseline.kv"),
        (avservo.ComputedTorque(k_null=-1.0), "baseline.k_null"),
        ("pid", "controller"),
    ],
)
def test_bad_baseline_settings_on_a_chain_name_the_field(controller, field):
    with pytest.raises(avservo.ConfigError) as info:
        avservo.simulate(chain(duration=0.1), controller=controller)
    assert info.value.field == field, str(info.value)


def test_the_baselines_need_the_sampled_loop_on_a_chain():
    sc = chain(duration=0.1)
    sc.sampling = None
    for c in ("ibvs", avservo.ComputedTorque()):
        with pytest.raises(avservo.ConfigError, match="controller"):
            avservo.simulate(sc, controller=c)


def test_a_diverging_baseline_reports_its_partial_run():
    sc = chain("ur5-triangle", duration=1.0)
    # lambda T = 5 at 1 kHz: the discrete outer loop is unstable
    with pytest.raises(avservo.DivergenceError) as info:
        avservo.simulate(sc, controller=avservo.IBVS(lam=5000.0, name="too_fast"))
    p = info.value.partial
    assert isinstance(p, avservo.SimResult) and p.controller == "too_fast" and 0 < len(p) < 1001


def test_compare_takes_a_chain_scenario():
    sc = chain("puma560-two-points", duration=2.0)
    names = ["paper", "ibvs", "computed_torque"]
    cmp = avservo.compare(sc, names)
    assert [r["controller"] for r in cmp.rows] == names
    for row in cmp.rows:
        r = cmp.results[row["controller"]]
        assert r == avservo.simulate(sc, controller=row["controller"])
        e = r.point_errors
        assert row["rms_error_px"] == pytest.approx(np.sqrt(np.mean(e**2)))
        assert row["peak_error_px"] == pytest.approx(e.max())
        assert row["final_error_px"] == pytest.approx(e[-1].max())
        assert row["peak_torque_Nm"] == pytest.approx(np.abs(r.u).max())
        assert not row["diverged"]
    assert cmp.rows[2]["final_error_px"] < 1e-2
    assert "computed_torque" in cmp.to_markdown()
    # without sampling, compare runs the sampled loop with ideal sensors (and says so)
    sc.sampling = None
    sc.duration = 0.2
    assert avservo.compare(sc, ["computed_torque"]).notes
