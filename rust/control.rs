//! The adaptive visual tracker of Section III: reference velocity qd_r (13) and its exact
//! derivative qdd_r (14), control law (20), adaptation laws (21)–(23) with the projection (24).
//!
//! [`AdaptiveTracker::evaluate`] is a pure function of the measurements (t, q, qd, x, xdot)
//! and the controller's own estimates; it returns the torque and the estimates' rates. It knows
//! only the *structure* of the robot and camera (the regressors) and never the true parameters,
//! so it can drive any plant: our simulator, a physics engine or a real arm.
//! [`TrackerState`] is a small stateful wrapper for a fixed-rate loop against an external plant.

use nalgebra::{Matrix2, Matrix3, SMatrix, SVector, Vector2, Vector3};

use crate::camera::{self, ThetaK, ThetaZ, DEPTH_REGRESSOR_RANGE, N_THETA_K, N_THETA_Z};
use crate::error::{Cause, Error, Result};
use crate::robot::arm3::{self, ThetaD, N_THETA_D};
use crate::robot::Arm3Kinematics;
use crate::trajectory::Trajectory;

/// Smallest admissible reciprocal condition number `lambda_min / lambda_max` of `Jhat Jhat^T`
/// before the pseudoinverse of (13) is declared lost (a `DivergenceError`).
pub const RANK_TOLERANCE: f64 = 1e-12;

/// Control and adaptation gains. All matrices symmetric positive definite, alpha > 0.
#[derive(Debug, Clone, PartialEq)]
pub struct Gains {
    /// K_p of (20), on pixel errors.
    pub kp: Matrix2<f64>,
    /// K_v of (20), on pixel velocity errors.
    pub kv: Matrix2<f64>,
    /// alpha of (9).
    pub alpha: f64,
    /// L_d of (21).
    pub l_d: SMatrix<f64, N_THETA_D, N_THETA_D>,
    /// L_k of (22).
    pub l_k: SMatrix<f64, N_THETA_K, N_THETA_K>,
    /// L_z of (23). The projection argument of (30)-(31) needs L_z to commute with Phi, i.e. to
    /// be diagonal; a full SPD L_z is accepted, but then V is only guaranteed non-increasing
    /// while no bound is active.
    pub l_z: Matrix3<f64>,
}

/// Checks that a square matrix is symmetric positive definite.
pub fn check_spd<const N: usize>(field: &str, m: &SMatrix<f64, N, N>) -> Result<()> {
    if m.iter().any(|v| !v.is_finite()) {
        return Err(Error::config(
            field,
            format!("a symmetric positive definite {N}x{N} matrix of finite numbers"),
            "a non-finite entry",
        ));
    }
    let scale = m.amax().max(f64::MIN_POSITIVE);
    if (m - m.transpose()).amax() > 1e-12 * scale {
        return Err(Error::config(
            field,
            format!("a symmetric positive definite {N}x{N} matrix"),
            "a matrix that is not symmetric",
        ));
    }
    if m.cholesky().is_none() {
        return Err(Error::config(
            field,
            format!("a symmetric positive definite {N}x{N} matrix"),
            "a matrix that is not positive definite",
        ));
    }
    Ok(())
}

impl Gains {
    /// Checks every gain.
    pub fn validate(&self, prefix: &str) -> Result<()> {
        check_spd(&format!("{prefix}.kp"), &self.kp)?;
        check_spd(&format!("{prefix}.kv"), &self.kv)?;
        if !(self.alpha.is_finite() && self.alpha > 0.0) {
            return Err(Error::config(
                format!("{prefix}.alpha"),
                "a finite number > 0",
                self.alpha,
            ));
        }
        check_spd(&format!("{prefix}.l_d"), &self.l_d)?;
        check_spd(&format!("{prefix}.l_k"), &self.l_k)?;
        check_spd(&format!("{prefix}.l_z"), &self.l_z)?;
        Ok(())
    }
}

/// The box `[theta_min, theta_max]` of the projection (24) for theta_z.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthBounds {
    pub min: ThetaZ,
    pub max: ThetaZ,
}

