//! The adaptive visual tracker of Section III: reference velocity qd_r (13) and its exact
//! derivative qdd_r (14), control law (20), adaptation laws (21)–(23) with the projection (24).
//!
//! [`AdaptiveTracker::evaluate`] is a pure function of the measurements (t, q, qd, x, xdot)
//! and the controller's own estimates; it returns the torque and the estimates' rates. It knows
//! only the *structure* of the robot and camera (the regressors) and never the true parameters,
//! so it can drive any plant: our simulator, a physics engine or a real arm.
//! [`TrackerState`] is a small stateful wrapper for a fixed-rate loop against an external plant.

use nalgebra::{Matrix2, Matrix2x3, Matrix3, SMatrix, SVector, Vector2, Vector3};

use crate::camera::{self, ThetaK, ThetaZ, DEPTH_REGRESSOR_RANGE, N_THETA_K, N_THETA_Z};
use crate::error::{Cause, Error, Result};
use crate::robot::arm3::{self, JointTrig, ThetaD, N_THETA_D};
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
    /// Optional joint-space damping K_s (N m s/rad): the control law (20) gets `- K_s s`, which
    /// adds `-s' K_s s <= 0` to the Lyapunov derivative (31), so the proof still holds. Zero
    /// (the paper's law) or symmetric positive definite.
    pub k_s: Matrix3<f64>,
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
        if self.k_s.iter().any(|v| *v != 0.0) {
            check_spd(&format!("{prefix}.k_s"), &self.k_s)?;
        }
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
    #[inline(always)]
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

/// `m v` for a gain matrix, accumulated column by column (`m_0 v_0 + m_1 v_1 + ...`, the order
/// of nalgebra's `gemv`) and inlined into the caller, so that the call does not force every
/// live value of the controller to the stack.
#[inline(always)]
fn gain_times<const N: usize>(m: &SMatrix<f64, N, N>, v: &SVector<f64, N>) -> SVector<f64, N> {
    let mut out = [0.0; N];
    for (i, o) in out.iter_mut().enumerate() {
        *o = m[(i, 0)] * v[0];
    }
    for j in 1..N {
        for (i, o) in out.iter_mut().enumerate() {
            *o += m[(i, j)] * v[j];
        }
    }
    SVector::from(out)
}

/// The Gram matrix `J J^T` of a 2x3 matrix (symmetric; three dot products).
#[inline(always)]
fn gram(j: &Matrix2x3<f64>) -> Matrix2<f64> {
    let (u, v) = (j.row(0), j.row(1));
    let uv = u.dot(&v);
    Matrix2::new(u.dot(&u), uv, uv, v.dot(&v))
}

