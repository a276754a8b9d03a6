//! The chain itself: joints, link inertials, gravity, and the Denavit–Hartenberg builders.

use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};

use crate::algebra::error::{Error, Result};
use crate::algebra::trig::sin_cos;

/// Number of standard inertial parameters per link.
pub const N_LINK_PARAMS: usize = 10;

/// One revolute joint.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// Name (URDF joint name, or `joint{i}`), used in error messages and parameter names.
    pub name: String,
    /// Fixed transform from the parent link's frame to the joint frame at `q = 0`.
    pub origin: Isometry3<f64>,
    /// Unit rotation axis in the joint frame.
    pub axis: Vector3<f64>,
    /// Lower and upper position limits (rad); infinite when unlimited.
    pub lower: f64,
    pub upper: f64,
    /// Reflected rotor inertia added to `M[i][i]` (kg m^2).
    pub armature: f64,
    /// Viscous friction coefficient: torque `-friction * qd_i` (N m s/rad).
    pub friction: f64,
}

/// The inertial block of one link: the 10 standard parameters (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inertial(pub [f64; N_LINK_PARAMS]);

impl Inertial {
    /// From mass, centre of mass `c` (link frame) and the inertia tensor about the centre of
    /// mass (link frame axes): parallel-axis shift to the frame origin.
    pub fn from_com(mass: f64, c: Vector3<f64>, i_com: Matrix3<f64>) -> Self {
        let i_o = i_com + mass * (c.dot(&c) * Matrix3::identity() - c * c.transpose());
        Inertial([
            mass,
            mass * c.x,
            mass * c.y,
            mass * c.z,
            i_o[(0, 0)],
            i_o[(0, 1)],
            i_o[(1, 1)],
            i_o[(0, 2)],
            i_o[(1, 2)],
            i_o[(2, 2)],
        ])
    }

    /// Mass.
    pub fn mass(&self) -> f64 {
        self.0[0]
    }

    /// First moment `h = m c`.
    pub fn first_moment(&self) -> Vector3<f64> {
        Vector3::new(self.0[1], self.0[2], self.0[3])
    }

    /// Rotational inertia about the frame origin.
    pub fn inertia_origin(&self) -> Matrix3<f64> {
        let p = &self.0;
        Matrix3::new(p[4], p[5], p[7], p[5], p[6], p[8], p[7], p[8], p[9])
    }

    /// Centre of mass (zero for a massless link).
    pub fn com(&self) -> Vector3<f64> {
        if self.mass() > 0.0 {
            self.first_moment() / self.mass()
        } else {
            Vector3::zeros()
        }
    }

    /// Rotational inertia about the centre of mass.
    pub fn inertia_com(&self) -> Matrix3<f64> {
        let (m, c) = (self.mass(), self.com());
        self.inertia_origin() - m * (c.dot(&c) * Matrix3::identity() - c * c.transpose())
    }

    /// The same body expressed in a frame `F` with `x_link = t * x_F`: the inertial seen from
    /// frame `F`, where `t` maps `F` coordinates into link coordinates.
    pub fn transformed(&self, t: &Isometry3<f64>) -> Self {
        // Body in link frame L; t: F -> L, i.e. x_L = R x_F + p. We want parameters in F.
        let r = t.rotation.to_rotation_matrix().into_inner();
        let p = t.translation.vector;
        let (m, c_l) = (self.mass(), self.com());
        // centre of mass in F
        let c_f = r.transpose() * (c_l - p);
        let i_com_f = r.transpose() * self.inertia_com() * r;
        Inertial::from_com(m, c_f, i_com_f)
    }

    /// Sum of two bodies' parameters (both in the same frame).
    pub fn add(&self, other: &Inertial) -> Self {
        let mut out = self.0;
        for (o, v) in out.iter_mut().zip(other.0.iter()) {
            *o += v;
        }
        Inertial(out)
    }

    /// Checks: finite, mass >= 0, and the inertia about the centre of mass positive
    /// semi-definite. The triangle inequality of principal moments is not enforced: classic
    /// tables (the PUMA 560's link 1: a lone 0.35 kg m^2 about the joint axis) violate it.
    /// `field` is the link's path (e.g. `robot.links[2]`); the refusal names its `mass`,
    /// `com` or `inertia`.
    pub fn validate(&self, field: &str) -> Result<()> {
        if self.0.iter().any(|v| !v.is_finite()) {
            return Err(Error::config(
                field,
                "10 finite inertial parameters (mass, mass x com, inertia)",
                "a non-finite entry (or one that overflows)",
            ));
        }
        let m = self.mass();
        if m < 0.0 {
            return Err(Error::config(format!("{field}.mass"), "a mass >= 0 kg", m));
        }
        if m == 0.0 && self.first_moment().norm() > 0.0 {
            return Err(Error::config(
                format!("{field}.com"),
                "a zero first moment for a massless link",
                self.first_moment().norm(),
            ));
        }
        let ic = self.inertia_com();
        let e = ic.symmetric_eigenvalues();
        let scale = ic.amax().max(1e-300);
        let tol = 1e-9 * scale;
        if e.iter().any(|&v| v < -tol) {
            return Err(Error::config(
                format!("{field}.inertia"),
                "an inertia tensor about the centre of mass that is positive semi-definite",
                format!("eigenvalues {:.3e}, {:.3e}, {:.3e}", e[0], e[1], e[2]),
            ));
        }
        Ok(())
    }
}

/// A serial chain of `n` revolute joints, with link `i` carried by joint `i`.
#[derive(Debug, Clone, PartialEq)]
pub struct SerialChain {
    pub joints: Vec<Joint>,
    /// Inertial of link `i`, in link `i`'s frame.
    pub links: Vec<Inertial>,
    /// Gravity acceleration in the base frame (m/s^2).
    pub gravity: Vector3<f64>,
}

