//! The Slotine–Li regressor Y_d (19) of the arm and its products `Y_d theta_d`, `Y_d' s`, and
//! the controller's nominal model with its workspace.

use nalgebra::{SMatrix, SVector, Vector3};

use super::kinematics::{Arm3Kinematics, JointTrig};

/// Number of dynamic base parameters theta_d (Property 3).
pub const N_THETA_D: usize = 10;

/// The Slotine–Li dynamic regressor, `3 x 10`.
pub type RegressorD = SMatrix<f64, 3, N_THETA_D>;

/// Dynamic parameters theta_d.
pub type ThetaD = SVector<f64, N_THETA_D>;

/// The Slotine–Li dynamic regressor (Property 3 / eq. (19)):
/// `Y_d(q, qd, v, a) theta_d = M(q) a + C(q, qd) v + g(q)` with C the Christoffel matrix and
/// theta_d the 10 base parameters of [`Arm3::base_parameters`](super::Arm3::base_parameters). `gravity` is the known
/// gravity acceleration carried by columns 7 and 8.
#[inline]
pub fn dynamics_regressor(
    q: &Vector3<f64>,
    qd: &Vector3<f64>,
    v: &Vector3<f64>,
    a: &Vector3<f64>,
    gravity: f64,
) -> RegressorD {
    dynamics_regressor_trig(&JointTrig::new(q), qd, v, a, gravity)
}

/// [`dynamics_regressor`] from the joint trigonometry of q (shared with [`Arm3Kinematics`]).
///
/// Only 19 of its 30 entries can be non-zero (see [`dynamics_regressor_mul`] and
/// [`dynamics_regressor_tr_mul`]).
#[inline(always)]
pub fn dynamics_regressor_trig(
    t: &JointTrig,
    qd: &Vector3<f64>,
    v: &Vector3<f64>,
    a: &Vector3<f64>,
    gravity: f64,
) -> RegressorD {
    let (s2, c2, s3, c3, s23, c23) = (t.s2, t.c2, t.s3, t.c3, t.s23, t.c23);
    let s2_2 = t.sin_2q2();
    let s23_2 = t.sin_2q23();
    let s223 = t.sin_2q2_q3();
    let (qd1, qd2, qd3) = (qd[0], qd[1], qd[2]);
    let (v1, v2, v3) = (v[0], v[1], v[2]);
    let (a1, a2, a3) = (a[0], a[1], a[2]);
    // Row 1: M11 a1 + 1/2 (D2 qd2 + D3 qd3) v1 + 1/2 qd1 (D2 v2 + D3 v3), D_i = dM11/dq_i.
    let p2 = qd2 * v1 + qd1 * v2; // pairs multiplying D2's basis
    let p23 = (qd2 + qd3) * v1 + qd1 * (v2 + v3);
    let p3 = qd3 * v1 + qd1 * v3;
    let w11 = qd1 * v1;
    let mut y = RegressorD::zeros();
    y[(0, 0)] = a1;
    y[(0, 1)] = s2 * s2 * a1 + 0.5 * s2_2 * p2;
    y[(0, 2)] = s23 * s23 * a1 + 0.5 * s23_2 * p23;
    y[(0, 3)] = c2 * c2 * a1 - 0.5 * s2_2 * p2;
    y[(0, 4)] = c23 * c23 * a1 - 0.5 * s23_2 * p23;
    y[(0, 5)] = 2.0 * c2 * c23 * a1 - s223 * p2 - c2 * s23 * p3;
    // Row 2
    y[(1, 1)] = -0.5 * s2_2 * w11;
    y[(1, 2)] = -0.5 * s23_2 * w11;
    y[(1, 3)] = a2 + 0.5 * s2_2 * w11;
    y[(1, 4)] = a2 + a3 + 0.5 * s23_2 * w11;
    y[(1, 5)] = 2.0 * c3 * a2 + c3 * a3 + s223 * w11 - s3 * qd3 * v2 - s3 * (qd2 + qd3) * v3;
    y[(1, 6)] = gravity * c2;
    y[(1, 7)] = gravity * c23;
    y[(1, 8)] = a2;
    // Row 3
    y[(2, 2)] = -0.5 * s23_2 * w11;
    y[(2, 4)] = a2 + a3 + 0.5 * s23_2 * w11;
    y[(2, 5)] = c3 * a2 + c2 * s23 * w11 + s3 * qd2 * v2;
    y[(2, 7)] = gravity * c23;
    y[(2, 9)] = a3;
    y
}

