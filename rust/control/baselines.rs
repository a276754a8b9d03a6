//! Baseline controllers to compare the paper's adaptive tracker against, as
//! [`Controller`](crate::control::sampled::Controller)s of the sampled-data loop
//! ([`crate::loops::sampled::SampledSim`]).
//!
//! - [`Ibvs`]: classical image-based visual servoing as ViSP and Corke's toolbox do it, in the
//!   eye-to-hand form of `v = -lambda L^+ e` with the feed-forward of the desired image
//!   velocity: an outer loop commands the feature point's base-frame velocity, resolved into
//!   joint velocities through the nominal manipulator Jacobian, and a joint-space inner loop
//!   (computed torque with the nominal model, or PD plus gravity) tracks them. The interaction
//!   matrix uses the true depth, a fixed depth or the nominal model's current depth
//!   ([`IbvsDepth`]).
//! - [`ComputedTorque`]: task-space computed torque in the image with the exact model, the
//!   upper bound of what any controller can do on a known plant.
//!
//! The paper's controller with its adaptation switched off, and the adaptive Jacobian tracker
//! with the depth held at its initial estimate, are [`crate::control::sampled::AdaptiveSampled`] with
//! [`crate::control::sampled::Adaptation::NONE`] and [`crate::control::sampled::Adaptation::FIXED_DEPTH`].
//!
//! This module's types are written for the paper's arm and camera (3 joints, 1 point) in fixed
//! sizes; the same baselines for any serial chain and m feature points are in [`chain`].
//!
//! # Geometry (the camera of [`crate::models::camera::paper`])
//! The camera is fixed and looks along -x of the base, image u along +y and v along -z:
//! `x = [alpha_x r_y / z, alpha_y (h - r_z) / z]`, `z = d - r_x`. The image velocity of the
//! point is `xdot = (1/z) L(x) rdot` with the interaction matrix
//! `L(x) = [[u, alpha_x, 0], [v, 0, -alpha_y]]` ([`interaction_matrix`]); its null space is the
//! camera ray through the point.
//!
//! # What the baselines know
//! Each is given its *model* explicitly at construction: an [`Arm3`] (lengths, masses,
//! inertias, gravity) and a [`Camera`] (distance, scale factors). Pass the plant's own values
//! for the exact-model variants and wrong ones (e.g. [`paper_estimates_model`]) to see what
//! model errors cost. Nothing reads the plant.
//!
//! `update` allocates nothing and never panics; it fails with a [`Cause`] when a measurement
//! is not finite, when the depth it uses is not positive, or when a matrix it must invert is
//! singular.

use crate::control::tracker::all_finite;
use nalgebra::{Matrix2, Matrix2x3, Matrix3, Vector2, Vector3};

pub mod chain;

use crate::algebra::error::{Cause, Error, Result};
use crate::algebra::filter::DifferenceFilter;
use crate::algebra::pinv::RANK_TOLERANCE;
use crate::algebra::trajectory::Trajectory;
use crate::control::paper::{check_spd, Measurement};
use crate::control::sampled::{FixedCommand, FixedController};
use crate::models::camera::paper::Camera;
use crate::models::robot::arm3::{Arm3Inertia, JointTrig, ThetaD};
use crate::models::robot::{Arm3, Arm3Kinematics};

// ---------------------------------------------------------------------------------------------
// Shared kinematics
// ---------------------------------------------------------------------------------------------

/// The interaction matrix of the point at image point `x` for this camera,
/// `L(x) = [[u, alpha_x, 0], [v, 0, -alpha_y]]`, so that `xdot = (1/z) L(x) rdot`.
#[inline]
pub fn interaction_matrix(camera: &Camera, x: &Vector2<f64>) -> Matrix2x3<f64> {
    Matrix2x3::new(x[0], camera.alpha_x, 0.0, x[1], 0.0, -camera.alpha_y)
}

