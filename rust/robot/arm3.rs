//! The paper's 3-DOF anthropomorphic arm (Fig. 1; dynamics from the scenario spec).
//!
//! Joint 1 turns about the vertical base z axis; joints 2 and 3 about horizontal axes normal to
//! the arm's vertical plane; q2 is the upper arm's elevation, q3 the elbow angle relative to it.
//! The feature point is the tip of link 3:
//! `r = [c1 (l2 c2 + l3 c23), s1 (l2 c2 + l3 c23), l1 + l2 s2 + l3 s23]`.
//!
//! [`Arm3`] is the true physical model (the plant's side). [`Arm3Kinematics`] and
//! [`dynamics_regressor`] are parameter-free: they are what the controller may know.

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

use crate::error::{Error, Result};

/// Number of dynamic base parameters theta_d (Property 3).
pub const N_THETA_D: usize = 10;

/// The Slotine–Li dynamic regressor, `3 x 10`.
pub type RegressorD = SMatrix<f64, 3, N_THETA_D>;
/// Dynamic parameters theta_d.
pub type ThetaD = SVector<f64, N_THETA_D>;

/// Physical parameters of the paper's arm (the true plant). Lengths in m, masses in kg,
/// inertias in kg m^2, gravity in m/s^2.
#[derive(Debug, Clone, PartialEq)]
pub struct Arm3 {
    /// Link lengths l1 (base height of joint 2), l2, l3.
    pub link_lengths: [f64; 3],
    /// Inertia of link 1 about the vertical axis, I1.
    pub link1_inertia: f64,
    /// Masses of links 2 and 3.
    pub masses: [f64; 2],
    /// Distances of the centres of mass of links 2 and 3 from their proximal joints, along the link.
    pub com: [f64; 2],
    /// Inertias of links 2 and 3 about their centre of mass, about the axes normal to the link (I_t).
    pub inertia_transverse: [f64; 2],
    /// Inertias of links 2 and 3 about the link axis (I_a).
    pub inertia_axial: [f64; 2],
    /// Reflected rotor inertia of each joint, added to M's diagonal.
    pub armature: [f64; 3],
    /// Gravity acceleration along -z of the base.
    pub gravity: f64,
}

impl Arm3 {
    /// The arm of the paper scenario (spec `paper-scenario.md`).
    pub fn paper() -> Self {
        let (m, l) = (10.0, 0.5);
        Arm3 {
            link_lengths: [0.5, 0.5, 0.5],
            link1_inertia: 0.5,
            masses: [m, m],
            com: [0.25, 0.25],
            inertia_transverse: [m * l * l / 12.0; 2],
            inertia_axial: [0.01, 0.01],
            armature: [5.0, 5.0, 5.0],
            gravity: 9.81,
        }
    }

    /// Checks that every parameter is finite and physically meaningful.
    pub fn validate(&self, prefix: &str) -> Result<()> {
        let f = |name: &str| format!("{prefix}.{name}");
        for (i, &l) in self.link_lengths.iter().enumerate() {
            if !(l.is_finite() && l >= 0.0) {
                return Err(Error::config(
                    f("link_lengths"),
                    "3 finite lengths >= 0 m (l1 may be 0; l2, l3 > 0)",
                    format!("element {i} = {l}"),
                ));
            }
        }
        for i in 1..3 {
            if self.link_lengths[i] <= 0.0 {
                return Err(Error::config(
                    f("link_lengths"),
                    "l2 > 0 and l3 > 0 (m)",
                    format!("element {i} = {}", self.link_lengths[i]),
                ));
            }
        }
        let nonneg = |name: &str, v: &[f64]| -> Result<()> {
            for (i, &x) in v.iter().enumerate() {
                if !(x.is_finite() && x >= 0.0) {
                    return Err(Error::config(
                        f(name),
                        "finite values >= 0",
                        format!("element {i} = {x}"),
                    ));
                }
            }
            Ok(())
        };
        nonneg("link1_inertia", &[self.link1_inertia])?;
        nonneg("masses", &self.masses)?;
        nonneg("com", &self.com)?;
        nonneg("inertia_transverse", &self.inertia_transverse)?;
        nonneg("inertia_axial", &self.inertia_axial)?;
        nonneg("armature", &self.armature)?;
        if !self.gravity.is_finite() {
            return Err(Error::config(
                f("gravity"),
                "a finite number (m/s^2)",
                self.gravity,
            ));
        }
        // M(q) must be positive definite for every q. M11 >= theta_1 = I1 + armature_1 for
        // physical (non-negative) parameters. The lower 2x2 block has a determinant that is
        // concave in c3 = cos q3, so it is positive for all q3 iff it is at c3 = +-1.
        let th = self.base_parameters();
        if th[0] <= 0.0 {
            return Err(Error::config(
                f("link1_inertia"),
                "I1 + armature[0] > 0 (else M(q) is singular)",
                th[0],
            ));
        }
        for c3 in [-1.0, 1.0] {
            let m22 = th[3] + th[4] + 2.0 * th[5] * c3 + th[8];
            let m23 = th[4] + th[5] * c3;
            let m33 = th[4] + th[9];
            if !(m33 > 0.0 && m22 * m33 - m23 * m23 > 0.0) {
                return Err(Error::config(
                    f("inertia_transverse"),
                    "link inertias, masses or armature such that M(q) is positive definite",
                    format!("a singular M(q) at cos q3 = {c3}"),
                ));
            }
        }
        Ok(())
    }

