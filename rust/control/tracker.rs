//! The one adaptive visual tracker: reference velocity (13)/(36) with the null-space term psi,
//! its exact derivative (14), control law (20)/(40), adaptation laws (21)–(23)/(41)–(43) with
//! the projection (24), and the optional joint damping `-K_s s`. Written once, generic over two
//! seams:
//!
//! - the **robot side** ([`RobotModel`]): the controller's nominal kinematic structure and the
//!   Slotine–Li products `Y_d(q, qd, qd_r, qdd_r) theta_d` and `Y_d' s` of (19)/(39). The
//!   paper's arm with its 10 hand-derived parameters ([`crate::models::robot::arm3::Arm3Model`]) is one
//!   implementation, a [`crate::models::robot::chain::SerialChain`] ([`crate::control::multi::ChainModel`]) another;
//! - the **camera side** ([`CameraModel`]): the depth and kinematic regressors Y_z, Y_k of
//!   Property 4 / (44), the approximate Jacobian Jhat (8)/(34) and their rates. The paper's
//!   camera with its 6 theta_k and 3 theta_z ([`crate::models::camera::paper::PaperCamera`]) is one, the
//!   automatic [`crate::models::camera::vision::VisionModel`] of m points the other.
//!
//! A third parameter, [`Sizes`], says whether the buffers of one evaluation have sizes known at
//! compile time (the paper's case, [`PaperSizes`]: everything on the stack, loops unrolled) or
//! at run time ([`DynSizes`]); the algorithm and the order of its arithmetic are the same.
//!
//! [`Tracker::run`] is a function of the measurements and the controller's own estimates; the
//! tracker holds only the controller's *nominal* models and never sees the plant.
//!
//! With `b = Z_hat xdot_r - Jhat psi`, `A = Jhat Jhat'` and `lambda = A^-1 b`, (36) is
//! `qd_r = Jhat' lambda + psi` (for one point, (13): `Z_hat = z_hat I`), so its total time
//! derivative (14) is `qdd_r = Jhat_dot' lambda + Jhat' A^-1 (b_dot - A_dot lambda) + psi_dot`
//! with `A_dot = Jhat_dot Jhat' + Jhat Jhat_dot'` and
//! `b_dot = Z_hat_dot xdot_r + Z_hat xddot_r - Jhat_dot psi - Jhat psi_dot`; Jhat_dot and
//! Z_hat_dot include the estimates' rates (22)–(23)/(42)–(43), which do not depend on qdd_r.

use std::sync::Arc;

use nalgebra::{DMatrix, DVector, Vector3};

use crate::algebra::error::{Cause, Error, Result};
use crate::algebra::pinv;
use crate::algebra::trajectory::Trajectory;

// ------------------------------------------------------------------------------------ seams

/// The robot side of the tracker: the controller's nominal model of the arm.
pub trait RobotModel: Send + Sync {
    /// Per-evaluation buffers (joint kinematics shared with the camera side, the products).
    type Ws: Clone + Send + std::fmt::Debug;
    /// Number of joints n.
    fn dof(&self) -> usize;
    /// Number of dynamic parameters p (the length of theta_d).
    fn n_theta_d(&self) -> usize;
    /// A workspace.
    fn workspace(&self) -> Self::Ws;
    /// The joint kinematics at the measured (q, qd), for the camera side and the products.
    fn update(&self, ws: &mut Self::Ws, q: &[f64], qd: &[f64]);
    /// (19)/(39): `(Y_d(q, qd, v, a) theta_d, Y_d(q, qd, v, a)' s)` with `v = qd_r`,
    /// `a = qdd_r`, after [`Self::update`] at (q, qd).
    #[allow(clippy::too_many_arguments)]
    fn products<'w>(
        &self,
        ws: &'w mut Self::Ws,
        q: &[f64],
        qd: &[f64],
        v: &[f64],
        a: &[f64],
        theta_d: &[f64],
        s: &[f64],
    ) -> (&'w [f64], &'w [f64]);
    /// Finite position limits of joint i, if it has them (for [`Redundancy::JointLimits`]).
    fn joint_limits(&self, i: usize) -> Option<(f64, f64)>;
    /// `gain grad w(q)` of the manipulability `w = sqrt(det(J J'))` of the point `offset` on
    /// `link` into `out`; `Ok(false)` when the model cannot give it (the tracker refuses the
    /// objective at construction: see [`Self::has_point_jacobians`]).
    fn manipulability_gradient(
        &self,
        ws: &mut Self::Ws,
        q: &[f64],
        link: usize,
        offset: &Vector3<f64>,
        gain: f64,
        out: &mut [f64],
    ) -> std::result::Result<(), Cause>;
    /// Whether [`Self::manipulability_gradient`] is implemented.
    fn has_point_jacobians(&self) -> bool;
}

/// The camera side of the tracker: the parameterisation of Property 4 for m points.
pub trait CameraModel<R: RobotModel>: Send + Sync {
    /// Per-evaluation buffers.
    type Ws: Clone + Send + std::fmt::Debug;
    /// Number of feature points m.
    fn n_points(&self) -> usize;
    /// Lengths of theta_k and theta_z.
    fn n_theta_k(&self) -> usize;
    fn n_theta_z(&self) -> usize;
    /// Names of the theta_z entries (for messages).
    fn theta_z_name(&self, i: usize) -> String;
    /// A workspace.
    fn workspace(&self) -> Self::Ws;
    /// Any check of the projection box that this parameterisation can make without a state
    /// (the paper's camera: z_hat > 0 over the whole workspace); `field` names the bounds.
    fn check_bounds(&self, bounds: &Bounds, field: &str) -> Result<()>;
    /// After the robot side's update: the depth regressors (6)/(44) and z_hat_i at theta_z, and
    /// whatever the products below need. `x` is the measured image, `[u0, v0, u1, v1, ...]`.
    fn regressors(&self, rob: &R::Ws, qd: &[f64], x: &[f64], theta_z: &[f64], ws: &mut Self::Ws);
    /// The estimated depths z_hat_i (after [`Self::regressors`]).
    fn z_hat<'w>(&self, ws: &'w Self::Ws) -> &'w [f64];
    /// `out = Y_k(q, qd, x)' w` (22)/(42).
    fn y_k_tr_mul(&self, rob: &R::Ws, ws: &Self::Ws, x: &[f64], w: &[f64], out: &mut [f64]);
    /// `out = sum_i c_i Y_z,i'` (23)/(43), one `c_i` per point.
    fn y_z_tr_mul(&self, ws: &Self::Ws, c: &[f64], out: &mut [f64]);
    /// Jhat (8)/(34), its total time derivative along (qd, xdot, the estimates' rates), and
    /// z_hat_dot.
    #[allow(clippy::too_many_arguments)]
    fn jacobians(
        &self,
        rob: &R::Ws,
        x: &[f64],
        xdot: &[f64],
        theta_k: &[f64],
        theta_z: &[f64],
        rate_z: &[f64],
        rate_k: &[f64],
        ws: &mut Self::Ws,
    );
    /// Jhat and Jhat_dot (`2m x n`, column-major) and z_hat_dot (m), after [`Self::jacobians`].
    fn jhat<'w>(&self, ws: &'w Self::Ws) -> &'w [f64];
    fn jhat_dot<'w>(&self, ws: &'w Self::Ws) -> &'w [f64];
    fn z_hat_dot<'w>(&self, ws: &'w Self::Ws) -> &'w [f64];
}

