//! The fixed pinhole camera of the paper scenario, and the linear parameterisations of
//! Property 4 for the paper's arm: depth regressor Y_z (6), kinematic regressor Y_k (7) and
//! the approximate Jacobian Jhat of (8).
//!
//! Camera geometry (spec): optical centre at `(d, 0, h)` in the base frame, optical axis along
//! -x of the base, image u along +y, image v along -z, principal point (0, 0), scale factors
//! alpha_x, alpha_y (px). Depth `z = d - r_x`, image point
//! `x = [alpha_x r_y / z, alpha_y (h - r_z) / z]`. The spec puts the optical centre at the height
//! of joint 2 (h = l1); any fixed h works, and the controller's parameterisation does not depend
//! on it.

use nalgebra::{Matrix2x3, RowVector3, SMatrix, SVector, Vector2, Vector3};

use crate::error::{Error, Result};
use crate::robot::Arm3Kinematics;

/// Number of kinematic parameters theta_k.
pub const N_THETA_K: usize = 6;
/// Number of depth parameters theta_z.
pub const N_THETA_Z: usize = 3;

/// Kinematic regressor Y_k, `2 x 6`.
pub type RegressorK = SMatrix<f64, 2, N_THETA_K>;
/// Kinematic parameters theta_k.
pub type ThetaK = SVector<f64, N_THETA_K>;
/// Depth parameters theta_z.
pub type ThetaZ = SVector<f64, N_THETA_Z>;

/// The true camera (the plant's side).
#[derive(Debug, Clone, PartialEq)]
pub struct Camera {
    /// Distance d of the optical centre from the base along +x (m).
    pub distance: f64,
    /// Height h of the optical centre above the base (m).
    pub height: f64,
    /// Scale factor along u (px).
    pub alpha_x: f64,
    /// Scale factor along v (px).
    pub alpha_y: f64,
}

impl Camera {
    /// Checks the parameters.
    pub fn validate(&self, prefix: &str) -> Result<()> {
        for (name, v, positive) in [
            ("distance", self.distance, true),
            ("height", self.height, false),
            ("alpha_x", self.alpha_x, true),
            ("alpha_y", self.alpha_y, true),
        ] {
            if !v.is_finite() || (positive && v <= 0.0) {
                let expected = if positive {
                    "a finite number > 0"
                } else {
                    "a finite number"
                };
                return Err(Error::config(format!("{prefix}.{name}"), expected, v));
            }
        }
        Ok(())
    }

    /// Depth of a base-frame point along the optical axis, `z = d - r_x` (m).
    #[inline]
    pub fn depth(&self, r: &Vector3<f64>) -> f64 {
        self.distance - r[0]
    }

    /// Projection of a base-frame point to the image (px).
    #[inline]
    pub fn project(&self, r: &Vector3<f64>) -> Vector2<f64> {
        let z = self.depth(r);
        Vector2::new(
            self.alpha_x * r[1] / z,
            self.alpha_y * (self.height - r[2]) / z,
        )
    }

    /// True image velocity, eq. (4): `xdot = (1/z) L(x) rdot` with, for this camera,
    /// `L(x) rdot = [alpha_x rdot_y + u rdot_x, -alpha_y rdot_z + v rdot_x]`.
    #[inline]
    pub fn image_velocity(&self, r: &Vector3<f64>, rdot: &Vector3<f64>) -> Vector2<f64> {
        let z = self.depth(r);
        let x = self.project(r);
        Vector2::new(
            (self.alpha_x * rdot[1] + x[0] * rdot[0]) / z,
            (-self.alpha_y * rdot[2] + x[1] * rdot[0]) / z,
        )
    }

    /// The true depth parameters `theta_z = [d, l2, l3]` for link lengths l2, l3.
    pub fn theta_z(&self, l2: f64, l3: f64) -> ThetaZ {
        ThetaZ::new(self.distance, l2, l3)
    }

    /// The true kinematic parameters
    /// `theta_k = [alpha_x l2, alpha_x l3, alpha_y l2, alpha_y l3, l2, l3]`.
    pub fn theta_k(&self, l2: f64, l3: f64) -> ThetaK {
        ThetaK::from_column_slice(&[
            self.alpha_x * l2,
            self.alpha_x * l3,
            self.alpha_y * l2,
            self.alpha_y * l3,
            l2,
            l3,
        ])
    }
}

