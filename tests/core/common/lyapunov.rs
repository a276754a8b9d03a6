//! The Lyapunov derivative of both loops, two ways: a finite difference of V along the
//! closed-loop flow, and the analytic expression (30)/(49) including the projection's term.
//! The method of tests/core/control.rs `lyapunov_derivative_matches_31`: an eighth-order central
//! difference of V(t + s, x + s f(t, x)) (the straight line tangent to the flow at (t, x), so
//! its derivative at s = 0 is dV/dt along the flow) with step H; the tolerance is
//! `1e-6 |analytic| + 4e-15 V / H` (the second part the round-off of the difference quotient).
#![allow(dead_code)]

use avservo::loops::multisim::MultiSim;
use avservo::loops::sim::{estimates_of, Simulation, State};
use avservo::models::camera::paper;
use avservo::models::robot::Arm3Kinematics;
use nalgebra::{DMatrix, DVector, Matrix2};

// the including test file loads common/numeric.rs as `numeric`
use super::numeric::{d8, Rng};

/// Step of the differences along the flow (s): the flows' fastest time constants are about a
/// millisecond, so the truncation error of d8 is far below round-off.
pub const H: f64 = 1e-5;

/// The terms of Vdot at one state.
#[derive(Debug, Clone, Copy)]
pub struct Vdot {
    /// The bound (31)/(50): `-dxd' K_v dxd - alpha dx' K_p dx`, and `- s' (K_s + F) s` with
    /// the joint damping K_s and the plant's viscous friction F (Y_d's friction column is
    /// `F qd_r`, so the plant's `F qd` leaves `-F s` in the closed loop (25)/(47)).
    pub bound: f64,
    /// The projection's term of (30)/(49): `-dth_z' (I - Phi) Y_z' Zhat^-1 e`, with Phi of (24)
    /// from theta_z_hat, the box and the raw rate (23)/(43) computed here, not by the tracker.
    pub projection: f64,
    /// Number of components frozen by (24).
    pub frozen: usize,
    /// V at the state.
    pub v: f64,
}

impl Vdot {
    /// The analytic Vdot, (30)/(49).
    pub fn analytic(&self) -> f64 {
        self.bound + self.projection
    }
    /// The agreement required of the finite difference.
    pub fn tolerance(&self) -> f64 {
        1e-6 * self.analytic().abs() + 4e-15 * self.v / H
    }
}

/// Whether (24) freezes a component at theta with raw rate `raw`.
pub fn frozen(theta: f64, raw: f64, lo: f64, hi: f64) -> bool {
    (theta >= hi && raw >= 0.0) || (theta <= lo && raw <= 0.0)
}

fn quad(m: &DMatrix<f64>, a: &[f64], b: &[f64]) -> f64 {
    let mut acc = 0.0;
    for i in 0..a.len() {
        for j in 0..b.len() {
            acc += a[i] * m[(i, j)] * b[j];
        }
    }
    acc
}

// ------------------------------------------------------------------------- Section III

/// V (26) at (t, x).
pub fn paper_v(sim: &Simulation, t: f64, x: &State) -> f64 {
    let st = sim.stage(t, x).expect("stage");
    sim.lyapunov_at(x, &st)
}

/// dV/dt along the flow by the central difference.
pub fn paper_vdot_fd(sim: &Simulation, t: f64, x: &State) -> f64 {
    let f = sim.stage(t, x).expect("stage").derivative;
    d8(|s| paper_v(sim, t + s, &(x + f * s)), H)
}

/// (30) at (t, x): the bound (31) and the term `-dth_z' (I - Phi) (1/z_hat) Y_z' xdot' e`.
pub fn paper_vdot(sim: &Simulation, t: f64, x: &State) -> Vdot {
    let st = sim.stage(t, x).expect("stage");
    let (m, c) = (&st.measurement, &st.control);
    let g = &sim.tracker.gains;
    let m2 = |a: &DMatrix<f64>| Matrix2::from_column_slice(a.as_slice());
    let (kp, kv, ks) = (m2(&g.kp), m2(&g.kv), &g.k_s);
    let s = c.s;
    let bound = -c.dxd.dot(&(kv * c.dxd))
        - g.alpha * c.dx.dot(&(kp * c.dx))
        - quad(ks, s.as_slice(), s.as_slice());
    let e = kv * c.dxd + kp * c.dx;
    let yz = paper::depth_regressor(&Arm3Kinematics::new(&m.q, &m.qd));
    let tz = estimates_of(x).theta_z;
    let truth = sim.plant.truth().theta_z;
    let b = &sim.tracker.bounds;
    let (mut projection, mut n_frozen) = (0.0, 0);
    for i in 0..3 {
        // (Y_z' xdot' e / z_hat)_i and the raw rate (23)
        let y = yz[i] * m.xdot.dot(&e) / c.z_hat;
        let raw = -g.l_z[(i, i)] * y;
        if frozen(tz[i], raw, b.min[i], b.max[i]) {
            projection -= (truth[i] - tz[i]) * y;
            n_frozen += 1;
        }
    }
    Vdot {
        bound,
        projection,
        frozen: n_frozen,
        v: sim.lyapunov_at(x, &st),
    }
}

// -------------------------------------------------------------------------- Section IV