// ------------------------------------------------------------------------------------ sizes

/// The sizes of one evaluation and the storage of its buffers.
pub trait Sizes: Copy + Send + Sync + std::fmt::Debug {
    /// One flat buffer holding every vector of an evaluation.
    type Buf: AsRef<[f64]> + AsMut<[f64]> + Clone + Send + std::fmt::Debug;
    /// n joints, m points, p = n_theta_d, n_k, n_z.
    fn dims(&self) -> DynSizes;
    /// A zeroed buffer of [`buffer_len`] entries.
    fn buffer(&self) -> Self::Buf;
}

/// The length of the flat buffer of one evaluation.
pub const fn buffer_len(d: DynSizes) -> usize {
    let DynSizes { n, m, p, nk, nz } = d;
    let m2 = 2 * m;
    10 * n + 13 * m2 + m2 * m2 + m + 2 * p + 2 * nk + 2 * nz
}

/// Sizes known at run time (any chain, any number of points), and the sizes of any
/// [`Sizes`] as numbers ([`Sizes::dims`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DynSizes {
    /// Joints.
    pub n: usize,
    /// Feature points.
    pub m: usize,
    /// Dynamic parameters theta_d.
    pub p: usize,
    /// Kinematic parameters theta_k.
    pub nk: usize,
    /// Depth parameters theta_z.
    pub nz: usize,
}

impl std::fmt::Display for DynSizes {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let DynSizes { n, m, p, nk, nz } = self;
        write!(f, "n = {n}, m = {m}, p = {p}, n_k = {nk}, n_z = {nz}")
    }
}

impl Sizes for DynSizes {
    type Buf = Vec<f64>;
    #[inline(always)]
    fn dims(&self) -> DynSizes {
        *self
    }
    fn buffer(&self) -> Vec<f64> {
        vec![0.0; buffer_len(*self)]
    }
}

/// The paper's sizes (3 joints, 1 point, 10 theta_d, 6 theta_k, 3 theta_z), fixed at compile
/// time: the buffers live on the stack.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PaperSizes;

const PAPER_DIMS: DynSizes = DynSizes {
    n: 3,
    m: 1,
    p: 10,
    nk: 6,
    nz: 3,
};
const PAPER_LEN: usize = buffer_len(PAPER_DIMS);

impl Sizes for PaperSizes {
    type Buf = [f64; PAPER_LEN];
    #[inline(always)]
    fn dims(&self) -> DynSizes {
        PAPER_DIMS
    }
    #[inline(always)]
    fn buffer(&self) -> [f64; PAPER_LEN] {
        [0.0; PAPER_LEN]
    }
}

// ------------------------------------------------------------------------------- settings

/// A non-decreasing schedule `rho(t)` of the kinematic and depth adaptation gains:
/// `L_k(t) = rho(t) L_k`, `L_z(t) = rho(t) L_z` in (22)–(23)/(42)–(43), `rho = from` until
/// `start`, rising linearly to 1 at `end` and 1 after. Since `rho` never decreases,
/// `d/dt L(t)^-1 <= 0`, so V of (26)/(46) with `L(t)` gets the extra term
/// `1/2 dth' (d/dt L(t)^-1) dth <= 0` in its derivative, and (31)/(50) still holds: the
/// estimates can learn slowly through the initial transient (whose energy bounds how far they
/// can move) and faster once it is over. [`Ramp::NONE`] is the paper's constant gains.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ramp {
    pub start: f64,
    pub end: f64,
    pub from: f64,
}

impl Ramp {
    /// Constant gains (rho = 1).
    pub const NONE: Ramp = Ramp {
        start: 0.0,
        end: 0.0,
        from: 1.0,
    };

    /// rho(t).
    #[inline(always)]
    pub fn at(&self, t: f64) -> f64 {
        if t >= self.end {
            1.0
        } else if t <= self.start {
            self.from
        } else {
            self.from + (1.0 - self.from) * (t - self.start) / (self.end - self.start)
        }
    }

    /// `0 <= start <= end` finite, `0 < from <= 1`; fields named `{field}.start`, ...
    pub fn validate(&self, field: &str) -> Result<()> {
        if !(self.start.is_finite() && self.start >= 0.0) {
            return Err(Error::config(
                format!("{field}.start"),
                "a finite time >= 0 (s)",
                self.start,
            ));
        }
        if !(self.end.is_finite() && self.end >= self.start) {
            return Err(Error::config(
                format!("{field}.end"),
                "a finite time >= its start (s)",
                self.end,
            ));
        }
        if !(self.from > 0.0 && self.from <= 1.0) {
            return Err(Error::config(
                format!("{field}.share"),
                "a number in (0, 1] (the gains' share until the start)",
                self.from,
            ));
        }
        Ok(())
    }
}