/// Depth regressor, eq. (6): `z = Y_z(q) theta_z`, `Y_z(q) = [1, -c1 c2, -c1 c23]`.
#[inline]
pub fn depth_regressor(k: &Arm3Kinematics) -> RowVector3<f64> {
    RowVector3::new(1.0, -k.e2[0], -k.e3[0])
}

/// Time derivative of Y_z along qd: `[0, -w2_x, -w3_x]` with `w_j = W_j qd`.
#[inline]
pub fn depth_regressor_dot(k: &Arm3Kinematics, qd: &Vector3<f64>) -> RowVector3<f64> {
    RowVector3::new(0.0, -(k.w2.row(0) * qd)[0], -(k.w3.row(0) * qd)[0])
}

/// The range of each entry of Y_z over all joint angles: `[1, 1]`, `[-1, 1]`, `[-1, 1]`.
/// Used to check that the projection bounds keep z_hat > 0 everywhere.
pub const DEPTH_REGRESSOR_RANGE: [(f64, f64); N_THETA_Z] = [(1.0, 1.0), (-1.0, 1.0), (-1.0, 1.0)];

/// Kinematic regressor, eq. (7): `J(q) qd = z xdot = Y_k(q, qd, x) theta_k`, where x = (u, v)
/// is the measured image point. Rows:
/// `[w2_y, w3_y, 0, 0, u w2_x, u w3_x]` and `[0, 0, -w2_z, -w3_z, v w2_x, v w3_x]`.
#[inline]
pub fn kinematic_regressor(k: &Arm3Kinematics, qd: &Vector3<f64>, x: &Vector2<f64>) -> RegressorK {
    let w2 = k.w2 * qd;
    let w3 = k.w3 * qd;
    let (u, v) = (x[0], x[1]);
    RegressorK::new(
        w2[1],
        w3[1],
        0.0,
        0.0,
        u * w2[0],
        u * w3[0], //
        0.0,
        0.0,
        -w2[2],
        -w3[2],
        v * w2[0],
        v * w3[0],
    )
}

/// Approximate Jacobian of (8): the 2x3 matrix with `Jhat qd = Y_k(q, qd, x) theta_k_hat`.
/// `w` are the direction Jacobians (W2, W3) or their time derivatives.
#[inline]
fn jhat_from(
    w2: &nalgebra::Matrix3<f64>,
    w3: &nalgebra::Matrix3<f64>,
    x: &Vector2<f64>,
    th: &ThetaK,
) -> Matrix2x3<f64> {
    let b = w2.row(0) * th[4] + w3.row(0) * th[5];
    let ru = w2.row(1) * th[0] + w3.row(1) * th[1] + b * x[0];
    let rv = -(w2.row(2) * th[2] + w3.row(2) * th[3]) + b * x[1];
    Matrix2x3::from_rows(&[ru, rv])
}

/// Approximate Jacobian Jhat(q, x, theta_k_hat), eq. (8).
#[inline]
pub fn jhat(k: &Arm3Kinematics, x: &Vector2<f64>, theta_k: &ThetaK) -> Matrix2x3<f64> {
    jhat_from(&k.w2, &k.w3, x, theta_k)
}

/// Exact time derivative of Jhat(q, x, theta_k_hat) along (qd, xdot, theta_k_hat_dot).
/// Jhat is bilinear in (W, theta) plus x times a term bilinear in (W, theta); the product rule
/// gives `Jhat(Wdot, x, th) + Jhat(W, x, thdot) + xdot (x) b(W, th)`.
#[inline]
pub fn jhat_dot(
    k: &Arm3Kinematics,
    x: &Vector2<f64>,
    xdot: &Vector2<f64>,
    theta_k: &ThetaK,
    theta_k_dot: &ThetaK,
) -> Matrix2x3<f64> {
    let b = k.w2.row(0) * theta_k[4] + k.w3.row(0) * theta_k[5];
    let mut jd =
        jhat_from(&k.w2_dot, &k.w3_dot, x, theta_k) + jhat_from(&k.w2, &k.w3, x, theta_k_dot);
    let mut r0 = jd.row_mut(0);
    r0 += b * xdot[0];
    let mut r1 = jd.row_mut(1);
    r1 += b * xdot[1];
    jd
}
