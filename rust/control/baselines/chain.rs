//! The baselines for any serial chain and m feature points (Section IV's plants), as
//! [`Controller`]s of the sampled-data loop ([`crate::loops::sampled::SampledSim`] of a
//! [`crate::plants::chain::ChainPlant`]):
//!
//! - [`ChainIbvs`]: classical IBVS with the stacked interaction matrix of the m points,
//!   `qd_cmd = J_img^# (xd_d - Lambda (x - x_d))`, where `J_img` (2m x n) stacks
//!   `L_i(x_i)/z_i J_p,i(q)` of the nominal camera, chain and points and `^#` is a damped
//!   least-squares inverse ([`RelativeDls`]); a joint-space inner loop (computed torque or PD
//!   plus gravity on the nominal chain, [`ChainInnerLoop`]) tracks `qd_cmd`. The depths are the
//!   true ones (an oracle), the nominal model's, or held fixed ([`ChainDepth`]).
//! - [`ChainComputedTorque`]: image-space computed torque with the exact model (the upper
//!   bound): `xdd_cmd = xdd_d - K_v (xdot - xd_d) - K_p (x - x_d)`,
//!   `qdd = J^+ (xdd_cmd - Jdot qd) - k_null (I - J^+ J) qd`, `u = M qdd + C qd + g + F qd`.
//!
//! The paper's law without adaptation and with the depth held fixed are
//! [`crate::control::sampled::AdaptiveSampled`] with [`crate::control::sampled::Adaptation::NONE`] and
//! [`crate::control::sampled::Adaptation::FIXED_DEPTH`] on either seam, as on the paper's arm.
//!
//! On the paper's arm (3 joints, 1 point) the fixed-size baselines of [`crate::control::baselines`] stay
//! in use: their IBVS resolves the minimum-norm point velocity `(L/z)^+ xdot_cmd` through the
//! square manipulator Jacobian, where this one takes the minimum-norm joint velocity of the
//! stacked `J_img`; the computed torque here is the same law (tested to agree on the paper's
//! arm built as a chain).
//!
//! # Geometry (the camera of [`crate::models::camera::vision`])
//! The camera's rotation `R` has the image u axis, the image v axis and the optical axis as
//! columns; a base-frame point `r` has depth `z = R_z'(r - c)` and image point
//! `x = [alpha_x R_u'(r - c)/z + u0, alpha_y R_v'(r - c)/z + v0]`. Its image velocity is
//! `xdot = (1/z) L(x) rdot` with the point-velocity interaction matrix
//! `L(x) = [[alpha_x, 0, -(u - u0)], [0, alpha_y, -(v - v0)]] R'` ([`interaction_matrix`]): the
//! derivative of the projection, `z udot = alpha_x R_u' rdot - (u - u0) zdot` with
//! `zdot = R_z' rdot`. Its rate along the motion is `Ldot rdot = -xdot zdot`, so
//! `xdd = (L rddot - 2 zdot xdot)/z` and, with `rddot = J_p qdd + Jdot_p qd`,
//! `Jdot_img qd = (L Jdot_p qd - 2 zdot xdot)/z`.
//!
//! `update` allocates nothing (every buffer is made at construction) and never panics; it fails
//! with a [`Cause`] for a measurement that is not finite or of the wrong size, a depth that is
//! not positive, or (computed torque) an image Jacobian that lost rank.

use nalgebra::{DMatrix, Matrix2x3, Vector2, Vector3};

use crate::algebra::error::{Cause, Error, Result};
use crate::algebra::filter::DifferenceFilter;
use crate::algebra::pinv::{cholesky_in_place, cholesky_solve};
use crate::algebra::trajectory::Trajectory;
use crate::control::sampled::{Command, Controller};
use crate::control::tracker::{check_spd, MultiMeasurement};
use crate::models::camera::vision::{validate_points, FeaturePoint, PinholeCamera};
use crate::models::robot::chain::dynamics::Dynamics;
use crate::models::robot::chain::{Kinematics, SerialChain};

// ---------------------------------------------------------------------------------------------
// Kinematics of the image
// ---------------------------------------------------------------------------------------------

/// The point-velocity interaction matrix of a pinhole camera at image point `(u, v)`,
/// `L(x) = [[alpha_x, 0, -(u - u0)], [0, alpha_y, -(v - v0)]] R'` (2x3, acting on base-frame
/// velocities), so that a point at depth z moving at `rdot` has `xdot = L(x) rdot / z`.
#[inline]
pub fn interaction_matrix(camera: &PinholeCamera, u: f64, v: f64) -> Matrix2x3<f64> {
    let r = &camera.rotation;
    let (du, dv) = (u - camera.u0, v - camera.v0);
    let (ax, ay) = (camera.alpha_x, camera.alpha_y);
    Matrix2x3::from_fn(|i, k| {
        if i == 0 {
            ax * r[(k, 0)] - du * r[(k, 2)]
        } else {
            ay * r[(k, 1)] - dv * r[(k, 2)]
        }
    })
}

