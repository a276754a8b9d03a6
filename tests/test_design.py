"""scenario_for and the gain design (avservo.design), on vendor and random arms."""

from __future__ import annotations

import copy
import dataclasses
from pathlib import Path

import numpy as np
import pytest
from scripts_dir import load

import avservo
from avservo import _core
from avservo.design import believed_model, image_jacobian
from avservo.design import gains as gains_rules
from avservo.design import stiffness as st
from avservo.design.adaptation import _kinematic_grams
from avservo.design.loop import _Loop
from avservo.design.picture import _picture

ROOT = Path(__file__).resolve().parent.parent
URDF = ROOT / "tests" / "data"


# ---------------------------------------------------------------------------------- the design


def test_design_places_the_fast_mode_for_the_control_rate_not_the_step(free_ur5):
    sc = avservo.scenario_for(free_ur5(), ["flange"], duration=1.0)
    # continuous time: the reference 1 kHz controller whatever dt; sampled: its own rate
    for dt, sampling, rate in (
        (1e-3, None, avservo.design.DESIGN_RATE_HZ),
        (2e-4, None, avservo.design.DESIGN_RATE_HZ),
        (1e-3, avservo.Sampling(control_rate_hz=500.0), 500.0),
    ):
        s = sc.copy()
        s.dt, s.sampling = dt, sampling
        s.gains = avservo.design_gains(s)
        lam_f = avservo.design.SAFETY * 2.0 * rate
        rep = st.stiffness(s)
        # on the true plant (the estimates are 20 % off): the fastest mode near the design's
        assert 0.6 < rep.fastest / lam_f < 1.6, (dt, sampling, rep.fastest)
        assert not rep.stiff
        assert s.gains.alpha == pytest.approx(min(lam_f / avservo.design.SEPARATION, 20.0))
    # the rule reads the controller's picture, not the plant
    robot, cam, pts = believed_model(sc)
    assert cam.alpha_x == pytest.approx(sc.estimate.initial["alpha_x"])
    # its image Jacobian P = Zhat^-1 Jhat against a finite difference of the believed projection
    p = _picture(sc).p
    q0, h = np.asarray(sc.q0), 1e-6

    def image(q):
        return np.ravel(cam.project(np.array([robot.point(q, pt.link, pt.offset) for pt in pts])))

    fd = np.array([(image(q0 + h * e) - image(q0 - h * e)) / (2 * h) for e in np.eye(6)]).T
    np.testing.assert_allclose(p, fd, rtol=1e-6, atol=1e-6 * np.abs(p).max())
    np.testing.assert_array_equal(p, image_jacobian(robot, cam, pts, q0))


def test_designed_gains_track_faster_with_a_faster_controller(free_ur5):
    def at(rate):
        return avservo.scenario_for(
            free_ur5(), ["flange"], duration=2.0, sampling=avservo.Sampling(control_rate_hz=rate)
        )

    base, fine = at(250.0), at(2000.0)
    assert fine.gains.alpha > base.gains.alpha
    assert (
        np.linalg.eigvalsh(np.array(fine.gains.k_s)).max()
        > np.linalg.eigvalsh(np.array(base.gains.k_s)).max()
    )


def test_a_step_too_long_for_the_designed_gains_is_refused_not_designed_around(free_ur5):
    sc = avservo.scenario_for(free_ur5(), ["flange"], duration=1.0, dt=0.01)
    assert sc.gains.alpha == avservo.scenario_for(free_ur5(), ["flange"], duration=1.0).gains.alpha
    with pytest.raises(avservo.ConfigError) as err:
        avservo.simulate(sc)
    assert err.value.field == "dt"


# ------------------------------------------------------------------------------- scenario_for