/// The pseudoinverse of the image Jacobian of the point, `(L/z)^+ = z L^T (L L^T)^-1` (3x2):
/// the minimum-norm point velocity producing a given image velocity. `L L^T` is never singular
/// for this camera (its determinant is at least `alpha_x^2 alpha_y^2`); `None` only for a
/// non-finite or zero input.
#[inline]
pub fn point_velocity_pinv(l: &Matrix2x3<f64>, z: f64) -> Option<nalgebra::Matrix3x2<f64>> {
    let g = l * l.transpose();
    let det = g[(0, 0)] * g[(1, 1)] - g[(0, 1)] * g[(1, 0)];
    if !(det > 0.0 && det.is_finite() && z.is_finite()) {
        return None;
    }
    let inv = Matrix2::new(g[(1, 1)], -g[(0, 1)], -g[(1, 0)], g[(0, 0)]) * (z / det);
    Some(l.transpose() * inv)
}

/// Damped least-squares inverse of the manipulator Jacobian, with the variable damping of
/// Nakamura & Hanafusa / Chiaverini: `J^# = J^T (J J^T + mu^2 I)^-1`, where
/// `mu^2 = (1 - (sigma_min / threshold)^2) max_damping^2` when the smallest singular value
/// `sigma_min` of J is below `threshold`, and 0 (the exact inverse) above it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dls {
    /// Singular value (m/rad) below which the damping turns on.
    pub threshold: f64,
    /// Damping mu at a singularity (m/rad); `|J^#| <= 1 / (2 max_damping)` there.
    pub max_damping: f64,
}

impl Default for Dls {
    /// `threshold = 0.05`, `max_damping = 0.05` (m/rad): a tenth of a link of the paper's arm.
    /// On the paper's path the smallest singular value of `J_m` stays within 0.081 to 0.153
    /// (true lengths) or 0.085 to 0.182 (the 0.4 m lengths of the paper's estimates), so the
    /// inverse is exact there; the damping only acts near the stretched or folded elbow
    /// (q3 = 0 or pi) or with the point near the base's vertical axis.
    fn default() -> Self {
        Dls {
            threshold: 0.05,
            max_damping: 0.05,
        }
    }
}

impl Dls {
    /// Checks both numbers (finite, > 0).
    pub fn validate(&self, prefix: &str) -> Result<()> {
        for (name, v) in [
            ("threshold", self.threshold),
            ("max_damping", self.max_damping),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::config(
                    format!("{prefix}.{name}"),
                    "a finite number > 0 (m/rad)",
                    v,
                ));
            }
        }
        Ok(())
    }

    /// The damped inverse `J^#` of a 3x3 Jacobian and the damping mu it used; `None` when J is
    /// not finite.
    #[inline]
    pub fn inverse(&self, j: &Matrix3<f64>) -> Option<(Matrix3<f64>, f64)> {
        if !j.iter().all(|v| v.is_finite()) {
            return None;
        }
        let smin = min_singular_value(j);
        if smin >= self.threshold {
            if let Some(inv) = j.try_inverse() {
                return Some((inv, 0.0));
            }
        }
        let r = (smin / self.threshold).min(1.0);
        let mu2 = (1.0 - r * r) * self.max_damping * self.max_damping;
        // with smin >= threshold and a failed exact inverse (impossible in exact arithmetic),
        // damp at least a little
        let mu2 = if mu2 > 0.0 {
            mu2
        } else {
            1e-12 * self.max_damping * self.max_damping
        };
        let g = j * j.transpose() + Matrix3::identity() * mu2;
        let inv = g.try_inverse()?;
        Some((j.transpose() * inv, mu2.sqrt()))
    }
}

/// The smallest singular value of a 3x3 matrix: the square root of the smallest eigenvalue of
/// `J^T J`, by the closed-form (trigonometric) solution of its characteristic cubic. Absolute
/// accuracy about `sqrt(eps) sigma_max`, ample for switching the damping on.
#[inline]
pub fn min_singular_value(j: &Matrix3<f64>) -> f64 {
    let a = j.tr_mul(j);
    let p1 = a[(0, 1)] * a[(0, 1)] + a[(0, 2)] * a[(0, 2)] + a[(1, 2)] * a[(1, 2)];
    let q = (a[(0, 0)] + a[(1, 1)] + a[(2, 2)]) / 3.0;
    let d0 = a[(0, 0)] - q;
    let d1 = a[(1, 1)] - q;
    let d2 = a[(2, 2)] - q;
    let p2 = d0 * d0 + d1 * d1 + d2 * d2 + 2.0 * p1;
    let lmin = if p2 <= 0.0 {
        q
    } else {
        let p = (p2 / 6.0).sqrt();
        let b = (a - Matrix3::identity() * q) * (1.0 / p);
        let r = (0.5 * b.determinant()).clamp(-1.0, 1.0);
        let phi = r.acos() / 3.0;
        q + 2.0 * p * (phi + 2.0 * std::f64::consts::FRAC_PI_3).cos()
    };
    lmin.max(0.0).sqrt()
}

