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

use nalgebra::{Matrix2x3, Matrix3, RowVector3, SMatrix, SVector, Vector2, Vector3};

use crate::algebra::error::{Error, Result};
use crate::models::robot::Arm3Kinematics;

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

    /// Depth, image point and image velocity of a base-frame point moving at rdot, with one
    /// division: `(z, x, xdot)` as [`Self::depth`], [`Self::project`] and
    /// [`Self::image_velocity`] give them (up to rounding).
    #[inline]
    pub fn observe(
        &self,
        r: &Vector3<f64>,
        rdot: &Vector3<f64>,
    ) -> (f64, Vector2<f64>, Vector2<f64>) {
        let z = self.depth(r);
        let inv_z = 1.0 / z;
        let x = Vector2::new(
            self.alpha_x * r[1] * inv_z,
            self.alpha_y * (self.height - r[2]) * inv_z,
        );
        let xdot = Vector2::new(
            (self.alpha_x * rdot[1] + x[0] * rdot[0]) * inv_z,
            (-self.alpha_y * rdot[2] + x[1] * rdot[0]) * inv_z,
        );
        (z, x, xdot)
    }

    /// The true depth parameters `theta_z = [d, l2, l3]` for link lengths l2, l3.
    pub fn theta_z(&self, l2: f64, l3: f64) -> ThetaZ {
        ThetaZ::new(self.distance, l2, l3)
    }

    /// The true kinematic parameters
    /// `theta_k = [alpha_x l2, alpha_x l3, alpha_y l2, alpha_y l3, l2, l3]`.
    pub fn theta_k(&self, l2: f64, l3: f64) -> ThetaK {
        ThetaK::from([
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

/// Time derivative of Y_z along the joint velocity that `k` was built with:
/// `[0, -edot_2x, -edot_3x]` (equal to [`depth_regressor_dot`] up to rounding).
#[inline]
pub fn depth_regressor_rate(k: &Arm3Kinematics) -> RowVector3<f64> {
    RowVector3::new(0.0, -k.e2_dot[0], -k.e3_dot[0])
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

/// `Y_k(q, qd, x)^T e` for a 2-vector e (used by the adaptation law (22)), from the link
/// directions' rates `edot_j = W_j qd` held in `k` (so qd is the one `k` was built with),
/// without forming Y_k:
/// `[e_u w2_y, e_u w3_y, -e_v w2_z, -e_v w3_z, (u e_u + v e_v) w2_x, (u e_u + v e_v) w3_x]`.
#[inline]
pub fn kinematic_regressor_tr_mul(
    k: &Arm3Kinematics,
    x: &Vector2<f64>,
    e: &Vector2<f64>,
) -> ThetaK {
    let (w2, w3) = (&k.e2_dot, &k.e3_dot);
    let xe = x[0] * e[0] + x[1] * e[1];
    ThetaK::from([
        e[0] * w2[1],
        e[0] * w3[1],
        -(e[1] * w2[2]),
        -(e[1] * w3[2]),
        xe * w2[0],
        xe * w3[0],
    ])
}

/// The image map of one link in the parameterisation (7)–(8): with `rdot = l2 edot_2 + l3
/// edot_3`, `z xdot = sum_j P_j edot_j` where, for link j (theta_k entries a_x l_j, a_y l_j, l_j),
/// `P_j = [[u l_j, a_x l_j, 0], [v l_j, 0, -a_y l_j]]`. Then `Jhat = P_2 W_2 + P_3 W_3`.
/// Stored are its four non-zero entries; the same type holds `Pdot_j`.
#[derive(Debug, Clone, Copy)]
struct LinkImageMap {
    ux: f64,
    uy: f64,
    vx: f64,
    vz: f64,
}

impl LinkImageMap {
    /// `P_j(x, theta_k)` for link `j` = 0 (link 2) or 1 (link 3).
    #[inline]
    fn at(j: usize, x: &Vector2<f64>, th: &ThetaK) -> Self {
        LinkImageMap {
            ux: x[0] * th[4 + j],
            uy: th[j],
            vx: x[1] * th[4 + j],
            vz: -th[2 + j],
        }
    }

    /// `Pdot_j` along (xdot, theta_k_dot).
    #[inline]
    fn rate(j: usize, x: &Vector2<f64>, xdot: &Vector2<f64>, th: &ThetaK, thd: &ThetaK) -> Self {
        LinkImageMap {
            ux: xdot[0] * th[4 + j] + x[0] * thd[4 + j],
            uy: thd[j],
            vx: xdot[1] * th[4 + j] + x[1] * thd[4 + j],
            vz: -thd[2 + j],
        }
    }

    /// `P_j c` for a 3-vector c.
    #[inline]
    fn apply(&self, c: &Vector3<f64>) -> Vector2<f64> {
        Vector2::new(
            self.ux * c[0] + self.uy * c[1],
            self.vx * c[0] + self.vz * c[2],
        )
    }

    /// `P_j c` for a 3-vector c whose z entry is 0 (a `d/dq1` column of W_j or Wdot_j).
    #[inline]
    fn apply_xy(&self, c: &Vector3<f64>) -> Vector2<f64> {
        Vector2::new(self.ux * c[0] + self.uy * c[1], self.vx * c[0])
    }
}

/// `P_2 A + P_3 B` for direction Jacobians (A, B) = (W2, W3) or their time derivatives, using
/// their structure (see [`Arm3Kinematics`]): z entries of the first columns are 0, the third
/// column of A is 0 and that of B equals its second.
#[inline(always)]
fn link_maps_times(
    p2: &LinkImageMap,
    p3: &LinkImageMap,
    a: &Matrix3<f64>,
    b: &Matrix3<f64>,
) -> Matrix2x3<f64> {
    let col = |m: &Matrix3<f64>, j: usize| Vector3::new(m[(0, j)], m[(1, j)], m[(2, j)]);
    let c0 = p2.apply_xy(&col(a, 0)) + p3.apply_xy(&col(b, 0));
    let c2 = p3.apply(&col(b, 1));
    let c1 = p2.apply(&col(a, 1)) + c2;
    Matrix2x3::new(c0[0], c1[0], c2[0], c0[1], c1[1], c2[1])
}

/// Approximate Jacobian Jhat(q, x, theta_k_hat), eq. (8): the 2x3 matrix with
/// `Jhat qd = Y_k(q, qd, x) theta_k_hat`, i.e. `Jhat = P_2 W_2 + P_3 W_3`. Reads only the
/// structurally non-zero entries of the W matrices that [`Arm3Kinematics::new`] builds.
#[inline(always)]
pub fn jhat(k: &Arm3Kinematics, x: &Vector2<f64>, theta_k: &ThetaK) -> Matrix2x3<f64> {
    let p2 = LinkImageMap::at(0, x, theta_k);
    let p3 = LinkImageMap::at(1, x, theta_k);
    link_maps_times(&p2, &p3, &k.w2, &k.w3)
}

/// Exact time derivative of Jhat(q, x, theta_k_hat) along (qd, xdot, theta_k_hat_dot), by the
/// product rule on `Jhat = sum_j P_j W_j`: `Jhat_dot = sum_j (Pdot_j W_j + P_j Wdot_j)` (with
/// the structure of [`Arm3Kinematics`], as [`jhat`]).
#[inline(always)]
pub fn jhat_dot(
    k: &Arm3Kinematics,
    x: &Vector2<f64>,
    xdot: &Vector2<f64>,
    theta_k: &ThetaK,
    theta_k_dot: &ThetaK,
) -> Matrix2x3<f64> {
    let p2 = LinkImageMap::at(0, x, theta_k);
    let p3 = LinkImageMap::at(1, x, theta_k);
    let p2_dot = LinkImageMap::rate(0, x, xdot, theta_k, theta_k_dot);
    let p3_dot = LinkImageMap::rate(1, x, xdot, theta_k, theta_k_dot);
    link_maps_times(&p2_dot, &p3_dot, &k.w2, &k.w3)
        + link_maps_times(&p2, &p3, &k.w2_dot, &k.w3_dot)
}

#[cfg(test)]
mod tests {
    //! The structured products of this file against dense products of the same matrices.
    use super::*;

    /// The dense form of (8): `Jhat = [th_ax W2_y + th_ax3 W3_y + u b, -(th_ay2 W2_z + th_ay3 W3_z)
    /// + v b]`, `b = l2 W2_x + l3 W3_x`, from the full 3x3 W matrices.
    fn jhat_dense(
        w2: &Matrix3<f64>,
        w3: &Matrix3<f64>,
        x: &Vector2<f64>,
        th: &ThetaK,
    ) -> Matrix2x3<f64> {
        let b = w2.row(0) * th[4] + w3.row(0) * th[5];
        let ru = w2.row(1) * th[0] + w3.row(1) * th[1] + b * x[0];
        let rv = -(w2.row(2) * th[2] + w3.row(2) * th[3]) + b * x[1];
        Matrix2x3::from_rows(&[ru, rv])
    }

    /// (kinematics at (q, qd), qd, x, xdot, theta_k, theta_k_dot)
    type Case = (
        Arm3Kinematics,
        Vector3<f64>,
        Vector2<f64>,
        Vector2<f64>,
        ThetaK,
        ThetaK,
    );

    fn cases() -> Vec<Case> {
        (0..100)
            .map(|k| {
                let f = |i: usize, s: f64| (((k * 11 + i * 17) % 89) as f64 / 89.0 - 0.5) * s;
                let q = Vector3::new(f(0, 7.0), f(1, 7.0), f(2, 7.0));
                let qd = Vector3::new(f(3, 6.0), f(4, 6.0), f(5, 6.0));
                let x = Vector2::new(f(6, 600.0), f(7, 600.0));
                let xdot = Vector2::new(f(8, 300.0), f(9, 300.0));
                let th = ThetaK::from_fn(|i, _| 1.0 + f(10 + i, 600.0));
                let thd = ThetaK::from_fn(|i, _| f(20 + i, 10.0));
                (Arm3Kinematics::new(&q, &qd), qd, x, xdot, th, thd)
            })
            .collect()
    }

    #[test]
    fn jhat_and_its_derivative_match_the_dense_forms() {
        for (k, _, x, xdot, th, thd) in cases() {
            let j = jhat(&k, &x, &th);
            let reference = jhat_dense(&k.w2, &k.w3, &x, &th);
            assert!((j - reference).amax() <= 1e-13 * reference.amax());
            let jd = jhat_dot(&k, &x, &xdot, &th, &thd);
            let b = k.w2.row(0) * th[4] + k.w3.row(0) * th[5];
            let mut reference =
                jhat_dense(&k.w2_dot, &k.w3_dot, &x, &th) + jhat_dense(&k.w2, &k.w3, &x, &thd);
            let mut r0 = reference.row_mut(0);
            r0 += b * xdot[0];
            let mut r1 = reference.row_mut(1);
            r1 += b * xdot[1];
            assert!((jd - reference).amax() <= 1e-13 * reference.amax());
        }
    }

    #[test]
    fn regressor_transpose_products_match_the_dense_ones() {
        for (k, qd, x, xdot, ..) in cases() {
            let e = xdot * 1e-3;
            let reference = kinematic_regressor(&k, &qd, &x).transpose() * e;
            let fast = kinematic_regressor_tr_mul(&k, &x, &e);
            assert!((fast - reference).amax() <= 1e-13 * (1.0 + reference.amax()));
            let rate = depth_regressor_rate(&k);
            let reference = depth_regressor_dot(&k, &qd);
            assert!((rate - reference).amax() <= 1e-14 * (1.0 + qd.amax()));
        }
    }

    #[test]
    fn one_division_observation_matches_project_and_image_velocity() {
        let cam = Camera {
            distance: 2.0,
            height: 0.5,
            alpha_x: 1000.0,
            alpha_y: 900.0,
        };
        for (k, ..) in cases() {
            let r = k.e2 * 0.5 + k.e3 * 0.4 + Vector3::new(0.0, 0.0, 0.5);
            let rdot = k.e2_dot * 0.5 + k.e3_dot * 0.4;
            let (z, x, xdot) = cam.observe(&r, &rdot);
            assert_eq!(z, cam.depth(&r));
            assert!((x - cam.project(&r)).amax() <= 1e-15 * 1e3);
            let reference = cam.image_velocity(&r, &rdot);
            assert!((xdot - reference).amax() <= 1e-14 * (1.0 + reference.amax()));
        }
    }
}

/// The camera side of the one tracker ([`crate::control::tracker::CameraModel`]) for the paper's
/// arm and camera: Y_z (6), Y_k (7) and Jhat (8) in the hand-derived parameterisation of 6 theta_k
/// and 3 theta_z (the spec's order).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PaperCamera;

/// Buffers of [`PaperCamera`] (all on the stack).
#[derive(Debug, Clone, Copy)]
pub struct PaperCameraWs {
    pub(crate) yz: RowVector3<f64>,
    pub(crate) z_hat: [f64; 1],
    pub(crate) z_hat_dot: [f64; 1],
    pub(crate) jhat: Matrix2x3<f64>,
    pub(crate) jhat_dot: Matrix2x3<f64>,
}

/// The theta_z names of the spec.
pub const THETA_Z_NAMES: [&str; N_THETA_Z] = ["d", "l2", "l3"];

#[inline(always)]
pub(crate) fn vec2(v: &[f64]) -> Vector2<f64> {
    Vector2::new(v[0], v[1])
}