/// `Y_d theta` for a regressor of [`dynamics_regressor`], reading only its 19 structurally
/// non-zero entries (row 1: columns 1–6, row 2: columns 2–9, row 3: columns 3, 5, 6, 8, 10).
/// Equal to the dense product up to the sign of zero terms.
#[inline(always)]
pub fn dynamics_regressor_mul(y: &RegressorD, th: &ThetaD) -> Vector3<f64> {
    let r0 = y[(0, 0)] * th[0]
        + y[(0, 1)] * th[1]
        + y[(0, 2)] * th[2]
        + y[(0, 3)] * th[3]
        + y[(0, 4)] * th[4]
        + y[(0, 5)] * th[5];
    let r1 = y[(1, 1)] * th[1]
        + y[(1, 2)] * th[2]
        + y[(1, 3)] * th[3]
        + y[(1, 4)] * th[4]
        + y[(1, 5)] * th[5]
        + y[(1, 6)] * th[6]
        + y[(1, 7)] * th[7]
        + y[(1, 8)] * th[8];
    let r2 = y[(2, 2)] * th[2]
        + y[(2, 4)] * th[4]
        + y[(2, 5)] * th[5]
        + y[(2, 7)] * th[7]
        + y[(2, 9)] * th[9];
    Vector3::new(r0, r1, r2)
}

/// `Y_d^T s` for a regressor of [`dynamics_regressor`], reading only its structurally non-zero
/// entries (see [`dynamics_regressor_mul`]).
#[inline(always)]
pub fn dynamics_regressor_tr_mul(y: &RegressorD, s: &Vector3<f64>) -> ThetaD {
    let (s0, s1, s2) = (s[0], s[1], s[2]);
    ThetaD::from([
        y[(0, 0)] * s0,
        y[(0, 1)] * s0 + y[(1, 1)] * s1,
        y[(0, 2)] * s0 + y[(1, 2)] * s1 + y[(2, 2)] * s2,
        y[(0, 3)] * s0 + y[(1, 3)] * s1,
        y[(0, 4)] * s0 + y[(1, 4)] * s1 + y[(2, 4)] * s2,
        y[(0, 5)] * s0 + y[(1, 5)] * s1 + y[(2, 5)] * s2,
        y[(1, 6)] * s1,
        y[(1, 7)] * s1 + y[(2, 7)] * s2,
        y[(1, 8)] * s1,
        y[(2, 9)] * s2,
    ])
}

/// The robot side of the one tracker ([`crate::control::tracker::RobotModel`]) for the paper's arm:
/// its kinematic structure ([`Arm3Kinematics`]) and the Slotine–Li products of its 10 hand-derived
/// base parameters (Property 3 / (19)). `gravity` is the gravity acceleration the controller's
/// regressor assumes: a known constant on the controller's side, not read from the plant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Arm3Model {
    pub gravity: f64,
}

/// Buffers of [`Arm3Model`] (all on the stack): the joint trigonometry and kinematic structure
/// of the measured (q, qd), and the two products.
#[derive(Debug, Clone, Copy)]
pub struct Arm3Ws {
    pub trig: JointTrig,
    pub kin: Arm3Kinematics,
    pub(crate) y_theta: [f64; 3],
    pub(crate) yt_s: [f64; N_THETA_D],
}

impl Arm3Ws {
    /// The structure at (q, qd) from the trigonometry of q computed by the caller (a simulator
    /// shares it with its plant: it holds only sines and cosines of the measured angles).
    #[inline(always)]
    pub fn set(&mut self, trig: &JointTrig, qd: &Vector3<f64>) {
        self.trig = *trig;
        self.kin = Arm3Kinematics::from_trig(trig, qd);
    }
}

#[inline(always)]
pub(crate) fn vec3(v: &[f64]) -> Vector3<f64> {
    Vector3::new(v[0], v[1], v[2])
}
