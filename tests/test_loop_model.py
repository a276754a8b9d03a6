"""The sampled-data loop as a discrete-time system (avservo.design.loop_model), the verdict behind a
camera (avservo.stiffness.loop_verdict, check_stiffness) and the loop-aware gain design."""

from __future__ import annotations

import numpy as np
import pytest

import avservo
from avservo import CameraSensor, Encoders, Sampling
from avservo.design import regions
from avservo.design.loop import _Loop
from avservo.design.loop_model import _eigvals, _participation, linearise
from avservo.design.stiffness import loop_verdict


@pytest.mark.parametrize("name", ["paper", "ur5-triangle"])
def test_the_monodromy_of_a_plain_hold_is_the_period_map_of_the_hold(name):
    # without a camera the window is one period: the plant's RK4 substeps with u held, the
    # controller's response to [q, qd, x, xdot, theta] and the rates integrated over T must
    # give the period map the hold's verdict builds otherwise (the plant's exact exponential,
    # the controller's total derivative with respect to the state): RK4 at T/2 is within 1e-8
    sc = avservo.scenario(name)
    sc.sampling = Sampling(control_rate_hz=1000.0, substeps=2)
    lp = _Loop(sc)
    phi, window, period, _ = linearise(lp, lp.x0, 0.0, sc.sampling).monodromy(sc.sampling)
    assert window == 1
    lin = regions._Linear(lp, lp.x0, 0.0, True, None)
    n, nx = lp.n, 2 * lp.n
    nt = len(lp.x0) - nx
    m = np.zeros((nx + n, nx + n))
    m[:nx, :nx], m[:nx, nx:] = lin.ap * period, lin.bp * period
    e = regions._expm(m)
    ref = np.zeros_like(phi)
    ref[:nx, :nx] = e[:nx, :nx] + e[:nx, nx:] @ lin.ku[:, :nx]
    ref[:nx, nx:] = e[:nx, nx:] @ lin.ku[:, nx:]
    ref[nx:, :nx] = period * lin.kr[:, :nx]
    ref[nx:, nx:] = np.eye(nt) + period * lin.kr[:, nx:]
    assert np.abs(phi - ref).max() <= 1e-8 * np.abs(ref).max()


def _camera_model(t=0.0):
    sc = avservo.scenario("ur5-triangle-realistic")
    lp = _Loop(sc)
    rng = np.random.default_rng(5)
    s = lp.x0 + 1e-2 * rng.standard_normal(len(lp.x0)) if t else lp.x0
    return sc, lp, linearise(lp, s, t, sc.sampling)


def test_the_monodromy_carries_theta_d_through_the_torque_exactly():
    # theta_d read by the torque alone is carried as the torque's share W theta_d: the map must
    # be the one that propagates theta_d itself. A rate reading theta_d (by 1e-300, nothing
    # numerically) makes the monodromy propagate it; the two maps agree to rounding
    sc, lp, lm = _camera_model(0.02)
    n, nd = lp.n, lp.sizes[0]
    carried, window, _, _, reader = lm._monodromy(sc.sampling, 1.0, 0.0)
    assert window == 50 and reader is not None
    th_d = 2 * n + 2 * lm.m2 + np.arange(nd)  # theta_d's columns of g
    lm.g[n, th_d[0]] = 1e-300
    full, _, _, _, reader = lm._monodromy(sc.sampling, 1.0, 0.0)
    assert reader is None
    assert np.abs(carried - full).max() <= 1e-13 * np.abs(full).max()