#[inline]
fn check_measurement(m: &Measurement) -> std::result::Result<(), Cause> {
    if !(m.t.is_finite() && all_finite(m.q.as_slice()) && all_finite(m.qd.as_slice())) {
        return Err(Cause::NonFiniteInput("the joint measurement (t, q, qd)"));
    }
    if !(all_finite(m.x.as_slice()) && all_finite(m.xdot.as_slice())) {
        return Err(Cause::NonFiniteInput("the image measurement (x, xdot)"));
    }
    Ok(())
}

#[inline]
fn check_depth(z: f64) -> std::result::Result<f64, Cause> {
    if z > 0.0 && z.is_finite() {
        Ok(z)
    } else {
        Err(Cause::DepthNotPositive(z))
    }
}

/// The manipulator Jacobian `J_m = l2 W2 + l3 W3` of an arm from its kinematic structure.
#[inline]
fn manipulator_jacobian(robot: &Arm3, kin: &Arm3Kinematics) -> Matrix3<f64> {
    kin.w2 * robot.link_lengths[1] + kin.w3 * robot.link_lengths[2]
}

/// The paper scenario's initial estimates as a nominal model: every link 0.4 m long (the arm's
/// masses, centres of mass, inertias and armature as in [`Arm3::paper`], so its base
/// parameters follow from the wrong lengths), camera distance 1.5 m, height 0.4 m (l1_hat; the
/// baselines never use it) and scale factors 800 px.
pub fn paper_estimates_model() -> (Arm3, Camera) {
    let robot = Arm3 {
        link_lengths: [0.4, 0.4, 0.4],
        ..Arm3::paper()
    };
    let camera = Camera {
        distance: 1.5,
        height: 0.4,
        alpha_x: 800.0,
        alpha_y: 800.0,
    };
    (robot, camera)
}

// ---------------------------------------------------------------------------------------------
// Image Jacobian of the point in joint space, and its rate (for computed torque)
// ---------------------------------------------------------------------------------------------

/// The image Jacobian of the feature point in joint space, `J_img = (1/z) L(x) J_m(q)` (2x3),
/// with `xdot = J_img qd`, and the velocity-product term `Jdot_img qd` of
/// `xdd = J_img qdd + Jdot_img qd`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImageJacobian {
    /// Depth z = d - r_x(q) of the model (m).
    pub z: f64,
    /// `J_img` (px/rad).
    pub j: Matrix2x3<f64>,
    /// `Jdot_img qd` (px/s^2).
    pub jdot_qd: Vector2<f64>,
}

impl ImageJacobian {
    /// Evaluates `J_img` and `Jdot_img qd` of a model (arm, camera) at (q, qd), with L(x) at
    /// the image point `x` and its rate from the image velocity `xdot` (measured, or
    /// [`Camera::observe`] of the model). By the product rule through `1/z`, `L(x)` and `J_m`:
    /// `Jdot_img qd = -(zdot/z) (L rdot)/z + (Ldot rdot + L Jdot_m qd)/z`, with
    /// `rdot = J_m qd`, `zdot = -rdot_x`, `Ldot rdot = [udot rdot_x, vdot rdot_x]` and
    /// `Jdot_m qd = l2 Wdot2 qd + l3 Wdot3 qd`.
    #[inline]
    pub fn new(
        robot: &Arm3,
        camera: &Camera,
        q: &Vector3<f64>,
        qd: &Vector3<f64>,
        x: &Vector2<f64>,
        xdot: &Vector2<f64>,
    ) -> std::result::Result<Self, Cause> {
        let trig = JointTrig::new(q);
        let kin = Arm3Kinematics::from_trig(&trig, qd);
        Self::from_parts(robot, camera, &trig, &kin, qd, x, xdot)
    }

