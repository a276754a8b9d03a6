//! The Section IV tracker on a generic serial chain: [`ChainModel`] is the robot side of the
//! one tracker ([`crate::control::tracker::Tracker`]) for a [`SerialChain`] (its Slotine–Li
//! products by O(n) recursive passes, theta_d standard or base parameters), and [`MultiTracker`] is
//! the tracker with that robot side and the automatic [`VisionModel`] of m points: (36)–(43) with
//! the projection (24), the null-space objective psi, and the optional joint damping `-K_s s`.
//!
//! The tracker holds only the controller's *nominal* chain (for the kinematic structure and the
//! Slotine–Li regressor) and the [`VisionModel`] built from nominal values; it never sees the
//! plant.

use nalgebra::{Matrix3, Vector3};

use crate::algebra::error::{Cause, Error, Result};
use crate::algebra::trajectory::Trajectory;
use crate::models::camera::vision::{VisionEval, VisionModel};
use crate::models::robot::chain::base::BaseParameters;
use crate::models::robot::chain::dynamics::Dynamics;
use crate::models::robot::chain::{Kinematics, SerialChain};

pub use crate::control::tracker::{
    check_spd as check_spd_dyn, Bounds, DynSizes, Gains as MultiGains, MultiEstimates,
    MultiMeasurement, NullSpaceFn, Redundancy, RobotModel,
};
use crate::control::tracker::{CameraModel, Tracker, Workspace};

/// How theta_d is parameterised: the 12 n standard parameters, or the identifiable base set.
#[derive(Debug, Clone, PartialEq)]
pub enum DynParams {
    Standard,
    Base(BaseParameters),
}

/// The robot side of the tracker for a serial chain: the controller's nominal chain (joint
/// structure for the kinematics and Y_d) and the parameterisation of theta_d.
#[derive(Debug, Clone, PartialEq)]
pub struct ChainModel {
    pub chain: SerialChain,
    pub dyn_params: DynParams,
}

/// Buffers of [`ChainModel`]: the nominal kinematics shared with the camera side, the
/// recursive dynamics, and the scratch of the manipulability objective.
#[derive(Debug, Clone)]
pub struct ChainWs {
    pub kin: Kinematics,
    pub dynamics: Dynamics,
    theta_std: Vec<f64>,
    yt_s: Vec<f64>,
    kin_tmp: Kinematics,
    pj: Vec<f64>,
}

impl RobotModel for ChainModel {
    type Ws = ChainWs;

    #[inline(always)]
    fn dof(&self) -> usize {
        self.chain.dof()
    }

    fn n_theta_d(&self) -> usize {
        match &self.dyn_params {
            DynParams::Standard => self.chain.n_params(),
            DynParams::Base(b) => b.independent.len(),
        }
    }

    fn workspace(&self) -> ChainWs {
        let n = self.chain.dof();
        ChainWs {
            kin: Kinematics::new(&self.chain),
            dynamics: Dynamics::new(&self.chain),
            theta_std: vec![0.0; self.chain.n_params()],
            yt_s: vec![0.0; self.n_theta_d()],
            kin_tmp: Kinematics::new(&self.chain),
            pj: vec![0.0; 3 * n],
        }
    }

    #[inline(always)]
    fn update(&self, ws: &mut ChainWs, q: &[f64], _qd: &[f64]) {
        ws.kin.update(q);
        ws.dynamics.share_joints(&ws.kin);
    }

