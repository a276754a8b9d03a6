//! Generic serial chains of revolute joints: the model (joints, link inertials, armature,
//! viscous friction, limits), the forward kinematics workspace, and the DH builders.
//!
//! Conventions (those of URDF and Pinocchio):
//! - Joint `i` sits at a fixed `origin` (rotation and translation) in the frame of link `i-1`
//!   (link `-1` is the base). Link `i`'s frame is the joint frame rotated by `q_i` about the
//!   unit `axis` (given in the joint frame): `T_i = T_{i-1} * origin_i * Rot(axis_i, q_i)`.
//! - Link `i`'s inertial parameters are the 10 standard ones about link `i`'s frame origin, in
//!   link `i`'s frame, in Pinocchio's order
//!   `[m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]`.
//! - Gravity is a vector in the base frame (e.g. `[0, 0, -9.81]`).
//!
//! Dynamics live in [`dynamics`]; the identifiable base parameters in [`base`].

use std::fmt;
use std::sync::Arc;

use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};

use crate::error::{Error, Result};

pub mod base;
pub mod dynamics;
pub mod presets;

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
    let (s, c) = q.sin_cos();
    let k = a.cross_matrix();
    Matrix3::identity() + s * k + (1.0 - c) * (k * k)
}

impl SerialChain {
    /// Number of joints.
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// Number of dynamic parameters: 10 per link, then one armature and one viscous friction
    /// column per joint (the order of [`dynamics::Dynamics::regressor`]).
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