def test_scenario_for_sets_up_what_it_documents():
    arm = avservo.ur5()
    sc = avservo.scenario_for(arm, ["flange", avservo.FeaturePoint("flange", (0.06, 0, 0))])
    assert isinstance(sc, avservo.Scenario) and len(sc.points) == 2
    centre = np.mean([arm.point(sc.q0, p.link, p.offset) for p in sc.points], axis=0)
    assert np.linalg.norm(np.asarray(sc.camera.position) - centre) == pytest.approx(1.5)
    assert (sc.camera.alpha_x, sc.camera.u0, sc.camera.v0) == (800.0, 320.0, 240.0)
    x0 = sc.initial_image()
    xd0 = np.array([c(0.0)[0][0] for c in sc.trajectory])
    np.testing.assert_allclose(np.linalg.norm(xd0 - x0, axis=1), 40.0)
    assert all(c.radius == 20.0 for c in sc.trajectory)
    # every uncertain quantity 20 % off (the camera by 0.2 D in all)
    info = sc.info()
    for name in info["quantity_names"]:
        v = sc.estimate.initial[name]
        if not name.startswith("camera."):
            truth = {"alpha_x": 800.0, "alpha_y": 800.0, "u0": 320.0, "v0": 240.0}.get(name)
            if truth is not None:
                assert abs(v / truth - 1) == pytest.approx(0.2)
    cam_err = [sc.estimate.initial[f"camera.{a}"] - sc.camera.position[i] for i, a in enumerate("xyz")]
    assert np.linalg.norm(cam_err) == pytest.approx(0.3)
    # the box holds the truth and the initial estimate
    lo, hi = np.array(sc.bounds.min), np.array(sc.bounds.max)
    assert np.all(lo <= info["theta_z_true"]) and np.all(info["theta_z_true"] <= hi)
    assert np.all(lo <= info["theta_z0"]) and np.all(info["theta_z0"] <= hi)
    # 2m < n: the rest posture of design_redundancy (its null-space slope alpha / 5 by central
    # differences, and a speed limit)
    assert sc.redundancy.kind == "rest_posture" and sc.redundancy.q_rest == list(sc.q0)
    assert sc.redundancy.gain == pytest.approx(sc.gains.alpha / 5, rel=1e-6)
    assert sc.redundancy.max_speed == avservo.design_redundancy(sc, sc.redundancy).max_speed
    assert not st.stiffness(sc).stiff


def test_scenario_for_is_seeded_and_every_piece_can_be_overridden(free_ur5):
    arm = free_ur5()
    a = avservo.scenario_for(arm, "flange")
    b = avservo.scenario_for(arm, "flange")
    c = avservo.scenario_for(arm, "flange", seed=1)
    assert a.estimate.initial == b.estimate.initial != c.estimate.initial
    exact = avservo.scenario_for(arm, "flange", estimate_error=0.0)
    info = exact.info()
    np.testing.assert_allclose(info["theta_k0"], info["theta_k_true"])
    q0 = [0.0, -1.2, 1.4, -1.8, -np.pi / 2, 0.0]
    cam = avservo.PinholeCamera.look_at([1.5, 0.5, 1.0], [0.3, 0.1, 0.4])
    circle = avservo.Circle([300.0, 200.0], 10.0, 1.0, 0.0)
    gains = avservo.ChainGains()
    sc = avservo.scenario_for(
        arm, ["flange"], q0, camera=cam, trajectory=[circle], gains=gains, uncertain=["intrinsics"],
        dt=5e-4, duration=3.0, name="mine", redundancy=avservo.Redundancy.joint_limits(),
    )  # fmt: skip
    assert sc.q0 == q0 and sc.trajectory == [circle] and sc.gains == gains
    np.testing.assert_array_equal(sc.camera.rotation, cam.rotation)
    np.testing.assert_array_equal(sc.camera.position, cam.position)
    assert sc.uncertain == ["intrinsics"] and sc.dt == 5e-4 and sc.duration == 3.0 and sc.name == "mine"
    assert sc.redundancy.kind == "joint_limits"
    assert set(sc.estimate.initial) == {"alpha_x", "alpha_y", "u0", "v0"}
    d = avservo.scenario_for(arm, "flange", design={"safety": 0.1})
    assert d.gains.alpha < a.gains.alpha


