"""The paper preset, the closed-loop guarantees on it, determinism, nested edits, divergence."""

from __future__ import annotations

import math

import numpy as np
import pytest

import avservo
from avservo import _core


def test_preset_matches_the_spec():
    sc = avservo.paper_scenario()
    assert sc.robot.link_lengths == [0.5, 0.5, 0.5]
    assert sc.camera.distance == 2.0 and sc.camera.alpha_x == 1000.0 and sc.camera.alpha_y == 1000.0
    assert sc.estimate.link_lengths == [0.4, 0.4, 0.4]
    assert sc.estimate.camera_distance == 1.5 and sc.estimate.alpha_x == 800.0
    np.testing.assert_array_equal(sc.estimate.theta_k(), [320, 320, 320, 320, 0.4, 0.4])
    np.testing.assert_array_equal(sc.estimate.theta_z(), [1.5, 0.4, 0.4])
    assert sc.gains.kp == 0.3 and sc.gains.kv == 0.03 and sc.gains.alpha == 0.1 and sc.gains.l_d == 10.0
    assert sc.theta_z_bounds == ([1.3, 0.25, 0.25], [3.0, 0.6, 0.6])
    assert sc.trajectory.center == [250.0, 250.0] and sc.trajectory.radius == 30.0
    assert sc.trajectory.omega == 1.0 and sc.trajectory.phase == math.pi / 2
    assert sc.q0 == [0.3, -0.6, 0.6] and sc.qd0 == [0.0, 0.0, 0.0]
    assert sc.dt == 1e-3 and sc.duration == 20.0
    th = sc.robot.base_parameters()
    it = 10 * 0.25 / 12
    expected = [0.5 + 5, 0.01, 0.01, it + 10 * 0.0625 + 10 * 0.25, it + 10 * 0.0625, 10 * 0.5 * 0.25,
                10 * 0.25 + 10 * 0.5, 10 * 0.25, 5, 5]  # fmt: skip
    np.testing.assert_allclose(th, expected, rtol=1e-15)
    # a fresh copy each time
    sc.q0[0] = 1.0
    assert avservo.paper_scenario().q0[0] == 0.3


def test_python_preset_is_bit_identical_to_the_rust_preset(paper_result):
    rust = _core.simulate_paper_preset()
    for name, arr in paper_result.arrays().items():
        assert np.array_equal(arr, rust[name]), name


def test_shapes(paper_result):
    r = paper_result
    n = 20001
    assert len(r) == n
    # one layout for every scenario: image arrays (T, m, 2) and depths (T, m), here m = 1
    shapes = {"t": (n,), "q": (n, 3), "qd": (n, 3), "x": (n, 1, 2), "xdot": (n, 1, 2),
              "x_d": (n, 1, 2), "xd_d": (n, 1, 2), "u": (n, 3), "theta_d": (n, 10), "theta_k": (n, 6),
              "theta_z": (n, 3), "z": (n, 1), "z_hat": (n, 1), "s": (n, 3), "lyapunov": (n,)}  # fmt: skip
    for name, shape in shapes.items():
        a = getattr(r, name)
        assert a.shape == shape and a.dtype == np.float64, name
        assert np.all(np.isfinite(a)), name
    np.testing.assert_allclose(r.t, np.arange(n) * 1e-3, rtol=0, atol=1e-12)


def test_initial_state_as_in_the_spec(paper_result):
    r = paper_result
    np.testing.assert_allclose(r.x[0, 0], [239.09, 250.26], atol=0.01)
    assert r.image_error[0] == pytest.approx(40.9, abs=0.05)
    np.testing.assert_array_equal(r.theta_k[0], [320, 320, 320, 320, 0.4, 0.4])
    np.testing.assert_array_equal(r.x_d[0, 0], [280.0, 250.0 + 30 * math.cos(math.pi / 2)])


def test_image_error_below_one_pixel_from_half_a_second(paper_result):
    r = paper_result
    late = r.image_error[r.t >= 0.5]
    assert late.max() < 1.0, late.max()
    # and it really was large before
    assert r.image_error[0] > 40


def test_lyapunov_non_increasing(paper_result):
    v = paper_result.lyapunov
    dv = np.diff(v)
    # RK4 error aside (the spec allows about 1e-6)
    assert dv.max() <= 1e-6, dv.max()
    assert v[-1] < v[0]


def test_estimates_stay_in_bounds_and_depth_positive(paper_result):
    r = paper_result
    lo, hi = avservo.paper_scenario().theta_z_bounds
    assert np.all(r.theta_z >= np.array(lo)) and np.all(r.theta_z <= np.array(hi))
    assert r.z_hat.min() > 0.1 - 1e-12
    # z_hat is Y_z(q) theta_z_hat
    c1, c2, c23 = np.cos(r.q[:, 0]), np.cos(r.q[:, 1]), np.cos(r.q[:, 1] + r.q[:, 2])
    zh = r.theta_z[:, 0] - c1 * c2 * r.theta_z[:, 1] - c1 * c23 * r.theta_z[:, 2]
    np.testing.assert_allclose(r.z_hat[:, 0], zh, rtol=1e-13)