#[inline]
fn all_finite<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> bool {
    // no early exit: a branch-free reduction over a handful of entries
    m.iter().fold(true, |ok, v| ok & v.is_finite())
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
    #[inline]
    pub fn evaluate(
        &self,
        m: &Measurement,
        est: &Estimates,
    ) -> std::result::Result<ControlOutput, Cause> {
        self.evaluate_trig(m, &JointTrig::new(&m.q), est)
    }

    /// [`Self::evaluate`] with the joint trigonometry of the measured angles supplied by the
    /// caller: `trig` must be `JointTrig::new(&m.q)` (a simulator computes it once per stage and
    /// shares it with the plant; it holds only sines and cosines of measured angles, no model
    /// parameter).
    pub fn evaluate_trig(
        &self,
        m: &Measurement,
        trig: &JointTrig,
        est: &Estimates,
    ) -> std::result::Result<ControlOutput, Cause> {
        debug_assert!(*trig == JointTrig::new(&m.q) || !all_finite(&m.q));
        if !(m.t.is_finite() && all_finite(&m.q) && all_finite(&m.qd)) {
            return Err(Cause::NonFiniteInput("the joint measurement (t, q, qd)"));
        }
        if !(all_finite(&m.x) && all_finite(&m.xdot)) {
            return Err(Cause::NonFiniteInput("the image measurement (x, xdot)"));
        }
        if !(all_finite(&est.theta_d) & all_finite(&est.theta_k) & all_finite(&est.theta_z)) {
            return Err(Cause::NonFiniteInput("an estimate"));
        }
        let g = &self.gains;
        let des = self.trajectory.eval(m.t);
        let dx = m.x - des.x;
        let dxd = m.xdot - des.xd;
        // (9), (10)
        let xd_r = des.xd - dx * g.alpha;
        let xdd_r = des.xdd - dxd * g.alpha;

        let kin = Arm3Kinematics::from_trig(trig, &m.qd);
        // (6)
        let yz = camera::depth_regressor(&kin);
        let z_hat = (yz * est.theta_z)[0];
        if !(z_hat > 0.0 && z_hat.is_finite()) {
            return Err(Cause::DepthNotPositive(z_hat));
        }
        // (1/z_hat) (K_v dxdot + K_p dx), shared by (20), (22), (23).
        let e_z = (g.kv * dxd + g.kp * dx) * (1.0 / z_hat);

        // (8) and the inverse of Jhat Jhat^T
        let jh = camera::jhat(&kin, &m.x, &est.theta_k);
        let a = invert_spd2(&gram(&jh))?;

        // (22): theta_k_hat_dot = (1/z_hat) L_k Y_k^T (K_v dxdot + K_p dx)
        let theta_k_rate = gain_times(
            &g.l_k,
            &camera::kinematic_regressor_tr_mul(&kin, &m.x, &e_z),
        );
        // (23) with (24): theta_z_hat_dot = -(1/z_hat) Phi L_z Y_z^T xdot^T (K_v dxdot + K_p dx)
        let raw_z = gain_times(&g.l_z, &(yz.transpose() * -m.xdot.dot(&e_z)));
        let theta_z_rate = self.bounds.project(&est.theta_z, &raw_z);

        // (13) with psi = 0: qd_r = z_hat Jhat^+ xd_r = z_hat Jhat^T y, y = (Jhat Jhat^T)^-1 xd_r
        let y = a * xd_r;
        let jt_y = jh.transpose() * y;
        let qd_r = jt_y * z_hat;
        let s = m.qd - qd_r;

        // (14): exact derivative along (qd, xdot, estimate rates, 1):
        // qdd_r = z_hat_dot Jhat^T y + z_hat (Jhat_dot^T y + Jhat^T y_dot), with
        // y_dot = (Jhat Jhat^T)^-1 (xdd_r - (Jhat_dot Jhat^T + Jhat Jhat_dot^T) y).
        let z_hat_dot =
            (camera::depth_regressor_rate(&kin) * est.theta_z)[0] + (yz * theta_z_rate)[0];
        let jd = camera::jhat_dot(&kin, &m.x, &m.xdot, &est.theta_k, &theta_k_rate);
        let jdt_y = jd.transpose() * y;
        let y_dot = a * (xdd_r - (jd * jt_y + jh * jdt_y));
        let qdd_r = jt_y * z_hat_dot + (jdt_y + jh.transpose() * y_dot) * z_hat;

        // (20): u = -(1/z_hat) Jhat^T (K_v dxdot + K_p dx) + Y_d(q, qd, qd_r, qdd_r) theta_d_hat
        // (- K_s s, the optional joint damping; exactly u when K_s = 0)
        let yd = arm3::dynamics_regressor_trig(trig, &m.qd, &qd_r, &qdd_r, self.gravity);
        let u = arm3::dynamics_regressor_mul(&yd, &est.theta_d) - jh.transpose() * e_z - g.k_s * s;
        // (21): theta_d_hat_dot = -L_d Y_d^T s
        let theta_d_rate = gain_times(&g.l_d, &arm3::dynamics_regressor_tr_mul(&yd, &-s));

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
///
/// With eigenvalues `lmin <= lmax`, `det = lmin lmax`, `tr = lmin + lmax`, and
/// `det / tr^2 = r / (1 + r)^2` increases with `r = lmin / lmax` on [0, 1]. So
/// `r >= RANK_TOLERANCE` iff `det >= K tr^2` with `K = RANK_TOLERANCE / (1 + RANK_TOLERANCE)^2`:
/// the test needs neither the square root of the eigenvalues nor a division (the
/// condition number itself is computed only to report a failure).
#[inline(always)]
fn invert_spd2(m: &Matrix2<f64>) -> std::result::Result<Matrix2<f64>, Cause> {
    const K: f64 = RANK_TOLERANCE / ((1.0 + RANK_TOLERANCE) * (1.0 + RANK_TOLERANCE));
    let (a, b, c) = (m[(0, 0)], m[(0, 1)], m[(1, 1)]);
    let tr = a + c;
    let det = a * c - b * b;
    // written so that a NaN (and a zero or an infinite trace) also counts as a loss of rank
    #[allow(clippy::neg_cmp_op_on_partial_ord)]
    if !(det >= K * (tr * tr) && det > 0.0 && tr < f64::INFINITY) {
        // eigenvalues of a symmetric 2x2: (tr +- sqrt((a - c)^2 + 4 b^2)) / 2
        let lmax = 0.5 * (tr + ((a - c) * (a - c) + 4.0 * b * b).sqrt());
        let rcond = if lmax > 0.0 { det / lmax / lmax } else { 0.0 };
        return Err(Cause::JacobianRankLost(if rcond.is_finite() {
            rcond
        } else {
            0.0
        }));
    }
    Ok(Matrix2::new(c, -b, -b, a) * (1.0 / det))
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gain_times_is_the_nalgebra_product() {
        let m = SMatrix::<f64, 10, 10>::from_fn(|i, j| ((i * 10 + j) as f64 * 0.37).sin());
        let v = SVector::<f64, 10>::from_fn(|i, _| (i as f64 * 1.3).cos() * 1e3);
        // the same column-by-column accumulation, so the same bits
        assert_eq!(gain_times(&m, &v), m * v);
        let m6 = SMatrix::<f64, 6, 6>::from_fn(|i, j| 1.0 / (1.0 + (i + 2 * j) as f64));
        let v6 = SVector::<f64, 6>::from_fn(|i, _| i as f64 - 2.5);
        assert_eq!(gain_times(&m6, &v6), m6 * v6);
    }

    /// The condition number `lmin / lmax` as the rank test was first written: the larger
    /// eigenvalue by the closed form, the smaller one as `det / lmax`.
    fn rcond(m: &Matrix2<f64>) -> f64 {
        let (a, b, c) = (m[(0, 0)], m[(0, 1)], m[(1, 1)]);
        let det = a * c - b * b;
        let lmax = 0.5 * (a + c + ((a - c) * (a - c) + 4.0 * b * b).sqrt());
        det / lmax / lmax
    }

    #[test]
    fn rank_test_without_square_root_is_the_condition_number_test() {
        let (mut accepted, mut rejected) = (0, 0);
        for k in 0..4000 {
            // symmetric positive semi-definite matrices with condition numbers from 1 to ~1e-16
            let (s, c) = (k as f64 * 0.7).sin_cos();
            let scale = 10f64.powf((k % 40) as f64 / 10.0 - 2.0);
            let small = scale * 10f64.powf(-((k % 97) as f64) / 6.0);
            let r = Matrix2::new(c, -s, s, c);
            let m = r * Matrix2::new(scale, 0.0, 0.0, small) * r.transpose();
            let m = (m + m.transpose()) * 0.5;
            let expected = rcond(&m);
            match invert_spd2(&m) {
                Ok(inv) => {
                    accepted += 1;
                    assert!(expected >= RANK_TOLERANCE * (1.0 - 1e-9), "{expected}");
                    let id = inv * m;
                    assert!((id - Matrix2::identity()).amax() < 1e-15 / expected);
                }
                Err(Cause::JacobianRankLost(reported)) => {
                    rejected += 1;
                    assert!(expected <= RANK_TOLERANCE * (1.0 + 1e-9), "{expected}");
                    assert!((reported - expected).abs() <= 1e-12 * expected.abs());
                }
                Err(other) => panic!("{other:?}"),
            }
        }
        assert!(accepted > 1000 && rejected > 1000, "{accepted} {rejected}");
        for bad in [
            Matrix2::zeros(),
            Matrix2::new(f64::NAN, 0.0, 0.0, 1.0),
            Matrix2::new(f64::INFINITY, 0.0, 0.0, 1.0),
            Matrix2::new(1.0, 1.0, 1.0, 1.0),
        ] {
            assert!(matches!(invert_spd2(&bad), Err(Cause::JacobianRankLost(_))));
        }
    }
}
