//! The forward kinematics workspace: joint trigonometry computed once per angle, link poses,
//! point Jacobians, and the geometry shared between workspaces of one chain.

use std::sync::Arc;

use nalgebra::{Matrix3, Vector3};

use super::{Joint, SerialChain};
use crate::algebra::trig::sin_cos;

/// `sin q_i` and `cos q_i` of every joint, remembered with the angle they belong to, so that
/// several recursions at the same `q` (the kinematics and the dynamics of one evaluation)
/// compute them once: [`JointTrig::get`] recomputes only an angle that differs, bitwise, from
/// the remembered one, so a stale entry is never returned.
#[derive(Debug, Clone, PartialEq)]
pub struct JointTrig {
    pub(super) bits: Vec<u64>,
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
            self.sc[i] = sin_cos(qi);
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
    /// and the bits of its geometry ([`joint_key`]), for
    /// [`crate::models::robot::chain::dynamics::Dynamics`].
    #[inline(always)]
    pub(crate) fn local(&self, i: usize) -> (&Matrix3<f64>, Option<u64>, &[u64; 7]) {
        (&self.local[i], self.at[i], &self.geom.key[i])
    }

    /// Every joint's rotation in its parent at the last update and the bits of its angle then
    /// ([`Self::local`] for all joints at once, as slices of `dof` entries).
    #[inline(always)]
    pub(crate) fn locals(&self) -> (&[Matrix3<f64>], &[Option<u64>]) {
        (&self.local, &self.at)
    }

    /// The geometry object (for [`crate::models::robot::chain::dynamics::Dynamics`] to recognise a
    /// workspace it has matched before).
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
        // every array cut to n up front: the loops then index without bounds checks
        let q = &q[..n];
        let (rot, pos, axis) = (&mut self.rot[..n], &mut self.pos[..n], &mut self.axis[..n]);
        let (local, at) = (&mut self.local[..n], &mut self.at[..n]);
        let g = &*self.geom;
        let (o_rot, o_k, o_k2) = (&g.origin_rot[..n], &g.origin_k[..n], &g.origin_k2[..n]);
        let (o_pos, o_axis) = (&g.origin_pos[..n], &g.origin_axis[..n]);
        let first = (0..n)
            .position(|i| at[i] != Some(q[i].to_bits()))
            .unwrap_or(n);
        let (mut r_prev, mut p_prev) = if first == 0 {
            (Matrix3::identity(), Vector3::zeros())
        } else {
            (rot[first - 1], pos[first - 1])
        };
        for i in first..n {
            let qi = q[i];
            let l = joint_rotation(&o_rot[i], &o_k[i], &o_k2[i], self.trig.get(i, qi));
            local[i] = l;
            at[i] = Some(qi.to_bits());
            pos[i] = p_prev + r_prev * o_pos[i];
            axis[i] = r_prev * o_axis[i];
            rot[i] = r_prev * l;
            r_prev = rot[i];
            p_prev = pos[i];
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