/// Gains of (13)/(36) and (20)–(23)/(40)–(43). Matrices symmetric positive definite (K_s may be
/// zero).
#[derive(Debug, Clone, PartialEq)]
pub struct Gains {
    /// K_p and K_v, `2m x 2m`, on pixel errors of all points stacked `[u0, v0, u1, v1, ...]`.
    pub kp: DMatrix<f64>,
    pub kv: DMatrix<f64>,
    /// alpha of (9).
    pub alpha: f64,
    /// L_d (p x p), L_k (n_k x n_k), L_z (n_z x n_z), SPD; L_z also diagonal (see
    /// [`check_l_z_diagonal`]: the projection argument of (30)–(31)/(49)–(50) needs it).
    pub l_d: DMatrix<f64>,
    pub l_k: DMatrix<f64>,
    pub l_z: DMatrix<f64>,
    /// Joint damping K_s (n x n): zero (the paper) or SPD; adds `-s'K_s s` to Vdot.
    pub k_s: DMatrix<f64>,
    /// The schedule of L_k and L_z ([`Ramp::NONE`]: constant, the paper's).
    pub ramp: Ramp,
    /// The image velocity in the depth law's regressor `Y_z(q, xdot)` of (23)/(43)-(44):
    /// false, the measured one (the paper's); true, the desired one `xd_d` (desired
    /// compensation, in the spirit of Sadegh and Horowitz): exact and noise-free behind a
    /// camera, whose measured velocity is a delayed, filtered difference of frames. Then (30)
    /// keeps the term `(z~_i / zhat_i) dxd_i' e_i` per point, and with `K_v = k_v I`,
    /// `K_p = beta alpha K_v`,
    /// `Vdot <= -k_v [(1 - eps) |dxd|^2 - eps beta alpha |dxd| |dx| + beta alpha^2 |dx|^2]`
    /// (eps the largest `|zhat_i - z_i| / zhat_i`), negative definite
    /// while `eps < 2 (sqrt(1 + beta) - 1) / beta` (0.83 for the designed `beta = 1`): the
    /// guarantee holds while the projection's box keeps the depth estimates that close.
    pub depth_desired: bool,
}

/// Checks that `m` is a symmetric positive definite `n x n` matrix.
pub fn check_spd(field: &str, m: &DMatrix<f64>, n: usize) -> Result<()> {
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

impl Gains {
    /// Checks every gain for `m` points, `p` dynamic parameters, `n_k`, `n_z` and `n` joints;
    /// fields are named `{prefix}.kp`, ...
    pub fn validate(&self, prefix: &str, dims: DynSizes) -> Result<()> {
        let DynSizes { n, m, p, nk, nz } = dims;
        check_spd(&format!("{prefix}.kp"), &self.kp, 2 * m)?;
        check_spd(&format!("{prefix}.kv"), &self.kv, 2 * m)?;
        if !(self.alpha.is_finite() && self.alpha > 0.0) {
            return Err(Error::config(
                format!("{prefix}.alpha"),
                "a finite number > 0",
                self.alpha,
            ));
        }
        check_spd(&format!("{prefix}.l_d"), &self.l_d, p)?;
        check_spd(&format!("{prefix}.l_k"), &self.l_k, nk)?;
        check_spd(&format!("{prefix}.l_z"), &self.l_z, nz)?;
        if self.k_s.nrows() != n || self.k_s.ncols() != n {
            return Err(Error::config(
                format!("{prefix}.k_s"),
                format!("a {n}x{n} matrix (zero or SPD)"),
                format!("{}x{}", self.k_s.nrows(), self.k_s.ncols()),
            ));
        }
        if self.k_s.iter().any(|v| *v != 0.0) {
            check_spd(&format!("{prefix}.k_s"), &self.k_s, n)?;
        }
        self.ramp.validate(&format!("{prefix}.ramp"))
    }
}

/// Refuses a non-diagonal L_z (field `field`).
///
/// Decision: with the rate (23)/(43) `-Phi L_z Y_z' Zhat^-1 e`, the theta_z term of Vdot is
/// `dth_z' L_z^-1 Phi L_z Y_z' Zhat^-1 e`, and (30)/(49) follows only if `L_z^-1 Phi L_z = Phi`,
/// i.e. L_z commutes with every 0/1 diagonal Phi, i.e. L_z is diagonal. Then each entry of the
/// left-over term `-dth_z' (I - Phi) Y_z' Zhat^-1 e` is <= 0 (a component is frozen only on a
/// bound, with the raw rate pointing out of a box that holds the truth), which gives (31)/(50).
/// With off-diagonal entries a frozen component still moves V through the others and V can
/// rise. Every box is finite ([`Bounds::validate`]), so a bound can always become active: a
/// full L_z is refused outright rather than accepted with a guarantee that holds only while no
/// bound is active.
pub fn check_l_z_diagonal(field: &str, l_z: &DMatrix<f64>) -> Result<()> {
    if !is_diagonal(l_z) {
        return Err(Error::config(
            field,
            "a diagonal matrix (scalar or diagonal entries): the projection (24) keeps V (26)/(46) non-increasing only if L_z commutes with Phi, see (30)/(49)",
            "a matrix with off-diagonal entries",
        ));
    }
    Ok(())
}

/// The box `[theta_min, theta_max]` of the projection (24) on theta_z.
#[derive(Debug, Clone, PartialEq)]
pub struct Bounds {
    pub min: DVector<f64>,
    pub max: DVector<f64>,
}

impl Bounds {
    /// Checks `n_z` finite entries with `min < max` each; `name(i)` names entry i.
    pub fn validate(&self, field: &str, nz: usize, name: &dyn Fn(usize) -> String) -> Result<()> {
        if self.min.len() != nz || self.max.len() != nz {
            return Err(Error::config(
                field,
                format!("min and max of {nz} entries (one per theta_z)"),
                format!("{} and {}", self.min.len(), self.max.len()),
            ));
        }
        for i in 0..nz {
            let (lo, hi) = (self.min[i], self.max[i]);
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(Error::config(
                    field,
                    "finite min < max for every theta_z",
                    format!("{} in [{lo}, {hi}]", name(i)),
                ));
            }
        }
        Ok(())
    }

    /// Projection operator (24) applied to a raw rate in place: component i is zeroed when
    /// theta_i sits on (or beyond) a bound and the rate pushes it further out.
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
    #[inline]
    pub fn clip(&self, theta: &mut [f64]) {
        for (i, th) in theta.iter_mut().enumerate() {
            *th = th.clamp(self.min[i], self.max[i]);
        }
    }

    /// Whether theta lies in the box.
    pub fn contains(&self, theta: &[f64]) -> bool {
        theta
            .iter()
            .enumerate()
            .all(|(i, v)| *v >= self.min[i] && *v <= self.max[i])
    }
}

