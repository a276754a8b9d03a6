//! The image Jacobian of the paper's point from a baseline's model, and its pseudoinverse.

use nalgebra::{Matrix2, Matrix2x3, Vector2, Vector3};

use super::checks::{check_depth, manipulator_jacobian};
use super::dls::interaction_matrix;
use crate::algebra::error::Cause;
use crate::algebra::pinv::RANK_TOLERANCE;
use crate::models::camera::paper::Camera;
use crate::models::robot::arm3::JointTrig;
use crate::models::robot::{Arm3, Arm3Kinematics};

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
    pub(super) fn from_parts(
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
pub(super) fn pinv_2x3(j: &Matrix2x3<f64>) -> std::result::Result<nalgebra::Matrix3x2<f64>, Cause> {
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
