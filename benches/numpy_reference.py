"""A plain NumPy implementation of the paper scenario, as a benchmarking baseline for avservo.

The same closed loop as ``avservo.simulate(avservo.paper_scenario())``: the 3-DOF arm and fixed
pinhole camera of ``shared/specs/paper-scenario.md``, the adaptive visual tracker of Section III
of the paper (qd_r (13) with psi = 0, its exact derivative qdd_r (14), control law (20),
adaptation laws (21)-(23) with the projection (24)), integrated by classical RK4 with the
controller evaluated at every stage and theta_z_hat clipped into its bounds after each step.
It is written the way one would in a research script: a per-step Python loop over small NumPy
arrays, one function per formula. The scenario's numbers are read from
``avservo.paper_scenario()``, so that both implementations always run the same case.

    python benches/numpy_reference.py [--duration 2.0] [--repeat 3]

prints the wall time per simulated RK4 step of this implementation and of ``avservo.simulate``.
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import dataclass

import numpy as np

import avservo

# --------------------------------------------------------------------------------------------
# Scenario
# --------------------------------------------------------------------------------------------


def _gain(value, n: int) -> np.ndarray:
    """A gain given as a scalar (times I), a vector of diagonal entries or a full matrix."""
    a = np.asarray(value, dtype=float)
    if a.ndim == 0:
        return float(a) * np.eye(n)
    if a.ndim == 1:
        return np.diag(a)
    return a.copy()


@dataclass
class Params:
    """Every number the closed loop needs. The plant's truth (robot, camera) is used only by the
    plant and by the Lyapunov function; the controller sees only the gains, bounds and path."""

    # true robot
    lengths: np.ndarray  # l1, l2, l3
    theta_d_true: np.ndarray  # the 10 base parameters
    gravity: float
    # true camera
    distance: float
    height: float
    alpha_x: float
    alpha_y: float
    # controller
    gravity_hat: float
    kp: np.ndarray
    kv: np.ndarray
    alpha: float
    l_d: np.ndarray
    l_k: np.ndarray
    l_z: np.ndarray
    tz_min: np.ndarray
    tz_max: np.ndarray
    center: np.ndarray
    radius: float
    omega: float
    phase: float
    # initial state
    q0: np.ndarray
    qd0: np.ndarray
    theta_d0: np.ndarray
    theta_k0: np.ndarray
    theta_z0: np.ndarray

    def __post_init__(self):
        # the Lyapunov function's weights, inverted once
        self.l_d_inv = np.linalg.inv(self.l_d)
        self.l_k_inv = np.linalg.inv(self.l_k)
        self.l_z_inv = np.linalg.inv(self.l_z)

    @property
    def theta_k_true(self) -> np.ndarray:
        _, l2, l3 = self.lengths
        ax, ay = self.alpha_x, self.alpha_y
        return np.array([ax * l2, ax * l3, ay * l2, ay * l3, l2, l3])

    @property
    def theta_z_true(self) -> np.ndarray:
        _, l2, l3 = self.lengths
        return np.array([self.distance, l2, l3])


def base_parameters(robot) -> np.ndarray:
    """theta_d = [I1 + arm1, I_a2, I_a3, I_t2 + m2 c2^2 + m3 l2^2, I_t3 + m3 c3^2, m3 l2 c3,
    m2 c2 + m3 l2, m3 c3, arm2, arm3] of an avservo.Anthropomorphic3."""
    _, l2, _ = robot.link_lengths
    m2, m3 = robot.masses
    c2, c3 = robot.com
    it2, it3 = robot.inertia_transverse
    ia2, ia3 = robot.inertia_axial
    a1, a2, a3 = robot.armature
    return np.array(
        [
            robot.link1_inertia + a1,
            ia2,
            ia3,
            it2 + m2 * c2**2 + m3 * l2**2,
            it3 + m3 * c3**2,
            m3 * l2 * c3,
            m2 * c2 + m3 * l2,
            m3 * c3,
            a2,
            a3,
        ]
    )


def load_params(scenario=None) -> Params:
    """The numbers of an avservo.Scenario (default: the paper scenario)."""
    sc = avservo.paper_scenario() if scenario is None else scenario
    est, g, cam, tr = sc.estimate, sc.gains, sc.camera, sc.trajectory
    lo, hi = sc.theta_z_bounds
    return Params(
        lengths=np.array(sc.robot.link_lengths, dtype=float),
        theta_d_true=base_parameters(sc.robot),
        gravity=float(sc.robot.gravity_acceleration),
        distance=float(cam.distance),
        height=float(cam.height),
        alpha_x=float(cam.alpha_x),
        alpha_y=float(cam.alpha_y),
        gravity_hat=float(est.gravity_acceleration),
        kp=_gain(g.kp, 2),
        kv=_gain(g.kv, 2),
        alpha=float(g.alpha),
        l_d=_gain(g.l_d, 10),
        l_k=_gain(g.l_k, 6),
        l_z=_gain(g.l_z, 3),
        tz_min=np.array(lo, dtype=float),
        tz_max=np.array(hi, dtype=float),
        center=np.array(tr.center, dtype=float),
        radius=float(tr.radius),
        omega=float(tr.omega),
        phase=float(tr.phase),
        q0=np.array(sc.q0, dtype=float),
        qd0=np.array(sc.qd0, dtype=float),
        theta_d0=np.array(est.theta_d, dtype=float),
        theta_k0=est.theta_k(),
        theta_z0=est.theta_z(),
    )


# --------------------------------------------------------------------------------------------
# Robot: kinematic structure, dynamics, Slotine-Li regressor
# --------------------------------------------------------------------------------------------


def direction(q1, phi, q1d, phid):
    """Unit link direction e = [c1 c_phi, s1 c_phi, s_phi], its partials in q1 and phi, and the
    time derivatives of those partials for the rates (q1d, phid)."""
    s1, c1 = math.sin(q1), math.cos(q1)
    sp, cp = math.sin(phi), math.cos(phi)
    e = np.array([c1 * cp, s1 * cp, sp])
    de_dq1 = np.array([-s1 * cp, c1 * cp, 0.0])
    de_dphi = np.array([-c1 * sp, -s1 * sp, cp])
    de_dq1_dot = np.array([-c1 * cp * q1d + s1 * sp * phid, -s1 * cp * q1d - c1 * sp * phid, 0.0])
    de_dphi_dot = np.array([s1 * sp * q1d - c1 * cp * phid, -c1 * sp * q1d - s1 * cp * phid, -sp * phid])
    return e, de_dq1, de_dphi, de_dq1_dot, de_dphi_dot


def kinematics(q, qd):
    """Directions e2, e3 of links 2 and 3, their Jacobians W_j = de_j/dq (rdot = l2 W2 qd +
    l3 W3 qd) and the time derivatives Wdot_j along qd."""
    e2, a2, b2, ad2, bd2 = direction(q[0], q[1], qd[0], qd[1])
    e3, a3, b3, ad3, bd3 = direction(q[0], q[1] + q[2], qd[0], qd[1] + qd[2])
    zero = np.zeros(3)
    w2 = np.array([a2, b2, zero]).T  # columns: d/dq1, d/dq2, d/dq3
    w3 = np.array([a3, b3, b3]).T
    w2_dot = np.array([ad2, bd2, zero]).T
    w3_dot = np.array([ad3, bd3, bd3]).T
    return e2, e3, w2, w3, w2_dot, w3_dot


def forward_kinematics(q, lengths):
    """Feature point (tip of link 3) in the base frame, and the manipulator Jacobian."""
    e2, e3, w2, w3, _, _ = kinematics(q, np.zeros(3))
    l1, l2, l3 = lengths
    r = np.array([0.0, 0.0, l1]) + l2 * e2 + l3 * e3
    jac = l2 * w2 + l3 * w3
    return r, jac


def inertia(q, th):
    """M(q) from the base parameters (armature included)."""
    s2, c2 = math.sin(q[1]), math.cos(q[1])
    s23, c23 = math.sin(q[1] + q[2]), math.cos(q[1] + q[2])
    c3 = math.cos(q[2])
    m11 = th[0] + th[1] * s2**2 + th[2] * s23**2 + th[3] * c2**2 + th[4] * c23**2 + 2 * th[5] * c2 * c23
    m22 = th[3] + th[4] + 2 * th[5] * c3 + th[8]
    m23 = th[4] + th[5] * c3
    m33 = th[4] + th[9]
    return np.array([[m11, 0.0, 0.0], [0.0, m22, m23], [0.0, m23, m33]])


def inertia_partials(q, th):
    """dM/dq_i, i = 1..3, stacked as an array of shape (3, 3, 3) (M does not depend on q1)."""
    s2_2 = math.sin(2 * q[1])
    s23_2 = math.sin(2 * (q[1] + q[2]))
    s223 = math.sin(2 * q[1] + q[2])
    c2, s23, s3 = math.cos(q[1]), math.sin(q[1] + q[2]), math.sin(q[2])
    d2 = (th[1] - th[3]) * s2_2 + (th[2] - th[4]) * s23_2 - 2 * th[5] * s223
    d3 = (th[2] - th[4]) * s23_2 - 2 * th[5] * c2 * s23
    f = -th[5] * s3
    dm = np.zeros((3, 3, 3))
    dm[1, 0, 0] = d2
    dm[2] = [[d3, 0.0, 0.0], [0.0, 2 * f, f], [0.0, f, 0.0]]
    return dm


def coriolis(q, qd, th):
    """Christoffel Coriolis matrix: C_kj = 1/2 sum_i (dM_kj/dq_i + dM_ki/dq_j - dM_ij/dq_k) qd_i."""
    dm = inertia_partials(q, th)  # dm[i, k, j] = dM_kj / dq_i
    christoffel = dm + dm.transpose(2, 1, 0) - dm.transpose(1, 0, 2)  # indexed [i, k, j]
    return 0.5 * np.einsum("ikj,i->kj", christoffel, qd)


def gravity_torque(q, th, g):
    c2, c23 = math.cos(q[1]), math.cos(q[1] + q[2])
    return np.array([0.0, g * (th[6] * c2 + th[7] * c23), g * th[7] * c23])


def dynamics_regressor(q, qd, v, a, g):
    """Slotine-Li regressor: Y_d(q, qd, v, a) theta_d = M(q) a + C(q, qd) v + g(q), 3 x 10."""
    s2, c2 = math.sin(q[1]), math.cos(q[1])
    q23 = q[1] + q[2]
    s23, c23 = math.sin(q23), math.cos(q23)
    s3, c3 = math.sin(q[2]), math.cos(q[2])
    s2_2, s23_2, s223 = math.sin(2 * q[1]), math.sin(2 * q23), math.sin(q[1] + q23)
    qd1, qd2, qd3 = qd
    v1, v2, v3 = v
    a1, a2, a3 = a
    # Row 1: M11 a1 + 1/2 (D2 qd2 + D3 qd3) v1 + 1/2 qd1 (D2 v2 + D3 v3), D_i = dM11/dq_i
    p2 = qd2 * v1 + qd1 * v2
    p23 = (qd2 + qd3) * v1 + qd1 * (v2 + v3)
    p3 = qd3 * v1 + qd1 * v3
    w11 = qd1 * v1
    y = np.zeros((3, 10))
    y[0, :6] = [
        a1,
        s2**2 * a1 + 0.5 * s2_2 * p2,
        s23**2 * a1 + 0.5 * s23_2 * p23,
        c2**2 * a1 - 0.5 * s2_2 * p2,
        c23**2 * a1 - 0.5 * s23_2 * p23,
        2 * c2 * c23 * a1 - s223 * p2 - c2 * s23 * p3,
    ]
    y[1, 1:9] = [
        -0.5 * s2_2 * w11,
        -0.5 * s23_2 * w11,
        a2 + 0.5 * s2_2 * w11,
        a2 + a3 + 0.5 * s23_2 * w11,
        2 * c3 * a2 + c3 * a3 + s223 * w11 - s3 * qd3 * v2 - s3 * (qd2 + qd3) * v3,
        g * c2,
        g * c23,
        a2,
    ]
    y[2, 2] = -0.5 * s23_2 * w11
    y[2, 4] = a2 + a3 + 0.5 * s23_2 * w11
    y[2, 5] = c3 * a2 + c2 * s23 * w11 + s3 * qd2 * v2
    y[2, 7] = g * c23
    y[2, 9] = a3
    return y


def plant_acceleration(p: Params, q, qd, u):
    """Forward dynamics (1): qdd = M^-1 (u - C qd - g)."""
    th = p.theta_d_true
    rhs = u - coriolis(q, qd, th) @ qd - gravity_torque(q, th, p.gravity)
    return np.linalg.solve(inertia(q, th), rhs)


# --------------------------------------------------------------------------------------------
# Camera: measurement and the parameterisations of Property 4
# --------------------------------------------------------------------------------------------


def observe(p: Params, q, qd):
    """Image point x, true image velocity xdot (4) and true depth z at (q, qd)."""
    r, jac = forward_kinematics(q, p.lengths)
    rdot = jac @ qd
    z = p.distance - r[0]
    x = np.array([p.alpha_x * r[1] / z, p.alpha_y * (p.height - r[2]) / z])
    xdot = np.array([p.alpha_x * rdot[1] + x[0] * rdot[0], -p.alpha_y * rdot[2] + x[1] * rdot[0]]) / z
    return x, xdot, z


def jhat_from(w2, w3, x, th):
    """The 2x3 matrix with Jhat qd = Y_k(q, qd, x) th, for direction Jacobians w2, w3."""
    b = w2[0] * th[4] + w3[0] * th[5]
    row_u = w2[1] * th[0] + w3[1] * th[1] + b * x[0]
    row_v = -(w2[2] * th[2] + w3[2] * th[3]) + b * x[1]
    return np.array([row_u, row_v])


def kinematic_regressor(w2, w3, qd, x):
    """Y_k(q, qd, x) of (7): z xdot = Y_k theta_k, 2 x 6."""
    r2, r3 = w2 @ qd, w3 @ qd
    u, v = x
    return np.array(
        [
            [r2[1], r3[1], 0.0, 0.0, u * r2[0], u * r3[0]],
            [0.0, 0.0, -r2[2], -r3[2], v * r2[0], v * r3[0]],
        ]
    )


# --------------------------------------------------------------------------------------------
# Controller: (9), (10), (13), (14), (20)-(24)
# --------------------------------------------------------------------------------------------


def desired(p: Params, t):
    """x_d, its velocity and acceleration on the circle."""
    s, c = math.sin(p.omega * t + p.phase), math.cos(p.omega * t + p.phase)
    r, w = p.radius, p.omega
    return (
        p.center + r * np.array([s, c]),
        r * w * np.array([c, -s]),
        -r * w * w * np.array([s, c]),
    )


def project_rate(p: Params, theta_z, rate):
    """Projection (24): zero a rate that pushes an estimate sitting on a bound further out."""
    blocked = ((theta_z >= p.tz_max) & (rate >= 0)) | ((theta_z <= p.tz_min) & (rate <= 0))
    return np.where(blocked, 0.0, rate)


def controller(p: Params, t, q, qd, x, xdot, theta_d, theta_k, theta_z):
    """Torque (20) and estimate rates (21)-(24) from the measurements and the estimates."""
    x_d, xd_d, xdd_d = desired(p, t)
    dx = x - x_d
    dxd = xdot - xd_d
    e = p.kv @ dxd + p.kp @ dx  # Kv dxdot + Kp dx, shared by (20), (22), (23)
    xd_r = xd_d - p.alpha * dx  # (9)
    xdd_r = xdd_d - p.alpha * dxd  # (10)

    e2, e3, w2, w3, w2_dot, w3_dot = kinematics(q, qd)
    y_z = np.array([1.0, -e2[0], -e3[0]])  # (6)
    z_hat = y_z @ theta_z
    if not z_hat > 0:
        raise FloatingPointError(f"estimated depth z_hat = {z_hat} <= 0 at t = {t}")

    j_hat = jhat_from(w2, w3, x, theta_k)  # (8)
    gram_inv = np.linalg.inv(j_hat @ j_hat.T)

    y_k = kinematic_regressor(w2, w3, qd, x)
    theta_k_rate = p.l_k @ (y_k.T @ e) / z_hat  # (22)
    raw_z_rate = p.l_z @ y_z * (-(xdot @ e) / z_hat)  # (23)
    theta_z_rate = project_rate(p, theta_z, raw_z_rate)  # (24)

    # (13) with psi = 0: qd_r = z_hat Jhat^T (Jhat Jhat^T)^-1 xd_r
    y = gram_inv @ xd_r
    qd_r = j_hat.T @ y * z_hat
    s = qd - qd_r  # (15)

    # (14): the exact time derivative of (13) along (qd, xdot, estimate rates, t)
    y_z_dot = np.array([0.0, -(w2[0] @ qd), -(w3[0] @ qd)])
    z_hat_dot = y_z_dot @ theta_z + y_z @ theta_z_rate
    b = w2[0] * theta_k[4] + w3[0] * theta_k[5]
    j_hat_dot = jhat_from(w2_dot, w3_dot, x, theta_k) + jhat_from(w2, w3, x, theta_k_rate) + np.outer(xdot, b)
    gram_dot = j_hat_dot @ j_hat.T + j_hat @ j_hat_dot.T
    y_dot = gram_inv @ (xdd_r - gram_dot @ y)
    qdd_r = j_hat.T @ y * z_hat_dot + (j_hat_dot.T @ y + j_hat.T @ y_dot) * z_hat

    y_d = dynamics_regressor(q, qd, qd_r, qdd_r, p.gravity_hat)
    u = y_d @ theta_d - j_hat.T @ e / z_hat  # (20)
    theta_d_rate = -p.l_d @ (y_d.T @ s)  # (21)
    return {
        "u": u,
        "theta_d_rate": theta_d_rate,
        "theta_k_rate": theta_k_rate,
        "theta_z_rate": theta_z_rate,
        "qd_r": qd_r,
        "qdd_r": qdd_r,
        "s": s,
        "z_hat": z_hat,
        "x_d": x_d,
        "xd_d": xd_d,
        "dx": dx,
    }


# --------------------------------------------------------------------------------------------
# Closed loop and RK4
# --------------------------------------------------------------------------------------------

# state = [q (3), qd (3), theta_d_hat (10), theta_k_hat (6), theta_z_hat (3)]
Q, QD, TD, TK, TZ = slice(0, 3), slice(3, 6), slice(6, 16), slice(16, 22), slice(22, 25)


def closed_loop(p: Params, t, state):
    """The closed-loop vector field at (t, state), and what was measured and computed there."""
    q, qd = state[Q], state[QD]
    x, xdot, z = observe(p, q, qd)
    c = controller(p, t, q, qd, x, xdot, state[TD], state[TK], state[TZ])
    qdd = plant_acceleration(p, q, qd, c["u"])
    derivative = np.concatenate([qd, qdd, c["theta_d_rate"], c["theta_k_rate"], c["theta_z_rate"]])
    return derivative, (x, xdot, z, c)


def lyapunov(p: Params, state, c):
    """V of (26), from the true parameters (simulation only)."""
    dd = p.theta_d_true - state[TD]
    dk = p.theta_k_true - state[TK]
    dz = p.theta_z_true - state[TZ]
    s, dx = c["s"], c["dx"]
    m = inertia(state[Q], p.theta_d_true)
    return 0.5 * (
        s @ m @ s
        + dd @ p.l_d_inv @ dd
        + dk @ p.l_k_inv @ dk
        + dz @ p.l_z_inv @ dz
        + dx @ (p.kp + p.alpha * p.kv) @ dx
    )


#: The recorded arrays, as in avservo's SimResult.
RECORDED = (
    "t",
    "q",
    "qd",
    "x",
    "xdot",
    "x_d",
    "xd_d",
    "u",
    "theta_d",
    "theta_k",
    "theta_z",
    "z",
    "z_hat",
    "lyapunov",
)


def simulate_numpy(duration: float = 20.0, dt: float = 1e-3, scenario=None) -> dict[str, np.ndarray]:
    """Runs the closed loop for ``duration`` s with RK4 steps of ``dt`` s and returns the arrays of
    ``avservo.simulate`` (one row per t_k = k dt, k = 0..round(duration / dt), from the state at
    t_k): t, q, qd, x, xdot, x_d, xd_d, u, theta_d, theta_k, theta_z, z, z_hat, lyapunov."""
    p = load_params(scenario)
    n = round(duration / dt)
    state = np.concatenate([p.q0, p.qd0, p.theta_d0, p.theta_k0, p.theta_z0])
    rows = {key: [] for key in RECORDED}
    for k in range(n + 1):
        t = k * dt
        k1, (x, xdot, z, c) = closed_loop(p, t, state)
        record = {
            "t": t,
            "q": state[Q],
            "qd": state[QD],
            "x": x,
            "xdot": xdot,
            "x_d": c["x_d"],
            "xd_d": c["xd_d"],
            "u": c["u"],
            "theta_d": state[TD],
            "theta_k": state[TK],
            "theta_z": state[TZ],
            "z": z,
            "z_hat": c["z_hat"],
            "lyapunov": lyapunov(p, state, c),
        }
        for key, value in record.items():
            rows[key].append(value)
        if k == n:
            break
        k2, _ = closed_loop(p, t + 0.5 * dt, state + 0.5 * dt * k1)
        k3, _ = closed_loop(p, t + 0.5 * dt, state + 0.5 * dt * k2)
        k4, _ = closed_loop(p, t + dt, state + dt * k3)
        state = state + dt / 6 * (k1 + 2 * (k2 + k3) + k4)
        state[TZ] = np.clip(state[TZ], p.tz_min, p.tz_max)
        if not np.all(np.isfinite(state)):
            raise FloatingPointError(f"the state became non-finite in the step from t = {t}")
    return {key: np.array(value) for key, value in rows.items()}


# --------------------------------------------------------------------------------------------
# Benchmark
# --------------------------------------------------------------------------------------------


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=2.0, help="simulated time of the NumPy run (s)")
    ap.add_argument("--repeat", type=int, default=3, help="timed NumPy runs, best is reported (default 3)")
    args = ap.parse_args()
    dt = avservo.paper_scenario().dt
    steps = round(args.duration / dt)

    simulate_numpy(duration=min(args.duration, 0.05), dt=dt)  # warm up
    times = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        simulate_numpy(duration=args.duration, dt=dt)
        times.append(time.perf_counter() - t0)
    best = min(times)
    print(f"NumPy reference: {args.duration:g} s simulated, {steps} RK4 steps of {dt * 1e3:g} ms")
    print(f"  best of {args.repeat}: {best:.3f} s per run, {best / steps * 1e6:.1f} us per step")

    sc = avservo.paper_scenario()
    rust_steps = round(sc.duration / sc.dt)
    avservo.simulate(sc)  # warm up
    rust = min(_timed(avservo.simulate, sc) for _ in range(10))
    print(f"avservo.simulate: {sc.duration:g} s simulated, {rust_steps} RK4 steps")
    print(f"  best of 10: {rust * 1e3:.1f} ms per run, {rust / rust_steps * 1e6:.2f} us per step")
    print(f"ratio NumPy / avservo per step: {(best / steps) / (rust / rust_steps):.0f}x")
    return 0


def _timed(fn, *args) -> float:
    t0 = time.perf_counter()
    fn(*args)
    return time.perf_counter() - t0


if __name__ == "__main__":
    raise SystemExit(main())