/// The closed-loop vector field f(t, x) of a chain run (rebuilt from the workspace that
/// `derivative` leaves: qd, the plant's qdd under the tracker's u, the three rates).
pub fn chain_flow(sim: &MultiSim, t: f64, x: &DVector<f64>) -> DVector<f64> {
    let mut ws = sim.work();
    sim.derivative(t, x, &mut ws, 0).expect("derivative");
    let l = sim.layout;
    let n = l.n;
    let xs = x.as_slice();
    let qdd = ws
        .plant
        .dynamics
        .forward_dynamics(&sim.plant.chain, &xs[0..n], &xs[n..2 * n], ws.ctl.u())
        .expect("forward dynamics")
        .clone();
    let mut f = DVector::zeros(l.len());
    f.rows_mut(0, n).copy_from_slice(&xs[n..2 * n]);
    f.rows_mut(n, n).copy_from(&qdd);
    f.rows_mut(l.td().start, l.nd)
        .copy_from_slice(ws.ctl.rate_d());
    f.rows_mut(l.tk().start, l.nk)
        .copy_from_slice(ws.ctl.rate_k());
    f.rows_mut(l.tz().start, l.nz)
        .copy_from_slice(ws.ctl.rate_z());
    f
}

/// V (46) at (t, x).
pub fn chain_v(sim: &MultiSim, t: f64, x: &DVector<f64>) -> f64 {
    let mut ws = sim.work();
    sim.derivative(t, x, &mut ws, 0).expect("derivative");
    sim.lyapunov(t, x, &mut ws)
}

/// dV/dt along the flow by the central difference.
pub fn chain_vdot_fd(sim: &MultiSim, t: f64, x: &DVector<f64>) -> f64 {
    let f = chain_flow(sim, t, x);
    d8(|s| chain_v(sim, t + s, &(x + &f * s)), H)
}

/// (49) at (t, x): the bound (50) `-dxd' K_v dxd - alpha dx' K_p dx - s' (K_s + F) s` and the term
/// `-dth_z' (I - Phi) Y_z(q, xdot)' Zhat^-1 e`, with row block i of Y_z(q, xdot) equal to
/// `xdot_i Y_z,i` (44).
pub fn chain_vdot(sim: &MultiSim, t: f64, x: &DVector<f64>) -> Vdot {
    let mut ws = sim.work();
    sim.derivative(t, x, &mut ws, 0).expect("derivative");
    let v = sim.lyapunov(t, x, &mut ws);
    let g = &sim.tracker.gains;
    let l = sim.layout;
    let (dx, dxd, s) = (ws.ctl.dx(), ws.ctl.dxd(), ws.ctl.s());
    let friction: f64 = (0..l.n)
        .map(|i| sim.plant.chain.joints[i].friction * s[i] * s[i])
        .sum();
    let bound =
        -quad(&g.kv, dxd, dxd) - g.alpha * quad(&g.kp, dx, dx) - quad(&g.k_s, s, s) - friction;
    let m2 = dx.len();
    let e: Vec<f64> = (0..m2)
        .map(|r| {
            (0..m2)
                .map(|c| g.kv[(r, c)] * dxd[c] + g.kp[(r, c)] * dx[c])
                .sum()
        })
        .collect();
    let cam = &ws.ctl.camera;
    let xdot = ws.plant.xdot.as_slice();
    let tz = &x.as_slice()[l.tz()];
    let (_, _, truth) = sim.truth();
    let b = &sim.tracker.bounds;
    let (mut projection, mut n_frozen) = (0.0, 0);
    for p in 0..l.nz {
        // (Y_z(q, xdot)' Zhat^-1 e)_p and the raw rate (43)
        let y: f64 = (0..m2 / 2)
            .map(|i| {
                (xdot[2 * i] * e[2 * i] + xdot[2 * i + 1] * e[2 * i + 1]) / cam.z_hat[i]
                    * cam.y_z[(i, p)]
            })
            .sum();
        let raw = -g.l_z[(p, p)] * y;
        if frozen(tz[p], raw, b.min[p], b.max[p]) {
            projection -= (truth[p] - tz[p]) * y;
            n_frozen += 1;
        }
    }
    Vdot {
        bound,
        projection,
        frozen: n_frozen,
        v,
    }
}

/// A state near the start with random velocities and estimates inside the bounds.
pub fn random_state(sim: &MultiSim, rng: &mut Rng) -> DVector<f64> {
    let mut x = sim.x0.clone();
    let l = sim.layout;
    for j in 0..l.n {
        x[j] += rng.range(-0.1, 0.1);
        x[l.n + j] = rng.range(-0.5, 0.5);
    }
    for i in l.td() {
        x[i] = rng.range(-1.0, 1.0);
    }
    for i in l.tk() {
        x[i] *= rng.range(0.9, 1.1);
    }
    let b = &sim.tracker.bounds;
    for (k, i) in l.tz().enumerate() {
        // strictly inside, so that the projection (24) is not active
        x[i] = b.min[k] + (b.max[k] - b.min[k]) * rng.range(0.3, 0.7);
    }
    x
}

/// Asserts that the recorded V never rises by more than RK4's error (1e-12 of V(0) per recorded
/// interval), naming `label` and the time.
pub fn assert_non_increasing(label: &str, t: &[f64], v: &[f64]) {
    for (k, w) in v.windows(2).enumerate() {
        assert!(
            w[1] <= w[0] + 1e-12 * v[0],
            "{label}: V rose by {:.3e} at t = {}",
            w[1] - w[0],
            t[k + 1]
        );
    }
}
