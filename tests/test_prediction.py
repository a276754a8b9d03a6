"""What the estimates learn (avservo.learning): the prediction errors of a run against independent
computations, their start and end values, the excitation of the path, and a summary without
non-finite numbers."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import avservo


def _short(sc: avservo.Scenario, duration: float) -> avservo.Scenario:
    sc = sc.copy()
    sc.duration = duration
    return sc


@pytest.fixture(scope="module")
def paper() -> avservo.SimResult:
    return avservo.simulate(_short(avservo.paper_scenario(), 1.0))


@pytest.fixture(scope="module")
def realistic() -> avservo.SimResult:
    """The paper's arm behind the realistic camera and encoders (measurement != truth)."""
    return avservo.simulate(_short(avservo.scenario("paper_realistic"), 1.0))


@pytest.fixture(scope="module")
def triangle() -> avservo.SimResult:
    return avservo.simulate(_short(avservo.scenario("ur5-triangle"), 0.5))


@pytest.fixture(scope="module")
def two_points_sampled() -> avservo.SimResult:
    sc = _short(avservo.scenario("puma560-two-points"), 0.5)
    sc.sampling = avservo.Sampling()
    return avservo.simulate(sc)


@pytest.fixture(scope="module")
def runs(paper, realistic, triangle, two_points_sampled) -> dict[str, avservo.SimResult]:
    return {"paper": paper, "realistic": realistic, "triangle": triangle, "two_points": two_points_sampled}


def _with_estimates(res: avservo.SimResult, **est: np.ndarray) -> avservo.SimResult:
    """The result with the given estimates at every row (the rest as recorded)."""
    rows = len(res)
    return dataclasses.replace(
        res, **{k: np.tile(np.asarray(v, dtype=float), (rows, 1)) for k, v in est.items()}
    )


def _measured(res: avservo.SimResult) -> tuple[np.ndarray, ...]:
    """q, qd, x, xdot as the controller's law used them (behind a camera with the image
    prediction, the predicted image and velocity)."""
    if res.q_meas is None:
        return res.q, res.qd, res.x, res.xdot
    if res.x_pred is not None:
        return res.q_meas, res.qd_meas, res.x_pred, res.xdot_pred
    return res.q_meas, res.qd_meas, res.x_meas, res.xdot_meas


# ------------------------------------------------------------------------ prediction errors


@pytest.mark.parametrize("name", ["paper", "realistic", "triangle", "two_points"])
def test_the_reevaluation_reproduces_the_controllers_reference(runs, name):
    res = runs[name]
    pred = res.prediction()
    _, qd, _, _ = _measured(res)
    assert pred.qd_r.shape == res.q.shape
    assert np.abs(qd - pred.qd_r - res.s).max() <= 1e-9 * (1 + np.abs(res.s).max())


@pytest.mark.parametrize("name", ["paper", "realistic", "triangle", "two_points"])
def test_the_true_estimates_predict_the_plant_exactly(runs, name):
    """Estimates set to the truth: Y_d theta_d is the plant's M qdd_r + C qd_r + g (+ F qd_r)
    and Jhat / z_hat the image Jacobian, at every row (the measured state is the true one in
    continuous runs and behind ideal sensors; behind the realistic sensors only the
    parameterisation is exact, so the comparison is made at the true state)."""
    res = runs[name]
    exact = _with_estimates(res, **res.truth)
    if res.q_meas is not None:
        exact = dataclasses.replace(
            exact, q_meas=res.q, qd_meas=res.qd, x_meas=res.x, xdot_meas=res.xdot, x_pred=None, xdot_pred=None
        )
    pred = exact.prediction()
    scale = np.abs(pred.required).max()
    assert scale > 1.0
    assert np.abs(pred.dynamics_error).max() <= 1e-10 * scale
    assert np.abs(pred.depth_error).max() <= 1e-12
    assert pred.jacobian_error.max() <= 1e-10
    s = pred.summary()
    assert s["dynamics_error_start_Nm"] <= 1e-10 * scale and s["jacobian_error_end"] <= 1e-10
    # the recorded run's own estimates are wrong: the errors are not zero
    wrong = res.prediction()
    assert np.abs(wrong.dynamics_error).max() > 1e-3 * scale and wrong.jacobian_error.min() > 1e-3


