"""Formulas checked through the Python API: Property 3 and 4 identities at random states,
M symmetric positive definite, Mdot - 2C skew, Jacobians and image velocity against finite
differences, and qdd_r (14) against a finite difference along the closed-loop flow."""

from __future__ import annotations

import numpy as np
import pytest

import avservo

RNG = np.random.default_rng(20261214)


def robots():
    yield avservo.Anthropomorphic3()
    # unequal parameters, so that coincidences of the paper's symmetric values cannot hide a bug
    yield avservo.Anthropomorphic3(
        link_lengths=[0.3, 0.7, 0.45], link1_inertia=0.8, masses=[3.0, 7.0], com=[0.2, 0.4],
        inertia_transverse=[0.05, 0.11], inertia_axial=[0.003, 0.02], armature=[0.1, 2.0, 3.0],
        gravity_acceleration=9.7,
    )  # fmt: skip


def states(n=25):
    for _ in range(n):
        yield (RNG.uniform(-np.pi, np.pi, 3), RNG.normal(0, 2, 3), RNG.normal(0, 2, 3), RNG.normal(0, 5, 3))


@pytest.mark.parametrize("robot", list(robots()))
def test_dynamics_regressor_identity(robot):
    th = robot.base_parameters()
    for q, qd, v, a in states():
        y = robot.dynamics_regressor(q, qd, v, a)
        assert y.shape == (3, 10)
        rhs = robot.inertia(q) @ a + robot.coriolis(q, qd) @ v + robot.gravity(q)
        np.testing.assert_allclose(y @ th, rhs, rtol=1e-12, atol=1e-12 * (1 + np.abs(rhs).max()))


@pytest.mark.parametrize("robot", list(robots()))
def test_inertia_spd_and_skew_property(robot):
    h = 1e-6
    for q, qd, _, _ in states():
        m = robot.inertia(q)
        np.testing.assert_array_equal(m, m.T)
        assert np.linalg.eigvalsh(m).min() > 0
        mdot = (robot.inertia(q + h * qd) - robot.inertia(q - h * qd)) / (2 * h)
        n = mdot - 2 * robot.coriolis(q, qd)
        scale = np.abs(mdot).max() + 1e-9
        np.testing.assert_allclose(n + n.T, 0, atol=1e-7 * scale)


@pytest.mark.parametrize("robot", list(robots()))
def test_jacobian_against_finite_differences(robot):
    h = 1e-6
    for q, _, _, _ in states(10):
        j = robot.jacobian(q)
        fd = np.column_stack(
            [(robot.forward_kinematics(q + h * e) - robot.forward_kinematics(q - h * e)) / (2 * h)
             for e in np.eye(3)]
        )  # fmt: skip
        np.testing.assert_allclose(j, fd, atol=1e-8)


def test_forward_kinematics_formula():
    r = avservo.Anthropomorphic3(link_lengths=[0.3, 0.7, 0.45])
    for q, _, _, _ in states(10):
        c1, s1 = np.cos(q[0]), np.sin(q[0])
        rho = 0.7 * np.cos(q[1]) + 0.45 * np.cos(q[1] + q[2])
        expected = [c1 * rho, s1 * rho, 0.3 + 0.7 * np.sin(q[1]) + 0.45 * np.sin(q[1] + q[2])]
        np.testing.assert_allclose(r.forward_kinematics(q), expected, rtol=0, atol=1e-15)


def camera_setups():
    yield avservo.Anthropomorphic3(), avservo.Camera()
    yield (avservo.Anthropomorphic3(link_lengths=[0.3, 0.7, 0.45]),
           avservo.Camera(distance=2.5, alpha_x=950.0, alpha_y=1040.0, height=0.1))  # fmt: skip