/// The stacked image Jacobian of m feature points of a model (chain, camera, points) in joint
/// space, `J_img` (2m x n, rows `[u0, v0, u1, v1, ...]`) with block i `L_i(x_i)/z_i J_p,i(q)`,
/// and optionally the velocity-product term `Jdot_img qd` of `xdd = J_img qdd + Jdot_img qd`.
/// `L_i` is taken at the given (measured) image points, `z_i` is the model's depth at q unless
/// the caller gives others, `J_p,i` is the model's point Jacobian. Buffers are made once.
#[derive(Debug, Clone)]
pub struct ImageJacobian {
    pub chain: SerialChain,
    pub camera: PinholeCamera,
    pub points: Vec<FeaturePoint>,
    kin: Kinematics,
    /// Point Jacobian scratch (3 x n, column-major).
    jp: Vec<f64>,
    /// The model's depths at the last q (m).
    z_model: Vec<f64>,
    /// The depths used (m).
    z: Vec<f64>,
    /// `J_img` (2m x n, column-major).
    j: Vec<f64>,
    /// `Jdot_img qd` (2m).
    jdot_qd: Vec<f64>,
}

impl ImageJacobian {
    /// For a model; checks it (errors name `{prefix}.robot`, `{prefix}.camera`,
    /// `{prefix}.points`).
    pub fn new(
        chain: SerialChain,
        camera: PinholeCamera,
        points: Vec<FeaturePoint>,
        prefix: &str,
    ) -> Result<Self> {
        check_model(&chain, &camera, &points, prefix)?;
        let (n, m) = (chain.dof(), points.len());
        Ok(ImageJacobian {
            kin: Kinematics::new(&chain),
            jp: vec![0.0; 3 * n],
            z_model: vec![0.0; m],
            z: vec![0.0; m],
            j: vec![0.0; 2 * m * n],
            jdot_qd: vec![0.0; 2 * m],
            chain,
            camera,
            points,
        })
    }

    /// Number of joints n and of points m.
    pub fn dims(&self) -> (usize, usize) {
        (self.chain.dof(), self.points.len())
    }

    /// The model's depths at q (m), after [`Self::depths`] or [`Self::evaluate`].
    pub fn model_depths(&self) -> &[f64] {
        &self.z_model
    }

    /// The depths used in the last [`Self::evaluate`] (m).
    pub fn used_depths(&self) -> &[f64] {
        &self.z
    }

    /// `J_img` of the last evaluation (2m x n, column-major).
    pub fn jacobian(&self) -> &[f64] {
        &self.j
    }

    /// `J_img` as a matrix (allocates: for tests and inspection).
    pub fn jacobian_matrix(&self) -> DMatrix<f64> {
        let (n, m) = self.dims();
        DMatrix::from_column_slice(2 * m, n, &self.j)
    }

    /// `Jdot_img qd` of the last evaluation with a rate (2m).
    pub fn jdot_qd(&self) -> &[f64] {
        &self.jdot_qd
    }

    /// Updates the model's kinematics at q and its depths ([`Self::model_depths`]).
    #[inline]
    pub fn depths(&mut self, q: &[f64]) -> &[f64] {
        self.kin.update(q);
        for (i, p) in self.points.iter().enumerate() {
            self.z_model[i] = self.camera.depth(&self.kin.point(p.link, &p.offset));
        }
        &self.z_model
    }

    /// `J_img` at q with `L_i` at the image points `x` (2m) and the depths `z` (m; `None`: the
    /// model's). With `rate = Some((qd, xdot))` also `Jdot_img qd`, the measured `xdot` in
    /// `Ldot` and the model's `J_img qd` in the rate of `1/z`. Fails on a depth that is not
    /// positive. Call after [`Self::depths`] at the same q.
    #[inline]
    pub fn evaluate(
        &mut self,
        x: &[f64],
        z: Option<&[f64]>,
        rate: Option<(&[f64], &[f64])>,
    ) -> std::result::Result<(), Cause> {
        let (n, m) = self.dims();
        let rows = 2 * m;
        match z {
            Some(z) => self.z.copy_from_slice(z),
            None => self.z.copy_from_slice(&self.z_model),
        }
        for i in 0..m {
            let zi = self.z[i];
            if !(zi > 0.0 && zi.is_finite()) {
                return Err(Cause::DepthNotPositive(zi));
            }
            let p = self.points[i];
            self.kin.point_jacobian(p.link, &p.offset, &mut self.jp);
            let l = interaction_matrix(&self.camera, x[2 * i], x[2 * i + 1]) / zi;
            for c in 0..n {
                let col = Vector3::new(self.jp[3 * c], self.jp[3 * c + 1], self.jp[3 * c + 2]);
                let v = l * col;
                self.j[c * rows + 2 * i] = v[0];
                self.j[c * rows + 2 * i + 1] = v[1];
            }
            if let Some((qd, xdot)) = rate {
                let (rdot, acc) = self.point_rates(p, qd);
                let zdot = self.camera.rotation.column(2).dot(&rdot);
                let xdot_model = l * rdot;
                let xdot_meas = Vector2::new(xdot[2 * i], xdot[2 * i + 1]);
                let jd = l * acc - (xdot_meas + xdot_model) * (zdot / zi);
                self.jdot_qd[2 * i] = jd[0];
                self.jdot_qd[2 * i + 1] = jd[1];
            }
        }
        Ok(())
    }