    #[inline]
    fn from_parts(
        robot: &Arm3,
        camera: &Camera,
        trig: &JointTrig,
        kin: &Arm3Kinematics,
        qd: &Vector3<f64>,
        x: &Vector2<f64>,
        xdot: &Vector2<f64>,
    ) -> std::result::Result<Self, Cause> {
        let [_, l2, l3] = robot.link_lengths;
        let r = robot.tip_position(trig);
        let z = check_depth(camera.depth(&r))?;
        let jm = manipulator_jacobian(robot, kin);
        let rdot = jm * qd;
        let jm_dot_qd = (kin.w2_dot * l2 + kin.w3_dot * l3) * qd;
        let l = interaction_matrix(camera, x);
        let inv_z = 1.0 / z;
        let z_dot = -rdot[0];
        let xdot_model = l * rdot * inv_z;
        let ldot_rdot = Vector2::new(xdot[0] * rdot[0], xdot[1] * rdot[0]);
        let jdot_qd = (ldot_rdot + l * jm_dot_qd) * inv_z - xdot_model * (z_dot * inv_z);
        Ok(ImageJacobian {
            z,
            j: l * jm * inv_z,
            jdot_qd,
        })
    }
}

/// `J^+ = J^T (J J^T)^-1` of a full-row-rank 2x3 matrix, or the loss of rank (reciprocal
/// condition number of `J J^T` below [`RANK_TOLERANCE`]).
#[inline]
fn pinv_2x3(j: &Matrix2x3<f64>) -> std::result::Result<nalgebra::Matrix3x2<f64>, Cause> {
    let g = j * j.transpose();
    let (a, b, c) = (g[(0, 0)], g[(0, 1)], g[(1, 1)]);
    let det = a * c - b * b;
    let disc = ((a - c) * (a - c) + 4.0 * b * b).sqrt();
    let lmax = 0.5 * (a + c + disc);
    let lmin = det / lmax;
    #[allow(clippy::neg_cmp_op_on_partial_ord)]
    if !(lmin >= RANK_TOLERANCE * lmax && lmin.is_finite()) {
        let rc = if lmax > 0.0 { lmin / lmax } else { 0.0 };
        return Err(Cause::JacobianRankLost(if rc.is_finite() {
            rc
        } else {
            0.0
        }));
    }
    Ok(j.transpose() * (Matrix2::new(c, -b, -b, a) * (1.0 / det)))
}

fn check_positive(field: &str, v: f64, unit: &str) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(Error::config(
            field,
            format!("a finite number > 0 ({unit})"),
            v,
        ))
    }
}

// ---------------------------------------------------------------------------------------------
// IBVS
// ---------------------------------------------------------------------------------------------

/// The depth IBVS puts into its interaction matrix `L(x)/z`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum IbvsDepth {
    /// `z = camera_distance - r_x(q)` with the given camera distance and link lengths (only
    /// l2, l3 enter), independently of the nominal model. With the plant's own values this is
    /// the **true depth** (an oracle: a depth sensor, or a perfectly known scene); see
    /// [`IbvsDepth::true_of`].
    Given {
        camera_distance: f64,
        link_lengths: [f64; 3],
    },
    /// `z = d_n - r_x,n(q)` from the nominal model at the current joint angles: the **current
    /// estimate** (the true depth when the nominal model is exact).
    Nominal,
    /// A constant depth (m), e.g. the desired one (the depth at the desired image point).
    Fixed(f64),
    /// A constant depth latched at the first update: the nominal model's depth at the first
    /// measured configuration, i.e. the initial one (the **default fixed depth**: the path of a
    /// tracking task keeps the point near its initial depth, and the desired depth is not
    /// defined by the image alone for a redundant arm). [`Ibvs::reset`] unlatches it.
    FixedInitial,
}

impl IbvsDepth {
    /// The true depth of a plant with this arm and camera.
    pub fn true_of(robot: &Arm3, camera: &Camera) -> Self {
        IbvsDepth::Given {
            camera_distance: camera.distance,
            link_lengths: robot.link_lengths,
        }
    }