    /// Checks the chain: at least one joint, one inertial per joint, unit (non-zero) axes,
    /// finite origins, physical inertials, armature and friction >= 0, lower <= upper, finite
    /// gravity, and a positive definite M(q) at q = 0 (a chain whose first joints carry no
    /// inertia at all is singular).
    pub fn validate(&self, prefix: &str) -> Result<()> {
        let n = self.dof();
        if n == 0 {
            return Err(Error::config(
                format!("{prefix}.joints"),
                "at least one revolute joint",
                "none",
            ));
        }
        if self.links.len() != n {
            return Err(Error::config(
                format!("{prefix}.links"),
                format!("one inertial per joint ({n})"),
                self.links.len(),
            ));
        }
        for (i, j) in self.joints.iter().enumerate() {
            if self.joints[..i].iter().any(|o| o.name == j.name) {
                return Err(Error::config(
                    format!("{prefix}.joints[{i}].name"),
                    "distinct joint names (parameters are named after them)",
                    format!("a second '{}'", j.name),
                ));
            }
            // the field is the user's path; the joint's name goes with the value
            let f = |what: &str| format!("{prefix}.joints[{i}].{what}");
            let of = |v: &dyn fmt::Display| format!("{v} (joint '{}')", j.name);
            let t = j.origin.translation.vector;
            let qv = j.origin.rotation.coords;
            if t.iter().any(|v| !v.is_finite()) {
                return Err(Error::config(
                    f("origin_xyz"),
                    "a finite 3-vector (m)",
                    of(&"non-finite"),
                ));
            }
            if qv.iter().any(|v| !v.is_finite()) {
                return Err(Error::config(
                    f("origin_rotation"),
                    "a finite rotation",
                    of(&"non-finite"),
                ));
            }
            let an = j.axis.norm();
            if !(an.is_finite() && (an - 1.0).abs() < 1e-9) {
                return Err(Error::config(
                    f("axis"),
                    "a unit 3-vector",
                    of(&format!("norm {an}")),
                ));
            }
            if j.lower.is_nan() || j.upper.is_nan() || j.lower > j.upper {
                return Err(Error::config(
                    f(if j.lower.is_nan() { "lower" } else { "upper" }),
                    "lower <= upper (rad)",
                    of(&format!("({}, {})", j.lower, j.upper)),
                ));
            }
            if !(j.armature.is_finite() && j.armature >= 0.0) {
                return Err(Error::config(
                    f("armature"),
                    "a finite number >= 0",
                    of(&j.armature),
                ));
            }
            if !(j.friction.is_finite() && j.friction >= 0.0) {
                return Err(Error::config(
                    f("friction"),
                    "a finite number >= 0",
                    of(&j.friction),
                ));
            }
            self.links[i].validate(&format!("{prefix}.links[{i}]"))?;
        }
        if self.gravity.iter().any(|v| !v.is_finite()) {
            return Err(Error::config(
                format!("{prefix}.gravity"),
                "a finite 3-vector (m/s^2)",
                "non-finite",
            ));
        }
        let mut dynws = dynamics::Dynamics::new(self);
        let q = vec![0.0; n];
        let m = dynws.mass_matrix(self, &q);
        if m.clone().cholesky().is_none() {
            return Err(Error::config(
                format!("{prefix}.links"),
                "inertials (and armature) giving a positive definite M(q)",
                "a singular M(q) at q = 0: some joint moves no inertia",
            ));
        }
        Ok(())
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

/// `sin q_i` and `cos q_i` of every joint, remembered with the angle they belong to, so that
/// several recursions at the same `q` (the kinematics and the dynamics of one evaluation)
/// compute them once: [`JointTrig::get`] recomputes only an angle that differs, bitwise, from
/// the remembered one, so a stale entry is never returned.
#[derive(Debug, Clone, PartialEq)]
pub struct JointTrig {
    bits: Vec<u64>,
    sc: Vec<(f64, f64)>,
}

impl JointTrig {
    /// For `n` joints, remembering nothing yet.
    pub fn new(n: usize) -> Self {
        JointTrig {
            bits: vec![f64::NAN.to_bits(); n],
            sc: vec![(f64::NAN, f64::NAN); n],
        }
    }

    /// `(sin q_i, cos q_i)` of joint `i` at angle `qi`.
    #[inline]
    pub fn get(&mut self, i: usize, qi: f64) -> (f64, f64) {
        let b = qi.to_bits();
        if self.bits[i] != b {
            self.bits[i] = b;
            self.sc[i] = qi.sin_cos();
        }
        self.sc[i]
    }

    /// Takes over what `other` remembers (same number of joints; otherwise nothing happens).
    #[inline]
    pub fn copy_from(&mut self, other: &JointTrig) {
        if other.bits.len() == self.bits.len() {
            self.bits.copy_from_slice(&other.bits);
            self.sc.copy_from_slice(&other.sc);
        }
    }
}

/// Forward kinematics workspace: the pose of every link frame, and every joint axis, in the
/// base frame. Preallocated; [`Kinematics::update`] allocates nothing.
#[derive(Debug, Clone)]
pub struct Kinematics {
    /// Rotation of link `i`'s frame in the base frame.
    pub rot: Vec<Matrix3<f64>>,
    /// Origin of link `i`'s frame (= joint `i`'s position) in the base frame.
    pub pos: Vec<Vector3<f64>>,
    /// Joint `i`'s unit axis in the base frame.
    pub axis: Vec<Vector3<f64>>,
    /// The chain's joint geometry (shared by workspaces of one geometry).
    geom: Arc<Geometry>,
    trig: JointTrig,
    /// Per joint: the rotation in its parent at the last update, and the angle's bits it was
    /// computed at (`None`: not yet). Link `i`'s pose is current when joints `0..=i` are.
    local: Vec<Matrix3<f64>>,
    at: Vec<Option<u64>>,
}

/// The constant joint geometry a [`Kinematics`] is built from.
#[derive(Debug)]
pub(crate) struct Geometry {
    /// Fixed rotations and translations of the origins (cached from the chain).
    origin_rot: Vec<Matrix3<f64>>,
    origin_pos: Vec<Vector3<f64>>,
    /// `R0 a`, `R0 K`, `R0 K^2` per joint (origin rotation `R0`, `K = [a]x`): the joint's
    /// rotation in its parent is `R0 (I + s K + (1 - c) K^2)`.
    origin_axis: Vec<Vector3<f64>>,
    origin_k: Vec<Matrix3<f64>>,
    origin_k2: Vec<Matrix3<f64>>,
    /// The bits of each joint's origin rotation and axis ([`joint_key`]).
    key: Vec<[u64; 7]>,
}

impl Geometry {
    fn new(chain: &SerialChain) -> Self {
        let r0 = |j: &Joint| j.origin.rotation.to_rotation_matrix().into_inner();
        Geometry {
            origin_rot: chain.joints.iter().map(r0).collect(),
            origin_pos: chain
                .joints
                .iter()
                .map(|j| j.origin.translation.vector)
                .collect(),
            origin_axis: chain
                .joints
                .iter()
                .map(|j| j.origin.rotation * j.axis)
                .collect(),
            origin_k: chain
                .joints
                .iter()
                .map(|j| r0(j) * j.axis.cross_matrix())
                .collect(),
            origin_k2: chain
                .joints
                .iter()
                .map(|j| {
                    let k = j.axis.cross_matrix();
                    r0(j) * (k * k)
                })
                .collect(),
            key: chain.joints.iter().map(joint_key).collect(),
        }
    }

    /// The same origins and axes, bit for bit (everything else is computed from them).
    fn same(&self, other: &Geometry) -> bool {
        let bits = |v: &Vector3<f64>| [v[0].to_bits(), v[1].to_bits(), v[2].to_bits()];
        self.key == other.key
            && self.origin_pos.len() == other.origin_pos.len()
            && self
                .origin_pos
                .iter()
                .zip(&other.origin_pos)
                .all(|(a, b)| bits(a) == bits(b))
    }
}

/// Whether `key` is [`joint_key`]`(j)`, compared field by field (building the key on the stack
/// and comparing it as one array stalls on store forwarding, on every dynamics call).
#[inline(always)]
pub(crate) fn joint_key_is(j: &Joint, key: &[u64; 7]) -> bool {
    let qc = &j.origin.rotation.coords;
    (qc[0].to_bits() == key[0])
        & (qc[1].to_bits() == key[1])
        & (qc[2].to_bits() == key[2])
        & (qc[3].to_bits() == key[3])
        & (j.axis[0].to_bits() == key[4])
        & (j.axis[1].to_bits() == key[5])
        & (j.axis[2].to_bits() == key[6])
}

/// The bits of a joint's origin rotation (quaternion) and axis: two joints with equal keys
/// have the same rotation in their parent at every angle.
#[inline(always)]
pub(crate) fn joint_key(j: &Joint) -> [u64; 7] {
    let qc = &j.origin.rotation.coords;
    [
        qc[0].to_bits(),
        qc[1].to_bits(),
        qc[2].to_bits(),
        qc[3].to_bits(),
        j.axis[0].to_bits(),
        j.axis[1].to_bits(),
        j.axis[2].to_bits(),
    ]
}

/// A joint's rotation in its parent, `R0 (I + s K + (1 - c) K^2) = R0 + s R0 K + (1 - c) R0 K^2`
/// from the cached products (one formula for the kinematics and the dynamics, so the two
/// agree bit for bit and can hand it to each other).
#[inline(always)]
pub(crate) fn joint_rotation(
    r0: &Matrix3<f64>,
    r0k: &Matrix3<f64>,
    r0k2: &Matrix3<f64>,
    (s, c): (f64, f64),
) -> Matrix3<f64> {
    r0 + s * r0k + (1.0 - c) * r0k2
}

impl Kinematics {
    /// Workspace for `chain`.
    pub fn new(chain: &SerialChain) -> Self {
        let n = chain.dof();
        Kinematics {
            rot: vec![Matrix3::identity(); n],
            pos: vec![Vector3::zeros(); n],
            axis: vec![Vector3::z(); n],
            geom: Arc::new(Geometry::new(chain)),
            trig: JointTrig::new(n),
            local: vec![Matrix3::identity(); n],
            at: vec![None; n],
        }
    }

    /// Whether `other` was built from a chain with the same joint geometry (origins and axes,
    /// bit for bit): its poses at any q are then exactly this workspace's.
    pub fn same_geometry(&self, other: &Kinematics) -> bool {
        Arc::ptr_eq(&self.geom, &other.geom) || self.geom.same(&other.geom)
    }

    /// Makes this workspace hold the very geometry object of `other` when they have
    /// [`Self::same_geometry`] (so that [`Self::share_poses`] between them is a pointer
    /// comparison). Returns whether they have.
    pub fn adopt_geometry(&mut self, other: &Kinematics) -> bool {
        let same = self.same_geometry(other);
        if same {
            self.geom = Arc::clone(&other.geom);
        }
        same
    }

    /// Takes over the poses of `other` (updated at the q the next [`Self::update`] will use)
    /// when both hold the same geometry object (see [`Self::adopt_geometry`], which does the
    /// full comparison once; here it is a pointer comparison, cheap on the hot path);
    /// otherwise only its sines and cosines. The next update then computes only what differs,
    /// so the result never depends on this. Returns whether the poses were taken.
    #[inline(always)]
    pub fn share_poses(&mut self, other: &Kinematics) -> bool {
        if !Arc::ptr_eq(&self.geom, &other.geom) {
            self.share_trig(&other.trig);
            return false;
        }
        self.trig.copy_from(&other.trig);
        self.rot.copy_from_slice(&other.rot);
        self.pos.copy_from_slice(&other.pos);
        self.axis.copy_from_slice(&other.axis);
        self.local.copy_from_slice(&other.local);
        self.at.copy_from_slice(&other.at);
        true
    }

    /// Joint `i`'s rotation in its parent at the last update, with the bits of its angle then
    /// and the bits of its geometry ([`joint_key`]), for [`crate::chain::dynamics::Dynamics`].
    #[inline(always)]
    pub(crate) fn local(&self, i: usize) -> (&Matrix3<f64>, Option<u64>, &[u64; 7]) {
        (&self.local[i], self.at[i], &self.geom.key[i])
    }

    /// The geometry object (for [`crate::chain::dynamics::Dynamics`] to recognise a workspace
    /// it has matched before).
    #[inline(always)]
    pub(crate) fn geometry(&self) -> &Arc<Geometry> {
        &self.geom
    }

    /// Takes over the sines and cosines another workspace computed (of another chain, maybe)
    /// at the q the next [`Self::update`] will use; any angle that differs is still computed,
    /// so the result never depends on this.
    #[inline(always)]
    pub fn share_trig(&mut self, trig: &JointTrig) {
        self.trig.copy_from(trig);
    }

    /// The sines and cosines of the last [`Self::update`], for other recursions at the same q
    /// (see [`Self::share_trig`]).
    pub fn trig(&self) -> &JointTrig {
        &self.trig
    }

    /// Number of joints.
    pub fn dof(&self) -> usize {
        self.rot.len()
    }

    /// The poses at `q` (`q.len() == dof`). Links whose joints `0..=i` are still at the
    /// angles (bit for bit) of the last update keep their poses; the rest are recomputed.
    #[inline(always)]
    pub fn update(&mut self, q: &[f64]) {
        let n = self.dof();
        let first = (0..n)
            .position(|i| self.at[i] != Some(q[i].to_bits()))
            .unwrap_or(n);
        let (mut r_prev, mut p_prev) = if first == 0 {
            (Matrix3::identity(), Vector3::zeros())
        } else {
            (self.rot[first - 1], self.pos[first - 1])
        };
        let g = &*self.geom;
        for (i, &qi) in q.iter().enumerate().take(n).skip(first) {
            let local = joint_rotation(
                &g.origin_rot[i],
                &g.origin_k[i],
                &g.origin_k2[i],
                self.trig.get(i, qi),
            );
            self.local[i] = local;
            self.at[i] = Some(qi.to_bits());
            self.pos[i] = p_prev + r_prev * g.origin_pos[i];
            self.axis[i] = r_prev * g.origin_axis[i];
            self.rot[i] = r_prev * local;
            r_prev = self.rot[i];
            p_prev = self.pos[i];
        }
    }

    /// Position in the base frame of the point with offset `p` in link `link`'s frame.
    #[inline(always)]
    pub fn point(&self, link: usize, p: &Vector3<f64>) -> Vector3<f64> {
        self.pos[link] + self.rot[link] * p
    }

    /// Translational Jacobian (3 x n, column-major into `out`, length `3 n`) of that point.
    /// Column `j` is `axis_j x (r - pos_j)` for `j <= link`, else zero.
    pub fn point_jacobian(&self, link: usize, p: &Vector3<f64>, out: &mut [f64]) {
        let r = self.point(link, p);
        for j in 0..self.dof() {
            let c = if j <= link {
                self.axis[j].cross(&(r - self.pos[j]))
            } else {
                Vector3::zeros()
            };
            out[3 * j..3 * j + 3].copy_from_slice(c.as_slice());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rodrigues_matches_nalgebra() {
        let a = Vector3::new(0.3, -0.5, 0.8).normalize();
        let r = axis_rotation(&a, 0.7);
        let n = UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(a), 0.7)
            .to_rotation_matrix()
            .into_inner();
        assert!((r - n).amax() < 1e-15);
    }

    #[test]
    fn joint_trig_recomputes_every_changed_angle() {
        let mut t = JointTrig::new(3);
        for q in [[0.3, -1.2, 2.0], [0.3, 0.5, 2.0], [-0.0, 0.5, 7.0]] {
            for (i, qi) in q.iter().enumerate() {
                assert_eq!(t.get(i, *qi), qi.sin_cos(), "joint {i} at {qi}");
            }
        }
        // +0.0 and -0.0 are told apart by their bits (the sines differ in sign)
        assert_eq!(t.get(0, 0.0).0.to_bits(), 0.0f64.to_bits());
        let mut u = JointTrig::new(3);
        u.copy_from(&t);
        assert_eq!(u, t);
        let mut other = JointTrig::new(2);
        other.copy_from(&t);
        assert_eq!(
            other.bits,
            JointTrig::new(2).bits,
            "a size mismatch copies nothing"
        );
    }

    #[test]
    fn kinematics_match_the_composed_joint_transforms() {
        // the poses from the cached origin products equal the plain product of the joints'
        // isometries R0 Rot(a, q) at several configurations (the cache is exercised)
        let (chain, _) = presets::ur5();
        let mut k = Kinematics::new(&chain);
        for s in 0..3 {
            let q: Vec<f64> = (0..6)
                .map(|j| 0.9 * s as f64 - 0.4 * j as f64 + 0.2)
                .collect();
            k.update(&q);
            let mut r = Matrix3::identity();
            let mut p = Vector3::zeros();
            for (j, jt) in chain.joints.iter().enumerate() {
                let r0 = jt.origin.rotation.to_rotation_matrix().into_inner();
                p += r * jt.origin.translation.vector;
                assert!((k.axis[j] - r * r0 * jt.axis).amax() < 1e-14);
                r = r * r0 * axis_rotation(&jt.axis, q[j]);
                assert!((k.rot[j] - r).amax() < 1e-14, "rotation {j}");
                assert!((k.pos[j] - p).amax() < 1e-14, "position {j}");
            }
        }
    }

    #[test]
    fn shared_joints_never_change_the_dynamics() {
        // a Dynamics handed the sines and joint rotations of another configuration, or of
        // another geometry, still computes the right qdd (bit for bit); the shared rotations
        // are taken when they fit (same geometry, same angle)
        let (chain, _) = presets::ur5();
        let mut other = chain.clone();
        other.joints[3].origin.rotation =
            UnitQuaternion::from_euler_angles(0.1, 0.0, 0.0) * other.joints[3].origin.rotation;
        let q = [0.1, -1.0, 1.2, -0.5, 0.7, 0.3];
        let qd = [0.2, -0.1, 0.3, 0.0, -0.4, 0.5];
        let u = [1.0, -2.0, 0.5, 0.1, 0.0, -0.2];
        let mut fresh = dynamics::Dynamics::new(&chain);
        let want = fresh.forward_dynamics(&chain, &q, &qd, &u).unwrap().clone();
        let want_tau = fresh.slotine_li(&chain, &q, &qd, &u, &qd).clone();
        for geometry in [&chain, &other] {
            let mut kin = Kinematics::new(geometry);
            let mut shared = dynamics::Dynamics::new(&chain);
            shared.forward_dynamics(&chain, &[0.0; 6], &qd, &u).unwrap(); // fills its cache
            for q_kin in [q, [0.0; 6], [0.1, -1.0, 9.0, -0.5, 0.7, 0.3], q] {
                kin.update(&q_kin);
                shared.share_joints(&kin);
                let got = shared.forward_dynamics(&chain, &q, &qd, &u).unwrap();
                assert_eq!(got, &want, "joints shared from q = {q_kin:?}");
                kin.update(&q_kin);
                shared.share_joints(&kin);
                let got = shared.slotine_li(&chain, &q, &qd, &u, &qd);
                assert_eq!(got, &want_tau, "joints shared from q = {q_kin:?}");
            }
        }
    }

    #[test]
    fn partial_updates_and_shared_poses_equal_a_fresh_update() {
        let (chain, _) = presets::ur5();
        let mut other = chain.clone();
        other.joints[2].origin.translation.vector.x += 0.01;
        let poses = |k: &Kinematics| (k.rot.clone(), k.pos.clone(), k.axis.clone());
        let qs = [
            [0.1, -1.0, 1.2, -0.5, 0.7, 0.3],
            [0.1, -1.0, 1.2, -0.5, 0.9, 0.3], // only joint 4 moves
            [0.1, -1.0, 1.2, -0.5, 0.9, 0.3], // nothing moves
            [0.4, -1.0, 1.2, -0.5, 0.9, 0.3], // the first joint moves
        ];
        let mut k = Kinematics::new(&chain);
        let mut same = Kinematics::new(&chain);
        let mut diff = Kinematics::new(&other);
        assert!(k.same_geometry(&same) && !k.same_geometry(&diff));
        assert!(same.adopt_geometry(&k) && !diff.adopt_geometry(&k));
        for q in qs {
            let mut fresh = Kinematics::new(&chain);
            fresh.update(&q);
            k.update(&q);
            assert_eq!(poses(&k), poses(&fresh), "partial update at {q:?}");
            // the same geometry takes the poses; another keeps its own (only the sines)
            assert!(same.share_poses(&k));
            same.update(&q);
            assert_eq!(poses(&same), poses(&fresh), "shared poses at {q:?}");
            assert!(!diff.share_poses(&k));
            diff.update(&q);
            let mut fresh_other = Kinematics::new(&other);
            fresh_other.update(&q);
            assert_eq!(poses(&diff), poses(&fresh_other), "other geometry at {q:?}");
        }
    }

    #[test]
    fn inertial_transform_round_trip() {
        let body = Inertial::from_com(
            2.0,
            Vector3::new(0.1, -0.2, 0.3),
            Matrix3::new(0.3, 0.01, 0.02, 0.01, 0.2, 0.03, 0.02, 0.03, 0.25),
        );
        let t = Isometry3::new(Vector3::new(0.4, 0.1, -0.3), Vector3::new(0.2, -0.4, 0.9));
        let back = body.transformed(&t).transformed(&t.inverse());
        for k in 0..N_LINK_PARAMS {
            assert!((back.0[k] - body.0[k]).abs() < 1e-14, "{k}");
        }
    }
}