impl DepthBounds {
    /// Checks `min < max` and that every theta_z in the box gives `z_hat > 0` at every joint
    /// configuration. The check is an interval bound: each entry of Y_z(q) ranges over
    /// [`DEPTH_REGRESSOR_RANGE`] as q varies, so `min_{q, theta} Y_z(q) theta >=
    /// sum_i min(y_lo theta_min, y_lo theta_max, y_hi theta_min, y_hi theta_max)`, and the box is
    /// accepted when that lower bound is > 0. It is conservative (it treats the entries as
    /// independent), which errs on the safe side.
    pub fn validate(&self, field: &str) -> Result<()> {
        for i in 0..N_THETA_Z {
            let (lo, hi) = (self.min[i], self.max[i]);
            if !(lo.is_finite() && hi.is_finite()) {
                return Err(Error::config(
                    field,
                    "a pair (min, max) of 3 finite numbers each",
                    format!("element {i}: ({lo}, {hi})"),
                ));
            }
            if lo >= hi {
                return Err(Error::config(
                    field,
                    "min < max in every element",
                    format!("element {i}: min {lo} >= max {hi}"),
                ));
            }
        }
        let zmin = self.depth_lower_bound();
        if zmin <= 0.0 {
            return Err(Error::config(
                field,
                "bounds under which z_hat = Y_z(q) theta_z > 0 for every q (interval bound: d_min - max|l2| - max|l3| > 0)",
                format!("bounds allowing z_hat down to {zmin} m"),
            ));
        }
        Ok(())
    }

    /// A lower bound of z_hat over every q and every theta_z in the box (see [`Self::validate`]).
    pub fn depth_lower_bound(&self) -> f64 {
        (0..N_THETA_Z)
            .map(|i| {
                let (ylo, yhi) = DEPTH_REGRESSOR_RANGE[i];
                let (a, b) = (self.min[i], self.max[i]);
                (ylo * a).min(ylo * b).min(yhi * a).min(yhi * b)
            })
            .sum()
    }

    /// Projection operator (24) applied to a raw rate: component i is zeroed when theta_i sits
    /// on (or beyond) a bound and the rate pushes it further out.
    #[inline]
    pub fn project(&self, theta: &ThetaZ, rate: &ThetaZ) -> ThetaZ {
        let mut out = *rate;
        for i in 0..N_THETA_Z {
            if (theta[i] >= self.max[i] && rate[i] >= 0.0)
                || (theta[i] <= self.min[i] && rate[i] <= 0.0)
            {
                out[i] = 0.0;
            }
        }
        out
    }

    /// Clips theta into the box.
    #[inline]
    pub fn clip(&self, theta: &mut ThetaZ) {
        for i in 0..N_THETA_Z {
            theta[i] = theta[i].clamp(self.min[i], self.max[i]);
        }
    }
}

/// What the controller measures at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    /// Time (s).
    pub t: f64,
    /// Joint angles (rad).
    pub q: Vector3<f64>,
    /// Joint velocities (rad/s).
    pub qd: Vector3<f64>,
    /// Image point (px).
    pub x: Vector2<f64>,
    /// Image velocity (px/s).
    pub xdot: Vector2<f64>,
}

/// The controller's estimates (or their rates).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimates {
    pub theta_d: ThetaD,
    pub theta_k: ThetaK,
    pub theta_z: ThetaZ,
}

/// Everything one evaluation of the controller produces.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlOutput {
    /// Joint torques u of (20) (N m).
    pub u: Vector3<f64>,
    /// Rates of the estimates: (21), (22), and (23) after the projection (24).
    pub rates: Estimates,
    /// Reference joint velocity qd_r of (13).
    pub qd_r: Vector3<f64>,
    /// Its exact time derivative qdd_r of (14).
    pub qdd_r: Vector3<f64>,
    /// Joint-space sliding vector s = qd - qd_r of (15).
    pub s: Vector3<f64>,
    /// Estimated depth z_hat = Y_z(q) theta_z_hat (m).
    pub z_hat: f64,
    /// Desired image point x_d (px).
    pub x_d: Vector2<f64>,
    /// Image error x - x_d (px).
    pub dx: Vector2<f64>,
    /// Image velocity error xdot - xd_d (px/s).
    pub dxd: Vector2<f64>,
}

/// The adaptive visual tracker: gains, projection bounds, desired path, and the gravity
/// acceleration its dynamic regressor assumes (a known constant, not a plant parameter read
/// from the plant).
#[derive(Debug, Clone, PartialEq)]
pub struct AdaptiveTracker {
    pub gains: Gains,
    pub bounds: DepthBounds,
    pub trajectory: Trajectory,
    pub gravity: f64,
}