/// The null-space objective psi of (13)/(36): `psi = -gain * grad H(q)` for a cost H.
/// With as many image coordinates as joints (`2m = n`) there is no null space: psi cancels
/// exactly and is not evaluated (a callback is then never called).
#[derive(Debug, Clone, PartialEq)]
pub enum Redundancy {
    /// psi = 0 (the paper's simulation).
    None,
    /// Rest posture: `H = 1/2 sum_i (q_i - q_rest_i)^2`, `psi = -gain (q - q_rest)`.
    RestPosture { gain: f64, q_rest: Vec<f64> },
    /// Joint-limit avoidance (Liegeois): `H = 1/(2n) sum_i ((q_i - mid_i) / range_i)^2` over
    /// the joints with finite limits of the controller's nominal model.
    JointLimits { gain: f64 },
    /// Manipulability of a point, `w = sqrt(det(J J'))` with J its 3 x n translational
    /// Jacobian on the nominal model: `psi = +gain grad w`. Its time derivative is a central
    /// difference of the analytic gradient along qd (step 1e-6 / |qd|), the one non-exact term
    /// of qdd_r when this objective is chosen.
    Manipulability {
        gain: f64,
        link: usize,
        offset: Vector3<f64>,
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

// ---------------------------------------------------------------------------------- tracker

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

/// The tracker (immutable; evaluation state lives in [`Workspace`]).
pub struct Tracker<R: RobotModel, C: CameraModel<R>, S: Sizes> {
    /// The controller's nominal robot model.
    pub robot: R,
    /// The controller's camera parameterisation.
    pub camera: C,
    pub gains: Gains,
    pub bounds: Bounds,
    /// One desired path per feature point.
    pub trajectories: Vec<Trajectory>,
    pub redundancy: Redundancy,
    pub custom: Option<Arc<dyn NullSpaceFn>>,
    /// The null-space speed limit v (rad/s) of `saturate_null_space`; infinite (the default
    /// of [`Tracker::build`]): none. Set through [`Tracker::with_max_null_speed`].
    max_null_speed: f64,
    sizes: S,
    /// Whether L_d, L_k, L_z are diagonal (then their products cost one multiply per entry).
    diagonal: [bool; 3],
    /// Their diagonals, contiguous (so that the products vectorise).
    diag: [Vec<f64>; 3],
}

impl<R, C, S> Clone for Tracker<R, C, S>
where
    R: RobotModel + Clone,
    C: CameraModel<R> + Clone,
    S: Sizes,
{
    fn clone(&self) -> Self {
        Tracker {
            robot: self.robot.clone(),
            camera: self.camera.clone(),
            gains: self.gains.clone(),
            bounds: self.bounds.clone(),
            trajectories: self.trajectories.clone(),
            redundancy: self.redundancy.clone(),
            custom: self.custom.clone(),
            max_null_speed: self.max_null_speed,
            sizes: self.sizes,
            diagonal: self.diagonal,
            diag: self.diag.clone(),
        }
    }
}

/// Equal models and settings, and the same callback object (if any).
impl<R, C, S> PartialEq for Tracker<R, C, S>
where
    R: RobotModel + PartialEq,
    C: CameraModel<R> + PartialEq,
    S: Sizes,
{
    fn eq(&self, other: &Self) -> bool {
        let same_custom = match (&self.custom, &other.custom) {
            (None, None) => true,
            (Some(a), Some(b)) => Arc::ptr_eq(a, b),
            _ => false,
        };
        self.robot == other.robot
            && self.camera == other.camera
            && self.gains == other.gains
            && self.bounds == other.bounds
            && self.trajectories == other.trajectories
            && self.redundancy == other.redundancy
            && self.max_null_speed == other.max_null_speed
            && same_custom
    }
}

impl<R, C, S> std::fmt::Debug for Tracker<R, C, S>
where
    R: RobotModel + std::fmt::Debug,
    C: CameraModel<R> + std::fmt::Debug,
    S: Sizes,
{
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Tracker")
            .field("robot", &self.robot)
            .field("camera", &self.camera)
            .field("gains", &self.gains)
            .field("bounds", &self.bounds)
            .field("trajectories", &self.trajectories)
            .field("redundancy", &self.redundancy)
            .field("custom", &self.custom.is_some())
            .field("max_null_speed", &self.max_null_speed)
            .finish()
    }
}

/// Buffers of one evaluation; after [`Tracker::run`] they hold its results (torque, rates,
/// qd_r, qdd_r, s, x_d, errors), read through the accessors.
#[derive(Debug, Clone)]
pub struct Workspace<R: RobotModel, C: CameraModel<R>, S: Sizes> {
    pub robot: R::Ws,
    pub camera: C::Ws,
    /// d psi / dq of a callback or built-in objective (n x n; empty, and never allocated, when
    /// the tracker has no null-space objective).
    psi_jac: DMatrix<f64>,
    buf: S::Buf,
    sizes: S,
}

/// The vectors of one evaluation, carved out of the flat buffer.
struct Bufs<'a> {
    u: &'a mut [f64],
    qd_r: &'a mut [f64],
    qdd_r: &'a mut [f64],
    s: &'a mut [f64],
    psi: &'a mut [f64],
    psi_dot: &'a mut [f64],
    psi_tmp: &'a mut [f64],
    q_tmp: &'a mut [f64],
    tmp_n: &'a mut [f64],
    tmp_n2: &'a mut [f64],
    x_d: &'a mut [f64],
    dx: &'a mut [f64],
    dxd: &'a mut [f64],
    xd_d: &'a mut [f64],
    xr_d: &'a mut [f64],
    xr_dd: &'a mut [f64],
    e: &'a mut [f64],
    w: &'a mut [f64],
    b: &'a mut [f64],
    bd: &'a mut [f64],
    lam: &'a mut [f64],
    lam_d: &'a mut [f64],
    a: &'a mut [f64],
    cz: &'a mut [f64],
    rate_d: &'a mut [f64],
    scratch_d: &'a mut [f64],
    rate_k: &'a mut [f64],
    scratch_k: &'a mut [f64],
    rate_z: &'a mut [f64],
    scratch_z: &'a mut [f64],
    /// 2m zeros (never written): xdot_r and its derivative of the null-space term alone.
    zero: &'a mut [f64],
}

#[inline(always)]
fn take<'a>(rest: &mut &'a mut [f64], len: usize) -> &'a mut [f64] {
    let (a, b) = std::mem::take(rest).split_at_mut(len);
    *rest = b;
    a
}

/// Offsets of the results in the flat buffer (the order of [`carve`]).
#[inline(always)]
fn offsets(dims: DynSizes) -> [usize; 12] {
    let DynSizes { n, m, p, nk, .. } = dims;
    let m2 = 2 * m;
    let u = 0;
    let qd_r = n;
    let qdd_r = 2 * n;
    let s = 3 * n;
    let x_d = 10 * n;
    let dx = x_d + m2;
    let dxd = dx + m2;
    let rate_d = 10 * n + 12 * m2 + m2 * m2 + m;
    let rate_k = rate_d + 2 * p;
    let rate_z = rate_k + 2 * nk;
    let xd_d = dxd + m2;
    [
        u, qd_r, qdd_r, s, x_d, dx, dxd, rate_d, rate_k, rate_z, 0, xd_d,
    ]
}

