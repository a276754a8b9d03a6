"""The null-space objective psi of (36) on a redundant arm: ``Redundancy.max_speed`` (the soft
limit of the null-space motion, in the core) and :func:`avservo.design_redundancy` (its gain and
limit designed so that the motion's leak into the image stays inside the margin).

The arm: a 7-joint anthropomorphic arm (``random_arm(0, "anthropomorphic")``, iiwa/Panda-like)
with three points, one on the elbow link and two on the flange, so that the null space (one
direction, 2m = 6 < n = 7) depends on the uncertain point offsets and camera: the controller's
null-space motion moves the true points (the leak). q0 is the default posture moved 0.6 rad
along that direction, so that every objective has something to do."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import avservo
from avservo import FeaturePoint, Redundancy

ARM_SEED = 0
#: the default posture of scenario_for on this arm and points, moved 0.6 rad along the null
#: space of its image Jacobian (rounded)
Q0 = [-0.682, 0.439, 0.561, -1.021, -0.12, -0.815, -0.174]
Q_DEFAULT = [-0.451, 0.46, 0.118, -0.951, -0.302, -0.983, -0.382]


def _arm_and_points() -> tuple[avservo.SerialChain, list[FeaturePoint]]:
    arm = avservo.random_arm(ARM_SEED, "anthropomorphic")
    points = [
        FeaturePoint(4, [0.05, 0.0, 0.03]),
        FeaturePoint(6, [0, 0, 0.03]),
        FeaturePoint(6, [0.06, 0, 0.03]),
    ]
    return arm, points


@pytest.fixture(scope="module")
def seven() -> avservo.Scenario:
    arm, points = _arm_and_points()
    return avservo.scenario_for(arm, points, q0=Q0, duration=60.0)


@pytest.fixture(scope="module")
def at_default() -> avservo.Scenario:
    """The same arm and points at scenario_for's default posture (Q_DEFAULT, unrounded)."""
    arm, points = _arm_and_points()
    return avservo.scenario_for(arm, points, duration=15.0)


def _null_term(sc: avservo.Scenario, q: np.ndarray, qd: np.ndarray, believed: bool = False) -> np.ndarray:
    """(I - Jhat^+ Jhat) psi as the controller applies it at (q, qd), at rest in the image, the
    initial estimates: qd_r with the scenario's objective minus qd_r without. The image is the
    true one (what the controller measures in a run), or with ``believed`` its own model's (what
    the design reads: Jhat depends on the measured image)."""
    free = sc.copy()
    free.redundancy = Redundancy()
    robot, cam, pts = avservo.design.believed_model(sc) if believed else (sc.robot, sc.camera, sc.points)
    x = cam.project(np.array([robot.point(q, p.link, p.offset) for p in pts])).reshape(-1)
    outs = []
    for s in (sc, free):
        ctl = avservo.AdaptiveController(s)
        est = ctl._inner.estimates()
        o = ctl.evaluate(0.0, q, qd, x, np.zeros_like(x), est["theta_d"], est["theta_k"], est["theta_z"])
        outs.append(np.asarray(o.qd_r))
    return outs[0] - outs[1]


# ------------------------------------------------------------------ the limit, max_speed


def test_max_speed_limits_the_null_space_motion_softly_in_its_direction(seven):
    """The core scales psi so that the null-space term nu of qd_r becomes nu / sqrt(1 + |nu|^2 /
    v^2): below v, along nu (measured through the Python binding, which passes max_speed)."""
    q = np.asarray(Q0) + 0.05
    qd = np.linspace(-0.1, 0.1, 7)
    sc = seven.copy()
    sc.redundancy = Redundancy.rest_posture(Q_DEFAULT, gain=4.0)
    nu = _null_term(sc, q, qd)
    assert np.linalg.norm(nu) > 0.5  # far from the rest posture: the limits below bind
    for v in (0.01, 0.1, 1.0):
        sc.redundancy = Redundancy.rest_posture(Q_DEFAULT, gain=4.0, max_speed=v)
        limited = _null_term(sc, q, qd)
        c = 1.0 / np.sqrt(1.0 + (nu @ nu) / v**2)
        np.testing.assert_allclose(limited, c * nu, rtol=1e-9, atol=1e-12)
        assert np.linalg.norm(limited) < v


