//! The adaptive visual tracker of Section IV for any serial chain and `m` feature points:
//! reference velocity (36) with the null-space term psi, its exact derivative (the
//! multi-point form of (14)), control law (40), adaptation laws (41)–(43) with the
//! projection (24), and the optional joint damping `-K_s s`.
//!
//! Like [`crate::control`], [`MultiTracker::evaluate`] is a function of the measurements and
//! the controller's own estimates: it holds only the controller's *nominal* chain (for the
//! kinematic structure and the Slotine–Li regressor) and the [`VisionModel`] built from
//! nominal values; it never sees the plant.
//!
//! With `b = Z_hat xdot_r - Jhat psi`, `A = Jhat Jhat'` and `lambda = A^-1 b`, (36) is
//! `qd_r = Jhat' lambda + psi`, so its total time derivative is
//! `qdd_r = Jhat_dot' lambda + Jhat' A^-1 (b_dot - A_dot lambda) + psi_dot` with
//! `A_dot = Jhat_dot Jhat' + Jhat Jhat_dot'` and
//! `b_dot = Z_hat_dot xdot_r + Z_hat xddot_r - Jhat_dot psi - Jhat psi_dot`; Jhat_dot and
//! Z_hat_dot include the estimates' rates (42)–(43), which do not depend on qdd_r.

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

use crate::chain::base::BaseParameters;
use crate::chain::dynamics::Dynamics;
use crate::chain::{Kinematics, SerialChain};
use crate::error::{Cause, Error, Result};
use crate::pinv;
use crate::trajectory::Trajectory;
use crate::vision::{VisionEval, VisionModel};

/// Smallest admissible Cholesky pivot of `Jhat Jhat'`, relative to its largest diagonal entry,
/// before the pseudoinverse of (36) is declared lost.
pub const RANK_TOLERANCE: f64 = 1e-12;

/// Gains of (36)/(40)–(43). Matrices symmetric positive definite (K_s may be zero).
#[derive(Debug, Clone, PartialEq)]
pub struct MultiGains {
    /// K_p and K_v, `2m x 2m`, on pixel errors of all points stacked `[u0, v0, u1, v1, ...]`.
    pub kp: DMatrix<f64>,
    pub kv: DMatrix<f64>,
    /// alpha of (9).
    pub alpha: f64,
    /// L_d (p x p), L_k (n_k x n_k), L_z (n_z x n_z).
    pub l_d: DMatrix<f64>,
    pub l_k: DMatrix<f64>,
    pub l_z: DMatrix<f64>,
    /// Joint damping K_s (n x n): zero (the paper) or SPD; adds `-s'K_s s` to Vdot.
    pub k_s: DMatrix<f64>,
}

/// Checks that `m` is a symmetric positive definite `n x n` matrix.
pub fn check_spd_dyn(field: &str, m: &DMatrix<f64>, n: usize) -> Result<()> {
    if m.nrows() != n || m.ncols() != n {
        return Err(Error::config(
            field,
            format!("a {n}x{n} symmetric positive definite matrix"),
            format!("a {}x{} matrix", m.nrows(), m.ncols()),
        ));
    }
    if m.iter().any(|v| !v.is_finite()) {
        return Err(Error::config(
            field,
            format!("a symmetric positive definite {n}x{n} matrix of finite numbers"),
            "a non-finite entry",
        ));
    }
    let scale = m.amax().max(f64::MIN_POSITIVE);
    if (m - m.transpose()).amax() > 1e-12 * scale {
        return Err(Error::config(
            field,
            format!("a symmetric positive definite {n}x{n} matrix"),
            "a matrix that is not symmetric",
        ));
    }
    if m.clone().cholesky().is_none() {
        return Err(Error::config(
            field,
            format!("a symmetric positive definite {n}x{n} matrix"),
            "a matrix that is not positive definite",
        ));
    }
    Ok(())
}