    /// The point's velocity `J_p qd` and velocity-product acceleration `Jdot_p qd` (the
    /// acceleration at qdd = 0) from the joint axes and origins of the last update:
    /// `Jdot_p qd = sum_j qd_j [(omega_{j-1} x a_j) x (r - p_j) + a_j x (rdot - pdot_j)]`,
    /// with `omega_{j-1}` the angular velocity of link j-1 (which carries joint j's axis `a_j`
    /// and origin `p_j`) and `pdot_j = pdot_{j-1} + omega_{j-1} x (p_j - p_{j-1})`.
    #[inline]
    fn point_rates(&self, p: FeaturePoint, qd: &[f64]) -> (Vector3<f64>, Vector3<f64>) {
        let k = &self.kin;
        let r = k.point(p.link, &p.offset);
        let mut rdot = Vector3::zeros();
        for (j, qdj) in qd.iter().enumerate().take(p.link + 1) {
            rdot += k.axis[j].cross(&(r - k.pos[j])) * *qdj;
        }
        let (mut om, mut pdot) = (Vector3::zeros(), Vector3::zeros());
        let mut acc = Vector3::zeros();
        for (j, qdj) in qd.iter().enumerate().take(p.link + 1) {
            if j > 0 {
                pdot += om.cross(&(k.pos[j] - k.pos[j - 1]));
            }
            let a = k.axis[j];
            let adot = om.cross(&a);
            acc += (adot.cross(&(r - k.pos[j])) + a.cross(&(rdot - pdot))) * *qdj;
            om += a * *qdj;
        }
        (rdot, acc)
    }
}

// ---------------------------------------------------------------------------------------------
// Small dense algebra (allocation-free)
// ---------------------------------------------------------------------------------------------

/// The smallest and largest eigenvalue of a symmetric `k x k` matrix (column-major, destroyed)
/// by cyclic Jacobi rotations, to relative accuracy about 1e-15 of the largest.
pub fn symmetric_eigen_extremes(a: &mut [f64], k: usize) -> (f64, f64) {
    let a = &mut a[..k * k];
    for _sweep in 0..60 {
        let (mut off, mut diag) = (0.0f64, 0.0f64);
        for p in 0..k {
            diag += a[p * k + p] * a[p * k + p];
            for q in p + 1..k {
                off += a[q * k + p] * a[q * k + p];
            }
        }
        if off <= 1e-32 * diag || off == 0.0 || !off.is_finite() {
            break;
        }
        for p in 0..k {
            for q in p + 1..k {
                let apq = a[q * k + p];
                if apq == 0.0 {
                    continue;
                }
                let theta = (a[q * k + q] - a[p * k + p]) / (2.0 * apq);
                let t = if theta.abs() > 1e150 {
                    0.5 / theta
                } else {
                    let sgn = if theta >= 0.0 { 1.0 } else { -1.0 };
                    sgn / (theta.abs() + (theta * theta + 1.0).sqrt())
                };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for r in 0..k {
                    let (arp, arq) = (a[p * k + r], a[q * k + r]);
                    a[p * k + r] = c * arp - s * arq;
                    a[q * k + r] = s * arp + c * arq;
                }
                for r in 0..k {
                    let (apr, aqr) = (a[r * k + p], a[r * k + q]);
                    a[r * k + p] = c * apr - s * aqr;
                    a[r * k + q] = s * apr + c * aqr;
                }
            }
        }
    }
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for p in 0..k {
        lo = lo.min(a[p * k + p]);
        hi = hi.max(a[p * k + p]);
    }
    (lo, hi)
}

/// `G = J J'` (rows x rows) of `J` (rows x n, column-major) into `g`.
#[inline]
fn gram(j: &[f64], rows: usize, n: usize, g: &mut [f64]) {
    for a in 0..rows {
        for b in 0..=a {
            let mut s = 0.0;
            for c in 0..n {
                s += j[c * rows + a] * j[c * rows + b];
            }
            g[b * rows + a] = s;
            g[a * rows + b] = s;
        }
    }
}

/// `out = J' y` (n) of `J` (rows x n, column-major).
#[inline]
fn tr_mul(j: &[f64], rows: usize, y: &[f64], out: &mut [f64]) {
    for (c, o) in out.iter_mut().enumerate() {
        let mut s = 0.0;
        for r in 0..rows {
            s += j[c * rows + r] * y[r];
        }
        *o = s;
    }
}

/// `out = A v` of a square `k x k` matrix (column-major).
#[inline]
fn mat_vec(a: &[f64], v: &[f64], out: &mut [f64]) {
    let k = v.len();
    for (r, o) in out.iter_mut().enumerate() {
        let mut s = 0.0;
        for c in 0..k {
            s += a[c * k + r] * v[c];
        }
        *o = s;
    }
}

/// Damped least-squares inverse of a wide image Jacobian with a damping relative to its size:
/// `J^# = J' (J J' + mu^2 I)^-1`, with `mu = max_damping sigma_max sqrt(1 - (rho/threshold)^2)`
/// when the ratio `rho = sigma_min / sigma_max` of its extreme singular values is below
/// `threshold`, and 0 (the exact pseudoinverse) above it: the variable damping of Nakamura &
/// Hanafusa / Chiaverini that the paper arm's [`crate::control::baselines::Dls`] uses, made free of
/// units (J_img is in px/rad, and its size changes with the camera and the arm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RelativeDls {
    /// `sigma_min / sigma_max` below which the damping turns on.
    pub threshold: f64,
    /// `mu / sigma_max` at a singularity; `|J^#| <= 1 / (2 mu)` there.
    pub max_damping: f64,
}