@pytest.mark.parametrize(
    ("redundancy", "expected"),
    [
        (Redundancy.joint_limits(max_speed=0.0), "a finite number > 0"),
        (Redundancy.joint_limits(max_speed=-1.0), "a finite number > 0"),
        (Redundancy.joint_limits(max_speed=float("inf")), "a finite number > 0"),
        (Redundancy.joint_limits(max_speed="fast"), "a finite number > 0"),
        (Redundancy(max_speed=0.1), "None without a null-space objective"),
    ],
)
def test_a_bad_max_speed_is_refused_by_name(seven, redundancy, expected):
    sc = seven.copy()
    sc.redundancy = redundancy
    with pytest.raises(avservo.ConfigError, match=expected) as e:
        sc.info()
    assert e.value.field == "redundancy.max_speed"


def test_max_speed_round_trips_through_the_core_dict(seven):
    sc = seven.copy()
    sc.redundancy = Redundancy.manipulability(gain=2.0, link=6, max_speed=0.3)
    back = Redundancy.from_core(sc.redundancy.to_core(sc.estimate.robot, 7))
    assert back.max_speed == 0.3 and back.kind == "manipulability" and back.gain == 2.0
    assert Redundancy.from_core(Redundancy.joint_limits().to_core(sc.estimate.robot, 7)).max_speed is None


# ------------------------------------------------------------ the design, design_redundancy

#: the default circle's period (omega = 0.5 rad/s): the objectives are compared over the last one
PERIOD = 4 * np.pi


def _null_direction(sc: avservo.Scenario) -> np.ndarray:
    """The unit null vector of the controller's image Jacobian at q0 (2m = 6, n = 7)."""
    robot, cam, pts = avservo.design.believed_model(sc)
    return np.linalg.svd(avservo.design.image_jacobian(robot, cam, pts, sc.q0))[2][-1]


def test_the_leak_gain_bounds_the_true_leak_and_vanishes_for_points_on_one_link(seven):
    """g of leak_gain bounds the true plant's image velocity per unit null-space speed of the
    controller (the truth is one plant whose estimates are 20 % off); three points on the flange
    see its whole pose, so their null space is the self-motion whatever the estimates: g = 0."""
    g = avservo.design.null_space.leak_gain(seven)
    sc = seven.copy()
    sc.redundancy = Redundancy.rest_posture(Q_DEFAULT, gain=1.0)
    q = np.asarray(Q0)
    nu = _null_term(sc, q, np.zeros(7))
    true_leak = avservo.design.image_jacobian(sc.robot, sc.camera, sc.points, q) @ nu
    assert 0 < np.linalg.norm(true_leak) <= g * np.linalg.norm(nu)
    arm, _ = _arm_and_points()
    flange = [
        FeaturePoint(6, [0, 0, 0.03]),
        FeaturePoint(6, [0.06, 0, 0.03]),
        FeaturePoint(6, [0, 0.06, 0.03]),
    ]
    one_link = avservo.scenario_for(arm, flange)
    assert avservo.design.null_space.leak_gain(one_link) == 0.0
    assert avservo.design_redundancy(one_link, Redundancy.joint_limits()).max_speed is None


def test_the_designed_speed_limit_and_rates_are_the_rule(seven):
    ns = avservo.design.null_space
    alpha = float(seven.gains.alpha)
    speed = ns.NULL_LEAK_PX * alpha / ns.leak_gain(seven)
    # the rest posture at q0: psi = -gain (q - q0), whose slope in the null space is -gain
    rest = avservo.design_redundancy(seven, Redundancy.rest_posture(seven.q0))
    assert rest.kind == "rest_posture" and rest.q_rest == list(seven.q0)
    assert rest.gain == pytest.approx(ns.NULL_RATE * alpha, rel=1e-6)
    assert rest.max_speed == pytest.approx(speed, rel=1e-12)
    # joint limits and manipulability: the slope of N psi along the null direction at q0,
    # measured here with another step, is NULL_RATE alpha
    u = _null_direction(seven)
    for objective in (Redundancy.joint_limits(), Redundancy.manipulability(link=6)):
        d = avservo.design_redundancy(seven, objective)
        assert d.max_speed == pytest.approx(speed, rel=1e-12)
        sc = seven.copy()
        sc.redundancy = dataclasses.replace(d, max_speed=None)
        h = 1e-4
        ahead, behind = (_null_term(sc, seven.q0 + k * h * u, np.zeros(7), believed=True) for k in (1, -1))
        slope = u @ (ahead - behind) / (2 * h)
        assert abs(slope) == pytest.approx(ns.NULL_RATE * alpha, rel=1e-4), objective.kind
    # a callback keeps its psi (its scale is the user's) and gets the limit; none stays none
    psi = lambda q: -np.asarray(q)  # noqa: E731
    cb = avservo.design_redundancy(seven, Redundancy.callback(psi))
    assert cb.psi is psi and cb.gain == 1.0 and cb.max_speed == pytest.approx(speed, rel=1e-12)
    assert avservo.design_redundancy(seven, Redundancy()) == Redundancy()
    # the default of scenario_for is the designed rest posture at q0
    assert seven.redundancy.kind == "rest_posture"
    assert seven.redundancy.gain == pytest.approx(rest.gain, rel=1e-12)
    assert seven.redundancy.max_speed == pytest.approx(speed, rel=1e-12)