    /// Y_d(q, qd, qd_r, qdd_r) theta_d and Y_d' s on the nominal chain by O(n) recursive passes
    /// (Y_d itself is never formed); base parameters scatter into their columns.
    #[inline(always)]
    fn products<'w>(
        &self,
        ws: &'w mut ChainWs,
        q: &[f64],
        qd: &[f64],
        v: &[f64],
        a: &[f64],
        theta_d: &[f64],
        s: &[f64],
    ) -> (&'w [f64], &'w [f64]) {
        let indep: Option<&[usize]> = match &self.dyn_params {
            DynParams::Standard => None,
            DynParams::Base(b) => Some(&b.independent),
        };
        match indep {
            None => ws.theta_std.copy_from_slice(theta_d),
            Some(ix) => {
                ws.theta_std.fill(0.0);
                for (&c, &t) in ix.iter().zip(theta_d) {
                    ws.theta_std[c] = t;
                }
            }
        }
        // both products share one set of joint transforms and one forward pass
        let (y_theta, yt_s) = ws.dynamics.regressor_mul_and_tr_mul(
            &self.chain,
            q,
            qd,
            v,
            a,
            ws.theta_std.as_slice(),
            s,
        );
        let yt_s = yt_s.as_slice();
        match indep {
            None => ws.yt_s.copy_from_slice(yt_s),
            Some(ix) => {
                for (o, &c) in ws.yt_s.iter_mut().zip(ix) {
                    *o = yt_s[c];
                }
            }
        }
        (y_theta.as_slice(), ws.yt_s.as_slice())
    }

    fn joint_limits(&self, i: usize) -> Option<(f64, f64)> {
        let j = &self.chain.joints[i];
        (j.lower.is_finite() && j.upper.is_finite() && j.upper > j.lower)
            .then_some((j.lower, j.upper))
    }

    fn has_point_jacobians(&self) -> bool {
        true
    }

    /// `gain grad w`, `w = sqrt(det(J J'))`: `dw/dq_k = w tr(J' A^-1 dJ/dq_k)` with
    /// `dJ_j/dq_k = a_k x J_j (k <= j)`, `a_j x J_k (k > j)`; columns beyond the point's link
    /// are zero. A singular point Jacobian gives no gradient information (zero).
    fn manipulability_gradient(
        &self,
        ws: &mut ChainWs,
        q: &[f64],
        link: usize,
        offset: &Vector3<f64>,
        gain: f64,
        out: &mut [f64],
    ) -> std::result::Result<(), Cause> {
        let n = q.len();
        let (kin, pj) = (&mut ws.kin_tmp, &mut ws.pj);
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
                out.fill(0.0);
                return Ok(());
            }
        };
        let w = det.sqrt();
        for (k, o) in out.iter_mut().enumerate().take(n) {
            let mut acc = 0.0;
            for j in 0..n {
                let d = if k <= j {
                    kin.axis[k].cross(&col(j))
                } else {
                    kin.axis[j].cross(&col(k))
                };
                acc += col(j).dot(&(ainv * d));
            }
            *o = gain * w * acc;
        }
        Ok(())
    }
}

/// The Section IV tracker: a serial chain and the automatic [`VisionModel`] of m points.
pub type MultiTracker = Tracker<ChainModel, VisionModel, DynSizes>;

/// Its preallocated buffers.
pub type MultiWorkspace = Workspace<ChainModel, VisionModel, DynSizes>;

impl CameraModel<ChainModel> for VisionModel {
    type Ws = VisionEval;

    #[inline(always)]
    fn n_points(&self) -> usize {
        VisionModel::n_points(self)
    }
    fn n_theta_k(&self) -> usize {
        VisionModel::n_theta_k(self)
    }
    fn n_theta_z(&self) -> usize {
        VisionModel::n_theta_z(self)
    }
    fn theta_z_name(&self, i: usize) -> String {
        self.theta_z_names()[i].clone()
    }
    fn workspace(&self) -> VisionEval {
        VisionModel::workspace(self)
    }
    /// The depths of a general camera and chain depend on q: the box is checked at q0 when a
    /// run is built ([`crate::loops::multisim::MultiSim::new`]).
    fn check_bounds(&self, _bounds: &Bounds, _field: &str) -> Result<()> {
        Ok(())
    }
    #[inline(always)]
    fn regressors(
        &self,
        rob: &ChainWs,
        qd: &[f64],
        x: &[f64],
        theta_z: &[f64],
        ws: &mut VisionEval,
    ) {
        VisionModel::regressors(self, &rob.kin, qd, x, theta_z, ws);
    }
    #[inline(always)]
    fn z_hat<'w>(&self, ws: &'w VisionEval) -> &'w [f64] {
        ws.z_hat.as_slice()
    }
    #[inline(always)]
    fn y_k_tr_mul(&self, _rob: &ChainWs, ws: &VisionEval, _x: &[f64], w: &[f64], out: &mut [f64]) {
        column_dots(&ws.y_k, w, out);
    }
    #[inline(always)]
    fn y_z_tr_mul(&self, ws: &VisionEval, c: &[f64], out: &mut [f64]) {
        column_dots(&ws.y_z, c, out);
    }
    #[inline(always)]
    fn jacobians(
        &self,
        rob: &ChainWs,
        x: &[f64],
        xdot: &[f64],
        theta_k: &[f64],
        _theta_z: &[f64],
        rate_z: &[f64],
        rate_k: &[f64],
        ws: &mut VisionEval,
    ) {
        VisionModel::jacobians(self, &rob.kin, x, xdot, theta_k, rate_z, rate_k, ws);
    }
    #[inline(always)]
    fn jhat<'w>(&self, ws: &'w VisionEval) -> &'w [f64] {
        ws.jhat.as_slice()
    }
    #[inline(always)]
    fn jhat_dot<'w>(&self, ws: &'w VisionEval) -> &'w [f64] {
        ws.jhat_dot.as_slice()
    }
    #[inline(always)]
    fn z_hat_dot<'w>(&self, ws: &'w VisionEval) -> &'w [f64] {
        ws.z_hat_dot.as_slice()
    }
}