impl Default for RelativeDls {
    /// `threshold = 0.002`, `max_damping = 0.002` (equal, as the paper arm's [`Dls`]
    /// defaults are). A pattern of points a few centimetres apart seen from 1.6 m is
    /// ill-conditioned by nature: on `ur5-triangle`'s path the ratio goes down to about 0.0065
    /// (the pattern's depth and tilt move its image little), on `puma560-two-points`' it stays
    /// above 0.023; the threshold sits a factor 3 below, so the inverse is exact on the presets'
    /// paths (tested), and acts near a true singularity (coincident points, a stretched arm).
    ///
    /// [`Dls`]: crate::control::baselines::Dls
    fn default() -> Self {
        RelativeDls {
            threshold: 0.002,
            max_damping: 0.002,
        }
    }
}

impl RelativeDls {
    /// Checks both numbers (finite, in (0, 1]).
    pub fn validate(&self, prefix: &str) -> Result<()> {
        for (name, v) in [
            ("threshold", self.threshold),
            ("max_damping", self.max_damping),
        ] {
            if !(v.is_finite() && v > 0.0 && v <= 1.0) {
                return Err(Error::config(
                    format!("{prefix}.{name}"),
                    "a number in (0, 1] (relative to the largest singular value)",
                    v,
                ));
            }
        }
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------------
// IBVS
// ---------------------------------------------------------------------------------------------

/// The depths IBVS puts into its interaction matrices `L_i(x_i)/z_i`.
#[derive(Debug, Clone, PartialEq)]
pub enum ChainDepth {
    /// The depths of a given model at the measured q; with the plant's own chain, camera and
    /// points ([`ChainDepth::true_of`]) the **true depths** (an oracle: a depth sensor or a
    /// perfectly known scene).
    Given {
        chain: SerialChain,
        camera: PinholeCamera,
        points: Vec<FeaturePoint>,
    },
    /// The nominal model's depths at the measured q (**estimated**).
    Nominal,
    /// Constant depths (m), one per point.
    Fixed(Vec<f64>),
    /// The nominal depths at the first measured configuration, latched (the **default fixed
    /// depth**, as on the paper's arm). [`ChainIbvs::reset`] unlatches them.
    FixedInitial,
}

/// The joint-space inner loop of [`ChainIbvs`], tracking `qd_cmd`.
#[derive(Debug, Clone, PartialEq)]
pub enum ChainInnerLoop {
    /// Computed torque on the nominal chain,
    /// `u = M_n(q) (qdd_ff + K_d (qd_cmd - qd)) + C_n(q, qd) qd + g_n(q) + F_n qd`
    /// (`F_n` its viscous friction), `K_d` (n x n, 1/s).
    ComputedTorque {
        kd: DMatrix<f64>,
        /// The acceleration feed-forward: the difference of successive `qd_cmd` over the time
        /// between their measurements, low-passed by this filter; `None` for `qdd_ff = 0`.
        feedforward: Option<DifferenceFilter>,
    },
    /// PD plus gravity on velocity: `u = K_d (qd_cmd - qd) + g_n(q)`, `K_d` (n x n, N m s/rad).
    PdGravity { kd: DMatrix<f64> },
}

impl ChainInnerLoop {
    /// Computed torque with `K_d = 50 I` (1/s) and the raw difference feed-forward (as on the
    /// paper's arm: a 20 ms velocity loop, `K_d T = 0.05` at 1 kHz).
    pub fn computed_torque_default(n: usize) -> Self {
        ChainInnerLoop::ComputedTorque {
            kd: DMatrix::identity(n, n) * 50.0,
            feedforward: Some(DifferenceFilter {
                cutoff_hz: f64::INFINITY,
            }),
        }
    }

    /// PD plus gravity with `K_d = 50 diag(M_n(q0))` (N m s/rad): a velocity loop of about
    /// 50 1/s on every joint at the initial configuration, whatever the arm's inertias (a fixed
    /// number does not fit both a 10 kg m^2 shoulder and a 0.1 kg m^2 wrist: at 1 kHz the
    /// zero-order hold needs `K_d T / M_ii < 2`).
    pub fn pd_gravity_default(chain: &SerialChain, q0: &[f64]) -> Result<Self> {
        let n = chain.dof();
        if q0.len() != n || q0.iter().any(|v| !v.is_finite()) {
            return Err(Error::config(
                "q0",
                format!("{n} finite numbers"),
                format!("{q0:?}"),
            ));
        }
        let m = Dynamics::new(chain).mass_matrix(chain, q0).clone();
        Ok(ChainInnerLoop::PdGravity {
            kd: DMatrix::from_diagonal(&m.diagonal()) * 50.0,
        })
    }

    fn validate(&self, prefix: &str, n: usize) -> Result<()> {
        match self {
            ChainInnerLoop::ComputedTorque { kd, feedforward } => {
                check_spd(&format!("{prefix}.kd"), kd, n)?;
                if let Some(f) = feedforward {
                    if f.cutoff_hz.is_nan() || f.cutoff_hz <= 0.0 {
                        return Err(Error::config(
                            format!("{prefix}.feedforward_cutoff_hz"),
                            "a cut-off frequency > 0 Hz (inf for the raw difference)",
                            f.cutoff_hz,
                        ));
                    }
                }
                Ok(())
            }
            ChainInnerLoop::PdGravity { kd } => check_spd(&format!("{prefix}.kd"), kd, n),
        }
    }
}

/// The settings of [`ChainIbvs`].
#[derive(Debug, Clone, PartialEq)]
pub struct ChainIbvsConfig {
    /// The nominal chain (kinematics for `J_p,i` and the nominal depths, dynamics for the inner
    /// loop), camera (for `L_i`) and points.
    pub chain: SerialChain,
    pub camera: PinholeCamera,
    pub points: Vec<FeaturePoint>,
    pub depth: ChainDepth,
    /// Lambda per image coordinate (1/s, 2m, `[u0, v0, u1, ...]`).
    pub lambda: Vec<f64>,
    pub inner: ChainInnerLoop,
    pub dls: RelativeDls,
    /// One desired path per point.
    pub trajectory: Vec<Trajectory>,
}

impl ChainIbvsConfig {
    /// The recommended settings (as on the paper's arm): `lambda = 10` (1/s) on every
    /// coordinate, the computed-torque inner loop of [`ChainInnerLoop::computed_torque_default`]
    /// and the default [`RelativeDls`].
    pub fn new(
        chain: SerialChain,
        camera: PinholeCamera,
        points: Vec<FeaturePoint>,
        depth: ChainDepth,
        trajectory: Vec<Trajectory>,
    ) -> Self {
        let (n, m) = (chain.dof(), points.len());
        ChainIbvsConfig {
            chain,
            camera,
            points,
            depth,
            lambda: vec![10.0; 2 * m],
            inner: ChainInnerLoop::computed_torque_default(n),
            dls: RelativeDls::default(),
            trajectory,
        }
    }

    /// Checks every field; errors name `baseline.<field>`.
    pub fn validate(&self) -> Result<()> {
        let (n, m) = (self.chain.dof(), self.points.len());
        check_model(&self.chain, &self.camera, &self.points, "baseline.nominal")?;
        match &self.depth {
            ChainDepth::Given {
                chain,
                camera,
                points,
            } => {
                check_model(chain, camera, points, "baseline.depth")?;
                if chain.dof() != n || points.len() != m {
                    return Err(Error::config(
                        "baseline.depth",
                        format!("a model of {n} joints and {m} points like the nominal one"),
                        format!("{} joints, {} points", chain.dof(), points.len()),
                    ));
                }
            }
            ChainDepth::Fixed(z) => {
                if z.len() != m || z.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
                    return Err(Error::config(
                        "baseline.fixed_depth",
                        format!("{m} finite depths > 0 (m), one per point"),
                        format!("{z:?}"),
                    ));
                }
            }
            ChainDepth::Nominal | ChainDepth::FixedInitial => {}
        }
        if self.lambda.len() != 2 * m || self.lambda.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
            return Err(Error::config(
                "baseline.lam",
                format!("a scalar or {} finite numbers > 0 (1/s)", 2 * m),
                format!("{:?}", self.lambda),
            ));
        }
        self.inner.validate("baseline", n)?;
        self.dls.validate("baseline.dls")?;
        check_paths(&self.trajectory, m)
    }
}