    /// A fixed depth equal to the model's depth at configuration q (e.g. the initial one, as
    /// [`IbvsDepth::FixedInitial`] latches it, but known at construction).
    pub fn fixed_at(robot: &Arm3, camera: &Camera, q: &Vector3<f64>) -> Self {
        IbvsDepth::Fixed(camera.depth(&robot.forward_kinematics(q)))
    }

    fn validate(&self, field: &str) -> Result<()> {
        match *self {
            IbvsDepth::Given {
                camera_distance,
                link_lengths,
            } => {
                check_positive(&format!("{field}.camera_distance"), camera_distance, "m")?;
                if let Some(i) = link_lengths
                    .iter()
                    .position(|l| !(l.is_finite() && *l >= 0.0))
                {
                    return Err(Error::config(
                        format!("{field}.link_lengths"),
                        "3 finite lengths >= 0 (m)",
                        format!("element {i} = {}", link_lengths[i]),
                    ));
                }
                Ok(())
            }
            IbvsDepth::Fixed(z) => check_positive(field, z, "m"),
            IbvsDepth::Nominal | IbvsDepth::FixedInitial => Ok(()),
        }
    }
}

/// The joint-space inner loop of [`Ibvs`], tracking the joint velocity command `qd_cmd`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum InnerLoop {
    /// Computed torque with the nominal model:
    /// `u = M_n(q) (qdd_ff + K_d (qd_cmd - qd)) + C_n(q, qd) qd + g_n(q)`, K_d in 1/s (the
    /// velocity loop's bandwidth per joint when the model is exact).
    ComputedTorque {
        kd: Matrix3<f64>,
        /// The acceleration feed-forward `qdd_ff`: the difference of `qd_cmd` between
        /// successive updates divided by the time between their measurements, low-passed by
        /// this filter (`cutoff_hz = inf` for the raw difference); zero at the first update.
        /// `None` for `qdd_ff = 0`.
        feedforward: Option<DifferenceFilter>,
    },
    /// PD plus gravity on velocity: `u = K_d (qd_cmd - qd) + g_n(q)`, K_d in N m s/rad.
    PdGravity { kd: Matrix3<f64> },
}

impl InnerLoop {
    /// Computed torque with `K_d = 50 I` (1/s) and the raw difference feed-forward: a 20 ms
    /// velocity loop, 20 control periods at 1 kHz, far inside the ZOH stability limit
    /// (`K_d T < 2`).
    pub fn computed_torque_default() -> Self {
        InnerLoop::ComputedTorque {
            kd: Matrix3::identity() * 50.0,
            feedforward: Some(DifferenceFilter {
                cutoff_hz: f64::INFINITY,
            }),
        }
    }

    /// PD plus gravity with `K_d = 300 I` (N m s/rad): with the paper arm's inertias (the
    /// diagonal of M is about 6 to 11 kg m^2 on the path, armature included) a velocity loop of
    /// 27 to 50 rad/s, `K_d T / M <= 0.05` at 1 kHz. It leaves a lag of `M qdd / K_d` that the
    /// computed-torque loop's feed-forward removes.
    pub fn pd_gravity_default() -> Self {
        InnerLoop::PdGravity {
            kd: Matrix3::identity() * 300.0,
        }
    }

    fn validate(&self, prefix: &str) -> Result<()> {
        match self {
            InnerLoop::ComputedTorque { kd, feedforward } => {
                check_spd(&format!("{prefix}.kd"), kd)?;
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
            InnerLoop::PdGravity { kd } => check_spd(&format!("{prefix}.kd"), kd),
        }
    }
}

/// The settings of [`Ibvs`].
#[derive(Debug, Clone, PartialEq)]
pub struct IbvsConfig {
    /// The nominal arm: kinematics for `J_m` and the nominal depth, dynamics for the inner loop.
    pub robot: Arm3,
    /// The nominal camera: scale factors for `L(x)`, distance for the nominal depth.
    pub camera: Camera,
    pub depth: IbvsDepth,
    /// lambda (1/s), the image error's decay rate.
    pub lambda: f64,
    pub inner: InnerLoop,
    pub dls: Dls,
    pub trajectory: Trajectory,
}

impl IbvsConfig {
    /// The recommended gains for a 1 kHz loop: `lambda = 10` (1/s), the computed-torque inner
    /// loop of [`InnerLoop::computed_torque_default`] and the default [`Dls`].
    /// `lambda = 10` settles the 41 px initial error of the paper scenario in under a second
    /// and stays a factor 5 below the inner loop's 50 1/s, so the cascade does not ring; a
    /// larger lambda shrinks the tracking error that model errors leave (it scales as
    /// 1/lambda) but raises the initial velocity command (lambda |e| z / alpha).
    pub fn new(robot: Arm3, camera: Camera, depth: IbvsDepth, trajectory: Trajectory) -> Self {
        IbvsConfig {
            robot,
            camera,
            depth,
            lambda: 10.0,
            inner: InnerLoop::computed_torque_default(),
            dls: Dls::default(),
            trajectory,
        }
    }