/// The null-space objective psi of (36): `psi = -gain * grad H(q)` for a cost H.
/// With as many image coordinates as joints (`2m = n`) there is no null space: psi cancels
/// exactly and is not evaluated (a callback is then never called).
#[derive(Debug, Clone, PartialEq)]
pub enum Redundancy {
    /// psi = 0 (the paper's simulation).
    None,
    /// Rest posture: `H = 1/2 sum_i (q_i - q_rest_i)^2`, `psi = -gain (q - q_rest)`.
    RestPosture { gain: f64, q_rest: Vec<f64> },
    /// Joint-limit avoidance (Liegeois): `H = 1/(2n) sum_i ((q_i - mid_i) / range_i)^2` over
    /// the joints with finite limits of the controller's nominal chain.
    JointLimits { gain: f64 },
    /// Manipulability of the first feature point, `w = sqrt(det(J J'))` with J its 3 x n
    /// translational Jacobian on the nominal chain: `psi = +gain grad w`. Its time derivative
    /// is a central difference of the analytic gradient along qd (step 1e-6 / |qd|), the one
    /// non-exact term of qdd_r when this objective is chosen.
    Manipulability {
        gain: f64,
        link: usize,
        offset: nalgebra::Vector3<f64>,
    },
}

/// A user-supplied psi(q) (e.g. a Python callable): fills `psi`, and `jac` = d psi / dq when it
/// can (returning `Ok(true)`); otherwise the tracker differentiates it along qd numerically.
pub trait NullSpaceFn: Send + Sync {
    fn eval(
        &self,
        q: &[f64],
        psi: &mut [f64],
        jac: &mut DMatrix<f64>,
    ) -> std::result::Result<bool, Cause>;
}

/// Box bounds of the projection (24) on theta_z.
#[derive(Debug, Clone, PartialEq)]
pub struct Bounds {
    pub min: DVector<f64>,
    pub max: DVector<f64>,
}

impl Bounds {
    /// Projection (24) of a raw rate.
    #[inline(always)]
    pub fn project(&self, theta: &[f64], rate: &mut [f64]) {
        for i in 0..rate.len() {
            if (theta[i] >= self.max[i] && rate[i] >= 0.0)
                || (theta[i] <= self.min[i] && rate[i] <= 0.0)
            {
                rate[i] = 0.0;
            }
        }
    }
    /// Clips theta into the box.
    pub fn clip(&self, theta: &mut [f64]) {
        for (i, th) in theta.iter_mut().enumerate() {
            *th = th.clamp(self.min[i], self.max[i]);
        }
    }
}

/// How theta_d is parameterised: the 12 n standard parameters, or the identifiable base set.
#[derive(Debug, Clone, PartialEq)]
pub enum DynParams {
    Standard,
    Base(BaseParameters),
}

/// The tracker (immutable; evaluation state lives in [`MultiWorkspace`]).
pub struct MultiTracker {
    /// The controller's nominal chain: joint structure for the kinematics and Y_d.
    pub chain: SerialChain,
    pub vision: VisionModel,
    pub gains: MultiGains,
    pub bounds: Bounds,
    /// One desired path per feature point.
    pub trajectories: Vec<Trajectory>,
    pub redundancy: Redundancy,
    pub custom: Option<Box<dyn NullSpaceFn>>,
    pub dyn_params: DynParams,
    /// Whether L_d, L_k, L_z are diagonal (then their products cost one multiply per entry).
    diagonal: [bool; 3],
}

/// Preallocated buffers of one evaluation; after [`MultiTracker::evaluate`] they hold the
/// results (torque, rates, qd_r, qdd_r, s, z_hat, x_d, errors).
#[derive(Debug, Clone)]
pub struct MultiWorkspace {
    pub kin: Kinematics,
    pub dynamics: Dynamics,
    pub vis: VisionEval,
    /// Results.
    pub u: DVector<f64>,
    pub rate_d: DVector<f64>,
    pub rate_k: DVector<f64>,
    pub rate_z: DVector<f64>,
    pub qd_r: DVector<f64>,
    pub qdd_r: DVector<f64>,
    pub s: DVector<f64>,
    pub x_d: DVector<f64>,
    pub dx: DVector<f64>,
    pub dxd: DVector<f64>,
    // scratch
    xd_d: DVector<f64>,
    xr_d: DVector<f64>,
    xr_dd: DVector<f64>,
    e: DVector<f64>,
    w: DVector<f64>,
    psi: DVector<f64>,
    psi_dot: DVector<f64>,
    psi_jac: DMatrix<f64>,
    psi_tmp: DVector<f64>,
    q_tmp: DVector<f64>,
    a: DMatrix<f64>,
    b: DVector<f64>,
    bd: DVector<f64>,
    lam: DVector<f64>,
    lam_d: DVector<f64>,
    tmp_n: DVector<f64>,
    tmp_n2: DVector<f64>,
    cz: DVector<f64>,
    theta_std: Vec<f64>,
    scratch_d: DVector<f64>,
    scratch_k: DVector<f64>,
    scratch_z: DVector<f64>,
    pj: Vec<f64>,
    kin_tmp: Kinematics,
}