    /// The true base parameters theta_d (Property 3), in the spec's order:
    /// `[I1 + arm1, I_a2, I_a3, I_t2 + m2 c2^2 + m3 l2^2, I_t3 + m3 c3^2, m3 l2 c3,
    ///   m2 c2 + m3 l2, m3 c3, arm2, arm3]`.
    pub fn base_parameters(&self) -> ThetaD {
        let [_, l2, _] = self.link_lengths;
        let [m2, m3] = self.masses;
        let [c2, c3] = self.com;
        let [it2, it3] = self.inertia_transverse;
        let [ia2, ia3] = self.inertia_axial;
        let [a1, a2, a3] = self.armature;
        ThetaD::from_column_slice(&[
            self.link1_inertia + a1,
            ia2,
            ia3,
            it2 + m2 * c2 * c2 + m3 * l2 * l2,
            it3 + m3 * c3 * c3,
            m3 * l2 * c3,
            m2 * c2 + m3 * l2,
            m3 * c3,
            a2,
            a3,
        ])
    }

    /// Forward kinematics of the feature point, eq. (2): `r = h(q)` in the base frame (m).
    pub fn forward_kinematics(&self, q: &Vector3<f64>) -> Vector3<f64> {
        let k = Arm3Kinematics::new(q, &Vector3::zeros());
        let [l1, l2, l3] = self.link_lengths;
        Vector3::new(0.0, 0.0, l1) + k.e2 * l2 + k.e3 * l3
    }

    /// Manipulator Jacobian of the feature point, eq. (3): `rdot = J_m(q) qd`.
    pub fn jacobian(&self, q: &Vector3<f64>) -> Matrix3<f64> {
        let k = Arm3Kinematics::new(q, &Vector3::zeros());
        k.w2 * self.link_lengths[1] + k.w3 * self.link_lengths[2]
    }

    /// Inertia matrix M(q) (Property 1), including the armature on its diagonal.
    pub fn inertia(&self, q: &Vector3<f64>) -> Matrix3<f64> {
        let th = self.base_parameters();
        let (s2, c2) = q[1].sin_cos();
        let (s23, c23) = (q[1] + q[2]).sin_cos();
        let c3 = q[2].cos();
        let m11 = th[0]
            + th[1] * s2 * s2
            + th[2] * s23 * s23
            + th[3] * c2 * c2
            + th[4] * c23 * c23
            + 2.0 * th[5] * c2 * c23;
        let m22 = th[3] + th[4] + 2.0 * th[5] * c3 + th[8];
        let m23 = th[4] + th[5] * c3;
        let m33 = th[4] + th[9];
        Matrix3::new(m11, 0.0, 0.0, 0.0, m22, m23, 0.0, m23, m33)
    }