/// Rotation by angle `q` about the unit axis `a` (Rodrigues).
#[inline]
pub fn axis_rotation(a: &Vector3<f64>, q: f64) -> Matrix3<f64> {
    let (s, c) = sin_cos(q);
    let k = a.cross_matrix();
    Matrix3::identity() + s * k + (1.0 - c) * (k * k)
}

impl SerialChain {
    /// Number of joints.
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// Number of dynamic parameters: 10 per link, then one armature and one viscous friction
    /// column per joint (the order of [`Dynamics::regressor`](super::dynamics::Dynamics::regressor)).
    pub fn n_params(&self) -> usize {
        12 * self.dof()
    }

    /// The true dynamic parameters in the regressor's order:
    /// `[link 0 (10), ..., link n-1 (10), armature (n), friction (n)]`.
    pub fn parameters(&self) -> Vec<f64> {
        let n = self.dof();
        let mut out = Vec::with_capacity(12 * n);
        for l in &self.links {
            out.extend_from_slice(&l.0);
        }
        out.extend(self.joints.iter().map(|j| j.armature));
        out.extend(self.joints.iter().map(|j| j.friction));
        out
    }

    /// Names of [`Self::parameters`], e.g. `elbow.m`, `elbow.mc_x`, `elbow.I_xx`,
    /// `elbow.armature` (links are named after the joint that carries them).
    pub fn parameter_names(&self) -> Vec<String> {
        const P: [&str; N_LINK_PARAMS] = [
            "m", "mc_x", "mc_y", "mc_z", "I_xx", "I_xy", "I_yy", "I_xz", "I_yz", "I_zz",
        ];
        let mut out = Vec::with_capacity(self.n_params());
        for j in &self.joints {
            for p in P {
                out.push(format!("{}.{p}", j.name));
            }
        }
        for j in &self.joints {
            out.push(format!("{}.armature", j.name));
        }
        for j in &self.joints {
            out.push(format!("{}.friction", j.name));
        }
        out
    }

    /// A chain from a Denavit–Hartenberg table. Each row is `(theta_offset, d, a, alpha)`;
    /// `q_i` adds to `theta_offset`. Standard convention (`modified = false`):
    /// `T_i = Rz(theta) Tz(d) Tx(a) Rx(alpha)`, with link `i`'s inertial (and any point on it)
    /// given in DH frame `i`; the last row's fixed part is returned as the flange transform
    /// (DH frame `n` in link `n-1`'s joint frame). Modified (Craig) convention:
    /// `T_i = Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(theta) Tz(d)` and the flange is identity.
    /// `inertials[i]` are expressed in DH frame `i`; they are moved to the joint frames here.
    pub fn from_dh(
        rows: &[[f64; 4]],
        modified: bool,
        inertials: &[Inertial],
        armature: &[f64],
        friction: &[f64],
        gravity: Vector3<f64>,
    ) -> Result<(SerialChain, Isometry3<f64>)> {
        let n = rows.len();
        if n == 0 {
            return Err(Error::config("dh", "at least one row", "none"));
        }
        for (field, len) in [
            ("inertials", inertials.len()),
            ("armature", armature.len()),
            ("friction", friction.len()),
        ] {
            if len != n {
                return Err(Error::config(
                    format!("dh.{field}"),
                    format!("{n} entries, one per DH row"),
                    len,
                ));
            }
        }
        for (i, r) in rows.iter().enumerate() {
            if r.iter().any(|v| !v.is_finite()) {
                return Err(Error::config(
                    format!("dh.rows[{i}]"),
                    "4 finite numbers (theta_offset, d, a, alpha)",
                    format!("{r:?}"),
                ));
            }
        }
        let rz = |th: f64| {
            Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), th),
            )
        };
        let rx = |al: f64| {
            Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), al),
            )
        };
        let tr = |x: f64, z: f64| {
            Isometry3::from_parts(Translation3::new(x, 0.0, z), UnitQuaternion::identity())
        };
        let mut joints = Vec::with_capacity(n);
        let mut links = Vec::with_capacity(n);
        let mut flange = Isometry3::identity();
        for (i, r) in rows.iter().enumerate() {
            let [th0, d, a, al] = *r;
            let (origin, link_frame) = if modified {
                let (a_prev, al_prev) = (a, al);
                // modified rows carry (theta_offset, d_i, a_{i-1}, alpha_{i-1})
                (
                    rx(al_prev) * tr(a_prev, 0.0) * rz(th0) * tr(0.0, d),
                    Isometry3::identity(),
                )
            } else {
                let prev = if i == 0 {
                    Isometry3::identity()
                } else {
                    let [_, dp, ap, alp] = rows[i - 1];
                    tr(0.0, dp) * tr(ap, 0.0) * rx(alp)
                };
                (prev * rz(th0), tr(0.0, d) * tr(a, 0.0) * rx(al))
            };
            if !modified && i == n - 1 {
                flange = link_frame;
            }
            joints.push(Joint {
                name: format!("joint{}", i + 1),
                origin,
                axis: Vector3::z(),
                lower: f64::NEG_INFINITY,
                upper: f64::INFINITY,
                armature: armature[i],
                friction: friction[i],
            });
            // inertial given in DH frame i = joint frame * link_frame: express in joint frame
            links.push(inertials[i].transformed(&link_frame.inverse()));
        }
        Ok((
            SerialChain {
                joints,
                links,
                gravity,
            },
            flange,
        ))
    }
}