/// The controller's inputs at one instant.
#[derive(Debug, Clone, Copy)]
pub struct MultiMeasurement<'a> {
    pub t: f64,
    pub q: &'a [f64],
    pub qd: &'a [f64],
    /// Image points and velocities, `[u0, v0, u1, v1, ...]` (px, px/s).
    pub x: &'a [f64],
    pub xdot: &'a [f64],
}

/// The estimates (or their rates).
#[derive(Debug, Clone, Copy)]
pub struct MultiEstimates<'a> {
    pub theta_d: &'a [f64],
    pub theta_k: &'a [f64],
    pub theta_z: &'a [f64],
}

impl MultiTracker {
    /// A validated tracker.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        chain: SerialChain,
        vision: VisionModel,
        gains: MultiGains,
        bounds: Bounds,
        trajectories: Vec<Trajectory>,
        redundancy: Redundancy,
        custom: Option<Box<dyn NullSpaceFn>>,
        dyn_params: DynParams,
    ) -> Result<Self> {
        chain.validate("estimate.robot")?;
        let n = chain.dof();
        let m = vision.n_points();
        if vision.dof() != n {
            return Err(Error::config(
                "points",
                format!("points on a {n}-joint chain"),
                vision.dof(),
            ));
        }
        if 2 * m > n {
            return Err(Error::config(
                "points",
                format!("2m <= n: at most {} feature points for a {n}-joint arm (the pseudoinverse of (36) needs a full-row-rank 2m x n Jhat)", n / 2),
                format!("{m} points"),
            ));
        }
        if trajectories.len() != m {
            return Err(Error::config(
                "trajectory",
                format!("one desired path per feature point ({m})"),
                trajectories.len(),
            ));
        }
        for (i, t) in trajectories.iter().enumerate() {
            t.validate(&format!("trajectory[{i}]"))?;
        }
        let p = match &dyn_params {
            DynParams::Standard => chain.n_params(),
            DynParams::Base(b) => b.independent.len(),
        };
        check_spd_dyn("gains.kp", &gains.kp, 2 * m)?;
        check_spd_dyn("gains.kv", &gains.kv, 2 * m)?;
        if !(gains.alpha.is_finite() && gains.alpha > 0.0) {
            return Err(Error::config(
                "gains.alpha",
                "a finite number > 0",
                gains.alpha,
            ));
        }
        check_spd_dyn("gains.l_d", &gains.l_d, p)?;
        check_spd_dyn("gains.l_k", &gains.l_k, vision.n_theta_k())?;
        check_spd_dyn("gains.l_z", &gains.l_z, vision.n_theta_z())?;
        if gains.k_s.nrows() != n || gains.k_s.ncols() != n {
            return Err(Error::config(
                "gains.k_s",
                format!("a {n}x{n} matrix (zero or SPD)"),
                format!("{}x{}", gains.k_s.nrows(), gains.k_s.ncols()),
            ));
        }
        if gains.k_s.iter().any(|v| *v != 0.0) {
            check_spd_dyn("gains.k_s", &gains.k_s, n)?;
        }
        let nz = vision.n_theta_z();
        if bounds.min.len() != nz || bounds.max.len() != nz {
            return Err(Error::config(
                "bounds",
                format!("min and max of {nz} entries (one per theta_z)"),
                format!("{} and {}", bounds.min.len(), bounds.max.len()),
            ));
        }
        for i in 0..nz {
            let (lo, hi) = (bounds.min[i], bounds.max[i]);
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(Error::config(
                    "bounds",
                    "finite min < max for every theta_z",
                    format!("{} in [{lo}, {hi}]", vision.theta_z_names()[i]),
                ));
            }
        }
        match &redundancy {
            Redundancy::None => {}
            Redundancy::RestPosture { gain, q_rest } => {
                if !(gain.is_finite() && *gain >= 0.0) {
                    return Err(Error::config(
                        "redundancy.gain",
                        "a finite number >= 0",
                        gain,
                    ));
                }
                if q_rest.len() != n || q_rest.iter().any(|v| !v.is_finite()) {
                    return Err(Error::config(
                        "redundancy.q_rest",
                        format!("{n} finite joint angles"),
                        q_rest.len(),
                    ));
                }
            }
            Redundancy::JointLimits { gain } => {
                if !(gain.is_finite() && *gain >= 0.0) {
                    return Err(Error::config(
                        "redundancy.gain",
                        "a finite number >= 0",
                        gain,
                    ));
                }
            }
            Redundancy::Manipulability { gain, link, offset } => {
                if !(gain.is_finite() && *gain >= 0.0) {
                    return Err(Error::config(
                        "redundancy.gain",
                        "a finite number >= 0",
                        gain,
                    ));
                }
                if *link >= n || offset.iter().any(|v| !v.is_finite()) {
                    return Err(Error::config(
                        "redundancy.link",
                        format!("a link in 0..{n} and a finite offset"),
                        link,
                    ));
                }
            }
        }
        let diagonal = [
            is_diagonal(&gains.l_d),
            is_diagonal(&gains.l_k),
            is_diagonal(&gains.l_z),
        ];
        Ok(MultiTracker {
            chain,
            vision,
            gains,
            bounds,
            trajectories,
            redundancy,
            custom,
            dyn_params,
            diagonal,
        })
    }

    /// Number of dynamic parameters (standard or base).
    pub fn n_theta_d(&self) -> usize {
        self.gains.l_d.nrows()
    }

    /// A workspace for [`Self::evaluate`].
    pub fn workspace(&self) -> MultiWorkspace {
        let n = self.chain.dof();
        let m2 = 2 * self.vision.n_points();
        let p = self.n_theta_d();
        MultiWorkspace {
            kin: Kinematics::new(&self.chain),
            dynamics: Dynamics::new(&self.chain),
            vis: self.vision.workspace(),
            u: DVector::zeros(n),
            rate_d: DVector::zeros(p),
            rate_k: DVector::zeros(self.vision.n_theta_k()),
            rate_z: DVector::zeros(self.vision.n_theta_z()),
            qd_r: DVector::zeros(n),
            qdd_r: DVector::zeros(n),
            s: DVector::zeros(n),
            x_d: DVector::zeros(m2),
            dx: DVector::zeros(m2),
            dxd: DVector::zeros(m2),
            xd_d: DVector::zeros(m2),
            xr_d: DVector::zeros(m2),
            xr_dd: DVector::zeros(m2),
            e: DVector::zeros(m2),
            w: DVector::zeros(m2),
            psi: DVector::zeros(n),
            psi_dot: DVector::zeros(n),
            psi_jac: DMatrix::zeros(n, n),
            psi_tmp: DVector::zeros(n),
            q_tmp: DVector::zeros(n),
            a: DMatrix::zeros(m2, m2),
            b: DVector::zeros(m2),
            bd: DVector::zeros(m2),
            lam: DVector::zeros(m2),
            lam_d: DVector::zeros(m2),
            tmp_n: DVector::zeros(n),
            tmp_n2: DVector::zeros(n),
            cz: DVector::zeros(m2 / 2),
            theta_std: vec![0.0; self.chain.n_params()],
            scratch_d: DVector::zeros(p),
            scratch_k: DVector::zeros(self.vision.n_theta_k()),
            scratch_z: DVector::zeros(self.vision.n_theta_z()),
            pj: vec![0.0; 3 * n],
            kin_tmp: Kinematics::new(&self.chain),
        }
    }

    /// psi(q) into `out` (built-ins only; `jac` gets d psi/dq when analytic). Returns whether
    /// `jac` was filled.
    fn psi_at(
        &self,
        q: &[f64],
        kin: &mut Kinematics,
        pj: &mut [f64],
        out: &mut DVector<f64>,
        jac: &mut DMatrix<f64>,
    ) -> std::result::Result<bool, Cause> {
        let n = q.len();
        match &self.redundancy {
            Redundancy::None => {
                out.as_mut_slice().fill(0.0);
                jac.as_mut_slice().fill(0.0);
                Ok(true)
            }
            Redundancy::RestPosture { gain, q_rest } => {
                jac.as_mut_slice().fill(0.0);
                for i in 0..n {
                    out[i] = -gain * (q[i] - q_rest[i]);
                    jac[(i, i)] = -gain;
                }
                Ok(true)
            }
            Redundancy::JointLimits { gain } => {
                jac.as_mut_slice().fill(0.0);
                for i in 0..n {
                    let j = &self.chain.joints[i];
                    if j.lower.is_finite() && j.upper.is_finite() && j.upper > j.lower {
                        let mid = 0.5 * (j.lower + j.upper);
                        let r = j.upper - j.lower;
                        let c = gain / (n as f64 * r * r);
                        out[i] = -c * (q[i] - mid);
                        jac[(i, i)] = -c;
                    } else {
                        out[i] = 0.0;
                    }
                }
                Ok(true)
            }
            Redundancy::Manipulability { gain, link, offset } => {
                let link = *link;
                kin.update(q);
                kin.point_jacobian(link, offset, pj);
                let col = |j: usize| Vector3::new(pj[3 * j], pj[3 * j + 1], pj[3 * j + 2]);
                let mut a = Matrix3::zeros();
                for j in 0..n {
                    a += col(j) * col(j).transpose();
                }
                let det = a.determinant();
                let ainv = match a.try_inverse() {
                    Some(inv) if det > 0.0 => inv,
                    _ => {
                        // singular point Jacobian: no gradient information
                        out.as_mut_slice().fill(0.0);
                        return Ok(false);
                    }
                };
                let w = det.sqrt();
                // dw/dq_k = w tr(J' A^-1 dJ/dq_k); dJ_j/dq_k = a_k x J_j (k <= j), a_j x J_k
                // (k > j); columns beyond the point's link are zero.
                for k in 0..n {
                    let mut acc = 0.0;
                    for j in 0..n {
                        let d = if k <= j {
                            kin.axis[k].cross(&col(j))
                        } else {
                            kin.axis[j].cross(&col(k))
                        };
                        acc += col(j).dot(&(ainv * d));
                    }
                    out[k] = gain * w * acc;
                }
                Ok(false)
            }
        }
    }
}