@pytest.mark.parametrize("name", ["paper", "realistic"])
def test_dynamics_error_is_the_estimated_model_minus_the_true_one(name):
    """An independent computation at a few rows: qd_r, qdd_r from the controller on its own
    (AdaptiveController.evaluate at the recorded measurement and estimates); the compensated
    torque from the estimated arm's M, C, g at the measured state (its base parameters are the
    fixed estimate), the needed one from the true arm's at the true state."""
    sc = _short(avservo.scenario("paper" if name == "paper" else "paper_realistic"), 0.5)
    nominal = avservo.Anthropomorphic3(masses=[8.0, 12.5], com=[0.22, 0.3], armature=[4.0, 5.5, 6.0])
    sc.estimate.theta_d = nominal.base_parameters().tolist()
    res = avservo.simulate(sc) if sc.sampling is None else avservo.simulate(sc, controller="no_adaptation")
    pred = res.prediction()
    ctl = avservo.AdaptiveController(sc)
    q, qd, x, xdot = _measured(res)
    true = sc.robot
    for k in (0, 7, len(res) // 2, len(res) - 1):
        out = ctl.evaluate(
            res.t[k], q[k], qd[k], x[k], xdot[k], res.theta_d[k], res.theta_k[k], res.theta_z[k]
        )
        np.testing.assert_allclose(pred.qd_r[k], out.qd_r, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(pred.qdd_r[k], out.qdd_r, rtol=1e-12, atol=1e-12)
        needed = true.inertia(res.q[k]) @ out.qdd_r + true.coriolis(res.q[k], res.qd[k]) @ out.qd_r
        needed += true.gravity(res.q[k])
        np.testing.assert_allclose(pred.required[k], needed, rtol=1e-12, atol=1e-9)
        if sc.sampling is not None or k == 0:  # the estimate of theta_d is still the nominal arm's
            comp = nominal.inertia(q[k]) @ out.qdd_r + nominal.coriolis(q[k], qd[k]) @ out.qd_r
            comp += nominal.gravity(q[k])
            np.testing.assert_allclose(pred.compensated[k], comp, rtol=1e-12, atol=1e-9)
            np.testing.assert_allclose(pred.dynamics_error[k], comp - needed, rtol=1e-10, atol=1e-8)
        yd = true.dynamics_regressor(q[k], qd[k], out.qd_r, out.qdd_r)
        np.testing.assert_allclose(pred.compensated[k], yd @ res.theta_d[k], rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("name", ["paper", "realistic", "triangle", "two_points"])
def test_depth_error_is_z_hat_minus_z(runs, name):
    res = runs[name]
    pred = res.prediction()
    assert pred.depth_error.shape == res.z.shape
    np.testing.assert_allclose(pred.depth_error, res.z_hat - res.z, rtol=0, atol=1e-12)


def _image_jacobian_by_differences(res: avservo.SimResult, k: int) -> np.ndarray:
    """d x / d q (2m x n) at row k by central differences of the scenario's true projection."""
    sc, q = res.scenario, res.q[k]
    if sc.is_chain:
        pts = sc.points

        def image(qq):
            r = np.array([sc.robot.point(qq, p.link, p.offset) for p in pts])
            return sc.camera.project(r).reshape(-1)
    else:

        def image(qq):
            return sc.camera.project(sc.robot.forward_kinematics(qq))

    h = 1e-6
    cols = [(image(q + h * e) - image(q - h * e)) / (2 * h) for e in np.eye(len(q))]
    return np.stack(cols, axis=1)


@pytest.mark.parametrize("name", ["paper", "triangle"])
def test_the_true_jacobian_is_the_derivative_of_the_projection(runs, name):
    res = runs[name]
    pred = res.prediction()
    m = res.n_points
    for k in (0, len(res) // 3, len(res) - 1):
        image_j = pred.jacobian[k] / np.repeat(res.z[k], 2)[:, None]
        want = _image_jacobian_by_differences(res, k)
        np.testing.assert_allclose(image_j, want, rtol=0, atol=1e-6 * np.abs(want).max())
        assert image_j.shape == (2 * m, res.q.shape[1])


def test_jhat_is_the_controllers_and_the_jacobian_error_its_relative_error(paper):
    """Jhat equals the Property 4 parameterisation of avservo.camera_regressors at the row's
    estimates, and the error is |Jhat/z_hat - J/z|_F / |J/z|_F."""
    pred = paper.prediction()
    for k in (0, 300, len(paper) - 1):
        _, _, jhat = avservo.camera_regressors(paper.q[k], paper.qd[k], paper.x[k, 0], paper.theta_k[k])
        np.testing.assert_allclose(pred.jhat[k], jhat, rtol=1e-13, atol=1e-9)
        a, b = jhat / paper.z_hat[k, 0], pred.jacobian[k] / paper.z[k, 0]
        want = np.linalg.norm(a - b) / np.linalg.norm(b)
        assert pred.jacobian_error[k, 0] == pytest.approx(want, rel=1e-10)


def test_start_and_end_judge_the_first_and_last_estimates_on_the_whole_run(paper):
    """start: the first row's estimates held over every row; end: the last row's."""
    pred = paper.prediction()
    for which, row in (("start", 0), ("end", -1)):
        held = _with_estimates(
            paper, **{k: getattr(paper, k)[row] for k in ("theta_d", "theta_k", "theta_z")}
        )
        # the same reference (qd_r, qdd_r) as the run's: only Y_d theta_d changes with the estimate
        yd = np.stack(
            [
                paper.scenario.robot.dynamics_regressor(paper.q[k], paper.qd[k], pred.qd_r[k], pred.qdd_r[k])
                for k in range(len(paper))
            ]
        )
        e = yd @ paper.theta_d[row] - pred.required
        w = np.gradient(paper.t)  # trapezoid weights of a uniform grid
        w[[0, -1]] = 0.5 * (paper.t[1] - paper.t[0])
        w /= paper.t[-1] - paper.t[0]
        want = math.sqrt(float(np.sum(w * np.sum(e * e, axis=1))))
        assert getattr(pred, which)["dynamics_Nm"] == pytest.approx(want, rel=1e-9)
        z_held = held.prediction().depth_error
        want_z = math.sqrt(float(np.sum(w * z_held[:, 0] ** 2)))
        assert getattr(pred, which)["depth_m"] == pytest.approx(want_z, rel=1e-9)
    assert pred.start["dynamics_Nm"] != pred.end["dynamics_Nm"]


def _trapezoid(t: np.ndarray) -> np.ndarray:
    w = np.zeros(len(t))
    w[:-1] += 0.5 * np.diff(t)
    w[1:] += 0.5 * np.diff(t)
    return w / (t[-1] - t[0])


@pytest.mark.parametrize("name", ["realistic", "two_points"])
def test_without_adaptation_start_equals_end(runs, name):
    """Constant estimates: start = end, both the RMS (per unit time) of the errors along the run
    (over the rows and the points)."""
    res = avservo.simulate(runs[name].scenario, controller="no_adaptation")
    s, pred = res.summary(), res.prediction()
    w = _trapezoid(res.t)
    along = {
        "dynamics_error_start_Nm": np.sum(pred.dynamics_error**2, axis=1),
        "depth_error_start_m": np.mean(pred.depth_error**2, axis=1),
        "jacobian_error_start": np.mean(pred.jacobian_error**2, axis=1),
    }
    for key, sq in along.items():
        assert s[key] == s[key.replace("start", "end")] > 0
        assert s[key] == pytest.approx(math.sqrt(float(np.sum(w * sq))), rel=1e-12)
    fixed = avservo.simulate(runs[name].scenario, controller="fixed_depth").summary()
    assert fixed["depth_error_start_m"] == fixed["depth_error_end_m"]
    assert fixed["dynamics_error_end_Nm"] != fixed["dynamics_error_start_Nm"]


@pytest.mark.parametrize("controller", ["ibvs", "computed_torque"])
def test_a_controller_without_estimates_reports_none(realistic, controller):
    res = avservo.simulate(realistic.scenario, controller=controller)
    assert res.prediction() is None and res.excitation() is None
    s = res.summary()
    assert all(s[k] is None for k in avservo.learning.PREDICTION_SUMMARY_KEYS)


# ------------------------------------------------------------------------------- excitation


def _at_rest(res: avservo.SimResult) -> avservo.SimResult:
    """The recorded arrays of a path without motion: the arm held at its first row, the desired
    point fixed at the image of that row (radius 0)."""
    rows = len(res)
    sc = res.scenario.copy()
    sc.trajectory = avservo.Circle(center=res.x[0, 0].tolist(), radius=0.0, omega=0.0)
    hold = {
        k: np.repeat(getattr(res, k)[:1], rows, axis=0) for k in ("q", "x", "theta_d", "theta_k", "theta_z")
    }
    zero = {k: np.zeros_like(getattr(res, k)) for k in ("qd", "xdot")}
    return dataclasses.replace(res, scenario=sc, **hold, **zero)


def test_a_path_without_motion_excites_only_gravity(paper):
    still = _at_rest(paper).excitation()
    moving = paper.excitation()
    assert still["theta_k"].rank == still["theta_z"].rank == 0
    assert still["theta_k"].condition is None and still["theta_k"].unexcited == avservo.THETA_K_NAMES
    assert np.all(still["theta_k"].gram == 0)
    # at rest, Y_d theta_d = g(q): the two gravity parameters m2 c2 + m3 l2 and m3 c3
    assert still["theta_d"].rank == 2
    assert set(still["theta_d"].unexcited) == set(avservo.THETA_D_NAMES) - {"m2 c2 + m3 l2", "m3 c3"}
    assert moving["theta_k"].rank >= 4 and moving["theta_z"].rank == 3 and moving["theta_d"].rank > 2
    for e in moving.values():
        assert e.condition is not None and 1 <= e.condition < 1 / e.rtol
        assert np.all(np.diff(e.singular_values) <= 0)


def test_the_gram_matrices_are_the_time_averages_of_the_regressors(paper):
    """Against the regressors of the Python API (Y_d of Property 3, Y_k and Y_z of Property 4)
    summed by the trapezoid rule, with a weight."""
    res = dataclasses.replace(paper, **{k: getattr(paper, k)[:201] for k in avservo.run.result.ARRAY_FIELDS})
    pred = res.prediction()
    wd = np.array([[2.0, 0.3, 0.0], [0.3, 1.0, 0.0], [0.0, 0.0, 0.5]])
    wi = np.array([[1.5, -0.2], [-0.2, 0.7]])
    ex = res.excitation(weight={"theta_d": wd, "image": wi})
    t = res.t
    w = np.zeros(len(t))
    w[:-1] += 0.5 * np.diff(t)
    w[1:] += 0.5 * np.diff(t)
    w /= t[-1] - t[0]
    g = {k: 0.0 for k in ("theta_d", "theta_k", "theta_z", "image")}
    for k in range(len(t)):
        yd = res.scenario.robot.dynamics_regressor(res.q[k], res.qd[k], pred.qd_r[k], pred.qdd_r[k])
        yz, yk, _ = avservo.camera_regressors(res.q[k], res.qd[k], res.x[k, 0], res.theta_k[k])
        yz44 = np.outer(res.xdot[k, 0], yz)
        img = np.hstack([yk, -yz44])
        g["theta_d"] = g["theta_d"] + w[k] * yd.T @ wd @ yd
        g["theta_k"] = g["theta_k"] + w[k] * yk.T @ wi @ yk
        g["theta_z"] = g["theta_z"] + w[k] * yz44.T @ wi @ yz44
        g["image"] = g["image"] + w[k] * img.T @ wi @ img
    for key, want in g.items():
        np.testing.assert_allclose(ex[key].gram, want, rtol=1e-10, atol=1e-12 * np.abs(want).max())
    # a weight per row equal to the constant one gives the same matrices
    per_row = res.excitation(weight={"theta_d": np.tile(wd, (len(t), 1, 1)), "image": wi})
    np.testing.assert_allclose(per_row["theta_d"].gram, ex["theta_d"].gram, rtol=1e-12)


def test_the_image_regressor_cannot_see_the_common_scale(paper):
    """theta_k and theta_z scaled together change no image velocity: [Y_k, -Y_z(q, xdot)]
    [theta_k; theta_z] = J qd - z xdot = 0 on the paper's arm, so its Gram matrix is singular
    along the true parameters."""
    ex = paper.excitation()["image"]
    th = np.concatenate([paper.truth["theta_k"], paper.truth["theta_z"]])
    u = th / np.linalg.norm(th)
    assert float(u @ ex.gram @ u) <= 1e-12 * ex.singular_values[0]
    assert ex.rank < len(th)
    assert ex.names[0] == "theta_k: alpha_x l2" and ex.names[-1] == "theta_z: l3"


def test_excitation_of_a_chain_names_its_parameters(triangle):
    ex = triangle.excitation()
    names = triangle.parameter_names
    for key in ("theta_d", "theta_k", "theta_z"):
        e = ex[key]
        assert e.names == names[key] and e.gram.shape == (len(names[key]),) * 2
        assert 0 < e.rank <= len(e.names)
        assert set(e.unexcited) <= set(e.names)
        np.testing.assert_allclose(e.unexcited_fraction.sum(), len(e.names) - e.rank, rtol=1e-9)


def test_excitation_refuses_bad_options(paper):
    with pytest.raises(avservo.ConfigError) as e:
        paper.excitation(weight={"theta_d": [[1.0, 2.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]})
    assert e.value.field == "weight['theta_d']" and "(not symmetric)" in str(e.value)
    with pytest.raises(avservo.ConfigError) as e:
        paper.excitation(weight={"image": -np.eye(2)})
    assert e.value.field == "weight['image']" and "(a negative eigenvalue)" in str(e.value)
    with pytest.raises(avservo.ConfigError) as e:
        paper.excitation(weight={"image": np.eye(3)})
    assert e.value.field == "weight['image']" and "shape (3, 3)" in str(e.value)
    with pytest.raises(avservo.ConfigError) as e:
        paper.excitation(weight={"theta_k": np.eye(2)})
    assert e.value.field == "weight"
    with pytest.raises(avservo.ConfigError) as e:
        paper.excitation(rtol=1.0)
    assert e.value.field == "rtol"


# ---------------------------------------------------------------------------------- summary


@pytest.mark.parametrize("name", ["paper", "realistic", "triangle", "two_points"])
def test_summary_holds_the_learning_keys_and_only_finite_numbers(runs, name):
    s = runs[name].summary()
    for k in avservo.learning.PREDICTION_SUMMARY_KEYS:
        assert isinstance(s[k], float) and math.isfinite(s[k]) and s[k] >= 0, k
    assert all(v is None or (isinstance(v, float) and math.isfinite(v)) for v in s.values())


def test_summary_of_a_short_run_says_none_where_undefined():
    res = avservo.simulate(_short(avservo.paper_scenario(), 0.3))
    s = res.summary()
    assert s["peak_error_after_0.5s_px"] is None
    assert all(v is None or math.isfinite(v) for v in s.values())
    empty = dataclasses.replace(res, **{k: getattr(res, k)[:0] for k in avservo.run.result.ARRAY_FIELDS})
    s = empty.summary()
    assert s["final_error_px"] is None and s["peak_torque_Nm"] is None
    assert all(s[k] is None for k in avservo.learning.PREDICTION_SUMMARY_KEYS)
