"""The standalone controller drives a plant it does not own: here a NumPy plant integrated in
the test, with the torque held over each control period (zero-order hold).

The period is 0.5 ms: with the paper's gains the velocity feedback (1/z_hat) Jhat' Kv J / z has
a time constant of about 1 ms on this arm, and the sampled loop with a 1 ms hold is unstable
(it diverges within 15 ms); 2 kHz is stable. The continuous-time simulation is unaffected."""

from __future__ import annotations

import numpy as np

import avservo


def test_standalone_controller_tracks_on_an_external_plant():
    sc = avservo.paper_scenario()
    robot, cam = sc.robot, sc.camera
    ctl = avservo.AdaptiveController(sc)

    def measure(q, qd):
        r = robot.forward_kinematics(q)
        return cam.project(r), cam.image_velocity(r, robot.jacobian(q) @ qd)

    def accel(q, qd, u):
        return np.linalg.solve(robot.inertia(q), u - robot.coriolis(q, qd) @ qd - robot.gravity(q))

    q, qd = np.array(sc.q0), np.array(sc.qd0)
    dt, sub = 5e-4, 2
    h = dt / sub
    errors = []
    for k in range(3000):
        t = k * dt
        x, xdot = measure(q, qd)
        out = ctl.step(t, q, qd, x, xdot, dt)
        errors.append(np.linalg.norm(out.dx))
        u = out.u
        for _ in range(sub):  # RK4 of the plant under the held torque
            k1q, k1v = qd, accel(q, qd, u)
            k2q, k2v = qd + 0.5 * h * k1v, accel(q + 0.5 * h * k1q, qd + 0.5 * h * k1v, u)
            k3q, k3v = qd + 0.5 * h * k2v, accel(q + 0.5 * h * k2q, qd + 0.5 * h * k2v, u)
            k4q, k4v = qd + h * k3v, accel(q + h * k3q, qd + h * k3v, u)
            q = q + h / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
            qd = qd + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
    errors = np.array(errors)
    assert errors[0] > 40
    assert errors[2000:].max() < 1.5, errors[2000:].max()  # t >= 1 s
    est = ctl.estimates
    lo, hi = sc.theta_z_bounds
    assert np.all(est["theta_z"] >= lo) and np.all(est["theta_z"] <= hi)
    assert not np.array_equal(est["theta_k"], sc.estimate.theta_k())  # it adapted


def test_evaluate_is_pure_and_matches_the_simulation(paper_result):
    r = paper_result
    ctl = avservo.AdaptiveController(r.scenario)
    before = ctl.estimates
    k = 1234
    args = (r.t[k], r.q[k], r.qd[k], r.x[k, 0], r.xdot[k, 0], r.theta_d[k], r.theta_k[k], r.theta_z[k])
    a, b = ctl.evaluate(*args), ctl.evaluate(*args)
    np.testing.assert_array_equal(a.u, b.u)
    np.testing.assert_array_equal(a.u, r.u[k])
    for key, v in ctl.estimates.items():
        np.testing.assert_array_equal(v, before[key])
    np.testing.assert_array_equal(a.x_d, r.x_d[k, 0])