/// Whether a square matrix is diagonal.
#[inline]
fn is_diagonal(m: &DMatrix<f64>) -> bool {
    let n = m.nrows();
    for j in 0..n {
        for i in 0..n {
            if i != j && m[(i, j)] != 0.0 {
                return false;
            }
        }
    }
    true
}

#[inline]
fn all_finite(v: &[f64]) -> bool {
    v.iter().fold(true, |ok, x| ok & x.is_finite())
}

/// `out = m v` (no allocation); `diagonal` says that `m` is, and then costs one product per entry.
#[inline(always)]
fn mat_vec(m: &DMatrix<f64>, v: &[f64], out: &mut [f64], diagonal: bool) {
    // on the column-major slice (nalgebra's (i, j) indexing costs more than the product here)
    let k = out.len();
    let ms = &m.as_slice()[..k * k];
    let v = &v[..k];
    if diagonal {
        for ((o, d), x) in out.iter_mut().zip(ms.iter().step_by(k + 1)).zip(v) {
            *o = d * x;
        }
        return;
    }
    for (i, o) in out.iter_mut().enumerate() {
        let mut acc = 0.0;
        for (j, vj) in v.iter().enumerate() {
            acc += ms[j * k + i] * vj;
        }
        *o = acc;
    }
}

/// `out_p = column_p(m)' v` for every column of `m` (the column length fixed at compile time
/// for 1 to 6 rows, the common numbers of points and image coordinates).
#[inline(always)]
fn column_dots(m: &DMatrix<f64>, v: &[f64], out: &mut [f64]) {
    #[inline(always)]
    fn run<const R: usize>(m: &[f64], v: &[f64], out: &mut [f64]) {
        let v: &[f64; R] = v[..R].try_into().expect("R entries");
        for (o, col) in out.iter_mut().zip(m.chunks_exact(R)) {
            let mut acc = 0.0;
            for r in 0..R {
                acc += col[r] * v[r];
            }
            *o = acc;
        }
    }
    let (rows, ms) = (m.nrows(), m.as_slice());
    match rows {
        1 => run::<1>(ms, v, out),
        2 => run::<2>(ms, v, out),
        3 => run::<3>(ms, v, out),
        4 => run::<4>(ms, v, out),
        6 => run::<6>(ms, v, out),
        _ => {
            for (o, col) in out.iter_mut().zip(ms.chunks_exact(rows)) {
                *o = col.iter().zip(v).fold(0.0, |acc, (a, b)| acc + a * b);
            }
        }
    }
}