#[inline(always)]
fn carve(buf: &mut [f64], dims: DynSizes) -> Bufs<'_> {
    let DynSizes { n, m, p, nk, nz } = dims;
    let m2 = 2 * m;
    let mut r = buf;
    Bufs {
        u: take(&mut r, n),
        qd_r: take(&mut r, n),
        qdd_r: take(&mut r, n),
        s: take(&mut r, n),
        psi: take(&mut r, n),
        psi_dot: take(&mut r, n),
        psi_tmp: take(&mut r, n),
        q_tmp: take(&mut r, n),
        tmp_n: take(&mut r, n),
        tmp_n2: take(&mut r, n),
        x_d: take(&mut r, m2),
        dx: take(&mut r, m2),
        dxd: take(&mut r, m2),
        xd_d: take(&mut r, m2),
        xr_d: take(&mut r, m2),
        xr_dd: take(&mut r, m2),
        e: take(&mut r, m2),
        w: take(&mut r, m2),
        b: take(&mut r, m2),
        bd: take(&mut r, m2),
        lam: take(&mut r, m2),
        lam_d: take(&mut r, m2),
        a: take(&mut r, m2 * m2),
        cz: take(&mut r, m),
        rate_d: take(&mut r, p),
        scratch_d: take(&mut r, p),
        rate_k: take(&mut r, nk),
        scratch_k: take(&mut r, nk),
        rate_z: take(&mut r, nz),
        scratch_z: take(&mut r, nz),
        zero: take(&mut r, m2),
    }
}

impl<R: RobotModel, C: CameraModel<R>, S: Sizes> Workspace<R, C, S> {
    #[inline(always)]
    fn slice(&self, which: usize, len: usize) -> &[f64] {
        let o = offsets(self.sizes.dims())[which];
        &self.buf.as_ref()[o..o + len]
    }
    /// The torque u of (20)/(40).
    #[inline(always)]
    pub fn u(&self) -> &[f64] {
        self.slice(0, self.sizes.dims().n)
    }
    /// qd_r of (13)/(36), its derivative qdd_r of (14), and s = qd - qd_r of (15)/(37).
    #[inline(always)]
    pub fn qd_r(&self) -> &[f64] {
        self.slice(1, self.sizes.dims().n)
    }
    #[inline(always)]
    pub fn qdd_r(&self) -> &[f64] {
        self.slice(2, self.sizes.dims().n)
    }
    #[inline(always)]
    pub fn s(&self) -> &[f64] {
        self.slice(3, self.sizes.dims().n)
    }
    /// Desired image points x_d, image errors x - x_d, velocity errors xdot - xd_d (2m).
    #[inline(always)]
    pub fn x_d(&self) -> &[f64] {
        self.slice(4, 2 * self.sizes.dims().m)
    }
    #[inline(always)]
    pub fn dx(&self) -> &[f64] {
        self.slice(5, 2 * self.sizes.dims().m)
    }
    /// Desired image velocities xd_d (2m).
    #[inline(always)]
    pub fn xd_d(&self) -> &[f64] {
        self.slice(11, 2 * self.sizes.dims().m)
    }
    #[inline(always)]
    pub fn dxd(&self) -> &[f64] {
        self.slice(6, 2 * self.sizes.dims().m)
    }
    /// Rates of the estimates: (21)/(41), (22)/(42), and (23)/(43) after the projection (24).
    #[inline(always)]
    pub fn rate_d(&self) -> &[f64] {
        self.slice(7, self.sizes.dims().p)
    }
    #[inline(always)]
    pub fn rate_k(&self) -> &[f64] {
        self.slice(8, self.sizes.dims().nk)
    }
    #[inline(always)]
    pub fn rate_z(&self) -> &[f64] {
        self.slice(9, self.sizes.dims().nz)
    }
}

