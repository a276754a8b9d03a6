"""The standalone controller drives a plant it does not own: here a NumPy plant integrated in
the test, with the torque held over each control period (zero-order hold).

The period is 0.5 ms: with the paper's gains the velocity feedback (1/z_hat) Jhat' Kv J / z has
a time constant of about 1 ms on this arm, and the sampled loop with a 1 ms hold is unstable
(it diverges within 15 ms); 2 kHz is stable. The continuous-time simulation is unaffected."""

from __future__ import annotations

import copy
import dataclasses
import tracemalloc

import numpy as np
import pytest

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


# --- the call path: arrays straight into the core, the same results and errors in every form


def _state(name):
    """A controller of the scenario and a measurement of its first recorded state."""
    sc = avservo.paper_scenario() if name == "paper" else avservo.scenario(name)
    sc.duration = 0.002
    res = avservo.simulate(sc, check_stiffness=False)
    meas = (np.asarray(res.q[1]), np.asarray(res.qd[1]), np.asarray(res.x[1]), np.asarray(res.xdot[1]))
    return sc, meas


def _same(a, b):
    for f in dataclasses.fields(avservo.ControlOutput):
        np.testing.assert_array_equal(getattr(a, f.name), getattr(b, f.name), err_msg=f.name)


def test_the_outputs_cross_in_the_order_of_the_fields():
    names = tuple(f.name for f in dataclasses.fields(avservo.ControlOutput))
    assert names == avservo._core.CONTROL_OUTPUT_FIELDS


@pytest.mark.parametrize("name", ["paper", "ur5-triangle"])
def test_every_accepted_form_gives_the_same_bits(name):
    """float64 arrays go to the core as they are; lists, integer arrays, strided views, 2m or
    (m, 2) images and int or numpy times are converted first: the same evaluation."""
    sc, (q, qd, x, xdot) = _state(name)
    ctl = avservo.AdaptiveController(sc)
    est = ctl.estimates
    th = (est["theta_d"], est["theta_k"], est["theta_z"])
    flat = x.reshape(-1)
    ref = ctl.evaluate(0.0, q, qd, flat, xdot.reshape(-1), *th)
    strided = np.empty((len(q), 2))
    strided[:, 0] = q
    backwards = xdot.reshape(-1)[::-1].copy()  # read backwards: xdot
    forms = [
        (0, q.tolist(), tuple(qd), x, xdot, *(v.tolist() for v in th)),  # lists, int t
        (np.float64(0.0), strided[:, 0], qd, x.reshape(-1, 2), xdot, *th),  # a strided view
        (0.0, q, qd, np.asfortranarray(x.reshape(-1, 2)), backwards[::-1], *th),  # F order, stride < 0
        (np.int32(0), q, np.zeros(len(q), dtype=int) + qd.astype(int), flat, xdot, *th),
    ]
    for args in forms[:3]:
        _same(ctl.evaluate(*args), ref)
    ints = ctl.evaluate(*forms[3])
    want = ctl.evaluate(0.0, q, qd.astype(int).astype(float), flat, xdot, *th)
    _same(ints, want)
    if name == "paper":
        assert isinstance(ref.z_hat, float) and ref.x_d.shape == (2,)
    else:
        m = len(sc.points)
        assert ref.z_hat.shape == (m,) and ref.x_d.shape == (m, 2)


@pytest.mark.parametrize("name", ["paper", "ur5-triangle"])
def test_a_bad_array_gets_the_error_of_the_conversion(name):
    """The core refuses a float64 array with a NaN or of the wrong shape by handing it to the
    package's conversion: the ConfigError names the argument and its form, as for a list."""
    sc, (q, qd, x, xdot) = _state(name)
    ctl = avservo.AdaptiveController(sc)
    before = {k: v.copy() for k, v in ctl.estimates.items()}
    nan_q = q.copy()
    nan_q[1] = np.nan
    for args, field in [
        ((0.0, nan_q, qd, x, xdot, 1e-3), "q"),
        ((0.0, q, qd[:-1], x, xdot, 1e-3), "qd"),
        ((0.0, q, qd, x.reshape(-1)[:-1], xdot, 1e-3), "x"),
        ((0.0, q, qd, x, xdot.reshape(-1)[:, None], 1e-3), "xdot"),
        ((np.inf, q, qd, x, xdot, 1e-3), "t"),
        ((0.0, q, qd, x, xdot, -1e-3), "dt"),
        ((0.0, q, qd, x, xdot, True), "dt"),
    ]:
        with pytest.raises(avservo.ConfigError) as fast:
            ctl.step(*args)
        listed = [a.tolist() if isinstance(a, np.ndarray) else a for a in args]
        with pytest.raises(avservo.ConfigError) as slow:
            ctl.step(*listed)
        assert fast.value.field == field, fast.value
        assert str(fast.value).split(", got")[0] == str(slow.value).split(", got")[0]
    for k, v in ctl.estimates.items():
        np.testing.assert_array_equal(v, before[k])