@pytest.mark.parametrize("t", [0.0, 0.02])
def test_eigenvalues_with_theta_d_split_off_are_the_monodromys(t):
    sc, lp, lm = _camera_model(t)
    phi, _, _, _, reader = lm._monodromy(sc.sampling, 1.0, 0.0)
    n, nd = lp.n, lp.sizes[0]
    d = slice(2 * n, 2 * n + nd)
    split = _eigvals(phi, d, reader)
    full = np.linalg.eigvals(phi)
    assert len(split) == len(full) and np.sum(split == 1.0) >= nd - n
    # every mode that is not a pole at zero (a defective cluster there moves by eps^(1/k))
    for mu in full[np.abs(full) > 1e-3]:
        assert np.min(np.abs(split - mu)) <= 1e-9 * max(1.0, abs(mu))
    # a reader the map does not match is refused: every eigenvalue is computed
    wrong = np.ones_like(reader)
    np.testing.assert_array_equal(_eigvals(phi, d, wrong), np.linalg.eigvals(phi))


def test_the_continuous_linearisation_splits_theta_d_off_and_finds_one_modes_vector(monkeypatch):
    # the stiffness check's A: theta_d's directions the joint accelerations do not see are
    # modes at zero; the others are A's eigenvalues, and a mode's vector is A's eigenvector
    sc = avservo.scenario("ur5-triangle")
    lp = _Loop(sc)
    lin = regions._Linear(lp, lp.x0, 0.0, False, None)
    n, nd = lp.n, lp.sizes[0]
    full, vecs = np.linalg.eig(lin.a)
    assert len(lin.ev) == len(full) and np.sum(lin.ev == 0.0) >= nd - n
    scale = np.abs(lin.a).max()  # eigenvalues are as accurate as |A| eps (times their condition)
    for lam in full[np.abs(full) > 1e-6]:
        assert np.min(np.abs(lin.ev - lam)) <= 1e-9 * abs(lam) + 1e-12 * scale
    for k in np.argsort(-np.abs(lin.ev))[:6]:
        v = lin.vector(int(k))
        ref = vecs[:, int(np.argmin(np.abs(full - lin.ev[k])))]
        # the same direction: |<ref, v>| = 1 for unit vectors
        assert abs(abs(np.vdot(ref, v)) - 1.0) <= 1e-8
        np.testing.assert_allclose(lin.a @ v, lin.ev[k] * v, atol=1e-8 * abs(lin.ev[k]))

    # a shifted matrix singular to the last bit: the vector comes from the full decomposition
    def singular(*_):
        raise np.linalg.LinAlgError("Singular matrix")

    k = int(np.argmax(np.abs(lin.ev)))
    monkeypatch.setattr(regions.np.linalg, "solve", singular)
    v = lin.vector(k)
    np.testing.assert_allclose(lin.a @ v, lin.ev[k] * v, atol=1e-8 * abs(lin.ev[k]))


def test_participation_is_right_beside_poles_at_zero_that_are_defective():
    # a map like a monodromy: a nilpotent block (frames in flight: a shift, one Jordan block at
    # zero) beside three simple modes, in a random basis. Each simple mode's participation is
    # |v_i w_i| of its right and left eigenvectors, known here from the basis
    rng = np.random.default_rng(11)
    k, dim = 30, 34
    j = np.zeros((dim, dim))
    j[np.arange(k - 1), np.arange(1, k)] = 1.0  # the shift
    j[k, k] = 1.4
    j[k + 1 :, k + 1 :] = [[0.6, 0.3, 0.0], [-0.3, 0.6, 0.0], [0.0, 0.0, -0.8]]
    basis, _ = np.linalg.qr(rng.normal(size=(dim, dim)))
    basis = basis * rng.uniform(0.5, 2.0, size=dim)
    phi = basis @ j @ np.linalg.inv(basis)
    mu, vec = np.linalg.eig(phi)
    part = _participation(phi, mu, vec)
    lm, lv = np.linalg.eig(j[k + 1 : k + 3, k + 1 : k + 3])
    inv = np.linalg.inv(basis)
    simple = [(1.4, basis[:, k], inv[k]), (-0.8, basis[:, k + 3], inv[k + 3])]
    for val, right in zip(lm, lv.T, strict=True):  # the complex pair, in the block's basis
        left = np.linalg.inv(lv)[list(lm).index(val)]
        simple.append((val, basis[:, k + 1 : k + 3] @ right, left @ inv[k + 1 : k + 3]))
    for val, v, w in simple:
        i = int(np.argmin(np.abs(mu - val)))
        want = np.abs(v * w) / np.abs(v * w).sum()
        np.testing.assert_allclose(part[:, i], want, atol=1e-8)