    /// Checks every field; errors name `baseline.<field>`.
    pub fn validate(&self) -> Result<()> {
        self.robot.validate("baseline.robot")?;
        self.camera.validate("baseline.camera")?;
        self.depth.validate("baseline.depth")?;
        check_positive("baseline.lambda", self.lambda, "1/s")?;
        self.inner.validate("baseline.inner")?;
        self.dls.validate("baseline.dls")?;
        self.trajectory.validate("baseline.trajectory")
    }
}

/// The terms of one IBVS evaluation (before the inner loop).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IbvsTerms {
    /// The depth used in `L(x)/z` (m).
    pub z: f64,
    /// Desired image point (px) and velocity (px/s).
    pub x_d: Vector2<f64>,
    pub xd_d: Vector2<f64>,
    /// Commanded image velocity `xd_d - lambda (x - x_d)` (px/s).
    pub xdot_cmd: Vector2<f64>,
    /// Commanded point velocity `(L/z)^+ xdot_cmd` (m/s, base frame).
    pub rdot_cmd: Vector3<f64>,
    /// Commanded joint velocity `J_m,n^# rdot_cmd` (rad/s).
    pub qd_cmd: Vector3<f64>,
    /// The damping of the least-squares inverse (0: exact inverse).
    pub damping: f64,
}

/// Image-based visual servoing (see the module docs) with a joint-space inner loop:
/// `rdot_cmd = (L(x)/z)^+ (xd_d - lambda (x - x_d))`, `qd_cmd = J_m,n(q)^# rdot_cmd`, then the
/// [`InnerLoop`] torque. `x` is the measured image point; `L(x)` uses the nominal camera's
/// scale factors; the depth is chosen by [`IbvsDepth`].
#[derive(Debug, Clone, PartialEq)]
pub struct Ibvs {
    config: IbvsConfig,
    theta_d: ThetaD,
    /// `(t, qd_cmd)` of the previous update, for the feed-forward difference.
    previous: Option<(f64, Vector3<f64>)>,
    qdd_ff: Vector3<f64>,
    latched_depth: Option<f64>,
}

impl Ibvs {
    /// Validates the settings and builds the controller.
    pub fn new(config: IbvsConfig) -> Result<Self> {
        config.validate()?;
        Ok(Ibvs {
            theta_d: config.robot.base_parameters(),
            config,
            previous: None,
            qdd_ff: Vector3::zeros(),
            latched_depth: None,
        })
    }

    /// The settings.
    pub fn config(&self) -> &IbvsConfig {
        &self.config
    }

    /// Forgets the feed-forward history and the latched depth (for a new run).
    pub fn reset(&mut self) {
        self.previous = None;
        self.qdd_ff = Vector3::zeros();
        self.latched_depth = None;
    }

    /// The depth latched by [`IbvsDepth::FixedInitial`], once latched.
    pub fn latched_depth(&self) -> Option<f64> {
        self.latched_depth
    }

    /// The outer loop at a measurement (does not change the controller's state, except that it
    /// returns the depth [`IbvsDepth::FixedInitial`] would latch).
    #[inline]
    pub fn terms(&self, m: &Measurement) -> std::result::Result<IbvsTerms, Cause> {
        check_measurement(m)?;
        self.terms_trig(m, &JointTrig::new(&m.q))
    }