def test_design_redundancy_refuses_what_it_cannot_design(seven):
    with pytest.raises(avservo.ConfigError) as e:
        avservo.design_redundancy(avservo.paper_scenario(), Redundancy.joint_limits())
    assert e.value.field == "scenario"
    with pytest.raises(avservo.ConfigError) as e:
        avservo.design_redundancy(seven, "joint_limits")
    assert e.value.field == "objective"
    # three points on the flange: the null space is the elbow's swivel, which leaves the elbow
    # joint (j4) where it is; with limits on that joint only, joint_limits has nothing to move
    arm, _ = _arm_and_points()
    for j in arm.joints:
        if j.name != "j4":
            j.lower, j.upper = -np.inf, np.inf
    flange = [
        FeaturePoint(6, [0, 0, 0.03]),
        FeaturePoint(6, [0.06, 0, 0.03]),
        FeaturePoint(6, [0, 0.06, 0.03]),
    ]
    sc = avservo.scenario_for(arm, flange, q0=Q_DEFAULT)
    with pytest.raises(avservo.ConfigError, match="no slope in the null space") as e:
        avservo.design_redundancy(sc, Redundancy.joint_limits())
    assert e.value.field == "redundancy"
    # 2m = n: no null space, nothing to design
    tri = avservo.scenario("ur5-triangle")
    assert avservo.design_redundancy(tri, Redundancy.joint_limits(gain=3.0)) == Redundancy.joint_limits(
        gain=3.0
    )


def test_the_speed_limit_keeps_a_persistent_push_inside_a_pixel(at_default):
    """A psi that pushes along the null space for the whole run (a rest posture 50 rad out of
    reach, at its designed gain) against the run without objective: with the designed limit the
    worst point stays below a pixel (measured 0.47 px, the image moved by 0.39 px); at 30 times
    the speed the image moves more, and by less than the rule's g v / alpha (measured 0.99 px
    against 3.0: the kinematic estimates learn part of the leak); without the limit (psi of
    200 rad/s) the loop is too stiff for its step, a refusal."""
    ns = avservo.design.null_space
    sc = at_default.copy()
    # the kinematic gains held at their start (no ramp): the rule is for estimates that stay
    # ENERGY_ERROR off; with the ramp the two runs' estimates learn along different paths, and
    # their difference is no longer the leak alone
    sc.gains = dataclasses.replace(
        sc.gains, ramp=None, l_k=_held(sc.gains, "l_k"), l_z=_held(sc.gains, "l_z")
    )
    free = sc.copy()
    free.redundancy = Redundancy()
    base = avservo.simulate(free)
    far = Redundancy.rest_posture(np.asarray(sc.q0) + 50 * _null_direction(sc))
    designed = avservo.design_redundancy(sc, far)
    late = base.t >= 5.0
    moved, worst = [], []
    for factor in (1.0, 30.0):
        sc.redundancy = dataclasses.replace(designed, max_speed=factor * designed.max_speed)
        res = avservo.simulate(sc)
        moved.append(np.linalg.norm(res.x - base.x, axis=2).max(axis=1)[late].max())
        worst.append(res.point_errors[late].max())
    assert worst[0] < 1.0
    rule = ns.leak_gain(sc) * 30 * designed.max_speed / float(sc.gains.alpha)  # 30 NULL_LEAK_PX
    assert rule == pytest.approx(30 * ns.NULL_LEAK_PX)
    assert moved[0] < moved[1] < rule
    sc.redundancy = dataclasses.replace(designed, max_speed=None)
    with pytest.raises(avservo.ConfigError, match="too stiff"):
        avservo.simulate(sc)


def _held(gains, name):
    """The kinematic (depth) gain before its ramp: the ramp's share of it."""
    share = 1.0 if gains.ramp is None else gains.ramp[2]
    return (share * np.asarray(getattr(gains, name), dtype=float)).tolist()


