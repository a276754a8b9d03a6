//! The damped least-squares inverse of the image Jacobian, with the damping ramp of its
//! smallest singular value.

use crate::algebra::error::{Error, Result};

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
pub(super) fn gram(j: &[f64], rows: usize, n: usize, g: &mut [f64]) {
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
pub(super) fn tr_mul(j: &[f64], rows: usize, y: &[f64], out: &mut [f64]) {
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
pub(super) fn mat_vec(a: &[f64], v: &[f64], out: &mut [f64]) {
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