    #[inline]
    fn terms_trig(
        &self,
        m: &Measurement,
        trig: &JointTrig,
    ) -> std::result::Result<IbvsTerms, Cause> {
        let c = &self.config;
        let kin = Arm3Kinematics::from_trig(trig, &Vector3::zeros());
        let nominal_depth = || c.camera.depth(&c.robot.tip_position(trig));
        let z = match c.depth {
            IbvsDepth::Given {
                camera_distance,
                link_lengths: [_, l2, l3],
            } => camera_distance - (kin.e2[0] * l2 + kin.e3[0] * l3),
            IbvsDepth::Nominal => nominal_depth(),
            IbvsDepth::Fixed(z) => z,
            IbvsDepth::FixedInitial => self.latched_depth.unwrap_or_else(nominal_depth),
        };
        let z = check_depth(z)?;
        let des = c.trajectory.eval(m.t);
        let xdot_cmd = des.xd - (m.x - des.x) * c.lambda;
        let l = interaction_matrix(&c.camera, &m.x);
        let pinv = point_velocity_pinv(&l, z)
            .ok_or(Cause::NonFiniteInput("the interaction matrix L(x)/z"))?;
        let rdot_cmd = pinv * xdot_cmd;
        let jm = manipulator_jacobian(&c.robot, &kin);
        let (jinv, damping) = c
            .dls
            .inverse(&jm)
            .ok_or(Cause::NonFiniteInput("the nominal Jacobian J_m(q)"))?;
        Ok(IbvsTerms {
            z,
            x_d: des.x,
            xd_d: des.xd,
            xdot_cmd,
            rdot_cmd,
            qd_cmd: jinv * rdot_cmd,
            damping,
        })
    }
}

impl FixedController for Ibvs {
    #[inline]
    fn update(
        &mut self,
        m: &Measurement,
        _period: f64,
    ) -> std::result::Result<FixedCommand, Cause> {
        check_measurement(m)?;
        let trig = JointTrig::new(&m.q);
        let terms = self.terms_trig(m, &trig)?;
        if matches!(self.config.depth, IbvsDepth::FixedInitial) && self.latched_depth.is_none() {
            self.latched_depth = Some(terms.z);
        }
        let c = &self.config;
        let e = terms.qd_cmd - m.qd;
        let u = match &c.inner {
            InnerLoop::ComputedTorque { kd, feedforward } => {
                if let Some(f) = feedforward {
                    match self.previous {
                        Some((t0, prev)) if m.t > t0 => {
                            let h = m.t - t0;
                            let a = f.factor(h);
                            self.qdd_ff += ((terms.qd_cmd - prev) / h - self.qdd_ff) * a;
                        }
                        _ => {}
                    }
                    self.previous = Some((m.t, terms.qd_cmd));
                }
                let mn = Arm3Inertia::new(&self.theta_d, &trig).matrix();
                mn * (self.qdd_ff + kd * e) + c.robot.bias_torque(&self.theta_d, &trig, &m.qd)
            }
            InnerLoop::PdGravity { kd } => {
                kd * e + c.robot.bias_torque(&self.theta_d, &trig, &Vector3::zeros())
            }
        };
        if !all_finite(u.as_slice()) {
            return Err(Cause::NonFiniteState("the baseline's torque command"));
        }
        Ok(FixedCommand {
            u,
            x_d: terms.x_d,
            xd_d: terms.xd_d,
            z_hat: terms.z,
            estimates: None,
            s: None,
        })
    }
}

// ---------------------------------------------------------------------------------------------
// Computed torque in the image (exact model: the upper bound)
// ---------------------------------------------------------------------------------------------

/// The settings of [`ComputedTorque`].
#[derive(Debug, Clone, PartialEq)]
pub struct ComputedTorqueConfig {
    /// The model arm (the plant's own for the upper bound).
    pub robot: Arm3,
    /// The model camera (the plant's own for the upper bound).
    pub camera: Camera,
    /// K_p' (1/s^2) on the image error.
    pub kp: Matrix2<f64>,
    /// K_v' (1/s) on the image velocity error.
    pub kv: Matrix2<f64>,
    /// Joint damping of the self-motion (1/s), `>= 0`.
    pub k_null: f64,
    pub trajectory: Trajectory,
}