fn check_model(
    chain: &SerialChain,
    camera: &PinholeCamera,
    points: &[FeaturePoint],
    prefix: &str,
) -> Result<()> {
    chain.validate(&format!("{prefix}.robot"))?;
    camera.validate(&format!("{prefix}.camera"))?;
    validate_points(points, chain.dof()).map_err(|e| match e {
        Error::Config {
            field,
            expected,
            got,
        } => Error::Config {
            field: format!("{prefix}.{field}"),
            expected,
            got,
        },
        other => other,
    })
}

fn check_paths(paths: &[Trajectory], m: usize) -> Result<()> {
    if paths.len() != m {
        return Err(Error::config(
            "baseline.trajectory",
            format!("{m} paths, one per point"),
            paths.len(),
        ));
    }
    for (i, p) in paths.iter().enumerate() {
        p.validate(&format!("baseline.trajectory[{i}]"))?;
    }
    Ok(())
}

/// The lengths and finiteness of a baseline's measurement, and the lengths of its command
/// buffers (n torques, 2m desired coordinates).
#[inline]
fn check_update(
    m: &MultiMeasurement,
    cmd: &Command,
    n: usize,
    pts: usize,
) -> std::result::Result<(), Cause> {
    if m.q.len() != n || m.qd.len() != n || m.x.len() != 2 * pts || m.xdot.len() != 2 * pts {
        return Err(Cause::WrongLength(
            "a measurement (q, qd of n joints; x, xdot of 2m coordinates)",
        ));
    }
    let fin = |v: &[f64]| v.iter().fold(true, |ok, x| ok & x.is_finite());
    if !(m.t.is_finite() && fin(m.q) && fin(m.qd)) {
        return Err(Cause::NonFiniteInput("the joint measurement (t, q, qd)"));
    }
    if !(fin(m.x) && fin(m.xdot)) {
        return Err(Cause::NonFiniteInput("the image measurement (x, xdot)"));
    }
    if cmd.u.len() != n || cmd.x_d.len() != 2 * pts || cmd.xd_d.len() != 2 * pts {
        return Err(Cause::WrongLength("the command buffers"));
    }
    Ok(())
}