def test_scenario_for_owns_what_it_is_given(free_ur5):
    """Editing a scenario (a sweep's perturbed link mass) reaches neither the arm, estimate or
    gains it was built from nor another scenario built from them."""
    arm = free_ur5()
    mass = arm.links[2].mass
    a = avservo.scenario_for(arm, ["flange"], duration=1.0)
    b = avservo.scenario_for(arm, ["flange"], duration=1.0)
    assert a.robot is not arm and a.robot is not b.robot
    a.robot.links[2].mass *= 1.3
    assert arm.links[2].mass == mass and b.robot.links[2].mass == mass
    est, gains = copy.deepcopy(a.estimate), copy.deepcopy(a.gains)
    c = avservo.scenario_for(arm, ["flange"], estimate=est, gains=gains, duration=1.0)
    c.estimate.robot.links[1].mass *= 2.0
    c.gains.kv *= 2.0
    assert est.robot.links[1].mass == a.estimate.robot.links[1].mass
    assert np.all(gains.kv == a.gains.kv)


def test_scenario_for_refuses_what_it_cannot_do():
    arm = avservo.ur5()
    with pytest.raises(avservo.ConfigError, match="at most 3 feature points"):
        avservo.scenario_for(arm, ["flange"] * 4)
    with pytest.raises(avservo.ConfigError, match="keyword 'camera_distanse'"):
        avservo.scenario_for(arm, "flange", camera_distanse=2.0)
    with pytest.raises(avservo.ConfigError, match="link"):
        avservo.scenario_for(arm, "no_such_frame")
    with pytest.raises(avservo.ConfigError, match="robot"):
        avservo.scenario_for("ur5", "flange")


def test_scenario_for_names_its_own_arguments():
    """By the user's path: the point in the list, the keyword (not the internal fields they
    lead to, nor an AttributeError)."""
    arm = avservo.ur5()

    def field(**kw):
        with pytest.raises(avservo.ConfigError) as err:
            avservo.scenario_for(arm, **kw)
        return err.value.field, str(err.value)

    f, msg = field(points=["flange", avservo.FeaturePoint("flang", (0.0, 0.0, 0.05))])
    assert f == "points[1].link" and msg.startswith("invalid points[1].link: expected a link index")
    f, msg = field(points="flange", sampling={"control_rate_hz": 1000.0})
    assert f == "sampling" and "an avservo.Sampling" in msg
    f, msg = field(points="flange", sampling={"control_rate_hz": 1000.0}, limits=True)
    assert f == "sampling"
    for e in (1.0, 2.0):
        f, msg = field(points="flange", estimate_error=e)
        assert f == "estimate_error" and "[0, 1)" in msg
    f, msg = field(points="flange", uncertain="intrinsics")  # not split into its letters
    assert f == "uncertain" and "a list of quantity or group names" in msg
    f, msg = field(points="flange", camera={"position": [1.0, 2.0, 3.0]})
    assert f == "camera" and "an avservo.PinholeCamera" in msg
    act = avservo.Actuators(max_torque=[100.0] * 5)  # the run's refusal, before the design
    f, msg = field(points="flange", sampling=avservo.Sampling(actuators=act))
    assert f == "sampling.actuators.max_torque" and "one number or 6" in msg and "5 numbers" in msg


def test_scenario_for_places_a_camera_straight_above_the_points():
    """Looking along gravity the view's up is the arm's radial direction (gravity has none
    across it), and the run tracks."""
    sc = avservo.scenario_for(avservo.ur5(), ["flange"], camera_direction=(0.0, 0.0, 1.0), duration=5.0)
    optical = sc.camera.rotation[2]  # the camera's z axis (rows: camera axes in the world)
    np.testing.assert_allclose(optical, [0.0, 0.0, -1.0], atol=1e-12)
    assert avservo.simulate(sc).image_error[-1] < 1.0


def test_default_posture_is_mid_range_or_well_conditioned():
    from avservo.design.posture import _Posture, default_posture

    panda = avservo.SerialChain.from_urdf(URDF / "panda.urdf")
    q = default_posture(panda, [avservo.FeaturePoint("panda_hand")])
    np.testing.assert_allclose(q, panda.limits.mean(axis=1))  # the Panda's mid-range is fine
    ur5 = avservo.ur5()  # at 0 the UR5 is stretched out (singular) and below its shoulder
    q = default_posture(ur5, [avservo.FeaturePoint("flange")])
    score, height = _Posture(ur5, [avservo.FeaturePoint("flange")]).score(q)
    assert score >= 0.1 and height >= 0.05