#[inline]
fn all_finite<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> bool {
    m.iter().all(|v| v.is_finite())
}

impl AdaptiveTracker {
    /// A tracker with validated gains, bounds and path.
    pub fn new(
        gains: Gains,
        bounds: DepthBounds,
        trajectory: Trajectory,
        gravity: f64,
    ) -> Result<Self> {
        gains.validate("gains")?;
        bounds.validate("theta_z_bounds")?;
        trajectory.validate("trajectory")?;
        if !gravity.is_finite() {
            return Err(Error::config(
                "estimate.gravity",
                "a finite number (m/s^2)",
                gravity,
            ));
        }
        Ok(AdaptiveTracker {
            gains,
            bounds,
            trajectory,
            gravity,
        })
    }

    /// One evaluation of the control law (20) and the adaptation laws (21)–(24) from the
    /// measurements and the current estimates. Allocation-free.
    ///
    /// Fails (without allocating) when an input is not finite, when z_hat <= 0, or when
    /// `Jhat Jhat^T` loses rank (see [`RANK_TOLERANCE`]).
    pub fn evaluate(
        &self,
        m: &Measurement,
        est: &Estimates,
    ) -> std::result::Result<ControlOutput, Cause> {
        if !(m.t.is_finite() && all_finite(&m.q) && all_finite(&m.qd)) {
            return Err(Cause::NonFiniteInput("the joint measurement (t, q, qd)"));
        }
        if !(all_finite(&m.x) && all_finite(&m.xdot)) {
            return Err(Cause::NonFiniteInput("the image measurement (x, xdot)"));
        }
        if !(all_finite(&est.theta_d) && all_finite(&est.theta_k) && all_finite(&est.theta_z)) {
            return Err(Cause::NonFiniteInput("an estimate"));
        }
        let g = &self.gains;
        let des = self.trajectory.eval(m.t);
        let dx = m.x - des.x;
        let dxd = m.xdot - des.xd;
        // K_v dxdot + K_p dx, shared by (20), (22), (23).
        let e = g.kv * dxd + g.kp * dx;
        // (9), (10)
        let xd_r = des.xd - dx * g.alpha;
        let xdd_r = des.xdd - dxd * g.alpha;

        let kin = Arm3Kinematics::new(&m.q, &m.qd);
        let yz = camera::depth_regressor(&kin);
        let z_hat = (yz * est.theta_z)[0];
        if !(z_hat > 0.0 && z_hat.is_finite()) {
            return Err(Cause::DepthNotPositive(z_hat));
        }
        let inv_z = 1.0 / z_hat;

        let jh = camera::jhat(&kin, &m.x, &est.theta_k);
        let gram = jh * jh.transpose();
        let a = invert_spd2(&gram)?;

        // (22): theta_k_hat_dot = (1/z_hat) L_k Y_k^T e
        let yk = camera::kinematic_regressor(&kin, &m.qd, &m.x);
        let theta_k_rate = g.l_k * (yk.transpose() * e) * inv_z;
        // (23) with (24): theta_z_hat_dot = -(1/z_hat) Phi L_z Y_z^T xdot^T e
        let raw_z = g.l_z * yz.transpose() * (-(m.xdot.dot(&e)) * inv_z);
        let theta_z_rate = self.bounds.project(&est.theta_z, &raw_z);

        // (13) with psi = 0: qd_r = z_hat Jhat^+ xd_r = z_hat Jhat^T y, y = (Jhat Jhat^T)^-1 xd_r
        let y = a * xd_r;
        let qd_r = jh.transpose() * y * z_hat;
        let s = m.qd - qd_r;

        // (14): exact derivative along (qd, xdot, estimate rates, 1).
        let z_hat_dot =
            (camera::depth_regressor_dot(&kin, &m.qd) * est.theta_z)[0] + (yz * theta_z_rate)[0];
        let jd = camera::jhat_dot(&kin, &m.x, &m.xdot, &est.theta_k, &theta_k_rate);
        let gram_dot = jd * jh.transpose() + jh * jd.transpose();
        let y_dot = a * (xdd_r - gram_dot * y);
        let qdd_r =
            jh.transpose() * y * z_hat_dot + (jd.transpose() * y + jh.transpose() * y_dot) * z_hat;

        // (20): u = -(1/z_hat) Jhat^T e + Y_d(q, qd, qd_r, qdd_r) theta_d_hat
        let yd = arm3::dynamics_regressor(&m.q, &m.qd, &qd_r, &qdd_r, self.gravity);
        let u = yd * est.theta_d - jh.transpose() * e * inv_z;
        // (21): theta_d_hat_dot = -L_d Y_d^T s
        let theta_d_rate = -(g.l_d * (yd.transpose() * s));

        Ok(ControlOutput {
            u,
            rates: Estimates {
                theta_d: theta_d_rate,
                theta_k: theta_k_rate,
                theta_z: theta_z_rate,
            },
            qd_r,
            qdd_r,
            s,
            z_hat,
            x_d: des.x,
            dx,
            dxd,
        })
    }
}