/// What one IBVS evaluation used (for inspection).
#[derive(Debug, Clone, PartialEq)]
pub struct ChainIbvsTerms {
    /// The depths in `L_i/z_i` (m).
    pub z: Vec<f64>,
    /// Commanded image velocity `xd_d - Lambda (x - x_d)` (px/s, 2m).
    pub xdot_cmd: Vec<f64>,
    /// Commanded joint velocity `J_img^# xdot_cmd` (rad/s, n).
    pub qd_cmd: Vec<f64>,
    /// `sigma_min / sigma_max` of `J_img`.
    pub ratio: f64,
    /// The damping mu of the least-squares inverse (px/rad; 0: exact pseudoinverse).
    pub damping: f64,
}

/// Classical IBVS for m points on any chain (see the module docs).
#[derive(Debug, Clone)]
pub struct ChainIbvs {
    config: ChainIbvsConfig,
    image: ImageJacobian,
    /// Kinematics of the depth model of [`ChainDepth::Given`].
    depth_kin: Option<Kinematics>,
    dynamics: Dynamics,
    latched: bool,
    z: Vec<f64>,
    xdot_cmd: Vec<f64>,
    qd_cmd: Vec<f64>,
    qd_prev: Vec<f64>,
    t_prev: Option<f64>,
    qdd_ff: Vec<f64>,
    e: Vec<f64>,
    a: Vec<f64>,
    g: Vec<f64>,
    y: Vec<f64>,
    ratio: f64,
    damping: f64,
}

impl ChainIbvs {
    /// Validates the settings and builds the controller (every buffer).
    pub fn new(config: ChainIbvsConfig) -> Result<Self> {
        config.validate()?;
        let (n, m) = (config.chain.dof(), config.points.len());
        let image = ImageJacobian::new(
            config.chain.clone(),
            config.camera.clone(),
            config.points.clone(),
            "baseline.nominal",
        )?;
        let depth_kin = match &config.depth {
            ChainDepth::Given { chain, .. } => Some(Kinematics::new(chain)),
            _ => None,
        };
        Ok(ChainIbvs {
            dynamics: Dynamics::new(&config.chain),
            image,
            depth_kin,
            latched: false,
            z: vec![0.0; m],
            xdot_cmd: vec![0.0; 2 * m],
            qd_cmd: vec![0.0; n],
            qd_prev: vec![0.0; n],
            t_prev: None,
            qdd_ff: vec![0.0; n],
            e: vec![0.0; n],
            a: vec![0.0; n],
            g: vec![0.0; 4 * m * m],
            y: vec![0.0; 2 * m],
            ratio: f64::NAN,
            damping: 0.0,
            config,
        })
    }

    /// The settings.
    pub fn config(&self) -> &ChainIbvsConfig {
        &self.config
    }

    /// Forgets the feed-forward history and the latched depths (for a new run).
    pub fn reset(&mut self) {
        self.t_prev = None;
        self.qdd_ff.fill(0.0);
        self.latched = false;
    }

    /// The depths latched by [`ChainDepth::FixedInitial`], once latched.
    pub fn latched_depths(&self) -> Option<&[f64]> {
        self.latched.then_some(&self.z[..])
    }

    /// The outer loop of the last update.
    pub fn terms(&self) -> ChainIbvsTerms {
        ChainIbvsTerms {
            z: self.z.clone(),
            xdot_cmd: self.xdot_cmd.clone(),
            qd_cmd: self.qd_cmd.clone(),
            ratio: self.ratio,
            damping: self.damping,
        }
    }