# ----------------------------------------------------------------------------- random arms


@pytest.mark.parametrize("k", range(10))
def test_small_study_on_random_arms(k):
    """The fast version of scripts/stiffness_study.py: the defaults pass the check and track,
    gains 30 times too stiff are refused and do diverge."""
    rng = np.random.default_rng([7, k])
    arm = avservo.random_arm(rng)
    m = int(rng.choice([1, 2, 3]))
    pts = [avservo.FeaturePoint("flange", o) for o in [(0, 0, 0.03), (0.06, 0, 0.03), (0, 0.06, 0.03)][:m]]
    sc = avservo.scenario_for(arm, pts, seed=k, duration=3.0)
    rep = st.stiffness(sc)
    assert not rep.stiff and rep.ratio < 0.5
    res = avservo.simulate(sc, check_stiffness=False)
    assert res.max_error_after(2.0).max() < 3.0
    assert res.lyapunov_increase() <= 1e-9
    stiff = sc.copy()
    stiff.duration = 0.5
    for f in ("kv", "kp", "k_s"):
        setattr(stiff.gains, f, (30.0 * np.asarray(getattr(stiff.gains, f), dtype=float)).tolist())
    assert st.stiffness(stiff).stiff
    with pytest.raises(avservo.DivergenceError):
        avservo.simulate(stiff, check_stiffness=False)