@pytest.mark.parametrize("setup", list(camera_setups()))
def test_property_4_identities(setup):
    robot, cam = setup
    _, l2, l3 = robot.link_lengths
    theta_z = np.array([cam.distance, l2, l3])
    theta_k = np.array([cam.alpha_x * l2, cam.alpha_x * l3, cam.alpha_y * l2, cam.alpha_y * l3, l2, l3])
    for _ in range(25):
        q = RNG.uniform([-0.6, -0.9, 0.1], [0.6, 0.3, 1.2])
        qd = RNG.normal(0, 1, 3)
        r = robot.forward_kinematics(q)
        x = cam.project(r)
        z = cam.depth(r)
        xdot = cam.image_velocity(r, robot.jacobian(q) @ qd)
        yz, yk, jh = avservo.camera_regressors(q, qd, x, theta_k)
        assert yz @ theta_z == pytest.approx(z, rel=1e-14)  # (6)
        np.testing.assert_allclose(yk @ theta_k, z * xdot, rtol=1e-12, atol=1e-9)  # (7)
        # Jhat qd = Y_k theta_k_hat for any theta_k_hat (8)
        th_hat = theta_k * RNG.uniform(0.5, 1.5, 6)
        _, _, jh_hat = avservo.camera_regressors(q, qd, x, th_hat)
        np.testing.assert_allclose(jh_hat @ qd, yk @ th_hat, rtol=1e-12, atol=1e-9)
        # with the true parameters Jhat is the true J = z dx/dq
        np.testing.assert_allclose(jh @ qd / z, xdot, rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("setup", list(camera_setups()))
def test_image_velocity_against_finite_differences(setup):
    robot, cam = setup
    h = 1e-6
    for _ in range(10):
        q = RNG.uniform([-0.6, -0.9, 0.1], [0.6, 0.3, 1.2])
        qd = RNG.normal(0, 1, 3)
        xdot = cam.image_velocity(robot.forward_kinematics(q), robot.jacobian(q) @ qd)
        fd = (
            cam.project(robot.forward_kinematics(q + h * qd))
            - cam.project(robot.forward_kinematics(q - h * qd))
        ) / (2 * h)
        np.testing.assert_allclose(xdot, fd, rtol=1e-7, atol=1e-6)


def test_recorded_image_velocity_is_the_derivative_of_the_recorded_path(paper_result):
    r = paper_result
    fd = (r.x[2:] - r.x[:-2]) / (2 * (r.t[1] - r.t[0]))
    # compare away from t = 0 (the run starts at rest with a torque step)
    k = slice(50, None)
    np.testing.assert_allclose(r.xdot[1:-1][k], fd[k], rtol=0, atol=2e-3 * np.abs(r.xdot).max())


def test_qdd_r_is_the_exact_derivative_of_qd_r_along_the_flow(paper_result):
    """qdd_r from the controller vs a central difference of qd_r along the recorded closed loop.

    The recorded states at t_k +- dt lie on the closed-loop flow (RK4, error O(dt^5) per step),
    so the central difference has error O(dt^2) relative to the exact derivative."""
    r = paper_result
    sc = r.scenario
    ctl = avservo.AdaptiveController(sc)
    lo, hi = (np.array(b) for b in sc.theta_z_bounds)
    dt = r.t[1] - r.t[0]

    def qd_r(k):
        return ctl.evaluate(
            r.t[k], r.q[k], r.qd[k], r.x[k, 0], r.xdot[k, 0], r.theta_d[k], r.theta_k[k], r.theta_z[k]
        )

    checked = 0
    for k in [200, 700, 1500, 4000, 9000, 15000]:
        assert np.all(r.theta_z[k - 1 : k + 2] > lo) and np.all(r.theta_z[k - 1 : k + 2] < hi)
        out = qd_r(k)
        fd = (qd_r(k + 1).qd_r - qd_r(k - 1).qd_r) / (2 * dt)
        scale = np.abs(out.qdd_r).max() + 1e-3
        np.testing.assert_allclose(out.qdd_r, fd, rtol=0, atol=1e-4 * scale)
        # and the identity (17): (1/z_hat) Jhat s = (1/z_hat) Jhat qd - xd_r
        checked += 1
    assert checked == 6


def test_identity_17_and_sliding_vector(paper_result):
    r = paper_result
    sc = r.scenario
    ctl = avservo.AdaptiveController(sc)
    for k in [0, 100, 3000, 12000]:
        out = ctl.evaluate(
            r.t[k], r.q[k], r.qd[k], r.x[k, 0], r.xdot[k, 0], r.theta_d[k], r.theta_k[k], r.theta_z[k]
        )
        _, _, jh = avservo.camera_regressors(r.q[k], r.qd[k], r.x[k, 0], r.theta_k[k])
        np.testing.assert_allclose(out.s, r.qd[k] - out.qd_r, rtol=1e-14, atol=1e-14)
        xd_r = r.xd_d[k, 0] - sc.gains.alpha * (r.x[k, 0] - r.x_d[k, 0])  # (9)
        np.testing.assert_allclose(jh @ out.s / out.z_hat, jh @ r.qd[k] / out.z_hat - xd_r, atol=1e-9)
        np.testing.assert_allclose(jh @ out.qd_r, out.z_hat * xd_r, rtol=1e-10, atol=1e-9)  # (13)
        assert out.z_hat == pytest.approx(r.z_hat[k], rel=1e-14)
        np.testing.assert_allclose(out.u, r.u[k], rtol=1e-13, atol=1e-10)