def test_the_hold_critical_period_is_where_the_period_map_loses_stability():
    sc = avservo.scenario("ur5-triangle")
    sc.sampling = Sampling(control_rate_hz=1000.0)
    lp = _Loop(sc)
    lin = regions._Linear(lp, lp.x0, 0.0, True, None)
    crit = lin.zoh_critical(1e-3)
    tol = 1.0 + 1e-3
    assert lin.zoh_radius(crit) <= tol < lin.zoh_radius(crit * (1.0 + 1e-4))
    # the same from a start on the unstable side
    assert abs(lin.zoh_critical(20.0 * crit) / crit - 1.0) <= 1e-4


def _preset(camera, name="ur5-triangle", duration=2.0):
    sc = avservo.scenario(name)
    sc.duration = duration
    sc.sampling = Sampling(control_rate_hz=1000.0, camera=camera)
    return sc


def test_the_verdict_sees_the_camera_break_the_presets_gains():
    # a plain hold: the loop is stable, and the run converges
    sc = _preset(None)
    assert loop_verdict(sc) is None
    assert avservo.simulate(sc).image_error[-1] < 1.0
    # behind a 60 frames/s camera with a frame of latency: a growing mode, and the run diverges
    sc = _preset(CameraSensor(rate_hz=60.0, latency_frames=1))
    mode = loop_verdict(sc)
    assert mode is not None and mode.rate > 0.1 * abs(mode.mode) and mode.block == "camera"
    with pytest.raises(avservo.DivergenceError) as err:
        avservo.simulate(sc, check_stiffness=False)
    assert err.value.t < 0.1


def test_a_divergence_the_linear_verdict_misses_is_caught_by_the_runs_first_second():
    # an ideal 1 kHz camera still delays the image by a period: a lightly growing mode (below
    # ZETA) that the run's own first second shows diverging
    sc = _preset(CameraSensor(rate_hz=1000.0, latency=0.0, noise_px=0.0, velocity_cutoff_hz=float("inf")))
    assert loop_verdict(sc) is None
    with pytest.raises(avservo.DivergenceError) as div:
        avservo.simulate(sc, check_stiffness=False)
    with pytest.raises(avservo.ConfigError) as err:
        avservo.simulate(sc)
    assert f"diverges at t = {div.value.t:.4g} s, in its first 1 s" in str(err.value)
    assert err.value.field == "gains"
    # simulate leaves those first seconds to the run itself; the check on its own runs them
    with pytest.raises(avservo.ConfigError) as direct:
        avservo.check_stiffness(sc)
    assert str(direct.value) == str(err.value)


def test_the_refusal_names_the_camera_and_its_fix_works():
    sc = _preset(CameraSensor(rate_hz=60.0, latency_frames=1), "ur5", 4.0)
    with pytest.raises(avservo.ConfigError) as err:
        avservo.simulate(sc)
    msg = str(err.value)
    assert "60 frames/s" in msg and "16.7 ms of latency" in msg and "0.3 px of noise" in msg
    assert "design_gains" in msg
    sc.gains = avservo.design_gains(sc)
    assert loop_verdict(sc) is None
    res = avservo.simulate(sc)
    assert res.image_error[-1] < 1.0


