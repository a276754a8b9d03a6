//! The true camera: a fixed pinhole camera, and the feature points it watches.

use nalgebra::{Matrix3, Vector2, Vector3};

use crate::algebra::error::{Error, Result};

/// A fixed pinhole camera.
#[derive(Debug, Clone, PartialEq)]
pub struct PinholeCamera {
    /// Orientation in the base frame: columns are the image u axis, the image v axis and the
    /// optical axis.
    pub rotation: Matrix3<f64>,
    /// Optical centre in the base frame (m).
    pub position: Vector3<f64>,
    /// Scale factors (px).
    pub alpha_x: f64,
    pub alpha_y: f64,
    /// Principal point (px).
    pub u0: f64,
    pub v0: f64,
}

impl PinholeCamera {
    /// Checks: finite, a proper rotation (orthonormal to 1e-9, det +1), alpha_x, alpha_y > 0.
    pub fn validate(&self, prefix: &str) -> Result<()> {
        let r = &self.rotation;
        if r.iter().chain(self.position.iter()).any(|v| !v.is_finite()) {
            return Err(Error::config(
                format!("{prefix}.rotation/position"),
                "finite numbers",
                "a non-finite entry",
            ));
        }
        let err = (r.transpose() * r - Matrix3::identity()).amax();
        if err > 1e-9 || r.determinant() < 0.0 {
            return Err(Error::config(
                format!("{prefix}.rotation"),
                "a rotation matrix (orthonormal columns u, v, optical axis; det +1)",
                format!("orthonormality error {err:.2e}, det {:.4}", r.determinant()),
            ));
        }
        for (name, v, pos) in [
            ("alpha_x", self.alpha_x, true),
            ("alpha_y", self.alpha_y, true),
            ("u0", self.u0, false),
            ("v0", self.v0, false),
        ] {
            if !v.is_finite() || (pos && v <= 0.0) {
                let e = if pos {
                    "a finite number > 0 (px)"
                } else {
                    "a finite number (px)"
                };
                return Err(Error::config(format!("{prefix}.{name}"), e, v));
            }
        }
        Ok(())
    }

    /// Depth of a base-frame point along the optical axis (m).
    #[inline]
    pub fn depth(&self, r: &Vector3<f64>) -> f64 {
        self.rotation.column(2).dot(&(r - self.position))
    }

    /// Depth, image point and image velocity of a base-frame point moving at `rdot`.
    #[inline]
    pub fn observe(
        &self,
        r: &Vector3<f64>,
        rdot: &Vector3<f64>,
    ) -> (f64, Vector2<f64>, Vector2<f64>) {
        let d = r - self.position;
        let (cu, cv, cz) = (
            self.rotation.column(0),
            self.rotation.column(1),
            self.rotation.column(2),
        );
        let z = cz.dot(&d);
        let inv = 1.0 / z;
        let x = Vector2::new(
            self.alpha_x * cu.dot(&d) * inv + self.u0,
            self.alpha_y * cv.dot(&d) * inv + self.v0,
        );
        let zd = cz.dot(rdot);
        let xdot = Vector2::new(
            (self.alpha_x * cu.dot(rdot) - (x[0] - self.u0) * zd) * inv,
            (self.alpha_y * cv.dot(rdot) - (x[1] - self.v0) * zd) * inv,
        );
        (z, x, xdot)
    }
}

/// A feature point fixed on link `link` at `offset` (link frame, m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FeaturePoint {
    pub link: usize,
    pub offset: Vector3<f64>,
}

/// Checks feature points on a chain of `n` links: at least one, each on a link in `0..n` with
/// a finite offset. Errors name `points[i].link` or `points[i].offset`.
pub fn validate_points(points: &[FeaturePoint], n: usize) -> Result<()> {
    if points.is_empty() {
        return Err(Error::config(
            "points",
            "at least one feature point",
            "none",
        ));
    }
    for (i, p) in points.iter().enumerate() {
        if p.link >= n {
            return Err(Error::config(
                format!("points[{i}].link"),
                format!("a link index in 0..{n}"),
                p.link,
            ));
        }
        if p.offset.iter().any(|v| !v.is_finite()) {
            return Err(Error::config(
                format!("points[{i}].offset"),
                "a finite 3-vector (m)",
                "non-finite",
            ));
        }
    }
    Ok(())
}
