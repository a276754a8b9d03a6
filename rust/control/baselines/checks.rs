//! What the paper arm's baselines share: the checks of a measurement and a depth, the
//! nominal manipulator Jacobian, the paper's wrong estimates as a model.

use crate::control::tracker::all_finite;
use nalgebra::Matrix3;

use crate::algebra::error::{Cause, Error, Result};
use crate::control::paper::Measurement;
use crate::models::camera::paper::Camera;
use crate::models::robot::{Arm3, Arm3Kinematics};

#[inline]
pub(super) fn check_measurement(m: &Measurement) -> std::result::Result<(), Cause> {
    if !(m.t.is_finite() && all_finite(m.q.as_slice()) && all_finite(m.qd.as_slice())) {
        return Err(Cause::NonFiniteInput("the joint measurement (t, q, qd)"));
    }
    if !(all_finite(m.x.as_slice()) && all_finite(m.xdot.as_slice())) {
        return Err(Cause::NonFiniteInput("the image measurement (x, xdot)"));
    }
    Ok(())
}

#[inline]
pub(super) fn check_depth(z: f64) -> std::result::Result<f64, Cause> {
    if z > 0.0 && z.is_finite() {
        Ok(z)
    } else {
        Err(Cause::DepthNotPositive(z))
    }
}

/// The manipulator Jacobian `J_m = l2 W2 + l3 W3` of an arm from its kinematic structure.
#[inline]
pub(super) fn manipulator_jacobian(robot: &Arm3, kin: &Arm3Kinematics) -> Matrix3<f64> {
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

pub(super) fn check_positive(field: &str, v: f64, unit: &str) -> Result<()> {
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