impl MultiTracker {
    /// One evaluation of (36), its derivative, the control law (40) and the adaptation laws
    /// (41)–(43) with the projection (24). Results are left in `ws` (`ws.u`, `ws.rate_*`, ...).
    /// Allocation-free with the built-in objectives (a user callback may allocate).
    ///
    /// Fails when an input is not finite, a z_hat_i <= 0, or `Jhat Jhat'` loses rank.
    ///
    /// Runs the copy compiled for the CPU's instruction set ([`crate::isa`]; the results are
    /// the same bit for bit).
    pub fn evaluate(
        &self,
        meas: &MultiMeasurement,
        est: &MultiEstimates,
        ws: &mut MultiWorkspace,
    ) -> std::result::Result<(), Cause> {
        #[cfg(target_arch = "x86_64")]
        if crate::isa::preferred() == crate::isa::Isa::X86_64V3 {
            // SAFETY: `preferred` hands out x86-64-v3 only on a CPU that supports it
            return unsafe { self.evaluate_v3(meas, est, ws) };
        }
        self.evaluate_inline(meas, est, ws)
    }

    crate::isa::v3_fn! {
        /// [`Self::evaluate_inline`] compiled for x86-64-v3.
        unsafe fn evaluate_v3(
            &self,
            meas: &MultiMeasurement,
            est: &MultiEstimates,
            ws: &mut MultiWorkspace,
        ) -> std::result::Result<(), Cause> {
            self.evaluate_inline(meas, est, ws)
        }
    }