def test_peak_torque_as_in_the_spec(paper_result):
    peak = np.abs(paper_result.u).max()
    assert 7.5e3 < peak < 8.1e3
    assert np.argmax(np.abs(paper_result.u).max(axis=1)) == 0


def test_recorded_desired_path_is_the_circle(paper_result):
    r = paper_result
    x, xd, _ = avservo.paper_scenario().trajectory(r.t)
    np.testing.assert_allclose(r.x_d[:, 0], x, rtol=0, atol=1e-10)
    np.testing.assert_allclose(r.xd_d[:, 0], xd, rtol=0, atol=1e-10)


def test_two_runs_are_bit_identical(paper_result):
    again = avservo.simulate(avservo.paper_scenario())
    assert again == paper_result
    for name, arr in paper_result.arrays().items():
        assert arr.tobytes() == getattr(again, name).tobytes(), name


def test_nested_assignment_changes_the_run():
    base = avservo.paper_scenario()
    base.duration = 0.2
    r0 = avservo.simulate(base)
    edits = [
        lambda s: setattr(s.robot, "masses", [12.0, 10.0]),
        lambda s: s.robot.link_lengths.__setitem__(2, 0.45),
        lambda s: setattr(s.camera, "distance", 2.2),
        lambda s: setattr(s.camera, "alpha_y", 900.0),
        lambda s: setattr(s.estimate, "alpha_x", 850.0),
        lambda s: setattr(s.estimate, "camera_distance", 1.6),
        lambda s: setattr(s.gains, "kp", [0.3, 0.4]),
        lambda s: setattr(s.gains, "l_d", np.diag(np.linspace(1, 10, 10))),
        lambda s: setattr(s.trajectory, "radius", 25.0),
        lambda s: s.q0.__setitem__(0, 0.25),
        # a box with the initial estimates on its lower face (and the truth inside it)
        lambda s: setattr(s, "theta_z_bounds", ([1.5, 0.4, 0.4], [2.5, 0.6, 0.6])),
    ]
    for i, edit in enumerate(edits):
        sc = base.copy()
        edit(sc)
        r = avservo.simulate(sc)
        assert not np.array_equal(r.q, r0.q), f"edit {i} did not change the run"
    # the base scenario is untouched by edits of copies
    assert avservo.simulate(base) == r0


def test_result_keeps_a_copy_of_the_scenario():
    sc = avservo.paper_scenario()
    sc.duration = 0.05
    r = avservo.simulate(sc)
    sc.duration = 1.0
    assert r.scenario.duration == 0.05
    assert len(r) == 51


def test_literal_paper_gains_diverge_with_a_clear_error():
    sc = avservo.paper_scenario()
    sc.gains.l_k = 10.0
    sc.gains.l_z = 10.0
    # refused before the first step: the adaptation loop is too stiff for RK4 at 1 ms
    with pytest.raises(avservo.ConfigError, match="too stiff.*gains.l_z"):
        avservo.simulate(sc)
    with pytest.raises(avservo.DivergenceError) as info:
        avservo.simulate(sc, check_stiffness=False)
    e = info.value
    assert isinstance(e, RuntimeError)
    assert 0 < e.t <= 20.0 and math.isfinite(e.t)
    assert isinstance(e.cause, str) and e.cause
    assert f"{e.t}" in str(e) or "t =" in str(e)
    p = e.partial
    assert isinstance(p, avservo.SimResult) and 0 < len(p) <= round(e.t / sc.dt) + 1
    for name, arr in p.arrays().items():
        assert np.all(np.isfinite(arr)), name


def test_summary(paper_result):
    s = paper_result.summary()
    assert s["peak_error_px"] == pytest.approx(paper_result.image_error.max())
    assert s["final_error_px"] < 1 and s["peak_error_after_0.5s_px"] < 1
    assert 7.5e3 < s["peak_torque_Nm"] < 8.1e3
    assert s["wall_time_s"] > 0


def test_save_npz(tmp_path, paper_result):
    p = tmp_path / "run.npz"
    paper_result.save_npz(p)
    with np.load(p) as z:
        for name, arr in paper_result.arrays().items():
            assert np.array_equal(z[name], arr)
        np.testing.assert_array_equal(z["true_theta_z"], [2.0, 0.5, 0.5])


@pytest.mark.parametrize("name", ["paper", "ur5-triangle", "paper_realistic"])
def test_simulate_converts_the_scenario_once(monkeypatch, name):
    """The memory estimate, the stability check and the run read the dict the validation
    made of the run's copy of the scenario (nothing changes that copy): one conversion per
    call, whatever the mode, and the arrays of a run without the check are the same."""
    sc = avservo.scenario(name)
    sc.duration = 0.05
    before = avservo.simulate(sc, check_stiffness=False)
    calls = []
    real = avservo.Scenario._to_core

    def counted(self, *a, **k):
        calls.append(1)
        return real(self, *a, **k)

    monkeypatch.setattr(avservo.Scenario, "_to_core", counted)
    monkeypatch.setattr(avservo.Scenario, "to_core", counted)
    res = avservo.simulate(sc)
    assert len(calls) == 1
    np.testing.assert_array_equal(res.x, before.x)
    np.testing.assert_array_equal(res.u, before.u)
