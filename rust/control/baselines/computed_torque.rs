//! Image-space computed torque on the paper's arm with the exact model.

use crate::control::tracker::all_finite;
use nalgebra::Matrix2;

use super::checks::check_measurement;
use super::jacobian::{pinv_2x3, ImageJacobian};
use crate::algebra::error::{Cause, Error, Result};
use crate::algebra::trajectory::Trajectory;
use crate::control::paper::{check_spd, Measurement};
use crate::control::sampled::{FixedCommand, FixedController};
use crate::models::camera::paper::Camera;
use crate::models::robot::arm3::{Arm3Inertia, JointTrig, ThetaD};
use crate::models::robot::{Arm3, Arm3Kinematics};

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
    pub(super) config: ComputedTorqueConfig,
    pub(super) theta_d: ThetaD,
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