    /// [`Self::evaluate`], inlined into its caller (which chooses the instruction set).
    #[inline(always)]
    pub(crate) fn evaluate_inline(
        &self,
        meas: &MultiMeasurement,
        est: &MultiEstimates,
        ws: &mut MultiWorkspace,
    ) -> std::result::Result<(), Cause> {
        let n = self.chain.dof();
        let m = self.vision.n_points();
        let m2 = 2 * m;
        let lengths_ok = meas.q.len() == n
            && meas.qd.len() == n
            && meas.x.len() == m2
            && meas.xdot.len() == m2
            && est.theta_d.len() == ws.rate_d.len()
            && est.theta_k.len() == ws.rate_k.len()
            && est.theta_z.len() == ws.rate_z.len()
            && ws.u.len() == n;
        if !lengths_ok {
            return Err(Cause::WrongLength(
                "a measurement, an estimate or the workspace (not built by this tracker)",
            ));
        }
        if !(meas.t.is_finite() && all_finite(meas.q) && all_finite(meas.qd)) {
            return Err(Cause::NonFiniteInput("the joint measurement (t, q, qd)"));
        }
        if !(all_finite(meas.x) && all_finite(meas.xdot)) {
            return Err(Cause::NonFiniteInput("the image measurement (x, xdot)"));
        }
        if !(all_finite(est.theta_d) && all_finite(est.theta_k) && all_finite(est.theta_z)) {
            return Err(Cause::NonFiniteInput("an estimate"));
        }
        let g = &self.gains;
        // desired paths, errors and the reference image velocity (9)-(10)
        let mut trig = None;
        for (i, tr) in self.trajectories.iter().enumerate() {
            let d = tr.eval_cached(meas.t, &mut trig);
            for r in 0..2 {
                let k = 2 * i + r;
                ws.x_d[k] = d.x[r];
                ws.xd_d[k] = d.xd[r];
                ws.dx[k] = meas.x[k] - d.x[r];
                ws.dxd[k] = meas.xdot[k] - d.xd[r];
                ws.xr_d[k] = d.xd[r] - g.alpha * ws.dx[k];
                ws.xr_dd[k] = d.xdd[r] - g.alpha * ws.dxd[k];
            }
        }
        // e = K_v dxd + K_p dx
        pinv::with_dims(
            n,
            m2,
            pinv::ImageError {
                kv: g.kv.as_slice(),
                kp: g.kp.as_slice(),
                dxd: ws.dxd.as_slice(),
                dx: ws.dx.as_slice(),
                e: ws.e.as_mut_slice(),
            },
        );

        ws.kin.update(meas.q);
        ws.dynamics.share_joints(&ws.kin);
        self.vision
            .regressors(&ws.kin, meas.qd, meas.x, est.theta_z, &mut ws.vis);
        for i in 0..m {
            let z = ws.vis.z_hat[i];
            if !(z > 0.0 && z.is_finite()) {
                return Err(Cause::DepthNotPositive(z));
            }
            // w = Z_hat^-1 e
            ws.w[2 * i] = ws.e[2 * i] / z;
            ws.w[2 * i + 1] = ws.e[2 * i + 1] / z;
        }
        // (42): rate_k = L_k Y_k' Z_hat^-1 e
        column_dots(&ws.vis.y_k, ws.w.as_slice(), ws.scratch_k.as_mut_slice());
        mat_vec(
            &g.l_k,
            ws.scratch_k.as_slice(),
            ws.rate_k.as_mut_slice(),
            self.diagonal[1],
        );
        // (43): rate_z = -Phi L_z Y_z(q, xdot)' Z_hat^-1 e, row block i of Y_z(q, xdot) being
        // xdot_i Y_z,i (44)
        for i in 0..m {
            ws.cz[i] = -(meas.xdot[2 * i] * ws.w[2 * i] + meas.xdot[2 * i + 1] * ws.w[2 * i + 1]);
        }
        column_dots(&ws.vis.y_z, ws.cz.as_slice(), ws.scratch_z.as_mut_slice());
        mat_vec(
            &g.l_z,
            ws.scratch_z.as_slice(),
            ws.rate_z.as_mut_slice(),
            self.diagonal[2],
        );
        self.bounds.project(est.theta_z, ws.rate_z.as_mut_slice());

        self.vision.jacobians(
            &ws.kin,
            meas.x,
            meas.xdot,
            est.theta_k,
            ws.rate_z.as_slice(),
            ws.rate_k.as_slice(),
            &mut ws.vis,
        );

        if m2 == n {
            // Jhat is square: (I - Jhat^+ Jhat) = 0, so psi cancels from qd_r and qdd_r exactly
            // (Jhat' A^-1 Jhat = I) and is not evaluated
            ws.psi.as_mut_slice().fill(0.0);
            ws.psi_dot.as_mut_slice().fill(0.0);
        } else {
            self.null_space(meas, ws)?;
        }

        // qd_r (36), its derivative qdd_r and s, through A = Jhat Jhat' (see the module docs)
        pinv::with_dims(
            n,
            m2,
            pinv::Reference {
                jh: ws.vis.jhat.as_slice(),
                jd: ws.vis.jhat_dot.as_slice(),
                psi: ws.psi.as_slice(),
                psi_dot: ws.psi_dot.as_slice(),
                z_hat: ws.vis.z_hat.as_slice(),
                z_hat_dot: ws.vis.z_hat_dot.as_slice(),
                xr_d: ws.xr_d.as_slice(),
                xr_dd: ws.xr_dd.as_slice(),
                qd: meas.qd,
                a: ws.a.as_mut_slice(),
                b: ws.b.as_mut_slice(),
                bd: ws.bd.as_mut_slice(),
                lam: ws.lam.as_mut_slice(),
                lam_d: ws.lam_d.as_mut_slice(),
                tmp_n: ws.tmp_n.as_mut_slice(),
                tmp_n2: ws.tmp_n2.as_mut_slice(),
                qd_r: ws.qd_r.as_mut_slice(),
                qdd_r: ws.qdd_r.as_mut_slice(),
                s: ws.s.as_mut_slice(),
            },
        )
        .map_err(|ratio| Cause::JacobianRankLost(ratio.max(0.0)))?;

        // Y_d(q, qd, qd_r, qdd_r) theta_d and Y_d' s on the nominal chain by O(n) recursive
        // passes (Y_d itself is never formed); base parameters scatter into their columns
        let indep: Option<&[usize]> = match &self.dyn_params {
            DynParams::Standard => None,
            DynParams::Base(b) => Some(&b.independent),
        };
        match indep {
            None => ws.theta_std.copy_from_slice(est.theta_d),
            Some(ix) => {
                ws.theta_std.fill(0.0);
                for (k, c) in ix.iter().enumerate() {
                    ws.theta_std[*c] = est.theta_d[k];
                }
            }
        }
        // both products share one set of joint transforms and one forward pass
        let (y_theta, yt_s) = ws.dynamics.regressor_mul_and_tr_mul(
            &self.chain,
            meas.q,
            meas.qd,
            ws.qd_r.as_slice(),
            ws.qdd_r.as_slice(),
            ws.theta_std.as_slice(),
            ws.s.as_slice(),
        );
        // u = -Jhat' Z_hat^-1 e + Y_d theta_d - K_s s (40)
        pinv::with_dims(
            n,
            m2,
            pinv::Torque {
                y_theta: y_theta.as_slice(),
                jh: ws.vis.jhat.as_slice(),
                w: ws.w.as_slice(),
                k_s: g.k_s.as_slice(),
                s: ws.s.as_slice(),
                u: ws.u.as_mut_slice(),
            },
        );
        // (41): rate_d = -L_d Y_d' s
        let yt_s = yt_s.as_slice();
        for (k, o) in ws.scratch_d.as_mut_slice().iter_mut().enumerate() {
            *o = -yt_s[indep.map_or(k, |ix| ix[k])];
        }
        mat_vec(
            &g.l_d,
            ws.scratch_d.as_slice(),
            ws.rate_d.as_mut_slice(),
            self.diagonal[0],
        );
        if !all_finite(ws.u.as_slice()) {
            return Err(Cause::NonFiniteState("the torque u"));
        }
        Ok(())
    }