@pytest.fixture(scope="module")
def free_run(seven) -> avservo.SimResult:
    sc = seven.copy()
    sc.redundancy = Redundancy()
    return avservo.simulate(sc)


def _last_period(res: avservo.SimResult) -> np.ndarray:
    return res.q[res.t >= res.t[-1] - PERIOD]


def _rest_distance(res: avservo.SimResult) -> float:
    return float(np.linalg.norm(_last_period(res) - np.asarray(Q_DEFAULT), axis=1).mean())


def _limit_cost(res: avservo.SimResult) -> float:
    """H = 1/(2n) sum ((q_i - mid_i) / range_i)^2, the joint-limit objective's cost."""
    robot = res.scenario.robot
    lo, hi = (np.array([getattr(j, k) for j in robot.joints]) for k in ("lower", "upper"))
    return float(
        np.mean(np.sum(((_last_period(res) - (lo + hi) / 2) / (hi - lo)) ** 2, axis=1) / (2 * len(lo)))
    )


def _manipulability(res: avservo.SimResult) -> float:
    """sqrt(det(J J')) of the flange's origin (link 6), the manipulability objective's w."""
    robot = res.scenario.robot
    ws = [robot.point_jacobian(q, 6, np.zeros(3)) for q in _last_period(res)[::100]]
    return float(np.mean([np.sqrt(np.linalg.det(j @ j.T)) for j in ws]))


# measured over the last period of 60 s, without an objective (the self-motion drifts):
# rest distance 3.09 rad, H 0.0201, w 0.0125; with each designed objective: rest distance 0.49
# (rest posture and its callback), H 0.0048 (joint limits), w 0.0376 (manipulability); worst
# image error after 5 s 0.42 px without, 0.32-0.35 px with
OBJECTIVES = {
    "rest_posture": (Redundancy.rest_posture(Q_DEFAULT), _rest_distance, -1),
    "joint_limits": (Redundancy.joint_limits(), _limit_cost, -1),
    "manipulability": (Redundancy.manipulability(link=6), _manipulability, +1),
    "callback": (
        Redundancy.callback(lambda q: np.asarray(Q_DEFAULT) - q, lambda q: -np.eye(7)),
        _rest_distance,
        -1,
    ),
}


@pytest.mark.parametrize("kind", list(OBJECTIVES))
def test_each_designed_objective_keeps_the_image_below_a_pixel_for_60_s_and_acts(seven, free_run, kind):
    objective, measure, sign = OBJECTIVES[kind]
    sc = seven.copy()
    sc.redundancy = avservo.design_redundancy(sc, objective)
    res = avservo.simulate(sc)
    assert res.t[-1] == pytest.approx(60.0)
    worst = float(res.point_errors[res.t >= 5.0].max())
    assert worst < 1.0, f"{kind}: worst point {worst:.3f} px after the transient"
    with_it, without = measure(res), measure(free_run)
    assert sign * (with_it - without) > 0.5 * abs(without), (
        f"{kind}: {with_it:.4g} against {without:.4g} without"
    )


def test_a_run_driven_into_a_singular_posture_says_so(seven, at_default):
    """A psi pushing along the null space at three times the designed speed for the whole run
    takes the arm into a posture where Jhat loses rank (at 18.9 s, 5.2 rad from q0; the step
    that fails reports a z_hat far out of range inside an RK4 stage): the DivergenceError names
    the falling conditioning and the objective. An early divergence of a too stiff loop (a rest
    posture at 100 times its designed gain, no limit) gets no such note."""
    sc = at_default.copy()
    sc.duration = 25.0
    far = avservo.design_redundancy(sc, Redundancy.rest_posture(np.asarray(sc.q0) + 50 * _null_direction(sc)))
    sc.redundancy = dataclasses.replace(far, max_speed=3 * far.max_speed)
    with pytest.raises(avservo.DivergenceError) as e:
        avservo.simulate(sc)
    assert "approaching a singular posture" in str(e.value) and "rest_posture" in e.value.cause
    assert e.value.t > 10.0
    stiff = seven.copy()
    stiff.duration = 1.0
    rest = avservo.design_redundancy(stiff, Redundancy.rest_posture(Q_DEFAULT))
    stiff.redundancy = dataclasses.replace(rest, gain=100 * rest.gain, max_speed=None)
    with pytest.raises(avservo.DivergenceError) as e:
        avservo.simulate(stiff)
    assert e.value.t < 0.1 and "singular posture" not in str(e.value)
