//! The parameter-free kinematic structure of the arm at (q, qd): joint trigonometry, link
//! directions and their rates, shared by the controller's regressors.

use nalgebra::{ArrayStorage, Matrix3, Vector3};

use crate::algebra::trig::sin_cos;

/// Sines and cosines of the joint angles, from which every trigonometric quantity of the arm
/// is built: q1, q2, q3 (three `sin_cos`) and the absolute elevation q2 + q3 of link 3.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointTrig {
    pub s1: f64,
    pub c1: f64,
    pub s2: f64,
    pub c2: f64,
    pub s3: f64,
    pub c3: f64,
    /// sin(q2 + q3)
    pub s23: f64,
    /// cos(q2 + q3)
    pub c23: f64,
}

impl JointTrig {
    /// The trigonometry of q.
    #[inline]
    pub fn new(q: &Vector3<f64>) -> Self {
        let (s1, c1) = sin_cos(q[0]);
        let (s2, c2) = sin_cos(q[1]);
        let (s3, c3) = sin_cos(q[2]);
        // q2 + q3 by the addition theorems (one sin_cos fewer; equal to sin_cos(q2 + q3)
        // up to rounding).
        let s23 = s2 * c3 + c2 * s3;
        let c23 = c2 * c3 - s2 * s3;
        JointTrig {
            s1,
            c1,
            s2,
            c2,
            s3,
            c3,
            s23,
            c23,
        }
    }

    /// `sin(2 q2) = 2 s2 c2`.
    #[inline]
    pub(super) fn sin_2q2(&self) -> f64 {
        2.0 * self.s2 * self.c2
    }

    /// `sin(2 (q2 + q3)) = 2 s23 c23`.
    #[inline]
    pub(super) fn sin_2q23(&self) -> f64 {
        2.0 * self.s23 * self.c23
    }

    /// `sin(2 q2 + q3) = sin(q2 + (q2 + q3)) = s2 c23 + c2 s23`.
    #[inline]
    pub(super) fn sin_2q2_q3(&self) -> f64 {
        self.s2 * self.c23 + self.c2 * self.s23
    }
}

/// The parameter-free kinematic structure of the arm at (q, qd): the unit directions of
/// links 2 and 3, `e2 = [c1 c2, s1 c2, s2]`, `e3 = [c1 c23, s1 c23, s23]`, their Jacobians
/// `W_j = d e_j / dq` (so that `rdot = l2 W2 qd + l3 W3 qd`), their rates `edot_j = W_j qd`
/// and the time derivatives `Wdot_j = d W_j / dt` along qd. Everything the controller needs
/// for Y_z, Y_k, Jhat and their derivatives is built from these.
///
/// Structure used by the camera's regressors: the columns of `W_j` are `d e_j / dq1` (whose z
/// entry is 0) and `d e_j / dphi_j` with `phi_2 = q2`, `phi_3 = q2 + q3`; so the third column
/// of `W2` is 0 and that of `W3` equals its second (likewise for `Wdot_j`).
#[derive(Debug, Clone, Copy)]
pub struct Arm3Kinematics {
    pub e2: Vector3<f64>,
    pub e3: Vector3<f64>,
    pub w2: Matrix3<f64>,
    pub w3: Matrix3<f64>,
    pub w2_dot: Matrix3<f64>,
    pub w3_dot: Matrix3<f64>,
    /// `edot_2 = W2 qd`, the rate of link 2's direction.
    pub e2_dot: Vector3<f64>,
    /// `edot_3 = W3 qd`, the rate of link 3's direction.
    pub e3_dot: Vector3<f64>,
}

/// A link direction `e = [c1 c_phi, s1 c_phi, s_phi]` with its partials in q1 and phi and
/// their time derivatives for rates (q1d, phid), and `edot = de/dq1 q1d + de/dphi phid`.
pub(super) struct Direction {
    pub(super) e: Vector3<f64>,
    pub(super) de_dq1: Vector3<f64>,
    pub(super) de_dphi: Vector3<f64>,
    pub(super) de_dq1_dot: Vector3<f64>,
    pub(super) de_dphi_dot: Vector3<f64>,
    pub(super) e_dot: Vector3<f64>,
}

impl Direction {
    /// From (s1, c1) of q1, (s_phi, c_phi) of the link's elevation phi and the rates.
    #[inline(always)]
    fn new(s1: f64, c1: f64, sp: f64, cp: f64, q1d: f64, phid: f64) -> Self {
        let de_dq1 = Vector3::new(-s1 * cp, c1 * cp, 0.0);
        let de_dphi = Vector3::new(-c1 * sp, -s1 * sp, cp);
        Direction {
            e: Vector3::new(c1 * cp, s1 * cp, sp),
            de_dq1_dot: Vector3::new(
                -c1 * cp * q1d + s1 * sp * phid,
                -s1 * cp * q1d - c1 * sp * phid,
                0.0,
            ),
            de_dphi_dot: Vector3::new(
                s1 * sp * q1d - c1 * cp * phid,
                -c1 * sp * q1d - s1 * cp * phid,
                -sp * phid,
            ),
            e_dot: Vector3::new(
                de_dq1[0] * q1d + de_dphi[0] * phid,
                de_dq1[1] * q1d + de_dphi[1] * phid,
                de_dphi[2] * phid,
            ),
            de_dq1,
            de_dphi,
        }
    }
}

/// The 3x3 matrix with columns a, b, c (stored directly; nalgebra's `from_columns` fills
/// through a generic loop that is not always inlined).
#[inline]
pub(super) fn from_columns(a: Vector3<f64>, b: Vector3<f64>, c: Vector3<f64>) -> Matrix3<f64> {
    Matrix3::from_array_storage(ArrayStorage([a.into(), b.into(), c.into()]))
}

impl Arm3Kinematics {
    /// Evaluates the structure at (q, qd).
    #[inline]
    pub fn new(q: &Vector3<f64>, qd: &Vector3<f64>) -> Self {
        Self::from_trig(&JointTrig::new(q), qd)
    }

    /// Evaluates the structure at (q, qd) from the joint trigonometry of q.
    #[inline(always)]
    pub fn from_trig(t: &JointTrig, qd: &Vector3<f64>) -> Self {
        let d2 = Direction::new(t.s1, t.c1, t.s2, t.c2, qd[0], qd[1]);
        let d3 = Direction::new(t.s1, t.c1, t.s23, t.c23, qd[0], qd[1] + qd[2]);
        let z = Vector3::zeros();
        Arm3Kinematics {
            e2: d2.e,
            e3: d3.e,
            w2: from_columns(d2.de_dq1, d2.de_dphi, z),
            w3: from_columns(d3.de_dq1, d3.de_dphi, d3.de_dphi),
            w2_dot: from_columns(d2.de_dq1_dot, d2.de_dphi_dot, z),
            w3_dot: from_columns(d3.de_dq1_dot, d3.de_dphi_dot, d3.de_dphi_dot),
            e2_dot: d2.e_dot,
            e3_dot: d3.e_dot,
        }
    }
}
