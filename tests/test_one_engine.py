"""The paper's Section V run through the one tracker equals the trajectory of the Section III
tracker it replaced: ``tests/data/paper_x_every10.npy`` holds that tracker's image path x(t)
(every 10th step of the 20 s run at 1 kHz), recorded before the two trackers became one."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import avservo

REFERENCE = Path(__file__).resolve().parent / "data" / "paper_x_every10.npy"


def test_paper_run_equals_the_replaced_section_iii_tracker():
    res = avservo.simulate(avservo.paper_scenario())
    ref = np.load(REFERENCE)
    x = res.x[::10, 0]
    assert x.shape == ref.shape == (2001, 2)
    worst = float(np.abs(x - ref).max())
    # the two differ only in the rounding of a few reordered products
    assert worst <= 1e-12, f"{worst:.3e} px"


# ----------------------------------------------------------- batches and sweeps, every kind


def _kinds(duration: float = 0.3) -> list:
    """The paper's scenario continuous and sampled (with a torque limit), and a chain scenario
    continuous and sampled."""
    paper = avservo.paper_scenario()
    paper.duration = duration
    sampled = paper.copy()
    sampled.sampling = avservo.Sampling(control_rate_hz=2000, actuators=avservo.Actuators(max_torque=2000))
    chain = avservo.scenario("ur5-triangle")
    chain.duration = duration
    chain_sampled = chain.copy()
    chain_sampled.sampling = avservo.Sampling(control_rate_hz=4000)
    return [paper, sampled, chain, chain_sampled]


def test_a_batch_of_every_kind_equals_simulate_bit_for_bit():
    scs = _kinds()
    got = avservo.simulate_many(scs, workers=2)
    for sc, g in zip(scs, got, strict=True):
        assert g == avservo.simulate(sc)
    # the sampled settings reach the batch (they were once ignored there)
    assert np.abs(got[1].u).max() == 2000.0
    assert np.abs(got[0].u).max() > 7000.0


@pytest.mark.parametrize("tail_from", [0.0, 0.2])
def test_summaries_of_every_kind_follow_the_runs(tail_from):
    # the runs outside the Rust batch (sampled, chains) are summarised in Python, by the same
    # definitions: the worst point's error at each row, its RMS over the rows, its peak from
    # tail_from on
    scs = _kinds()
    s = avservo.summarize_many(scs, workers=2, tail_from=tail_from)
    for i, sc in enumerate(scs):
        r = avservo.simulate(sc)
        e = r.image_error
        assert s["final_error_px"][i] == e[-1]
        assert s["peak_error_px"][i] == e.max()
        assert s["tail_peak_error_px"][i] == e[r.t >= tail_from - 1e-12].max()
        assert s["rms_error_px"][i] == pytest.approx(np.sqrt(np.mean(e * e)), rel=1e-12)
        assert s["peak_torque_Nm"][i] == np.abs(r.u).max()
        assert s["steps"][i] == len(r) and not s["diverged"][i]
    assert s["peak_torque_Nm"][1] == 2000.0


# a batch split into chunks (behind a progress bar; on Dask: tests/test_dask.py) is one batch


def test_a_batch_in_chunks_behind_a_progress_bar_equals_one_batch():
    pytest.importorskip("tqdm")
    scs = _kinds() * 2
    scs[4].duration = 0.2  # not all the same
    whole = avservo.simulate_many(scs, progress=False)
    chunked = avservo.simulate_many(scs, progress=True, chunk_size=3)
    assert len(chunked) == len(scs)
    for i, (a, b) in enumerate(zip(chunked, whole, strict=True)):
        assert a == b, i
    s_whole = avservo.simulate_many(scs, summary=True, progress=False)
    s_chunked = avservo.simulate_many(scs, summary=True, progress=True, chunk_size=3)
    assert s_chunked["cause"] == s_whole["cause"]
    for k, v in s_whole.items():
        if k != "cause":
            assert np.array_equal(s_chunked[k], v, equal_nan=True), k


def test_sweeps_reach_into_lists_and_sampling():
    base = avservo.scenario("ur5-triangle")
    base.duration = 0.3
    vary = {
        "robot.links[2].mass": avservo.Uniform(-0.1, 0.1),
        "camera.position[0]": avservo.Uniform(-0.05, 0.05),
        "points[1].offset[2]": avservo.Uniform(-0.1, 0.1),
    }
    t = avservo.sweep(base, vary=vary, samples=3, seed=1, as_frame=False)
    for path in vary:
        assert len(set(t[path].tolist())) == 3, path
    # the drawn values are the ones that ran
    sc = base.copy()
    sc.robot.links[2].mass = float(t["robot.links[2].mass"][0])
    sc.camera.position[0] = float(t["camera.position[0]"][0])
    sc.points[1].offset[2] = float(t["points[1].offset[2]"][0])
    assert t["final_error_px"][0] == avservo.simulate(sc).point_errors[-1].max()
    # a sampling field sets the run (it once left every row identical)
    p = avservo.paper_scenario()
    p.duration = 0.2
    p.sampling = avservo.Sampling(control_rate_hz=2000, camera=avservo.CameraSensor(rate_hz=1000))
    noise = {"sampling.camera.noise_px": avservo.Grid([0.0, 5.0], mode="value")}
    t2 = avservo.sweep(p, vary=noise, as_frame=False)
    assert t2["rms_error_px"][0] != t2["rms_error_px"][1]
    with pytest.raises(avservo.ConfigError, match=r"links\[20\]"):
        avservo.sweep(base, vary={"robot.links[20].mass": avservo.Uniform(-0.1, 0.1)})


# ------------------------------------------------ the standalone controller, the MuJoCo plant


def test_the_standalone_controller_takes_a_chain_scenario():
    sc = avservo.scenario("ur5-triangle")
    ctl = avservo.AdaptiveController(sc)
    ref = avservo._core.Controller.chain(sc.to_core())  # the core's tracker, unwrapped
    n, m = len(sc.robot.joints), len(sc.points)
    q = np.asarray(sc.q0, dtype=float)
    x = sc.initial_image()
    out = ctl.step(0.0, q, np.zeros(n), x, np.zeros((m, 2)), 1e-3)
    raw = ref.step(0.0, q, np.zeros(n), x.ravel(), np.zeros(2 * m), 1e-3)
    want = dict(zip(avservo._core.CONTROL_OUTPUT_FIELDS, raw, strict=True))
    assert isinstance(out, avservo.ControlOutput)
    np.testing.assert_array_equal(out.u, want["u"])
    assert out.x_d.shape == (m, 2) and out.z_hat.shape == (m,)
    for k, v in ctl.estimates.items():
        np.testing.assert_array_equal(v, ref.estimates()[k])


def test_a_chain_scenario_runs_on_the_mujoco_plant():
    pytest.importorskip("mujoco")
    sc = avservo.scenario("ur5-triangle")
    sc.duration = 0.05
    r = avservo.simulate(sc, plant="mujoco")  # avservo.Sampling(): 2 kHz, ideal sensors
    assert r.x.shape == (101, 3, 2)
    # the same loop, controller, rate and arm on avservo's own plant (the same RK4 step:
    # roundoff apart)
    sc.sampling = avservo.Sampling()
    own = avservo.simulate(sc)
    assert np.abs(r.x - own.x).max() < 1e-9
    # the actuator limits act on MuJoCo as on avservo's plant
    sc.sampling = avservo.Sampling(actuators=avservo.Actuators(max_torque=10.0))
    lim = avservo.simulate(sc, plant="mujoco")
    assert np.abs(lim.u).max() <= 10.0 and lim.saturation.max() > 0
    np.testing.assert_allclose(lim.x, avservo.simulate(sc).x, rtol=0, atol=1e-9)


def test_one_scenario_class_and_one_result_layout():
    paper, chain = avservo.paper_scenario(), avservo.scenario("ur5-triangle")
    assert type(paper) is type(chain) is avservo.Scenario
    assert not paper.is_chain and chain.is_chain
    assert (paper.dof, paper.n_points, chain.dof, chain.n_points) == (3, 1, 6, 3)
    # today's paper field paths keep working
    paper.camera.distance = float(paper.camera.distance)
    paper.estimate.link_lengths[0] = float(paper.estimate.link_lengths[0])
    paper.gains.kp = float(paper.gains.kp)
    for sc in (paper, chain):
        sc.duration = 0.01
    a, b = avservo.simulate(paper), avservo.simulate(chain)
    assert type(a) is type(b) is avservo.SimResult
    assert a.arrays().keys() == b.arrays().keys()
    assert a.x.shape == (11, 1, 2) and b.x.shape == (11, 3, 2)
    assert a.z.shape == (11, 1) and b.z.shape == (11, 3)
    assert a.image_error.shape == b.image_error.shape == (11,)


@pytest.mark.parametrize(
    ("make", "field", "value"),
    [
        (avservo.paper_scenario, "points", [avservo.FeaturePoint(2)]),
        (avservo.paper_scenario, "bounds", avservo.ChainBounds()),
        (avservo.paper_scenario, "redundancy", avservo.Redundancy()),
        (avservo.paper_scenario, "uncertain", ["intrinsics"]),
        (avservo.paper_scenario, "base_parameters", False),
        (lambda: avservo.scenario("ur5"), "theta_z_bounds", ([1.0], [2.0])),
    ],
)
def test_a_field_of_the_other_kind_is_refused_by_name(make, field, value):
    sc = make()
    setattr(sc, field, value)
    with pytest.raises(avservo.ConfigError, match="does not apply") as e:
        avservo.simulate(sc)
    assert e.value.field == field


def test_a_robot_of_neither_kind_is_refused():
    sc = avservo.paper_scenario()
    sc.robot = "ur5"
    with pytest.raises(avservo.ConfigError) as e:
        avservo.simulate(sc)
    assert e.value.field == "robot" and "SerialChain" in str(e.value)