    /// The outer loop: depths, `xdot_cmd`, `J_img`, `qd_cmd`; writes x_d and xd_d into `x_d`,
    /// `xd_d`.
    #[inline]
    fn outer(
        &mut self,
        m: &MultiMeasurement,
        x_d: &mut [f64],
        xd_d: &mut [f64],
    ) -> std::result::Result<(), Cause> {
        let c = &self.config;
        let (n, pts) = self.image.dims();
        let rows = 2 * pts;
        self.image.depths(m.q);
        match &c.depth {
            ChainDepth::Given { camera, points, .. } => {
                if let Some(k) = self.depth_kin.as_mut() {
                    k.update(m.q);
                    for (i, p) in points.iter().enumerate() {
                        self.z[i] = camera.depth(&k.point(p.link, &p.offset));
                    }
                }
            }
            ChainDepth::Nominal => self.z.copy_from_slice(self.image.model_depths()),
            ChainDepth::Fixed(z) => self.z.copy_from_slice(z),
            ChainDepth::FixedInitial => {
                if !self.latched {
                    self.z.copy_from_slice(self.image.model_depths());
                }
            }
        }
        self.image.evaluate(m.x, Some(&self.z), None)?;
        if matches!(c.depth, ChainDepth::FixedInitial) {
            self.latched = true;
        }
        let mut cache = None;
        for (i, path) in c.trajectory.iter().enumerate() {
            let d = path.eval_cached(m.t, &mut cache);
            for k in 0..2 {
                let r = 2 * i + k;
                x_d[r] = d.x[k];
                xd_d[r] = d.xd[k];
                self.xdot_cmd[r] = d.xd[k] - c.lambda[r] * (m.x[r] - d.x[k]);
            }
        }
        // qd_cmd = J' (J J' + mu^2 I)^-1 xdot_cmd
        let j = self.image.jacobian();
        gram(j, rows, n, &mut self.g);
        let (lo, hi) = symmetric_eigen_extremes(&mut self.g, rows);
        if !(hi > 0.0 && hi.is_finite()) {
            return Err(Cause::NonFiniteInput("the image Jacobian J_img"));
        }
        self.ratio = (lo.max(0.0) / hi).sqrt();
        let dls = c.dls;
        let r = (self.ratio / dls.threshold).min(1.0);
        let mut mu2 = (1.0 - r * r) * dls.max_damping * dls.max_damping * hi;
        gram(j, rows, n, &mut self.g);
        let mut tries = 0;
        loop {
            for d in 0..rows {
                self.g[d * rows + d] += mu2;
            }
            match cholesky_in_place(&mut self.g, rows) {
                Ok(()) => break,
                Err(_) if tries < 2 => {
                    // numerically singular without damping (at the threshold): damp a little
                    tries += 1;
                    gram(j, rows, n, &mut self.g);
                    mu2 = mu2.max(1e-12 * dls.max_damping * dls.max_damping * hi) * 1e3;
                }
                Err(rc) => return Err(Cause::JacobianRankLost(rc)),
            }
        }
        self.damping = mu2.sqrt();
        self.y.copy_from_slice(&self.xdot_cmd);
        cholesky_solve(&self.g, &mut self.y, rows);
        tr_mul(j, rows, &self.y, &mut self.qd_cmd);
        Ok(())
    }
}

impl Controller for ChainIbvs {
    fn n_estimates(&self) -> (usize, usize, usize) {
        (0, 0, 0)
    }

