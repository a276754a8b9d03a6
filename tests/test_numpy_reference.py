"""The NumPy benchmark baseline (benches/numpy_reference.py) computes the same closed loop as
avservo.simulate, and its formulas are right on their own (not merely copied): M(q) from the
links' kinetic energy, the Slotine-Li identity, Mdot - 2C skew, Property 4, qdd_r (14) as the
derivative of qd_r (13) along the closed-loop flow."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

import avservo
from avservo.run.result import ARRAY_FIELDS, IMAGE_FIELDS

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benches"))
nr = pytest.importorskip("numpy_reference", reason="benches/numpy_reference.py cannot be imported")

DURATION = 0.3
RNG = np.random.default_rng(20261215)

#: Largest error allowed, relative to each array's largest magnitude.
RTOL = 1e-9


@pytest.fixture(scope="module")
def runs():
    sc = avservo.paper_scenario()
    sc.duration = DURATION
    return nr.simulate_numpy(duration=DURATION, dt=sc.dt), avservo.simulate(sc)


def relative_error(a, b) -> float:
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-300))


def _layout(key: str, a: np.ndarray) -> np.ndarray:
    """The reference's paper layout ((T, 2) images, (T,) depths) in avservo's (m = 1)."""
    if key in IMAGE_FIELDS:
        return a.reshape(len(a), 1, 2)
    return a.reshape(len(a), 1) if key in ("z", "z_hat") else a


def test_same_keys_and_shapes(runs):
    ref, rust = runs
    assert set(ref) == set(ARRAY_FIELDS) - {"s"}  # the reference does not record s
    for key, value in ref.items():
        assert _layout(key, value).shape == getattr(rust, key).shape, key
    assert len(ref["t"]) == round(DURATION / 1e-3) + 1


@pytest.mark.parametrize("key", [k for k in ARRAY_FIELDS if k != "s"])
def test_agrees_with_avservo(runs, key):
    ref, rust = runs
    err = relative_error(_layout(key, ref[key]), getattr(rust, key))
    assert err <= RTOL, f"{key}: max |numpy - avservo| / max |avservo| = {err:.3e}"


def test_scenario_numbers_are_the_papers():
    p = nr.load_params()
    truth = avservo.paper_scenario().truth()
    np.testing.assert_array_equal(p.theta_d_true, truth["theta_d"])
    np.testing.assert_array_equal(p.theta_k_true, truth["theta_k"])
    np.testing.assert_array_equal(p.theta_z_true, truth["theta_z"])
    np.testing.assert_array_equal(p.theta_k0, [320, 320, 320, 320, 0.4, 0.4])
    np.testing.assert_array_equal(p.theta_z0, [1.5, 0.4, 0.4])
    np.testing.assert_array_equal(np.diag(p.l_k), [10, 10, 10, 10, 1e-5, 1e-5])
    np.testing.assert_array_equal(np.diag(p.l_z), [1e-2, 1e-3, 1e-3])
    np.testing.assert_array_equal(p.kp, 0.3 * np.eye(2))
    np.testing.assert_array_equal(p.kv, 0.03 * np.eye(2))


# ---- the reference's formulas, checked independently of avservo ------------------------------


def first_principles_inertia(q, robot):
    """M(q) = sum over links of m Jv'Jv + Jw' I Jw, plus the armature, for an Anthropomorphic3."""
    s1, c1 = np.sin(q[0]), np.cos(q[0])
    e2, e3, w2, w3, _, _ = nr.kinematics(q, np.zeros(3))
    ez, n = np.array([0.0, 0.0, 1.0]), np.array([s1, -c1, 0.0])  # joint 1 axis, joints 2-3 axis
    _, l2, _ = robot.link_lengths
    m = np.diag(robot.armature).astype(float)
    m += robot.link1_inertia * np.outer([1, 0, 0], [1, 0, 0])
    links = [
        (e2, np.column_stack([ez, n, np.zeros(3)]), robot.com[0] * w2, 0),
        (e3, np.column_stack([ez, n, n]), l2 * w2 + robot.com[1] * w3, 1),
    ]
    for e, jw, jv, i in links:
        inertia = robot.inertia_transverse[i] * (np.eye(3) - np.outer(e, e)) + robot.inertia_axial[
            i
        ] * np.outer(e, e)
        m += robot.masses[i] * jv.T @ jv + jw.T @ inertia @ jw
    return m


def robots():
    yield avservo.Anthropomorphic3()
    yield avservo.Anthropomorphic3(
        link_lengths=[0.3, 0.7, 0.45], link1_inertia=0.8, masses=[3.0, 7.0], com=[0.2, 0.4],
        inertia_transverse=[0.05, 0.11], inertia_axial=[0.003, 0.02], armature=[0.1, 2.0, 3.0],
    )  # fmt: skip


@pytest.mark.parametrize("robot", list(robots()))
def test_inertia_matches_first_principles(robot):
    th = nr.base_parameters(robot)
    for q in RNG.uniform(-np.pi, np.pi, (20, 3)):
        np.testing.assert_allclose(
            nr.inertia(q, th), first_principles_inertia(q, robot), rtol=1e-13, atol=1e-13
        )


def potential(q, th, g=9.81):
    """Gravity potential U = g (theta_7 s2 + theta_8 s23), so that g(q) = dU/dq."""
    return g * (th[6] * np.sin(q[1]) + th[7] * np.sin(q[1] + q[2]))


def test_dynamics_identities():
    h = 1e-6
    for _ in range(20):
        th = RNG.uniform(0.1, 2.0, 10)  # any parameters: the identities are linear in theta_d
        q, qd, v, a = RNG.normal(0, 1.5, (4, 3))
        rhs = nr.inertia(q, th) @ a + nr.coriolis(q, qd, th) @ v + nr.gravity_torque(q, th, 9.81)
        np.testing.assert_allclose(nr.dynamics_regressor(q, qd, v, a, 9.81) @ th, rhs, rtol=1e-12, atol=1e-12)
        dm_fd = [(nr.inertia(q + h * ei, th) - nr.inertia(q - h * ei, th)) / (2 * h) for ei in np.eye(3)]
        np.testing.assert_allclose(nr.inertia_partials(q, th), dm_fd, atol=1e-8)
        mdot = np.einsum("ikj,i->kj", nr.inertia_partials(q, th), qd)
        skew = mdot - 2 * nr.coriolis(q, qd, th)
        np.testing.assert_allclose(skew + skew.T, 0, atol=1e-12)
        grad = [(potential(q + h * ei, th) - potential(q - h * ei, th)) / (2 * h) for ei in np.eye(3)]
        np.testing.assert_allclose(nr.gravity_torque(q, th, 9.81), grad, atol=1e-7)


def test_camera_parameterisations():
    p = nr.load_params()
    h = 1e-6
    for _ in range(20):
        q = RNG.uniform([-0.6, -0.9, 0.1], [0.6, 0.3, 1.2])
        qd = RNG.normal(0, 1, 3)
        x, xdot, z = nr.observe(p, q, qd)
        x_plus, _, _ = nr.observe(p, q + h * qd, qd)
        x_minus, _, _ = nr.observe(p, q - h * qd, qd)
        np.testing.assert_allclose(xdot, (x_plus - x_minus) / (2 * h), rtol=1e-7, atol=1e-6)
        e2, e3, w2, w3, _, _ = nr.kinematics(q, qd)
        assert np.array([1.0, -e2[0], -e3[0]]) @ p.theta_z_true == pytest.approx(z, rel=1e-14)  # (6)
        y_k = nr.kinematic_regressor(w2, w3, qd, x)
        np.testing.assert_allclose(y_k @ p.theta_k_true, z * xdot, rtol=1e-12, atol=1e-9)  # (7)
        th = p.theta_k_true * RNG.uniform(0.5, 1.5, 6)
        np.testing.assert_allclose(nr.jhat_from(w2, w3, x, th) @ qd, y_k @ th, rtol=1e-12, atol=1e-9)  # (8)


def test_qdd_r_is_the_derivative_of_qd_r_along_the_flow(runs):
    """qdd_r vs a central difference of qd_r(t, state) along the closed-loop vector field f:
    (qd_r(t + h, s + h f) - qd_r(t - h, s - h f)) / 2h is the derivative along the flow to O(h^2)."""
    ref, _ = runs
    p = nr.load_params()
    h = 1e-6

    def qd_r(t, state):
        x, xdot, _ = nr.observe(p, state[nr.Q], state[nr.QD])
        return nr.controller(
            p, t, state[nr.Q], state[nr.QD], x, xdot, state[nr.TD], state[nr.TK], state[nr.TZ]
        )

    for k in [0, 20, 100, 299]:
        t = ref["t"][k]
        state = np.concatenate(
            [ref["q"][k], ref["qd"][k], ref["theta_d"][k], ref["theta_k"][k], ref["theta_z"][k]]
        )
        assert np.all(state[nr.TZ] > p.tz_min) and np.all(state[nr.TZ] < p.tz_max)  # no projection active
        f, _ = nr.closed_loop(p, t, state)
        fd = (qd_r(t + h, state + h * f)["qd_r"] - qd_r(t - h, state - h * f)["qd_r"]) / (2 * h)
        qdd_r = qd_r(t, state)["qdd_r"]
        np.testing.assert_allclose(qdd_r, fd, rtol=0, atol=1e-6 * (np.abs(qdd_r).max() + 1e-3))
