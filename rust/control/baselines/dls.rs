//! The paper arm's kinematic inverse for IBVS: the point-velocity pseudoinverse, and the
//! damped least-squares inverse of the 3 x 3 manipulator Jacobian with its smallest singular
//! value.

use nalgebra::{Matrix2, Matrix2x3, Matrix3, Vector2};

use crate::algebra::error::{Error, Result};
use crate::models::camera::paper::Camera;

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
