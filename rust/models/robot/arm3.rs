//! The paper's 3-DOF anthropomorphic arm (Fig. 1; dynamics from the scenario spec).
//!
//! Joint 1 turns about the vertical base z axis; joints 2 and 3 about horizontal axes normal to
//! the arm's vertical plane; q2 is the upper arm's elevation, q3 the elbow angle relative to it.
//! The feature point is the tip of link 3:
//! `r = [c1 (l2 c2 + l3 c23), s1 (l2 c2 + l3 c23), l1 + l2 s2 + l3 s23]`.
//!
//! [`Arm3`] is the true physical model (the plant's side). [`Arm3Kinematics`] and
//! [`dynamics_regressor`] are parameter-free: they are what the controller may know.

use nalgebra::{ArrayStorage, Matrix3, SMatrix, SVector, Vector3};

use crate::algebra::error::{Error, Result};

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
    /// The arm of the paper scenario (spec `docs/paper-scenario.md`).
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
        ThetaD::from([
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
    #[inline]
    pub fn forward_kinematics(&self, q: &Vector3<f64>) -> Vector3<f64> {
        self.tip_position(&JointTrig::new(q))
    }

    /// Forward kinematics (2) from precomputed joint trigonometry:
    /// `r = [c1 (l2 c2 + l3 c23), s1 (l2 c2 + l3 c23), l1 + l2 s2 + l3 s23]`.
    #[inline(always)]
    pub fn tip_position(&self, t: &JointTrig) -> Vector3<f64> {
        let [l1, l2, l3] = self.link_lengths;
        let reach = l2 * t.c2 + l3 * t.c23;
        Vector3::new(t.c1 * reach, t.s1 * reach, l1 + l2 * t.s2 + l3 * t.s23)
    }

    /// Manipulator Jacobian of the feature point, eq. (3): `rdot = J_m(q) qd`.
    #[inline]
    pub fn jacobian(&self, q: &Vector3<f64>) -> Matrix3<f64> {
        let k = Arm3Kinematics::new(q, &Vector3::zeros());
        k.w2 * self.link_lengths[1] + k.w3 * self.link_lengths[2]
    }

    /// Tip velocity `rdot = J_m(q) qd` of eq. (3) from precomputed joint trigonometry, without
    /// forming J_m: `rdot = l2 e2dot + l3 e3dot` with the link directions' rates (see
    /// [`Arm3Kinematics`]).
    #[inline(always)]
    pub fn tip_velocity(&self, t: &JointTrig, qd: &Vector3<f64>) -> Vector3<f64> {
        let [_, l2, l3] = self.link_lengths;
        let w = qd[1] + qd[2];
        // d/dt (l c_phi) and d/dt (l s_phi) of both links, then the rotation by q1.
        let reach_dot = -(l2 * t.s2 * qd[1] + l3 * t.s23 * w);
        let reach = l2 * t.c2 + l3 * t.c23;
        Vector3::new(
            t.c1 * reach_dot - t.s1 * reach * qd[0],
            t.s1 * reach_dot + t.c1 * reach * qd[0],
            l2 * t.c2 * qd[1] + l3 * t.c23 * w,
        )
    }

    /// Inertia matrix M(q) (Property 1), including the armature on its diagonal.
    #[inline]
    pub fn inertia(&self, q: &Vector3<f64>) -> Matrix3<f64> {
        self.inertia_trig(&JointTrig::new(q))
    }

    /// [`Self::inertia`] from precomputed joint trigonometry (e.g. the trigonometry a
    /// simulation stage already computed for the same q).
    #[inline]
    pub fn inertia_trig(&self, t: &JointTrig) -> Matrix3<f64> {
        Arm3Inertia::new(&self.base_parameters(), t).matrix()
    }

    /// Partial derivatives dM/dq_i, i = 1..3 (M does not depend on q1).
    pub fn inertia_partials(&self, q: &Vector3<f64>) -> [Matrix3<f64>; 3] {
        let th = self.base_parameters();
        let p = InertiaPartials::new(&th, &JointTrig::new(q));
        let (d2, d3, f) = (p.d2, p.d3, p.f);
        let dm2 = Matrix3::new(d2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        let dm3 = Matrix3::new(d3, 0.0, 0.0, 0.0, 2.0 * f, f, 0.0, f, 0.0);
        [Matrix3::zeros(), dm2, dm3]
    }

    /// Coriolis and centrifugal matrix C(q, qd) from the Christoffel symbols of M, so that
    /// `Mdot - 2C` is skew-symmetric (the paper's `(1/2) Mdot + S`, Property 2).
    ///
    /// With the only non-zero partials of M, `D2 = dM11/dq2`, `D3 = dM11/dq3`,
    /// `dM22/dq3 = 2f` and `dM23/dq3 = f` (`f = -theta_6 s3`), the Christoffel sum
    /// [`christoffel_coriolis`] reduces to
    /// `C = [[ (D2 qd2 + D3 qd3)/2, D2 qd1/2, D3 qd1/2 ],
    ///       [ -D2 qd1/2,           f qd3,    f (qd2 + qd3) ],
    ///       [ -D3 qd1/2,           -f qd2,   0 ]]`.
    pub fn coriolis(&self, q: &Vector3<f64>, qd: &Vector3<f64>) -> Matrix3<f64> {
        let p = InertiaPartials::new(&self.base_parameters(), &JointTrig::new(q));
        let (h2, h3) = (0.5 * p.d2, 0.5 * p.d3);
        Matrix3::new(
            h2 * qd[1] + h3 * qd[2],
            h2 * qd[0],
            h3 * qd[0],
            -h2 * qd[0],
            p.f * qd[2],
            p.f * (qd[1] + qd[2]),
            -h3 * qd[0],
            -p.f * qd[1],
            0.0,
        )
    }

    /// Gravity torques g(q).
    #[inline]
    pub fn gravity_torque(&self, q: &Vector3<f64>) -> Vector3<f64> {
        self.gravity_torque_at(&self.base_parameters(), &JointTrig::new(q))
    }

    /// Gravity torques g(q) from the base parameters and precomputed joint trigonometry:
    /// `g = gravity [0, theta_7 c2 + theta_8 c23, theta_8 c23]`.
    #[inline]
    fn gravity_torque_at(&self, th: &ThetaD, t: &JointTrig) -> Vector3<f64> {
        let g = self.gravity;
        Vector3::new(0.0, g * (th[6] * t.c2 + th[7] * t.c23), g * th[7] * t.c23)
    }

    /// The bias torque `C(q, qd) qd + g(q)` of eq. (1), in closed form (see [`Self::coriolis`]):
    /// `C qd = [(D2 qd2 + D3 qd3) qd1, -D2 qd1^2/2 + f qd3 (2 qd2 + qd3), -D3 qd1^2/2 - f qd2^2]`.
    #[inline(always)]
    pub fn bias_torque(&self, th: &ThetaD, t: &JointTrig, qd: &Vector3<f64>) -> Vector3<f64> {
        let p = InertiaPartials::new(th, t);
        let (qd1, qd2, qd3) = (qd[0], qd[1], qd[2]);
        let h = 0.5 * qd1 * qd1;
        let c_qd = Vector3::new(
            (p.d2 * qd2 + p.d3 * qd3) * qd1,
            p.f * qd3 * (2.0 * qd2 + qd3) - p.d2 * h,
            -(p.d3 * h + p.f * qd2 * qd2),
        );
        c_qd + self.gravity_torque_at(th, t)
    }

    /// Forward dynamics, eq. (1): `qdd = M(q)^-1 (u - C(q, qd) qd - g(q))` from precomputed
    /// joint trigonometry, with the block-diagonal solve of [`Arm3Inertia::solve`]. `None` when
    /// M(q) is not positive definite (only possible for unphysical parameters).
    #[inline(always)]
    pub fn forward_dynamics(
        &self,
        t: &JointTrig,
        qd: &Vector3<f64>,
        u: &Vector3<f64>,
    ) -> Option<Vector3<f64>> {
        let th = self.base_parameters();
        let rhs = u - self.bias_torque(&th, t, qd);
        Arm3Inertia::new(&th, t).solve(&rhs)
    }
}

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
        let (s1, c1) = q[0].sin_cos();
        let (s2, c2) = q[1].sin_cos();
        let (s3, c3) = q[2].sin_cos();
        // q2 + q3 by the addition theorems (one sin_cos fewer; equal to (q2 + q3).sin_cos()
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
    fn sin_2q2(&self) -> f64 {
        2.0 * self.s2 * self.c2
    }

    /// `sin(2 (q2 + q3)) = 2 s23 c23`.
    #[inline]
    fn sin_2q23(&self) -> f64 {
        2.0 * self.s23 * self.c23
    }

    /// `sin(2 q2 + q3) = sin(q2 + (q2 + q3)) = s2 c23 + c2 s23`.
    #[inline]
    fn sin_2q2_q3(&self) -> f64 {
        self.s2 * self.c23 + self.c2 * self.s23
    }
}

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
struct InertiaPartials {
    d2: f64,
    d3: f64,
    f: f64,
}

impl InertiaPartials {
    #[inline]
    fn new(th: &ThetaD, t: &JointTrig) -> Self {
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
struct Direction {
    e: Vector3<f64>,
    de_dq1: Vector3<f64>,
    de_dphi: Vector3<f64>,
    de_dq1_dot: Vector3<f64>,
    de_dphi_dot: Vector3<f64>,
    e_dot: Vector3<f64>,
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
fn from_columns(a: Vector3<f64>, b: Vector3<f64>, c: Vector3<f64>) -> Matrix3<f64> {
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

#[cfg(test)]
mod tests {
    //! The closed forms of this file against the generic constructions they replace (the
    //! Christoffel sum, a Cholesky solve, dense regressor products).
    use super::*;

    /// A few deterministic states (q, qd, v, a) spread over the joint space.
    fn states() -> Vec<[Vector3<f64>; 4]> {
        (0..200)
            .map(|k| {
                let f = |i: usize, s: f64| (((k * 7 + i * 13) % 97) as f64 / 97.0 - 0.5) * s;
                [
                    Vector3::new(f(0, 7.0), f(1, 7.0), f(2, 7.0)),
                    Vector3::new(f(3, 6.0), f(4, 6.0), f(5, 6.0)),
                    Vector3::new(f(6, 6.0), f(7, 6.0), f(8, 6.0)),
                    Vector3::new(f(9, 20.0), f(10, 20.0), f(11, 20.0)),
                ]
            })
            .collect()
    }

    fn arm() -> Arm3 {
        Arm3 {
            link_lengths: [0.4, 0.7, 0.3],
            link1_inertia: 0.3,
            masses: [7.0, 3.0],
            com: [0.3, 0.1],
            inertia_transverse: [0.2, 0.05],
            inertia_axial: [0.02, 0.005],
            armature: [1.0, 2.0, 0.5],
            gravity: 9.81,
        }
    }

    #[test]
    fn joint_trig_matches_direct_sin_cos() {
        for [q, ..] in states() {
            let t = JointTrig::new(&q);
            let (s23, c23) = (q[1] + q[2]).sin_cos();
            assert!((t.s23 - s23).abs() < 1e-15 && (t.c23 - c23).abs() < 1e-15);
            assert!((t.sin_2q2() - (2.0 * q[1]).sin()).abs() < 1e-15);
            assert!((t.sin_2q23() - (2.0 * (q[1] + q[2])).sin()).abs() < 1e-15);
            assert!((t.sin_2q2_q3() - (2.0 * q[1] + q[2]).sin()).abs() < 1e-15);
        }
    }

    #[test]
    fn closed_form_coriolis_is_the_christoffel_sum() {
        let arm = arm();
        for [q, qd, ..] in states() {
            let c = arm.coriolis(&q, &qd);
            let reference = christoffel_coriolis(&arm.inertia_partials(&q), &qd);
            assert!((c - reference).amax() <= 1e-14 * (1.0 + reference.amax()));
            let t = JointTrig::new(&q);
            let bias = arm.bias_torque(&arm.base_parameters(), &t, &qd);
            let expected = reference * qd + arm.gravity_torque(&q);
            assert!((bias - expected).amax() <= 1e-13 * (1.0 + expected.amax()));
        }
    }

    #[test]
    fn block_solve_matches_cholesky() {
        let arm = arm();
        for [q, qd, u, _] in states() {
            let t = JointTrig::new(&q);
            let m = arm.inertia(&q);
            let rhs = u - arm.coriolis(&q, &qd) * qd - arm.gravity_torque(&q);
            let reference = m.cholesky().unwrap().solve(&rhs);
            let qdd = arm.forward_dynamics(&t, &qd, &u).unwrap();
            assert!((qdd - reference).amax() <= 1e-13 * (1.0 + reference.amax()));
        }
        let singular = Arm3Inertia {
            m11: 1.0,
            m22: 1.0,
            m23: 1.0,
            m33: 1.0,
        };
        assert!(singular.solve(&Vector3::x()).is_none());
        let nan = Arm3Inertia {
            m11: f64::NAN,
            ..singular
        };
        assert!(nan.solve(&Vector3::x()).is_none());
    }

    #[test]
    fn sparse_regressor_products_equal_the_dense_ones() {
        let th = arm().base_parameters();
        for [q, qd, v, a] in states() {
            let y = dynamics_regressor(&q, &qd, &v, &a, 9.81);
            // the entries outside the pattern are zero...
            for (i, j) in [(0, 6), (0, 7), (0, 8), (0, 9), (1, 0), (1, 9)]
                .into_iter()
                .chain([(2, 0), (2, 1), (2, 3), (2, 6), (2, 8)])
            {
                assert_eq!(y[(i, j)], 0.0);
            }
            // ...so the sparse products are the dense ones, summed in the same order
            assert_eq!(dynamics_regressor_mul(&y, &th), y * th);
            assert_eq!(dynamics_regressor_tr_mul(&y, &v), y.transpose() * v);
        }
    }

    #[test]
    fn direction_rates_are_w_times_qd() {
        for [q, qd, ..] in states() {
            let k = Arm3Kinematics::new(&q, &qd);
            let scale = 1.0 + qd.amax();
            assert!((k.e2_dot - k.w2 * qd).amax() <= 1e-15 * scale);
            assert!((k.e3_dot - k.w3 * qd).amax() <= 1e-15 * scale);
        }
    }
}

/// The robot side of the one tracker ([`crate::control::tracker::RobotModel`]) for the paper's arm: its
/// kinematic structure ([`Arm3Kinematics`]) and the Slotine–Li products of its 10 hand-derived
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