/// The soft speed limit of the null-space motion `nu = (I - Jhat^+ Jhat) psi` of (36):
/// `psi <- c psi` with `c = 1 / sqrt(1 + |nu|^2 / v^2)`, so that the null-space term of qd_r
/// becomes `c nu`, of norm below `v` (and `nu` itself while `|nu| << v`), still in the null
/// space of Jhat. `psi_dot <- c psi_dot + c_dot psi` with `c_dot = -c^3 (nu' nu_dot) / v^2` is
/// its exact time derivative, so qdd_r (14) stays the exact derivative of qd_r.
///
/// Decision: the proof does not need psi. (47)–(49) use only `Jhat qd_r = Z_hat xdot_r`, which
/// holds for any psi, and the exactness of qdd_r in (45). So Vdot (49)–(50) is the same with
/// the limited psi, and a bounded `c nu` keeps qd_r bounded (what the convergence argument
/// needs of psi). Limiting `nu` rather than psi does not slow an objective whose gradient lies
/// mostly in the range of Jhat'.
#[inline(always)]
fn saturate_null_space(v: f64, nu: &[f64], nu_dot: &[f64], psi: &mut [f64], psi_dot: &mut [f64]) {
    let (mut nn, mut nd) = (0.0, 0.0);
    for (a, b) in nu.iter().zip(nu_dot) {
        nn += a * a;
        nd += a * b;
    }
    let inv_v2 = 1.0 / (v * v);
    let c = 1.0 / (1.0 + nn * inv_v2).sqrt();
    let c_dot = -c * c * c * nd * inv_v2;
    for (p, pd) in psi.iter_mut().zip(psi_dot.iter_mut()) {
        *pd = c * *pd + c_dot * *p;
        *p *= c;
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

/// Whether every entry of `v` is finite (branch-free: one pass, no early exit).
#[inline(always)]
pub(crate) fn all_finite(v: &[f64]) -> bool {
    v.iter().fold(true, |ok, x| ok & x.is_finite())
}

/// `out = m v` (no allocation); `diag` is `Some(the diagonal of m)` when `m` is diagonal, and
/// then the product costs one multiply per entry.
#[inline(always)]
fn mat_vec(m: &DMatrix<f64>, v: &[f64], out: &mut [f64], diag: Option<&[f64]>) {
    // on the column-major slice (nalgebra's (i, j) indexing costs more than the product here)
    let k = out.len();
    let ms = &m.as_slice()[..k * k];
    let v = &v[..k];
    if let Some(d) = diag {
        for ((o, d), x) in out.iter_mut().zip(&d[..k]).zip(v) {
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

impl<R: RobotModel, C: CameraModel<R>, S: Sizes> Tracker<R, C, S> {
    /// A validated tracker. Field names in errors: `gains.*`, `bounds_field`, `trajectory[i]`,
    /// `redundancy.*`, `points`.
    #[allow(clippy::too_many_arguments)]
    pub fn build(
        robot: R,
        camera: C,
        gains: Gains,
        bounds: Bounds,
        bounds_field: &str,
        trajectories: Vec<Trajectory>,
        redundancy: Redundancy,
        custom: Option<Arc<dyn NullSpaceFn>>,
        sizes: S,
    ) -> Result<Self> {
        let n = robot.dof();
        let m = camera.n_points();
        let dims = DynSizes {
            n,
            m,
            p: robot.n_theta_d(),
            nk: camera.n_theta_k(),
            nz: camera.n_theta_z(),
        };
        if sizes.dims() != dims {
            return Err(Error::config(
                "points",
                format!("the sizes of the models ({dims})"),
                sizes.dims(),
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
            let field = if m == 1 { "trajectory" } else { "trajectories" };
            return Err(Error::config(
                field,
                format!("one desired path per feature point ({m})"),
                trajectories.len(),
            ));
        }
        for (i, t) in trajectories.iter().enumerate() {
            if m == 1 {
                t.validate("trajectory")?;
            } else {
                t.validate(&format!("trajectory[{i}]"))?;
            }
        }
        gains.validate("gains", dims)?;
        check_l_z_diagonal("gains.l_z", &gains.l_z)?;
        bounds.validate(bounds_field, dims.nz, &|i| camera.theta_z_name(i))?;
        camera.check_bounds(&bounds, bounds_field)?;
        let gain_ok = |gain: &f64| -> Result<()> {
            if !(gain.is_finite() && *gain >= 0.0) {
                return Err(Error::config(
                    "redundancy.gain",
                    "a finite number >= 0",
                    gain,
                ));
            }
            Ok(())
        };
        match &redundancy {
            Redundancy::None => {}
            Redundancy::RestPosture { gain, q_rest } => {
                gain_ok(gain)?;
                if q_rest.len() != n || q_rest.iter().any(|v| !v.is_finite()) {
                    return Err(Error::config(
                        "redundancy.q_rest",
                        format!("{n} finite joint angles"),
                        q_rest.len(),
                    ));
                }
            }
            Redundancy::JointLimits { gain } => {
                gain_ok(gain)?;
                if (0..n).all(|i| robot.joint_limits(i).is_none()) {
                    return Err(Error::config(
                        "redundancy",
                        "an objective the controller's robot model supports (joint_limits needs finite joint limits)",
                        "joint_limits on a model without joint limits",
                    ));
                }
            }
            Redundancy::Manipulability { gain, link, offset } => {
                gain_ok(gain)?;
                if !robot.has_point_jacobians() {
                    return Err(Error::config(
                        "redundancy",
                        "an objective the controller's robot model supports (manipulability needs a serial chain)",
                        "manipulability",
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
        let diag = [
            gains.l_d.diagonal().as_slice().to_vec(),
            gains.l_k.diagonal().as_slice().to_vec(),
            gains.l_z.diagonal().as_slice().to_vec(),
        ];
        Ok(Tracker {
            robot,
            camera,
            gains,
            bounds,
            trajectories,
            redundancy,
            custom,
            max_null_speed: f64::INFINITY,
            sizes,
            diagonal,
            diag,
        })
    }

    /// The tracker with the null-space speed limited to `v` rad/s (`saturate_null_space`);
    /// `f64::INFINITY` removes the limit. A finite `v` must be > 0 (field `redundancy.max_speed`).
    pub fn with_max_null_speed(mut self, v: f64) -> Result<Self> {
        if v.is_nan() || v <= 0.0 {
            return Err(Error::config(
                "redundancy.max_speed",
                "a number > 0 (rad/s) or None (no limit)",
                v,
            ));
        }
        self.max_null_speed = v;
        Ok(self)
    }

    /// The null-space speed limit (rad/s; infinite: none).
    pub fn max_null_speed(&self) -> f64 {
        self.max_null_speed
    }

    #[inline(always)]
    fn diag_of(&self, i: usize) -> Option<&[f64]> {
        self.diagonal[i].then_some(self.diag[i].as_slice())
    }

    /// n joints, m points, p = n_theta_d, n_k, n_z.
    #[inline(always)]
    pub fn dims(&self) -> DynSizes {
        self.sizes.dims()
    }

    /// Number of dynamic parameters.
    pub fn n_theta_d(&self) -> usize {
        self.dims().p
    }

    /// A workspace for [`Self::run`].
    pub fn workspace(&self) -> Workspace<R, C, S> {
        let n = self.dims().n;
        let k = if self.has_objective() { n } else { 0 };
        Workspace {
            robot: self.robot.workspace(),
            camera: self.camera.workspace(),
            psi_jac: DMatrix::zeros(k, k),
            buf: self.sizes.buffer(),
            sizes: self.sizes,
        }
    }

    /// One evaluation of (13)/(36), its derivative (14), the control law (20)/(40) and the
    /// adaptation laws (21)–(23)/(41)–(43) with the projection (24). Results are left in `ws`.
    /// Allocation-free with the built-in objectives (a user callback may allocate).
    ///
    /// Fails when an input is not finite, a z_hat_i <= 0, or `Jhat Jhat'` loses rank.
    #[inline(always)]
    pub fn run(
        &self,
        meas: &MultiMeasurement,
        est: &MultiEstimates,
        ws: &mut Workspace<R, C, S>,
    ) -> std::result::Result<(), Cause> {
        self.check_inputs(meas, est)?;
        self.robot.update(&mut ws.robot, meas.q, meas.qd);
        self.run_updated(meas, est, ws)
    }

    /// Length and finiteness of the inputs.
    #[inline(always)]
    fn check_inputs(
        &self,
        meas: &MultiMeasurement,
        est: &MultiEstimates,
    ) -> std::result::Result<(), Cause> {
        let DynSizes { n, m, p, nk, nz } = self.dims();
        let lengths_ok = meas.q.len() == n
            && meas.qd.len() == n
            && meas.x.len() == 2 * m
            && meas.xdot.len() == 2 * m
            && est.theta_d.len() == p
            && est.theta_k.len() == nk
            && est.theta_z.len() == nz;
        if !lengths_ok {
            return Err(Cause::WrongLength(
                "a measurement or an estimate (not of this tracker's sizes)",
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
        Ok(())
    }

    /// [`Self::run`] with the robot side already updated at (q, qd) by the caller (a
    /// simulator that shares the joint trigonometry of the measured q with its plant); the
    /// inputs are still checked.
    #[inline(always)]
    pub fn run_shared(
        &self,
        meas: &MultiMeasurement,
        est: &MultiEstimates,
        ws: &mut Workspace<R, C, S>,
    ) -> std::result::Result<(), Cause> {
        self.check_inputs(meas, est)?;
        self.run_updated(meas, est, ws)
    }

    #[inline(always)]
    fn run_updated(
        &self,
        meas: &MultiMeasurement,
        est: &MultiEstimates,
        ws: &mut Workspace<R, C, S>,
    ) -> std::result::Result<(), Cause> {
        let dims = self.dims();
        let DynSizes { n, m, .. } = dims;
        let m2 = 2 * m;
        let Workspace {
            robot: rws,
            camera: cws,
            psi_jac,
            buf,
            ..
        } = ws;
        let mut b = carve(buf.as_mut(), dims);
        let g = &self.gains;
        // desired paths, errors and the reference image velocity (9)-(10)
        let mut trig = None;
        for (i, tr) in self.trajectories.iter().enumerate() {
            let d = tr.eval_cached(meas.t, &mut trig);
            for r in 0..2 {
                let k = 2 * i + r;
                b.x_d[k] = d.x[r];
                b.xd_d[k] = d.xd[r];
                b.dx[k] = meas.x[k] - d.x[r];
                b.dxd[k] = meas.xdot[k] - d.xd[r];
                b.xr_d[k] = d.xd[r] - g.alpha * b.dx[k];
                b.xr_dd[k] = d.xdd[r] - g.alpha * b.dxd[k];
            }
        }
        // e = K_v dxd + K_p dx
        pinv::with_dims(
            n,
            m2,
            pinv::ImageError {
                kv: g.kv.as_slice(),
                kp: g.kp.as_slice(),
                dxd: b.dxd,
                dx: b.dx,
                e: b.e,
            },
        );

        self.camera
            .regressors(rws, meas.qd, meas.x, est.theta_z, cws);
        let z_hat = self.camera.z_hat(cws);
        for (i, &z) in z_hat.iter().enumerate().take(m) {
            if !(z > 0.0 && z.is_finite()) {
                return Err(Cause::DepthNotPositive(z));
            }
            // w = Z_hat^-1 e
            let zi = 1.0 / z;
            b.w[2 * i] = b.e[2 * i] * zi;
            b.w[2 * i + 1] = b.e[2 * i + 1] * zi;
        }
        // (22)/(42): rate_k = rho(t) L_k Y_k' Z_hat^-1 e (rho: the gains' schedule, Ramp, which
        // scales (23)/(43) too)
        let rho = g.ramp.at(meas.t);
        self.camera.y_k_tr_mul(rws, cws, meas.x, b.w, b.scratch_k);
        mat_vec(&g.l_k, b.scratch_k, b.rate_k, self.diag_of(1));
        if rho != 1.0 {
            b.rate_k.iter_mut().for_each(|r| *r *= rho);
        }
        // (23)/(43): rate_z = -Phi L_z Y_z(q, xdot)' Z_hat^-1 e, row block i of Y_z(q, xdot)
        // being xdot_i Y_z,i (44)
        let v = if g.depth_desired { &*b.xd_d } else { meas.xdot };
        for i in 0..m {
            b.cz[i] = -(v[2 * i] * b.w[2 * i] + v[2 * i + 1] * b.w[2 * i + 1]);
        }
        self.camera.y_z_tr_mul(cws, b.cz, b.scratch_z);
        mat_vec(&g.l_z, b.scratch_z, b.rate_z, self.diag_of(2));
        if rho != 1.0 {
            b.rate_z.iter_mut().for_each(|r| *r *= rho);
        }
        // (24)
        self.bounds.project(est.theta_z, b.rate_z);

        self.camera.jacobians(
            rws,
            meas.x,
            meas.xdot,
            est.theta_k,
            est.theta_z,
            b.rate_z,
            b.rate_k,
            cws,
        );

        if m2 == n {
            // Jhat is square: (I - Jhat^+ Jhat) = 0, so psi cancels from qd_r and qdd_r exactly
            // (Jhat' A^-1 Jhat = I) and is not evaluated
            b.psi.fill(0.0);
            b.psi_dot.fill(0.0);
        } else {
            self.null_space(meas, rws, b.psi, b.psi_dot, b.psi_tmp, b.q_tmp, psi_jac)?;
            if self.max_null_speed.is_finite() && self.has_objective() {
                // N psi and its time derivative (into qd_r and qdd_r, overwritten below); then
                // psi scaled so that N psi saturates
                self.reference(cws, &mut b, meas.qd, true)?;
                saturate_null_space(self.max_null_speed, b.qd_r, b.qdd_r, b.psi, b.psi_dot);
            }
        }

        // qd_r (13)/(36), its derivative qdd_r (14) and s, through A = Jhat Jhat'
        self.reference(cws, &mut b, meas.qd, false)?;

        // Y_d(q, qd, qd_r, qdd_r) theta_d and Y_d' s (19)/(39) on the nominal robot model
        let (y_theta, yt_s) =
            self.robot
                .products(rws, meas.q, meas.qd, b.qd_r, b.qdd_r, est.theta_d, b.s);
        // u = -Jhat' Z_hat^-1 e + Y_d theta_d - K_s s (20)/(40)
        pinv::with_dims(
            n,
            m2,
            pinv::Torque {
                y_theta,
                jh: self.camera.jhat(cws),
                w: b.w,
                k_s: g.k_s.as_slice(),
                s: b.s,
                u: b.u,
            },
        );
        // (21)/(41): rate_d = -L_d Y_d' s
        for (o, v) in b.scratch_d.iter_mut().zip(yt_s) {
            *o = -v;
        }
        mat_vec(&g.l_d, b.scratch_d, b.rate_d, self.diag_of(0));
        if !all_finite(b.u) {
            return Err(Cause::NotFinite("the controller's torque u"));
        }
        Ok(())
    }

    /// qd_r (13)/(36), its derivative qdd_r (14) and s, through A = Jhat Jhat', into `b`; with
    /// `null_only` at xdot_r = 0 (and its derivative 0): the null-space term `N psi` alone and
    /// its time derivative.
    #[inline(always)]
    fn reference(
        &self,
        cws: &C::Ws,
        b: &mut Bufs<'_>,
        qd: &[f64],
        null_only: bool,
    ) -> std::result::Result<(), Cause> {
        let DynSizes { n, m, .. } = self.dims();
        let (xr_d, xr_dd): (&[f64], &[f64]) = if null_only {
            (b.zero, b.zero)
        } else {
            (b.xr_d, b.xr_dd)
        };
        pinv::with_dims(
            n,
            2 * m,
            pinv::Reference {
                jh: self.camera.jhat(cws),
                jd: self.camera.jhat_dot(cws),
                psi: b.psi,
                psi_dot: b.psi_dot,
                z_hat: self.camera.z_hat(cws),
                z_hat_dot: self.camera.z_hat_dot(cws),
                xr_d,
                xr_dd,
                qd,
                a: b.a,
                b: b.b,
                bd: b.bd,
                lam: b.lam,
                lam_d: b.lam_d,
                tmp_n: b.tmp_n,
                tmp_n2: b.tmp_n2,
                qd_r: b.qd_r,
                qdd_r: b.qdd_r,
                s: b.s,
            },
        )
        .map_err(|ratio| Cause::JacobianRankLost(ratio.max(0.0)))
    }

    /// Whether the tracker has a null-space objective (a built-in one or a callback).
    #[inline(always)]
    fn has_objective(&self) -> bool {
        !matches!(self.redundancy, Redundancy::None) || self.custom.is_some()
    }

    /// psi(q) of (36) and its time derivative along qd, into `psi`, `psi_dot`.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn null_space(
        &self,
        meas: &MultiMeasurement,
        rws: &mut R::Ws,
        psi: &mut [f64],
        psi_dot: &mut [f64],
        psi_tmp: &mut [f64],
        q_tmp: &mut [f64],
        jac: &mut DMatrix<f64>,
    ) -> std::result::Result<(), Cause> {
        let n = meas.q.len();
        if !self.has_objective() {
            psi.fill(0.0);
            psi_dot.fill(0.0);
            return Ok(());
        }
        let analytic = match &self.custom {
            Some(f) => {
                let ok = f.eval(meas.q, psi, jac)?;
                if !all_finite(psi) {
                    return Err(Cause::NonFiniteInput("the null-space term psi"));
                }
                ok
            }
            None => self.psi_at(meas.q, rws, psi, jac)?,
        };
        if analytic {
            mat_vec(jac, meas.qd, psi_dot, None);
            return Ok(());
        }
        // central difference along qd
        let speed = meas.qd.iter().map(|v| v * v).sum::<f64>().sqrt();
        if speed == 0.0 {
            psi_dot.fill(0.0);
            return Ok(());
        }
        let h = 1e-6 / speed;
        for sign in [1.0, -1.0] {
            for ((t, q), qd) in q_tmp.iter_mut().zip(meas.q).zip(meas.qd).take(n) {
                *t = q + sign * h * qd;
            }
            let target: &mut [f64] = if sign > 0.0 { psi_tmp } else { psi_dot };
            match &self.custom {
                Some(f) => {
                    f.eval(q_tmp, target, jac)?;
                }
                None => {
                    self.psi_at(q_tmp, rws, target, jac)?;
                }
            }
        }
        for j in 0..n {
            psi_dot[j] = (psi_tmp[j] - psi_dot[j]) / (2.0 * h);
        }
        Ok(())
    }

    /// psi(q) into `out` (built-ins only; `jac` gets d psi/dq when analytic). Returns whether
    /// `jac` was filled.
    fn psi_at(
        &self,
        q: &[f64],
        rws: &mut R::Ws,
        out: &mut [f64],
        jac: &mut DMatrix<f64>,
    ) -> std::result::Result<bool, Cause> {
        let n = q.len();
        match &self.redundancy {
            Redundancy::None => {
                out.fill(0.0);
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
                    match self.robot.joint_limits(i) {
                        Some((lo, hi)) if hi > lo => {
                            let mid = 0.5 * (lo + hi);
                            let r = hi - lo;
                            let c = gain / (n as f64 * r * r);
                            out[i] = -c * (q[i] - mid);
                            jac[(i, i)] = -c;
                        }
                        _ => out[i] = 0.0,
                    }
                }
                Ok(true)
            }
            Redundancy::Manipulability { gain, link, offset } => {
                self.robot
                    .manipulability_gradient(rws, q, *link, offset, *gain, out)?;
                Ok(false)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The flat buffer of an evaluation is exactly the vectors [`carve`] cuts from it, one
    /// after another, and [`offsets`] points at the ones the workspace's accessors read.
    #[test]
    fn the_buffer_is_exactly_the_carved_vectors_and_offsets_find_them() {
        let sizes = [
            PAPER_DIMS,
            DynSizes {
                n: 6,
                m: 3,
                p: 46,
                nk: 29,
                nz: 8,
            },
            DynSizes {
                n: 7,
                m: 2,
                p: 1,
                nk: 2,
                nz: 5,
            },
        ];
        for d in sizes {
            let len = buffer_len(d);
            let mut buf = vec![0.0; len];
            let base = buf.as_ptr() as usize;
            let b = carve(&mut buf, d);
            let at = |s: &[f64]| (s.as_ptr() as usize - base) / std::mem::size_of::<f64>();
            let all: [&[f64]; 31] = [
                b.u,
                b.qd_r,
                b.qdd_r,
                b.s,
                b.psi,
                b.psi_dot,
                b.psi_tmp,
                b.q_tmp,
                b.tmp_n,
                b.tmp_n2,
                b.x_d,
                b.dx,
                b.dxd,
                b.xd_d,
                b.xr_d,
                b.xr_dd,
                b.e,
                b.w,
                b.b,
                b.bd,
                b.lam,
                b.lam_d,
                b.a,
                b.cz,
                b.rate_d,
                b.scratch_d,
                b.rate_k,
                b.scratch_k,
                b.rate_z,
                b.scratch_z,
                b.zero,
            ];
            let mut next = 0;
            for v in all {
                assert_eq!(at(v), next, "{d}: the vectors tile the buffer in order");
                next += v.len();
            }
            assert_eq!(next, len, "{d}: the buffer holds nothing else");
            let o = offsets(d);
            let read = [
                (0, all[0]),
                (1, all[1]),
                (2, all[2]),
                (3, all[3]),
                (4, all[10]),
                (5, all[11]),
                (6, all[12]),
                (7, all[24]),
                (8, all[26]),
                (9, all[28]),
                (11, all[13]),
            ];
            for (k, v) in read {
                assert_eq!(o[k], at(v), "{d}: offset {k}");
            }
        }
    }
}