    /// psi(q) of (36) and its time derivative along qd, into `ws.psi`, `ws.psi_dot`.
    #[inline(always)]
    fn null_space(
        &self,
        meas: &MultiMeasurement,
        ws: &mut MultiWorkspace,
    ) -> std::result::Result<(), Cause> {
        let n = meas.q.len();
        if matches!(self.redundancy, Redundancy::None) && self.custom.is_none() {
            ws.psi.as_mut_slice().fill(0.0);
            ws.psi_dot.as_mut_slice().fill(0.0);
            return Ok(());
        }
        let analytic = match &self.custom {
            Some(f) => {
                let ok = f.eval(meas.q, ws.psi.as_mut_slice(), &mut ws.psi_jac)?;
                if !all_finite(ws.psi.as_slice()) {
                    return Err(Cause::NonFiniteInput("the null-space term psi"));
                }
                ok
            }
            None => self.psi_at(
                meas.q,
                &mut ws.kin_tmp,
                &mut ws.pj,
                &mut ws.psi,
                &mut ws.psi_jac,
            )?,
        };
        if analytic {
            mat_vec(&ws.psi_jac, meas.qd, ws.psi_dot.as_mut_slice(), false);
            return Ok(());
        }
        // central difference along qd
        let speed = meas.qd.iter().map(|v| v * v).sum::<f64>().sqrt();
        if speed == 0.0 {
            ws.psi_dot.as_mut_slice().fill(0.0);
            return Ok(());
        }
        let h = 1e-6 / speed;
        for sign in [1.0, -1.0] {
            for j in 0..n {
                ws.q_tmp[j] = meas.q[j] + sign * h * meas.qd[j];
            }
            let target = if sign > 0.0 {
                &mut ws.psi_tmp
            } else {
                &mut ws.psi_dot
            };
            match &self.custom {
                Some(f) => {
                    f.eval(ws.q_tmp.as_slice(), target.as_mut_slice(), &mut ws.psi_jac)?;
                }
                None => {
                    self.psi_at(
                        ws.q_tmp.as_slice(),
                        &mut ws.kin_tmp,
                        &mut ws.pj,
                        target,
                        &mut ws.psi_jac,
                    )?;
                }
            }
        }
        for j in 0..n {
            ws.psi_dot[j] = (ws.psi_tmp[j] - ws.psi_dot[j]) / (2.0 * h);
        }
        Ok(())
    }
}