    /// Partial derivatives dM/dq_i, i = 1..3 (M does not depend on q1).
    pub fn inertia_partials(&self, q: &Vector3<f64>) -> [Matrix3<f64>; 3] {
        let th = self.base_parameters();
        let s2_2 = (2.0 * q[1]).sin();
        let s23_2 = (2.0 * (q[1] + q[2])).sin();
        let s223 = (2.0 * q[1] + q[2]).sin();
        let c2 = q[1].cos();
        let s23 = (q[1] + q[2]).sin();
        let s3 = q[2].sin();
        let d2 = (th[1] - th[3]) * s2_2 + (th[2] - th[4]) * s23_2 - 2.0 * th[5] * s223;
        let d3 = (th[2] - th[4]) * s23_2 - 2.0 * th[5] * c2 * s23;
        let f = -th[5] * s3;
        let dm2 = Matrix3::new(d2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        let dm3 = Matrix3::new(d3, 0.0, 0.0, 0.0, 2.0 * f, f, 0.0, f, 0.0);
        [Matrix3::zeros(), dm2, dm3]
    }

    /// Coriolis and centrifugal matrix C(q, qd) from the Christoffel symbols of M, so that
    /// `Mdot - 2C` is skew-symmetric (the paper's `(1/2) Mdot + S`, Property 2).
    pub fn coriolis(&self, q: &Vector3<f64>, qd: &Vector3<f64>) -> Matrix3<f64> {
        christoffel_coriolis(&self.inertia_partials(q), qd)
    }

    /// Gravity torques g(q).
    pub fn gravity_torque(&self, q: &Vector3<f64>) -> Vector3<f64> {
        let th = self.base_parameters();
        let c2 = q[1].cos();
        let c23 = (q[1] + q[2]).cos();
        let g = self.gravity;
        Vector3::new(0.0, g * (th[6] * c2 + th[7] * c23), g * th[7] * c23)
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

/// The parameter-free kinematic structure of the arm at (q, qd): the unit directions of
/// links 2 and 3, `e2 = [c1 c2, s1 c2, s2]`, `e3 = [c1 c23, s1 c23, s23]`, their Jacobians
/// `W_j = d e_j / dq` (so that `rdot = l2 W2 qd + l3 W3 qd`) and the time derivatives
/// `Wdot_j = d W_j / dt` along qd. Everything the controller needs for Y_z, Y_k, Jhat and
/// their derivatives is built from these.
#[derive(Debug, Clone, Copy)]
pub struct Arm3Kinematics {
    pub e2: Vector3<f64>,
    pub e3: Vector3<f64>,
    pub w2: Matrix3<f64>,
    pub w3: Matrix3<f64>,
    pub w2_dot: Matrix3<f64>,
    pub w3_dot: Matrix3<f64>,
}

/// Direction `e = [c1 c_phi, s1 c_phi, s_phi]`, its partials in q1 and phi, and their time
/// derivatives for rates (q1d, phid).
#[inline]
fn direction(q1: f64, phi: f64, q1d: f64, phid: f64) -> [Vector3<f64>; 5] {
    let (s1, c1) = q1.sin_cos();
    let (sp, cp) = phi.sin_cos();
    let e = Vector3::new(c1 * cp, s1 * cp, sp);
    let de_dq1 = Vector3::new(-s1 * cp, c1 * cp, 0.0);
    let de_dphi = Vector3::new(-c1 * sp, -s1 * sp, cp);
    let de_dq1_dot = Vector3::new(
        -c1 * cp * q1d + s1 * sp * phid,
        -s1 * cp * q1d - c1 * sp * phid,
        0.0,
    );
    let de_dphi_dot = Vector3::new(
        s1 * sp * q1d - c1 * cp * phid,
        -c1 * sp * q1d - s1 * cp * phid,
        -sp * phid,
    );
    [e, de_dq1, de_dphi, de_dq1_dot, de_dphi_dot]
}

impl Arm3Kinematics {
    /// Evaluates the structure at (q, qd).
    #[inline]
    pub fn new(q: &Vector3<f64>, qd: &Vector3<f64>) -> Self {
        let [e2, a2, b2, ad2, bd2] = direction(q[0], q[1], qd[0], qd[1]);
        let [e3, a3, b3, ad3, bd3] = direction(q[0], q[1] + q[2], qd[0], qd[1] + qd[2]);
        let z = Vector3::zeros();
        Arm3Kinematics {
            e2,
            e3,
            w2: Matrix3::from_columns(&[a2, b2, z]),
            w3: Matrix3::from_columns(&[a3, b3, b3]),
            w2_dot: Matrix3::from_columns(&[ad2, bd2, z]),
            w3_dot: Matrix3::from_columns(&[ad3, bd3, bd3]),
        }
    }
}

/// The Slotine–Li dynamic regressor (Property 3 / eq. (19)):
/// `Y_d(q, qd, v, a) theta_d = M(q) a + C(q, qd) v + g(q)` with C the Christoffel matrix and
/// theta_d the 10 base parameters of [`Arm3::base_parameters`]. `gravity` is the known
/// gravity acceleration carried by columns 7 and 8.
#[inline]
pub fn dynamics_regressor(
    q: &Vector3<f64>,
    qd: &Vector3<f64>,
    v: &Vector3<f64>,
    a: &Vector3<f64>,
    gravity: f64,
) -> RegressorD {
    let (s2, c2) = q[1].sin_cos();
    let q23 = q[1] + q[2];
    let (s23, c23) = q23.sin_cos();
    let (s3, c3) = q[2].sin_cos();
    let s2_2 = (2.0 * q[1]).sin();
    let s23_2 = (2.0 * q23).sin();
    let s223 = (q[1] + q23).sin();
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