@pytest.mark.parametrize(
    "camera",
    [
        CameraSensor(rate_hz=250.0, latency_frames=1),
        CameraSensor(rate_hz=60.0, latency_frames=1),
        CameraSensor(rate_hz=30.0, latency_frames=2, noise_px=0.5),
    ],
    ids=["250Hz-1", "60Hz-1", "30Hz-2"],
)
def test_designed_gains_follow_the_camera(camera):
    sc = _preset(camera, "ur5", 4.0)
    sc.sampling.encoders = Encoders()
    g = avservo.design_gains(sc)
    delay = camera._to_core()["latency"] + 0.5 / camera.rate_hz + 0.5e-3
    assert g.image_prediction == "encoders"
    assert g.alpha <= avservo.design.PHASE / (avservo.design.gains.PREDICTION_ERROR * delay) * (1 + 1e-12)
    sc.gains = g
    res = avservo.simulate(sc)  # passes the check
    assert np.all(np.isfinite(res.image_error))
    assert res.image_error[len(res.t) // 2 :].max() < 2.0


def test_the_design_ignores_the_integrator_step():
    arm = avservo.ur5()
    a = avservo.scenario_for(arm, "flange", duration=0.01)
    b = avservo.scenario_for(arm, "flange", duration=0.01, dt=2e-4)
    assert a.gains.alpha == b.gains.alpha
    np.testing.assert_array_equal(np.asarray(a.gains.k_s), np.asarray(b.gains.k_s))


def test_a_passive_mode_no_gain_moves_is_refused_naming_the_joint_and_the_armature_fixes_it(free_ur5):
    arm = free_ur5()
    arm.joints[5].friction = 10.0  # a URDF's <dynamics damping> over a light wrist
    with pytest.raises(avservo.ConfigError) as err:
        avservo.scenario_for(arm, "flange", duration=1.0)
    msg = str(err.value)
    name = arm.joint_names[5]
    assert f"joint {name!r}" in msg and "armature" in msg
    value = float(msg.split(f"armature={{{name!r}: ")[1].split("}")[0])
    arm.joints[5].armature += value
    sc = avservo.scenario_for(arm, "flange", duration=2.0)
    res = avservo.simulate(sc)
    assert res.image_error[-1] < 1.0


def test_the_torque_at_start_stays_within_the_efforts():
    arm = avservo.SerialChain.from_urdf(avservo.data_path("ur5.urdf"))
    smp = Sampling(control_rate_hz=1000.0, actuators=avservo.Actuators.from_robot(arm))
    sc = avservo.scenario_for(arm, ["tool0"], duration=0.01, sampling=smp)
    u0 = np.abs(avservo.design.torque_at_start(sc))
    effort = np.array([j.effort for j in arm.joints], dtype=float)
    grav = np.abs(arm.gravity(np.asarray(sc.q0)))
    assert np.all(u0 <= avservo.design.EFFORT_SHARE * (effort - grav) * (1 + 1e-9))
    # the model's efforts bind the same way without actuators in the loop; an arm without
    # either keeps its full bandwidth
    model = avservo.scenario_for(arm, ["tool0"], duration=0.01, sampling=Sampling(control_rate_hz=1000.0))
    assert model.gains == sc.gains
    bare = avservo.SerialChain.from_urdf(avservo.data_path("ur5.urdf"))
    for j in bare.joints:
        j.effort = None
    free = avservo.scenario_for(bare, ["tool0"], duration=0.01, sampling=Sampling(control_rate_hz=1000.0))
    assert free.gains.alpha > sc.gains.alpha


def test_the_paper_behind_a_camera_is_refused_and_its_fix_works():
    sc = avservo.paper_scenario()
    sc.duration = 4.0
    sc.sampling = Sampling(
        control_rate_hz=1000.0, camera=CameraSensor(rate_hz=60.0, latency_frames=1), encoders=Encoders()
    )
    with pytest.raises(avservo.ConfigError) as err:  # the printed gains: too stiff for the hold
        avservo.simulate(sc)
    assert err.value.field == "sampling.control_rate_hz" and "avservo.design_gains(sc)" in str(err.value)
    sc.gains = avservo.design_gains(sc)
    res = avservo.simulate(sc)  # passes the check
    assert res.image_error[len(res.t) // 2 :].max() < 2.0
