//! The paper's true arm: forward kinematics, Jacobian, M(q), its partial derivatives, the
//! Christoffel C(q, qd), g(q), and the base parameters theta_d.

use nalgebra::{Matrix3, Vector3};

use super::inertia::{Arm3Inertia, InertiaPartials};
use super::kinematics::{Arm3Kinematics, JointTrig};
use super::regressor::ThetaD;
use crate::algebra::error::{Error, Result};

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
    /// [`christoffel_coriolis`](super::christoffel_coriolis) reduces to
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