/// `out_p = column_p(m)' v` for every column of `m` (the column length fixed at compile time
/// for 1, 2, 3, 4 and 6 rows, the common numbers of points and image coordinates; a general
/// loop for the others).
#[inline(always)]
fn column_dots(m: &nalgebra::DMatrix<f64>, v: &[f64], out: &mut [f64]) {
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
    /// A validated tracker of a chain and m points (Section IV), over [`Tracker::build`].
    #[allow(clippy::too_many_arguments)]
    pub fn for_chain(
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
        if vision.dof() != n {
            return Err(Error::config(
                "points",
                format!("points on a {n}-joint chain"),
                vision.dof(),
            ));
        }
        let robot = ChainModel { chain, dyn_params };
        let sizes = DynSizes {
            n,
            m: vision.n_points(),
            p: robot.n_theta_d(),
            nk: vision.n_theta_k(),
            nz: vision.n_theta_z(),
        };
        Tracker::build(
            robot,
            vision,
            gains,
            bounds,
            "bounds",
            trajectories,
            redundancy,
            custom.map(std::sync::Arc::from),
            sizes,
        )
    }

    /// The controller's nominal chain.
    pub fn chain(&self) -> &SerialChain {
        &self.robot.chain
    }

    /// One evaluation of (36), its derivative, the control law (40) and the adaptation laws
    /// (41)–(43) with the projection (24). Results are left in `ws` (`ws.u`, `ws.rate_*`, ...).
    /// Allocation-free with the built-in objectives (a user callback may allocate).
    ///
    /// Fails when an input is not finite, a z_hat_i <= 0, or `Jhat Jhat'` loses rank.
    ///
    /// Runs the copy compiled for the CPU's instruction set ([`crate::algebra::isa`]; the results
    /// are the same bit for bit).
    pub fn evaluate(
        &self,
        meas: &MultiMeasurement,
        est: &MultiEstimates,
        ws: &mut MultiWorkspace,
    ) -> std::result::Result<(), Cause> {
        #[cfg(target_arch = "x86_64")]
        if crate::algebra::isa::preferred() == crate::algebra::isa::Isa::X86_64V3 {
            // SAFETY: `preferred` hands out x86-64-v3 only on a CPU that supports it
            return unsafe { self.evaluate_v3(meas, est, ws) };
        }
        self.evaluate_inline(meas, est, ws)
    }

    crate::algebra::isa::v3_fn! {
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
        self.run(meas, est, ws)
    }
}

#[cfg(test)]
mod tests {
    use super::column_dots;
    use nalgebra::DMatrix;

    /// `column_dots` is `m' v` (1, 3 and 7 columns) for 1 to 8 rows: the fixed-size arms (1,
    /// 2, 3, 4, 6 rows) and the general loop (5, 7, 8 rows), bit for bit the sum in row order.
    #[test]
    fn column_dots_is_the_transposed_product_for_every_row_count() {
        for rows in 1..=8 {
            for cols in [1, 3, 7] {
                let m = DMatrix::from_fn(rows, cols, |r, c| {
                    ((r * 7 + c * 3) % 11) as f64 * 0.37 - 1.5 + r as f64 * 1e-3
                });
                let v: Vec<f64> = (0..rows).map(|r| 0.5 - r as f64 * 0.83).collect();
                let mut out = vec![f64::NAN; cols];
                column_dots(&m, &v, &mut out);
                for (c, o) in out.iter().enumerate() {
                    let mut want = 0.0;
                    for (r, vr) in v.iter().enumerate() {
                        want += m[(r, c)] * vr;
                    }
                    assert_eq!(o.to_bits(), want.to_bits(), "{rows} x {cols}, column {c}");
                }
            }
        }
    }
}