impl ComputedTorqueConfig {
    /// The recommended gains for a 1 kHz loop: `K_p' = 100 I`, `K_v' = 20 I` (a critically
    /// damped image error with natural frequency 10 rad/s: settled in about a second,
    /// `omega T = 0.01` at 1 kHz) and `k_null = 10` (1/s, the self-motion decays in 0.1 s).
    pub fn new(robot: Arm3, camera: Camera, trajectory: Trajectory) -> Self {
        ComputedTorqueConfig {
            robot,
            camera,
            kp: Matrix2::identity() * 100.0,
            kv: Matrix2::identity() * 20.0,
            k_null: 10.0,
            trajectory,
        }
    }

    /// Checks every field; errors name `baseline.<field>`.
    pub fn validate(&self) -> Result<()> {
        self.robot.validate("baseline.robot")?;
        self.camera.validate("baseline.camera")?;
        check_spd("baseline.kp", &self.kp)?;
        check_spd("baseline.kv", &self.kv)?;
        if !(self.k_null.is_finite() && self.k_null >= 0.0) {
            return Err(Error::config(
                "baseline.k_null",
                "a finite number >= 0 (1/s)",
                self.k_null,
            ));
        }
        self.trajectory.validate("baseline.trajectory")
    }
}

/// Task-space computed torque in the image with a model (the exact one for the upper bound):
/// `xdd_cmd = xdd_d - K_v' (xdot - xd_d) - K_p' (x - x_d)`,
/// `qdd = J_img^+ (xdd_cmd - Jdot_img qd) - k_null (I - J_img^+ J_img) qd`,
/// `u = M qdd + C qd + g`, with [`ImageJacobian`] at the measured (x, xdot) and
/// `J^+ = J^T (J J^T)^-1` (minimum norm). The arm is redundant for the 2-D image task: the
/// null-space term damps the self-motion (joint motion that moves the point along the camera
/// ray) without touching the image dynamics, since `J_img (I - J^+ J) = 0`; with the exact
/// model the image error obeys `e'' + K_v' e' + K_p' e = 0` up to the zero-order hold.
#[derive(Debug, Clone, PartialEq)]
pub struct ComputedTorque {
    config: ComputedTorqueConfig,
    theta_d: ThetaD,
}

impl ComputedTorque {
    /// Validates the settings and builds the controller.
    pub fn new(config: ComputedTorqueConfig) -> Result<Self> {
        config.validate()?;
        Ok(ComputedTorque {
            theta_d: config.robot.base_parameters(),
            config,
        })
    }

    /// The settings.
    pub fn config(&self) -> &ComputedTorqueConfig {
        &self.config
    }
}

impl FixedController for ComputedTorque {
    #[inline]
    fn update(
        &mut self,
        m: &Measurement,
        _period: f64,
    ) -> std::result::Result<FixedCommand, Cause> {
        check_measurement(m)?;
        let c = &self.config;
        let trig = JointTrig::new(&m.q);
        let kin = Arm3Kinematics::from_trig(&trig, &m.qd);
        let ij = ImageJacobian::from_parts(&c.robot, &c.camera, &trig, &kin, &m.qd, &m.x, &m.xdot)?;
        let des = c.trajectory.eval(m.t);
        let xdd_cmd = des.xdd - c.kv * (m.xdot - des.xd) - c.kp * (m.x - des.x);
        let jp = pinv_2x3(&ij.j)?;
        let qd_task = jp * (ij.j * m.qd);
        let qdd = jp * (xdd_cmd - ij.jdot_qd) - (m.qd - qd_task) * c.k_null;
        let mn = Arm3Inertia::new(&self.theta_d, &trig).matrix();
        let u = mn * qdd + c.robot.bias_torque(&self.theta_d, &trig, &m.qd);
        if !all_finite(u.as_slice()) {
            return Err(Cause::NonFiniteState("the baseline's torque command"));
        }
        Ok(FixedCommand {
            u,
            x_d: des.x,
            xd_d: des.xd,
            z_hat: ij.z,
            estimates: None,
            s: None,
        })
    }
}
