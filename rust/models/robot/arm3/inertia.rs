//! The inertia matrix M(q) with its partial derivatives dM/dq, and the Christoffel form of
//! C(q, qd) from them.

use nalgebra::{Matrix3, Vector3};

use super::kinematics::JointTrig;
use super::regressor::ThetaD;

/// The non-zero entries of M(q) (Property 1): M is block diagonal, `M12 = M13 = 0`, so
/// `M = diag(m11, [[m22, m23], [m23, m33]])` with
/// `m11 = theta_1 + theta_2 s2^2 + theta_3 s23^2 + theta_4 c2^2 + theta_5 c23^2 + 2 theta_6 c2 c23`,
/// `m22 = theta_4 + theta_5 + 2 theta_6 c3 + theta_9`, `m23 = theta_5 + theta_6 c3`,
/// `m33 = theta_5 + theta_10`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Arm3Inertia {
    pub m11: f64,
    pub m22: f64,
    pub m23: f64,
    pub m33: f64,
}

impl Arm3Inertia {
    /// M(q) from the base parameters and the joint trigonometry.
    #[inline]
    pub fn new(th: &ThetaD, t: &JointTrig) -> Self {
        let m11 = th[0]
            + th[1] * t.s2 * t.s2
            + th[2] * t.s23 * t.s23
            + th[3] * t.c2 * t.c2
            + th[4] * t.c23 * t.c23
            + 2.0 * th[5] * t.c2 * t.c23;
        Arm3Inertia {
            m11,
            m22: th[3] + th[4] + 2.0 * th[5] * t.c3 + th[8],
            m23: th[4] + th[5] * t.c3,
            m33: th[4] + th[9],
        }
    }

    /// The full 3x3 matrix.
    #[inline]
    pub fn matrix(&self) -> Matrix3<f64> {
        Matrix3::new(
            self.m11, 0.0, 0.0, 0.0, self.m22, self.m23, 0.0, self.m23, self.m33,
        )
    }

    /// `M^-1 rhs` by the block structure: a division for joint 1 and Cramer's rule for the
    /// 2x2 block of joints 2, 3. `None` unless M is positive definite (`m11 > 0`, `m22 > 0`,
    /// `m22 m33 - m23^2 > 0`; a NaN fails too).
    #[inline]
    pub fn solve(&self, rhs: &Vector3<f64>) -> Option<Vector3<f64>> {
        let det = self.m22 * self.m33 - self.m23 * self.m23;
        if !(self.m11 > 0.0 && self.m22 > 0.0 && det > 0.0) {
            return None;
        }
        let inv_det = 1.0 / det;
        Some(Vector3::new(
            rhs[0] / self.m11,
            (self.m33 * rhs[1] - self.m23 * rhs[2]) * inv_det,
            (self.m22 * rhs[2] - self.m23 * rhs[1]) * inv_det,
        ))
    }
}

/// The non-zero partial derivatives of M(q): `D2 = dM11/dq2`, `D3 = dM11/dq3`, and
/// `f = -theta_6 s3` with `dM22/dq3 = 2f`, `dM23/dq3 = dM32/dq3 = f`.
#[derive(Debug, Clone, Copy)]
pub(super) struct InertiaPartials {
    pub(super) d2: f64,
    pub(super) d3: f64,
    pub(super) f: f64,
}

impl InertiaPartials {
    #[inline]
    pub(super) fn new(th: &ThetaD, t: &JointTrig) -> Self {
        let s23_2 = t.sin_2q23();
        InertiaPartials {
            d2: (th[1] - th[3]) * t.sin_2q2() + (th[2] - th[4]) * s23_2
                - 2.0 * th[5] * t.sin_2q2_q3(),
            d3: (th[2] - th[4]) * s23_2 - 2.0 * th[5] * t.c2 * t.s23,
            f: -th[5] * t.s3,
        }
    }
}

/// `C_kj = sum_i Gamma_ijk qd_i`, `Gamma_ijk = 1/2 (dM_kj/dq_i + dM_ki/dq_j - dM_ij/dq_k)`.
pub fn christoffel_coriolis(dm: &[Matrix3<f64>; 3], qd: &Vector3<f64>) -> Matrix3<f64> {
    let mut c = Matrix3::zeros();
    for k in 0..3 {
        for j in 0..3 {
            let mut acc = 0.0;
            for i in 0..3 {
                acc += (dm[i][(k, j)] + dm[j][(k, i)] - dm[k][(i, j)]) * qd[i];
            }
            c[(k, j)] = 0.5 * acc;
        }
    }
    c
}
