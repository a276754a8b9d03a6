//! IBVS on the paper's arm: the image-space command resolved through the point velocity,
//! and the joint-space inner loop that tracks it.

use crate::control::tracker::all_finite;
use nalgebra::{Matrix3, Vector2, Vector3};

use super::checks::{check_depth, check_measurement, check_positive, manipulator_jacobian};
use super::dls::{interaction_matrix, point_velocity_pinv, Dls};
use crate::algebra::error::{Cause, Error, Result};
use crate::algebra::filter::DifferenceFilter;
use crate::algebra::trajectory::Trajectory;
use crate::control::paper::{check_spd, Measurement};
use crate::control::sampled::{FixedCommand, FixedController};
use crate::models::camera::paper::Camera;
use crate::models::robot::arm3::{Arm3Inertia, JointTrig, ThetaD};
use crate::models::robot::{Arm3, Arm3Kinematics};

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
    pub(super) config: IbvsConfig,
    pub(super) theta_d: ThetaD,
    /// `(t, qd_cmd)` of the previous update, for the feed-forward difference.
    pub(super) previous: Option<(f64, Vector3<f64>)>,
    pub(super) qdd_ff: Vector3<f64>,
    pub(super) latched_depth: Option<f64>,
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