    #[inline]
    fn update(
        &mut self,
        m: &MultiMeasurement,
        _period: f64,
        cmd: &mut Command,
    ) -> std::result::Result<(), Cause> {
        let (n, pts) = self.image.dims();
        check_update(m, cmd, n, pts)?;
        self.outer(m, &mut cmd.x_d, &mut cmd.xd_d)?;
        for i in 0..n {
            self.e[i] = self.qd_cmd[i] - m.qd[i];
        }
        let chain = &self.config.chain;
        match &self.config.inner {
            ChainInnerLoop::ComputedTorque { kd, feedforward } => {
                if let Some(f) = feedforward {
                    if let Some(t0) = self.t_prev {
                        if m.t > t0 {
                            let h = m.t - t0;
                            let a = f.factor(h);
                            for i in 0..n {
                                let d = (self.qd_cmd[i] - self.qd_prev[i]) / h;
                                self.qdd_ff[i] += (d - self.qdd_ff[i]) * a;
                            }
                        }
                    }
                    self.t_prev = Some(m.t);
                    self.qd_prev.copy_from_slice(&self.qd_cmd);
                }
                mat_vec(kd.as_slice(), &self.e, &mut self.a);
                for i in 0..n {
                    self.a[i] += self.qdd_ff[i];
                }
                let u = self.dynamics.slotine_li(chain, m.q, m.qd, m.qd, &self.a);
                cmd.u.copy_from_slice(u.as_slice());
            }
            ChainInnerLoop::PdGravity { kd } => {
                mat_vec(kd.as_slice(), &self.e, &mut cmd.u);
                let g = self.dynamics.gravity(chain, m.q);
                for (u, gi) in cmd.u.iter_mut().zip(g.iter()) {
                    *u += gi;
                }
            }
        }
        if !cmd.u.iter().all(|v| v.is_finite()) {
            return Err(Cause::NonFiniteState("the baseline's torque command"));
        }
        cmd.z_hat.copy_from_slice(&self.z);
        cmd.has_estimates = false;
        cmd.has_s = false;
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------------
// Computed torque in the image (exact model: the upper bound)
// ---------------------------------------------------------------------------------------------

/// The settings of [`ChainComputedTorque`].
#[derive(Debug, Clone, PartialEq)]
pub struct ChainComputedTorqueConfig {
    /// The model (the plant's own for the upper bound).
    pub chain: SerialChain,
    pub camera: PinholeCamera,
    pub points: Vec<FeaturePoint>,
    /// K_p (1/s^2) and K_v (1/s) on the 2m image coordinates (2m x 2m SPD).
    pub kp: DMatrix<f64>,
    pub kv: DMatrix<f64>,
    /// Damping of the self-motion (1/s), `>= 0` (no effect when 2m = n).
    pub k_null: f64,
    pub trajectory: Vec<Trajectory>,
}

impl ChainComputedTorqueConfig {
    /// The recommended gains (as on the paper's arm): `K_p = 100 I`, `K_v = 20 I` (critically
    /// damped, 10 rad/s) and `k_null = 10` (1/s).
    pub fn new(
        chain: SerialChain,
        camera: PinholeCamera,
        points: Vec<FeaturePoint>,
        trajectory: Vec<Trajectory>,
    ) -> Self {
        let r = 2 * points.len();
        ChainComputedTorqueConfig {
            chain,
            camera,
            points,
            kp: DMatrix::identity(r, r) * 100.0,
            kv: DMatrix::identity(r, r) * 20.0,
            k_null: 10.0,
            trajectory,
        }
    }

    /// Checks every field; errors name `baseline.<field>`.
    pub fn validate(&self) -> Result<()> {
        let m = self.points.len();
        check_model(&self.chain, &self.camera, &self.points, "baseline.model")?;
        check_spd("baseline.kp", &self.kp, 2 * m)?;
        check_spd("baseline.kv", &self.kv, 2 * m)?;
        if !(self.k_null.is_finite() && self.k_null >= 0.0) {
            return Err(Error::config(
                "baseline.k_null",
                "a finite number >= 0 (1/s)",
                self.k_null,
            ));
        }
        check_paths(&self.trajectory, m)
    }
}

/// Image-space computed torque for m points on any chain with a model (the exact one for the
/// upper bound), see the module docs. `J^+ = J' (J J')^-1` (minimum norm); with 2m < n the
/// null-space term damps the self-motion without touching the image dynamics. With the exact
/// model each image coordinate obeys `e'' + K_v e' + K_p e = 0` up to the zero-order hold.
#[derive(Debug, Clone)]
pub struct ChainComputedTorque {
    config: ChainComputedTorqueConfig,
    image: ImageJacobian,
    dynamics: Dynamics,
    b: Vec<f64>,
    ev: Vec<f64>,
    ep: Vec<f64>,
    tmp: Vec<f64>,
    g: Vec<f64>,
    qdd: Vec<f64>,
}

impl ChainComputedTorque {
    /// Validates the settings and builds the controller (every buffer).
    pub fn new(config: ChainComputedTorqueConfig) -> Result<Self> {
        config.validate()?;
        let (n, m) = (config.chain.dof(), config.points.len());
        let image = ImageJacobian::new(
            config.chain.clone(),
            config.camera.clone(),
            config.points.clone(),
            "baseline.model",
        )?;
        Ok(ChainComputedTorque {
            dynamics: Dynamics::new(&config.chain),
            image,
            b: vec![0.0; 2 * m],
            ev: vec![0.0; 2 * m],
            ep: vec![0.0; 2 * m],
            tmp: vec![0.0; 2 * m],
            g: vec![0.0; 4 * m * m],
            qdd: vec![0.0; n],
            config,
        })
    }

    /// The settings.
    pub fn config(&self) -> &ChainComputedTorqueConfig {
        &self.config
    }
}

impl Controller for ChainComputedTorque {
    fn n_estimates(&self) -> (usize, usize, usize) {
        (0, 0, 0)
    }

    #[inline]
    fn update(
        &mut self,
        m: &MultiMeasurement,
        _period: f64,
        cmd: &mut Command,
    ) -> std::result::Result<(), Cause> {
        let (n, pts) = self.image.dims();
        let rows = 2 * pts;
        check_update(m, cmd, n, pts)?;
        let c = &self.config;
        self.image.depths(m.q);
        self.image.evaluate(m.x, None, Some((m.qd, m.xdot)))?;
        let mut cache = None;
        for (i, path) in c.trajectory.iter().enumerate() {
            let d = path.eval_cached(m.t, &mut cache);
            for k in 0..2 {
                let r = 2 * i + k;
                cmd.x_d[r] = d.x[k];
                cmd.xd_d[r] = d.xd[k];
                self.ev[r] = m.xdot[r] - d.xd[k];
                self.ep[r] = m.x[r] - d.x[k];
                self.b[r] = d.xdd[k];
            }
        }
        // b = xdd_cmd - Jdot qd + k_null J qd
        mat_vec(c.kv.as_slice(), &self.ev, &mut self.tmp);
        for r in 0..rows {
            self.b[r] -= self.tmp[r];
        }
        mat_vec(c.kp.as_slice(), &self.ep, &mut self.tmp);
        let j = self.image.jacobian();
        let jdot_qd = self.image.jdot_qd();
        for r in 0..rows {
            let mut jq = 0.0;
            for col in 0..n {
                jq += j[col * rows + r] * m.qd[col];
            }
            self.b[r] += -self.tmp[r] - jdot_qd[r] + c.k_null * jq;
        }
        // qdd = J' (J J')^-1 b - k_null qd
        gram(j, rows, n, &mut self.g);
        cholesky_in_place(&mut self.g, rows).map_err(Cause::JacobianRankLost)?;
        cholesky_solve(&self.g, &mut self.b, rows);
        tr_mul(j, rows, &self.b, &mut self.qdd);
        for i in 0..n {
            self.qdd[i] -= c.k_null * m.qd[i];
        }
        let u = self
            .dynamics
            .slotine_li(&c.chain, m.q, m.qd, m.qd, &self.qdd);
        cmd.u.copy_from_slice(u.as_slice());
        if !cmd.u.iter().all(|v| v.is_finite()) {
            return Err(Cause::NonFiniteState("the baseline's torque command"));
        }
        cmd.z_hat.copy_from_slice(self.image.used_depths());
        cmd.has_estimates = false;
        cmd.has_s = false;
        Ok(())
    }
}
