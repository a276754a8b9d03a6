"""The sampled-data mode from Python: sensors, actuators, variants, baselines, comparison."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

import avservo


def sampled(duration=1.0, **kw) -> avservo.Scenario:
    sc = avservo.paper_scenario()
    sc.duration = duration
    sc.sampling = avservo.Sampling(**kw)
    return sc


def test_ideal_sampled_run_tracks_like_the_continuous_one():
    sc = sampled(duration=3.0, control_rate_hz=2000.0)
    r = avservo.simulate(sc)
    assert len(r) == 6001 and r.controller == "paper"
    np.testing.assert_allclose(r.t[1] - r.t[0], 5e-4)
    # ideal sensors: the controller saw the truth
    np.testing.assert_array_equal(r.x_meas, r.x)
    np.testing.assert_array_equal(r.qd_meas, r.qd)
    assert r.image_error[r.t >= 0.5].max() < 1.0
    cont = avservo.paper_scenario()
    cont.duration = 3.0
    c = avservo.simulate(cont)
    # same instants, close trajectories (zero-order hold at 2 kHz vs the continuous loop)
    assert np.abs(r.q[::2] - c.q).max() < 5e-3
    np.testing.assert_array_equal(r.saturation, [0, 0, 0])


def test_paper_gains_at_1_khz_with_a_hold_diverge_clearly():
    # refused before the first update: the 0.5 ms mode is too fast for a 1 ms hold
    with pytest.raises(avservo.ConfigError, match="sampling.control_rate_hz"):
        avservo.simulate(sampled(duration=1.0, control_rate_hz=1000.0))
    with pytest.raises(avservo.DivergenceError) as info:
        avservo.simulate(sampled(duration=1.0, control_rate_hz=1000.0), check_stiffness=False)
    assert info.value.t < 0.05
    assert np.all(np.isfinite(info.value.partial.q))


def test_seeded_sensor_noise_reproduces_bit_for_bit():
    kw = dict(
        control_rate_hz=2000.0,
        camera=avservo.CameraSensor(rate_hz=500.0, latency=0.0, noise_px=0.2, velocity_cutoff_hz=math.inf),
        encoders=avservo.Encoders(),
        seed=5,
    )
    # the paper's gains behind a camera: the check refuses them (tests/test_loop_model.py); run
    # anyway, the noisy fast feedback may diverge, and the partials must agree
    try:
        a = avservo.simulate(sampled(duration=0.2, **kw), check_stiffness=False)
        b = avservo.simulate(sampled(duration=0.2, **kw), check_stiffness=False)
    except avservo.DivergenceError as e:
        a = e.partial
        with pytest.raises(avservo.DivergenceError) as again:
            avservo.simulate(sampled(duration=0.2, **kw), check_stiffness=False)
        b = again.value.partial
    assert a == b
    assert not np.array_equal(a.x_meas, a.x)  # noise really was added
    kw["seed"] = 6
    try:
        c = avservo.simulate(sampled(duration=0.2, **kw), check_stiffness=False)
    except avservo.DivergenceError as e:
        c = e.partial
    n = min(len(a), len(c))
    assert not np.array_equal(a.x_meas[:n], c.x_meas[:n])


def test_torque_limits_are_respected_and_reported():
    sc = sampled(
        duration=1.0, control_rate_hz=2000.0, actuators=avservo.Actuators(max_torque=[900, 900, 400])
    )
    r = avservo.simulate(sc)
    assert np.all(np.abs(r.u) <= np.array([900, 900, 400]) + 1e-9)
    clipped = (r.u != r.u_cmd).mean(axis=0)
    np.testing.assert_allclose(r.saturation, clipped)
    assert r.saturation[0] > 0
    s = r.summary()
    assert s["saturation_joint1"] == pytest.approx(r.saturation[0])


@pytest.mark.parametrize("name", ["no_adaptation", "fixed_depth"])
def test_variants_of_the_paper_controller(name):
    sc = sampled(duration=2.0, control_rate_hz=2000.0)
    r = avservo.simulate(sc, controller=name)
    assert r.controller == name
    if name == "no_adaptation":
        np.testing.assert_array_equal(r.theta_k, np.tile(sc.estimate.theta_k(), (len(r), 1)))
    else:
        np.testing.assert_array_equal(r.theta_z, np.tile(sc.estimate.theta_z(), (len(r), 1)))
        assert not np.array_equal(r.theta_k[-1], r.theta_k[0])


def test_baselines_run_and_the_exact_ones_converge():
    sc = sampled(duration=3.0, control_rate_hz=1000.0)
    ct = avservo.simulate(sc, controller="computed_torque")
    assert ct.image_error[ct.t >= 2.0].max() < 1e-2
    assert ct.theta_d.shape == (len(ct), 0) and ct.lyapunov.shape == (0,)
    # IBVS with the true depth on a kinematically exact nominal model converges
    exact = avservo.IBVS(depth="true", nominal_robot=sc.robot, nominal_camera=sc.camera, name="ibvs_exact")
    ib = avservo.simulate(sc, controller=exact)
    assert ib.controller == "ibvs_exact"
    assert ib.image_error[ib.t >= 2.0].max() < 1e-2
    np.testing.assert_allclose(ib.z_hat, ib.z, rtol=1e-12)
    # with the paper's wrong estimates its error stays bounded but does not vanish
    wrong = avservo.simulate(sc, controller="ibvs")
    late = wrong.image_error[wrong.t >= 2.0]
    assert 0.05 < late.max() < 5.0


def test_controller_names_and_objects_are_checked():
    sc = sampled(duration=0.1)
    with pytest.raises(avservo.ConfigError, match="controller"):
        avservo.simulate(sc, controller="pid")
    with pytest.raises(avservo.ConfigError, match="continuous-time"):
        avservo.simulate(avservo.paper_scenario(), controller="ibvs")
    with pytest.raises(avservo.ConfigError, match="baseline.lam"):
        avservo.simulate(sc, controller=avservo.IBVS(lam=-1.0))
    with pytest.raises(avservo.ConfigError, match="baseline.depth"):
        avservo.simulate(sc, controller=avservo.IBVS(depth="guess"))
    with pytest.raises(avservo.ConfigError, match="baseline.kp"):
        avservo.simulate(sc, controller=avservo.ComputedTorque(kp=[[1, 2], [0, 1]]))


@pytest.mark.parametrize(
    ("edit", "field"),
    [
        (lambda s: setattr(s, "control_rate_hz", 0.0), "sampling.control_rate_hz"),
        (lambda s: setattr(s, "substeps", 0), "sampling.substeps"),
        (lambda s: setattr(s, "seed", -1), "sampling.seed"),
        (lambda s: setattr(s, "camera", avservo.CameraSensor(rate_hz=-5)), "sampling.camera.rate_hz"),
        (lambda s: setattr(s, "camera", avservo.CameraSensor(noise_px=-1)), "sampling.camera.noise_px"),
        (lambda s: setattr(s, "camera", avservo.CameraSensor(latency=math.nan)), "sampling.camera.latency"),
        (lambda s: setattr(s, "encoders", avservo.Encoders(resolution=-1)), "sampling.encoders.resolution"),
        (
            lambda s: setattr(s, "actuators", avservo.Actuators(max_torque=[1, 2])),
            "sampling.actuators.max_torque",
        ),
        (lambda s: setattr(s, "actuators", avservo.Actuators(max_rate=0)), "sampling.actuators.max_rate"),
        (lambda s: setattr(s, "camera", "60Hz"), "sampling.camera"),
    ],
)
def test_bad_sampling_values(edit, field):
    sc = sampled(duration=0.1)
    edit(sc.sampling)
    with pytest.raises(avservo.ConfigError) as info:
        avservo.simulate(sc)
    assert field in str(info.value)


def test_compare_table_agrees_with_the_runs(tmp_path):
    sc = sampled(duration=2.0, control_rate_hz=2000.0)
    cmp = avservo.compare(sc, ["paper", "no_adaptation", "computed_torque"])
    assert [r["controller"] for r in cmp.rows] == ["paper", "no_adaptation", "computed_torque"]
    for row in cmp.rows:
        r = cmp.results[row["controller"]]
        again = avservo.simulate(sc, controller=row["controller"])
        assert again == r  # the table's runs are exactly the standalone runs
        e = r.image_error
        assert row["rms_error_px"] == pytest.approx(np.sqrt(np.mean(e**2)))
        assert row["peak_error_px"] == pytest.approx(e.max())
        assert row["final_error_px"] == pytest.approx(e[-1])
        assert row["peak_torque_Nm"] == pytest.approx(np.abs(r.u).max())
        assert not row["diverged"]
        ts = row["settling_time_s"]
        assert np.all(e[r.t >= ts] < 1.0) and e[r.t < ts][-1] >= 1.0
    csv = cmp.to_csv(tmp_path / "t.csv")
    assert csv.splitlines()[0].startswith("controller,rms_error_px")
    md = cmp.to_markdown(tmp_path / "t.md")
    assert "computed_torque" in md and (tmp_path / "t.md").read_text() == md


def test_compare_reports_divergence_in_its_row():
    sc = avservo.paper_scenario()
    sc.duration = 0.5
    sc.sampling = avservo.Sampling(control_rate_hz=1000.0)  # the paper's gains diverge at 1 kHz
    cmp = avservo.compare(sc, ["paper", "computed_torque"])
    row = cmp.rows[0]
    assert row["diverged"] and 0 < row["t_diverged"] < 0.05 and row["cause"]
    assert isinstance(cmp.results["paper"], avservo.DivergenceError)
    assert not cmp.rows[1]["diverged"]


def test_compare_plots(tmp_path):
    pytest.importorskip("matplotlib")
    import avservo.plot

    cmp = avservo.compare(sampled(duration=1.0, control_rate_hz=2000.0), ["paper", "computed_torque"])
    for f in (avservo.plot.compare_paths, avservo.plot.compare_errors):
        fig = f(cmp)
        ax = fig.axes[0]
        assert ax.get_title() and ax.get_xlabel() and ax.get_ylabel()
        assert ax.get_legend() is not None or fig.legends  # compare_paths: one legend for its panels
        fig.savefig(tmp_path / f"{f.__name__}.png")
        assert (tmp_path / f"{f.__name__}.png").stat().st_size > 1000


def test_cli_compare_writes_the_table_and_figures(tmp_path):
    pytest.importorskip("matplotlib")
    out = tmp_path / "cmp"
    p = subprocess.run(
        [sys.executable, "-m", "avservo", "compare", "paper_ideal", "--out", str(out), "--duration", "1",
         "--controllers", "paper,computed_torque"],
        capture_output=True, text=True, cwd=tmp_path,
    )  # fmt: skip
    assert p.returncode == 0, p.stderr
    for f in ("comparison.csv", "comparison.md", "compare_paths.png", "compare_errors.png"):
        assert (out / f).stat().st_size > 0
    assert "computed_torque" in p.stdout
    bad = subprocess.run(
        [sys.executable, "-m", "avservo", "compare", "nope", "--out", str(out)],
        capture_output=True,
        text=True,
    )
    assert bad.returncode == 2


def test_realistic_preset_is_what_it_says_and_runs():
    from avservo.presets import comparison_presets

    presets = comparison_presets()
    assert {"paper_ideal", "paper_realistic"} <= set(presets)
    sc = presets["paper_realistic"].scenario()
    cam = sc.sampling.camera
    assert cam.rate_hz == 60.0 and cam.latency_frames == 1 and cam.noise_px == 0.3
    assert sc.sampling.actuators is not None and sc.sampling.encoders is not None
    sc.duration = 2.0
    r = avservo.simulate(sc)
    assert np.all(np.abs(r.u) <= np.array([1500, 1500, 800]) + 1e-9)
    assert not np.array_equal(r.x_meas, r.x)  # the controller saw noisy, delayed frames
    # the frame is held: the measured image changes at most 60 times a second (+1 for the start)
    changes = np.count_nonzero(np.any(np.diff(r.x_meas, axis=0) != 0, axis=(1, 2)))
    assert changes <= 60 * 2 + 1
    # the paper's printed gains behind this camera do not track (every joint saturates)
    printed = presets["paper_realistic"].scenario()
    printed.gains = avservo.Gains()
    printed.duration = 2.0
    with pytest.raises(avservo.ConfigError, match="too stiff"):  # the 0.5 ms mode, a 1 ms hold
        avservo.simulate(printed)
    try:
        bad = avservo.simulate(printed, check_stiffness=False)
        assert bad.saturation.min() > 0.5
    except avservo.DivergenceError:
        pass


def test_joint_damping_gain_is_validated_and_used():
    sc = avservo.paper_scenario()
    sc.duration = 0.2
    base = avservo.simulate(sc)
    sc.gains.k_s = 50.0
    damped = avservo.simulate(sc)
    assert not np.array_equal(base.u, damped.u)
    assert np.diff(damped.lyapunov).max() <= 1e-6  # -s'K_s s keeps V non-increasing
    sc.gains.k_s = [[1.0, 2.0], [2.0, 1.0]]
    with pytest.raises(avservo.ConfigError, match="gains.k_s"):
        avservo.simulate(sc)


def _sampled_copy(sc, duration):
    sc = sc.copy()
    sc.duration = duration
    sc.sampling = avservo.Sampling()
    return sc


def test_the_core_refuses_a_mujoco_binding_it_cannot_use():
    """The core's ``plant=`` seam (the binding of ``avservo.plants.mujoco``; no MuJoCo needed
    here): a binding of another size, or a MuJoCo library that cannot be opened, is a
    ConfigError naming ``plant`` before anything runs (the addresses are never touched)."""
    from avservo import _core
    from avservo.config.baselines import ADAPTIVE_VARIANTS

    sc = _sampled_copy(avservo.paper_scenario(), 0.01)
    binding = {
        "library": "/nonexistent/libmujoco.so",
        **dict.fromkeys(["model", "data", "qpos", "qvel", "qfrc_applied", "xpos", "xmat"], 1),
        "warning_number": 1,
        "warning_stride": 8,
        "unstable": [0, 1, 2, 3],
        "nq": 3,
        "nv": 3,
        "nbody": 4,
        "qpos_adr": [0, 1, 2],
        "dof_adr": [0, 1, 2],
        "points": [(3, [0.1, 0.0, 0.0])],
        "camera_rotation": np.eye(3).tolist(),
        "camera_position": [1.0, 0.0, 0.0],
        "camera_alpha": [1000.0, 1000.0],
        "camera_principal": [0.0, 0.0],
        "rk4": True,
        "keep": None,
    }

    def run(p):
        cfg, samp = sc._to_core(), sc.sampling._to_core()
        return _core.simulate_sampled(cfg, samp, ADAPTIVE_VARIANTS["paper"], None, p)

    with pytest.raises(avservo.ConfigError, match="could not be opened") as e:
        run(binding)
    assert e.value.field == "plant"
    with pytest.raises(avservo.ConfigError, match="a MuJoCo plant of 3 joints and 1 points") as e:
        run({**binding, "qpos_adr": [0, 1], "dof_adr": [0, 1]})
    assert e.value.field == "plant"


@pytest.mark.parametrize("name", ["paper", "ur5-triangle"])
@pytest.mark.parametrize("controller", ["paper", "ibvs", "computed_torque"])
def test_the_one_record_carries_the_desired_velocity_of_every_loop(name, controller):
    """Both loops record xd_d (the desired paths' velocity, as the controller used it) in the
    one record: it equals the paths' derivative at each row's time."""
    sc = avservo.scenario(name)
    sc.duration = 0.05
    sc.sampling = avservo.Sampling()
    runs = [avservo.simulate(sc, controller=controller, check_stiffness=False)]
    if controller == "paper":
        sc.sampling = None
        runs.append(avservo.simulate(sc, check_stiffness=False))
    for res in runs:
        want = np.stack([c(res.t)[1] for c in sc.trajectories()], axis=1)
        assert res.xd_d.shape == res.x_d.shape == want.shape
        np.testing.assert_allclose(res.xd_d, want, rtol=0, atol=1e-12)
        want_x = np.stack([c(res.t)[0] for c in sc.trajectories()], axis=1)
        np.testing.assert_allclose(res.x_d, want_x, rtol=0, atol=1e-12)