def test_the_paper_keeps_its_printed_gains_and_the_design_works_on_it_too():
    sc = avservo.paper_scenario()
    printed = avservo.Gains()
    assert sc.gains == printed  # the spec's gains, untouched
    g = avservo.design_gains(sc)
    assert isinstance(g, avservo.Gains) and g != printed
    # continuous time: designed as the 1 kHz hold; l_k, l_z scaled by the estimates as for a chain
    lam_f = avservo.design.SAFETY * 2.0 * avservo.design.DESIGN_RATE_HZ
    assert g.alpha == pytest.approx(min(lam_f / avservo.design.SEPARATION, avservo.design.ALPHA_MAX))
    tk = np.array([320.0, 320.0, 320.0, 320.0, 0.4, 0.4])
    np.testing.assert_allclose(np.asarray(g.l_k) / g.l_k[0], tk**2 / tk[0] ** 2, rtol=1e-12)
    s = sc.copy()
    s.gains = g
    s.duration = 5.0
    res = avservo.simulate(s)
    assert res.image_error[len(res.t) // 2 :].max() < 1.0
    # behind the realistic preset's camera: the preset is this design
    from avservo.presets import realistic_paper_scenario

    real = realistic_paper_scenario()
    assert real.gains == avservo.design_gains(real)
    # the image predicted from the encoders: what stays delayed is the prediction's error
    assert real.gains.image_prediction == "encoders"
    delay = 1 / 60 + 0.5 / 60 + 0.5e-3
    assert real.gains.alpha <= avservo.design.PHASE / (avservo.design.gains.PREDICTION_ERROR * delay)


def test_behind_a_camera_the_kinematic_gains_ramp_up_after_the_transient():
    """Rule 5: the designed L_k and L_z hold ``share`` of themselves until SETTLE / alpha and reach
    themselves at twice that; ramped up, the kinematic loop's fastest mode along the nominal path
    (k_v L B B') is at most KINEMATIC_FAST alpha; the depth law reads the desired velocity. The
    ramp's gains make the estimates move: more than with the gains held at their start."""
    from avservo import design

    sc = avservo.scenario("paper_realistic")
    g = sc.gains
    start, end, share = g.ramp
    assert start == pytest.approx(design.SETTLE / g.alpha) and end == pytest.approx(2 * start)
    assert 0 < share < 1
    assert g.depth_velocity == "desired"
    pic = _picture(sc)
    probe = _picture(sc).gains(g.kp, g.kv, g.alpha, 1.0, design.PROBE_L, design.PROBE_L, g.k_s)
    grams, unit = _kinematic_grams(sc, pic, probe)
    lz = np.concatenate([g.l_k, g.l_z])  # absolute, diagonal
    assert np.allclose(lz[: len(g.l_k)] / unit[: len(g.l_k)], lz[0] / unit[0])  # one relative gain
    h = np.sqrt(g.kv * lz)
    peak = max(np.linalg.eigvalsh(h[:, None] * m * h[None, :])[-1] for m in grams)
    # with the image predicted, the laws learn at the camera's own bandwidth alpha_l
    alpha_l = min(g.alpha, design.PHASE / design.loop_timing(sc, 3).image_delay)
    assert alpha_l < g.alpha
    assert 0.2 * design.KINEMATIC_FAST * alpha_l < peak <= design.KINEMATIC_FAST * alpha_l * (1 + 1e-9)
    held = sc.copy()
    held.gains = dataclasses.replace(
        g, l_k=list(share * np.asarray(g.l_k)), l_z=list(share * np.asarray(g.l_z)), ramp=None
    )
    moved = [
        np.abs(r.theta_k[-1] - r.theta_k[0]).max() for r in (avservo.simulate(sc), avservo.simulate(held))
    ]
    assert moved[0] > 3 * moved[1]


@pytest.mark.parametrize("timing", ["continuous", "hold 500 Hz", "camera 60 Hz"])
def test_the_designed_damping_is_the_linearised_loops(free_ur5, timing):
    """Rule 2 of docs/loop-design.md against the loop it designs: on the believed model (the
    controller's own picture) at q0, the joint damping -d qdd / d qd of the linearised loop has
    its largest eigenvalue at lambda_f (a quarter of the hold's limit 2 / T, the reference 1 kHz
    controller in continuous time) and the others at kappa_s = (1 - split) lambda_f, split 0.3
    with exact measurements and 0.01 behind a camera."""
    sampling = {
        "continuous": None,
        "hold 500 Hz": avservo.Sampling(control_rate_hz=500.0),
        "camera 60 Hz": avservo.Sampling(
            control_rate_hz=1000.0, camera=avservo.CameraSensor(rate_hz=60.0, latency_frames=1)
        ),
    }[timing]
    sc = avservo.scenario_for(free_ur5(), ["flange"], duration=1.0, sampling=sampling)
    pic = _picture(sc)
    loop = pic.believed.copy()
    loop.gains, loop.sampling = sc.gains, None
    lp = _Loop(loop)
    n = lp.n
    a = lp.linear(lp.x0, 0.0, False)["a"]
    damping = np.sort(np.linalg.eigvals(-a[n : 2 * n, n : 2 * n]).real)
    lam_f = damping[-1]
    if timing != "camera 60 Hz":
        rate = avservo.design.DESIGN_RATE_HZ if sampling is None else 500.0
        assert lam_f == pytest.approx(avservo.design.SAFETY * 2.0 * rate, rel=1e-6)
    split = avservo.design.CAMERA_SPLIT if timing == "camera 60 Hz" else avservo.design.SPLIT
    # one point: the image feedback damps two directions, K_s all six
    np.testing.assert_allclose(damping[: n - 2], (1.0 - split) * lam_f, rtol=1e-6)
    assert (1.0 - split) * lam_f < damping[n - 2] <= lam_f


def test_a_scenario_with_nothing_uncertain_gets_gains_it_can_run():
    """With ``uncertain = []`` there is no kinematic or depth estimate: the design still gives
    gains the scenario accepts (an empty block's adaptation gain is never used), and the run
    tracks."""
    sc = avservo.scenario("ur5-triangle")
    sc.uncertain, sc.estimate.initial, sc.duration = [], {}, 1.0
    sc.gains = avservo.design_gains(sc)
    assert sc.gains.l_k > 0 and sc.gains.l_z > 0
    res = avservo.simulate(sc)
    assert res.image_error[-1] < 0.5 * res.image_error[0]


@pytest.mark.parametrize("camera", [False, True], ids=["ideal", "60fps-camera"])
def test_the_image_error_s_linearised_roots_are_minus_the_designed_alpha(camera):
    """Rule 3's bandwidth against the closed loop itself: with the controller's model exact (its
    estimate the plant, theta_d the nominal inertials) and the arm at rest on a still desired
    image, the loop linearised at that equilibrium (adaptation off) has the image error's 2m
    roots at exactly -alpha (s = qd - qd_r decays apart: Zhat^-1 Jhat s = dxdot + alpha dx), the
    other n at the damping's rates (rule 2), far faster. Behind a camera alpha is the delay's
    limit."""
    sc = avservo.scenario("ur5-triangle")
    sc.estimate = avservo.ChainEstimate(
        copy.deepcopy(sc.robot), copy.deepcopy(sc.camera), copy.deepcopy(sc.points), theta_d="nominal"
    )
    sc.uncertain = []
    # x_d = center + r [sin(phase), cos(phase)] held at the initial image
    sc.trajectory = [
        avservo.Circle(list(np.asarray(x) - [0.0, 10.0]), 10.0, 0.0, 0.0) for x in sc.initial_image()
    ]
    if camera:
        sc.sampling = avservo.Sampling(control_rate_hz=1000.0, camera=avservo.CameraSensor())
    # behind the camera on its frames as they are: rule 3's delay term at d = 1
    sc.gains = avservo.design_gains(sc, image_prediction="none" if camera else None)
    alpha = float(sc.gains.alpha)
    assert (alpha < 20.0) == camera  # the camera's delay, not the ceiling, sets it behind one
    loop = _core.LinearLoop("chain", sc._run_core())
    n, nd, nk, nz = loop.layout()
    assert (n, nk, nz) == (6, 0, 0)
    s0 = np.asarray(loop.x0(), dtype=float)
    lin = loop.at(0.0, s0, np.zeros_like(s0), (False, False, False), False)
    assert np.abs(np.asarray(lin["f0"])[: 2 * n]).max() < 1e-9  # an equilibrium
    roots = np.sort(np.linalg.eigvals(np.asarray(lin["a"])[: 2 * n, : 2 * n]).real)
    slow, fast = roots[n:], roots[:n]
    assert np.allclose(slow, -alpha, rtol=1e-6), (slow, alpha)
    # s's roots: K_s = (1 - split) lambda_f M damps every joint, the image gain adds up to
    # split lambda_f, so they lie in [-lambda_f, -(1 - split) lambda_f] (rule 2)
    split = gains_rules.CAMERA_SPLIT if camera else gains_rules.SPLIT
    lam_f = -fast.min()
    assert fast.max() <= -(1.0 - split) * lam_f * (1.0 - 1e-6), (fast, split)
    if camera:  # behind a camera the damping is the separation above the image bandwidth
        assert lam_f == pytest.approx(gains_rules.SEPARATION * alpha, rel=1e-6)
    else:
        assert lam_f >= gains_rules.SEPARATION * alpha


def test_a_refused_alpha_above_the_design_names_the_design_not_a_step_down():
    """alpha = 250 behind 60 frames/s on the UR5: the refusal used to name a slower loop at 0.6 of
    it, which passed the check and tracked at 20-30 px; the design gives 2.3 1/s. The refusal
    says so, and its fix, applied, passes the check and converges. (At alpha = 100 the check
    passes a loop that tracks at 110-135 px and diverges at 8.9 s: the check analyses the
    loop's stability at its start, not its accuracy, docs/loop-design.md.)"""
    arm = avservo.SerialChain.from_urdf(URDF / "ur5.urdf")
    smp = avservo.Sampling(
        control_rate_hz=1000.0, camera=avservo.CameraSensor(rate_hz=60.0, latency_frames=1)
    )
    sc = avservo.scenario_for(arm, ["tool0"], sampling=smp, duration=15.0)
    designed = float(sc.gains.alpha)
    sc.gains = avservo.design_gains(sc, alpha=250.0)
    with pytest.raises(avservo.ConfigError) as err:
        avservo.simulate(sc)
    msg = str(err.value)
    assert f"{250.0 / designed:.3g} times the {designed:.3g} 1/s the design gives" in msg, msg
    assert "design_gains(sc, alpha=" not in msg
    sc.gains = avservo.design_gains(sc)
    res = avservo.simulate(sc)
    assert res.summary()["final_error_px"] < 1.0


def test_gravity_adaptation_stays_critically_damped_along_the_nominal_path():
    """Rule 5's gravity part: the loop ``M^-1 Y_g L Y_g'`` at q0 and at every posture of the
    nominal path has a squared frequency of at most GRAVITY kappa_s^2, reached at one of them.
    Random arm 63 (top-heavy) has gravity columns small at q0: weighted there alone, the loop
    was 13.9 times faster along the path, and behind 60 frames/s the run diverged at 11.7 s."""
    from avservo.design.adaptation import EXCITATION_SAMPLES, GRAVITY, _gravity_rates
    from avservo.design.path import nominal_path

    arm = avservo.random_arm(63, variant="top-heavy")
    sc = avservo.scenario_for(arm, ["flange"], seed=63)
    pic = _picture(sc)
    nd = pic.gravity_columns.shape[1]
    _, qs, _, _ = nominal_path(sc, EXCITATION_SAMPLES, pic)
    ld = _gravity_rates(pic, GRAVITY, nd, qs)
    assert np.all(ld >= 0) and np.any(ld > 0)

    def w2(q):
        yg, mass = pic.gravity_loop(np.asarray(q, dtype=float))
        return float(np.linalg.eigvals(np.linalg.solve(mass, (yg * ld) @ yg.T)).real.max())

    along = np.array([w2(pic.q0)] + [w2(q) for q in qs])
    assert along.max() == pytest.approx(GRAVITY, rel=1e-9)
    # the rule read at q0 alone meets the bound there and breaks it along the path
    at_q0 = _gravity_rates(pic, GRAVITY, nd)
    yg, mass = pic.gravity_loop(pic.q0)
    assert float(np.linalg.eigvals(np.linalg.solve(mass, (yg * at_q0) @ yg.T)).real.max()) == pytest.approx(
        GRAVITY, rel=1e-9
    )
    ratio = max(
        float(np.linalg.eigvals(np.linalg.solve(m, (y * at_q0) @ y.T)).real.max())
        for y, m in (pic.gravity_loop(q) for q in qs)
    )
    assert ratio > 10.0 * GRAVITY


def test_arm_63_behind_60_frames_converges_with_gravity_weighted_along_its_path():
    """The run of the test above behind the corpus's 60 frames/s camera: it had diverged at 11.7 s
    (a wrist oscillating with a growing amplitude); with gravity's weights read along the path it
    converges below 1 px, and below 2 px over the second half."""
    smp = load("loop_corpus").sampling("60 Hz, 1 frame, 0.3 px")
    arm = avservo.random_arm(63, variant="top-heavy")
    sc = avservo.scenario_for(arm, ["flange"], duration=20.0, sampling=smp, seed=63)
    err = avservo.simulate(sc).image_error
    assert err[-1] < 1.0 and err[len(err) // 2 :].max() < 2.0


@pytest.mark.parametrize("seed, variant", [(17, "damped"), (64, "plain"), (80, "plain")])
def test_gravity_learnt_at_the_joint_damping_behind_30_frames(seed, variant):
    """Rule 5 sizes gravity's adaptation for kappa_s behind every camera (the encoders read the
    posture it holds), and rule 6 first lowers that damping where the loop grows, halving it a
    round. Behind the corpus's 30 frames/s camera, sized for the camera's damping, arm 17
    passed 2.3 px over the second half (gravity learnt too slowly); sized for kappa_s with no
    fallback, the design of arm 64 shrank alpha to 0.59 1/s and the run ended at 29 px; with a
    single fallback straight to the camera's damping, arm 80 passed 2.1 px over the second
    half. All three keep rule 3's alpha and converge."""
    smp = load("loop_corpus").sampling("30 Hz, 2 frames, 0.5 px")
    arm = avservo.random_arm(seed, variant=variant)
    sc = avservo.scenario_for(arm, ["flange"], duration=20.0, sampling=smp, seed=seed)
    assert sc.gains.alpha == pytest.approx(4.0 * np.pi, rel=1e-12)  # rule 3 behind this camera
    err = avservo.simulate(sc).image_error
    assert err[-1] < 1.0 and err[len(err) // 2 :].max() < 2.0