/// Inverse of the 2x2 Gram matrix `Jhat Jhat^T`, or the loss of rank.
#[inline]
fn invert_spd2(m: &Matrix2<f64>) -> std::result::Result<Matrix2<f64>, Cause> {
    let (a, b, c) = (m[(0, 0)], m[(0, 1)], m[(1, 1)]);
    let tr = a + c;
    let det = a * c - b * b;
    // eigenvalues of a symmetric 2x2: (tr +- sqrt(tr^2 - 4 det)) / 2
    let disc = ((a - c) * (a - c) + 4.0 * b * b).sqrt();
    let lmax = 0.5 * (tr + disc);
    let lmin = det / lmax;
    let rcond = if lmax > 0.0 { lmin / lmax } else { 0.0 };
    // written so that a NaN condition number also counts as a loss of rank
    #[allow(clippy::neg_cmp_op_on_partial_ord)]
    if !(rcond >= RANK_TOLERANCE) {
        return Err(Cause::JacobianRankLost(if rcond.is_finite() {
            rcond
        } else {
            0.0
        }));
    }
    Ok(Matrix2::new(c, -b, -b, a) / det)
}

/// The tracker with its own estimates, for a fixed-rate loop against an external plant.
///
/// [`TrackerState::step`] evaluates the controller at the measurement, then advances the
/// estimates over the period dt by one explicit Euler step of (21)–(23) and clips theta_z_hat
/// into its bounds (the discrete-time counterpart of the projection (24)). The returned torque
/// is meant to be held over the period (zero-order hold).
#[derive(Debug, Clone, PartialEq)]
pub struct TrackerState {
    pub tracker: AdaptiveTracker,
    pub estimates: Estimates,
}

impl TrackerState {
    /// A tracker starting from the given estimates (theta_z_hat must lie in the bounds).
    pub fn new(tracker: AdaptiveTracker, estimates: Estimates) -> Result<Self> {
        check_estimates(&tracker.bounds, &estimates)?;
        Ok(TrackerState { tracker, estimates })
    }

    /// Evaluates the controller and advances the estimates by dt (s).
    pub fn step(&mut self, m: &Measurement, dt: f64) -> std::result::Result<ControlOutput, Cause> {
        let out = self.tracker.evaluate(m, &self.estimates)?;
        let e = &mut self.estimates;
        e.theta_d += out.rates.theta_d * dt;
        e.theta_k += out.rates.theta_k * dt;
        e.theta_z += out.rates.theta_z * dt;
        self.tracker.bounds.clip(&mut e.theta_z);
        Ok(out)
    }
}

/// Checks that estimates are finite and theta_z_hat lies within the bounds.
pub fn check_estimates(bounds: &DepthBounds, est: &Estimates) -> Result<()> {
    fn finite<const N: usize>(field: &str, v: &SVector<f64, N>) -> Result<()> {
        if let Some(i) = v.iter().position(|x| !x.is_finite()) {
            return Err(Error::config(
                field,
                format!("{N} finite numbers"),
                format!("element {i} = {}", v[i]),
            ));
        }
        Ok(())
    }
    finite("estimate.theta_d", &est.theta_d)?;
    finite("estimate.theta_k", &est.theta_k)?;
    finite("estimate.theta_z", &est.theta_z)?;
    for i in 0..N_THETA_Z {
        let v = est.theta_z[i];
        if v < bounds.min[i] || v > bounds.max[i] {
            return Err(Error::config(
                "estimate.theta_z (= [camera_distance, l2, l3])",
                "initial depth estimates within theta_z_bounds",
                format!(
                    "element {i} = {v} outside [{}, {}]",
                    bounds.min[i], bounds.max[i]
                ),
            ));
        }
    }
    Ok(())
}
