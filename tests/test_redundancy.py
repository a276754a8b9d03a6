"""The null-space objective psi of (36) on a redundant arm: ``Redundancy.max_speed`` (the soft
limit of the null-space motion, in the core) and :func:`avservo.design_redundancy` (its gain and
limit designed so that the motion's leak into the image stays inside the margin).

The arm: a 7-joint anthropomorphic arm (``random_arm(0, "anthropomorphic")``, iiwa/Panda-like)
with three points, one on the elbow link and two on the flange, so that the null space (one
direction, 2m = 6 < n = 7) depends on the uncertain point offsets and camera: the controller's
null-space motion moves the true points (the leak). q0 is the default posture moved 0.6 rad
along that direction, so that every objective has something to do."""

from __future__ import annotations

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


def _null_term(sc: avservo.Scenario, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """(I - Jhat^+ Jhat) psi as the controller applies it at (q, qd), the true image, the initial
    estimates: qd_r with the scenario's objective minus qd_r without."""
    free = sc.copy()
    free.redundancy = Redundancy()
    x = sc.camera.project(np.array([sc.robot.point(q, p.link, p.offset) for p in sc.points])).reshape(-1)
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