@pytest.mark.parametrize("name", ["paper", "ur5-triangle"])
def test_step_into_writes_what_step_returns(name):
    sc, (q, qd, x, xdot) = _state(name)
    a, b = avservo.AdaptiveController(sc), avservo.AdaptiveController(sc)
    out = b.new_output()
    arrays = {f.name: getattr(out, f.name) for f in dataclasses.fields(out)}
    for k in range(3):
        t = 1e-3 * k
        want = a.step(t, q, qd, x, xdot, 1e-3)
        assert b.step_into(out, t, q, qd, x, xdot, 1e-3) is None
        _same(out, want)
        for key, v in a.estimates.items():
            np.testing.assert_array_equal(b.estimates[key], v)
    for key, arr in arrays.items():
        if isinstance(arr, np.ndarray):
            assert getattr(out, key) is arr, key  # written in place
    b.step_into(out, 0.0, q.tolist(), qd, x.tolist(), xdot, 1e-3)  # converted first, then written
    _same(out, a.step(0.0, q, qd, x, xdot, 1e-3))


@pytest.mark.parametrize("name", ["paper", "ur5-triangle"])
def test_step_into_refuses_an_output_it_cannot_write_before_stepping(name):
    sc, (q, qd, x, xdot) = _state(name)
    ctl = avservo.AdaptiveController(sc)
    before = {k: v.copy() for k, v in ctl.estimates.items()}
    ro = ctl.new_output()
    ro.s.flags.writeable = False
    shared = ctl.new_output()
    shared.qdd_r = shared.qd_r
    strided = np.zeros((*ctl.new_output().dx.shape, 2))[..., 0]  # the right shape, not contiguous
    listed = [0.0] * len(before["theta_k"])
    bad = [
        (dataclasses.replace(ctl.new_output(), u=np.zeros(len(q) + 1)), "out.u"),
        (dataclasses.replace(ctl.new_output(), dx=strided), "out.dx"),
        (dataclasses.replace(ctl.new_output(), theta_k_rate=listed), "out.theta_k_rate"),
        (ro, "out.s"),
        (shared, "out.qdd_r"),
        (object(), "out.u"),
    ]
    for out, field in bad:
        keep = copy.deepcopy(vars(out)) if hasattr(out, "__dict__") else None
        with pytest.raises(avservo.ConfigError) as e:
            ctl.step_into(out, 0.0, q, qd, x, xdot, 1e-3)
        assert e.value.field == field, e.value
        if keep is not None:
            _same(out, avservo.ControlOutput(**keep))
    with pytest.raises(avservo.ConfigError, match="xdot"):
        ctl.step_into(ctl.new_output(), 0.0, q, qd, x, xdot.reshape(-1)[:1], 1e-3)
    for k, v in ctl.estimates.items():
        np.testing.assert_array_equal(v, before[k])


def test_step_into_makes_no_array():
    """With the arrays of one output, a call makes no array (tracemalloc sees NumPy's arrays
    and their buffers); ``step`` makes its eleven at every call."""
    sc, (q, qd, x, xdot) = _state("ur5-triangle")
    ctl = avservo.AdaptiveController(sc)
    out = ctl.new_output()

    def peak(call):
        call()  # warm
        tracemalloc.start()
        try:
            base = tracemalloc.get_traced_memory()[0]
            for _ in range(200):
                call()
            return tracemalloc.get_traced_memory()[1] - base
        finally:
            tracemalloc.stop()

    noop = peak(lambda: None)  # the loop and the measurement's own bytes
    into = peak(lambda: ctl.step_into(out, 0.0, q, qd, x, xdot, 1e-9))
    step = peak(lambda: ctl.step(0.0, q, qd, x, xdot, 1e-9))
    assert into - noop < 64, (into, noop)  # less than one array (its object alone is ~100 B)
    assert step - noop > 11 * 100, (step, noop)
