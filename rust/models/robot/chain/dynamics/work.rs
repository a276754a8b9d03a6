//! The recursions' workspace: joint rotations, spatial velocities and accelerations, the
//! Newton–Euler pass over the links.

use nalgebra::{Matrix3, Vector3};

use std::sync::Arc;

use super::{
    joint_key, joint_key_is, joint_rotation, Geometry, JointTrig, SerialChain, N_LINK_PARAMS,
};

pub(super) type V3 = Vector3<f64>;

/// Index pairs `(r, s)` of the six inertia parameters `I_xx, I_xy, I_yy, I_xz, I_yz, I_zz`.
pub(super) const INERTIA_PAIRS: [(usize, usize); 6] =
    [(0, 0), (0, 1), (1, 1), (0, 2), (1, 2), (2, 2)];

/// The per-joint recursive state.
#[derive(Debug, Clone)]
pub(super) struct Work {
    /// Rotation of link `i`'s frame in its parent's frame (origin rotation times joint rotation).
    pub(super) rot: Vec<Matrix3<f64>>,
    /// Origin of link `i`'s frame in its parent's frame.
    pub(super) pos: Vec<V3>,
    /// Joint axis in link `i`'s frame.
    pub(super) axis: Vec<V3>,
    /// Angular velocity (the Niemeyer–Slotine wrench needs only the angular part of the
    /// velocity `nu_i`), reference velocity and reference acceleration (angular, linear).
    pub(super) om: Vec<V3>,
    pub(super) w: Vec<(V3, V3)>,
    pub(super) alpha: Vec<(V3, V3)>,
    /// Body wrenches (moment, force); the CRBA's column forces `Ic_i S_i`.
    pub(super) f: Vec<(V3, V3)>,
    /// Axes of the joints `0..=i` in link `i`'s frame (the body Jacobian), updated in place.
    pub(super) jac: Vec<(V3, V3)>,
    /// Composite inertias (mass, first moment, rotational inertia about the origin as its
    /// six entries `xx, xy, yy, xz, yz, zz`).
    pub(super) ic: Vec<(f64, V3, [f64; 6])>,
    /// Scratch torque.
    pub(super) tau: Vec<f64>,
    /// Per-joint constants of the rotation (see [`Work::set_q`]).
    pub(super) cache: Vec<RotCache>,
    /// The bits of the angle `rot[i]` was computed at (`None`: not valid for the cached
    /// geometry).
    pub(super) rot_at: Vec<Option<u64>>,
    /// The geometry of a [`Kinematics`] found equal to the cached one (joint by joint): its
    /// rotations are taken over without comparing again. Held (not just its address), so it
    /// cannot be freed and its address reused by another geometry.
    pub(super) matched: Option<Arc<Geometry>>,
    /// The joint angles' sines and cosines.
    pub(super) trig: JointTrig,
    /// Velocity-product accelerations `c_i = (X_i nu_p) x (S_i qd_i)` of the ABA.
    pub(super) cor: Vec<(V3, V3)>,
    /// `U_i = I^A_i S_i` of the ABA.
    pub(super) uvec: Vec<(V3, V3)>,
    /// `1 / D_i` with `D_i = S_i^T I^A_i S_i + armature_i`, and `u_i = tau_i - S_i^T p^A_i`, of
    /// the ABA.
    pub(super) dd: Vec<f64>,
    pub(super) uj: Vec<f64>,
}

/// `R0`, `R0 K`, `R0 K^2` of one joint (origin rotation `R0`, `K = [axis]x`), with the
/// origin quaternion and axis they were computed from.
#[derive(Debug, Clone)]
pub(super) struct RotCache {
    pub(super) key: [u64; 7],
    /// Whether the axis is `+z` exactly (the CRBA then reads components instead of products
    /// with it: the same values).
    pub(super) z: bool,
    pub(super) r0: Matrix3<f64>,
    pub(super) r0k: Matrix3<f64>,
    pub(super) r0k2: Matrix3<f64>,
}

#[inline(always)]
pub(super) fn add(a: (V3, V3), b: (V3, V3)) -> (V3, V3) {
    (a.0 + b.0, a.1 + b.1)
}

/// `R S R^T` for a symmetric `S` (the upper triangle computed, then mirrored).
#[inline(always)]
pub(super) fn congruence_sym(r: &Matrix3<f64>, s: &Matrix3<f64>) -> Matrix3<f64> {
    let t = r * s;
    let d =
        |i: usize, j: usize| t[(i, 0)] * r[(j, 0)] + t[(i, 1)] * r[(j, 1)] + t[(i, 2)] * r[(j, 2)];
    let (xx, xy, xz, yy, yz, zz) = (d(0, 0), d(0, 1), d(0, 2), d(1, 1), d(1, 2), d(2, 2));
    Matrix3::new(xx, xy, xz, xy, yy, yz, xz, yz, zz)
}

/// Motion vector `m` from a parent's frame into a link's, whose frame has the rotation `r` and
/// the origin `p` in the parent's: `X m` ([`Work::motion_in`]).
#[inline(always)]
pub(super) fn motion_by(r: &Matrix3<f64>, p: &V3, m: (V3, V3)) -> (V3, V3) {
    let rt = r.transpose();
    (rt * m.0, rt * (m.1 + m.0.cross(p)))
}

/// Force `f` from that link's frame into its parent's: `X^T f`.
#[inline(always)]
pub(super) fn force_by(r: &Matrix3<f64>, p: &V3, f: (V3, V3)) -> (V3, V3) {
    let rf = r * f.1;
    (r * f.0 + p.cross(&rf), rf)
}

/// `[p]x M`, column by column.
#[inline(always)]
pub(super) fn cross_cols(p: &V3, m: &Matrix3<f64>) -> Matrix3<f64> {
    Matrix3::from_columns(&[
        p.cross(&m.column(0)),
        p.cross(&m.column(1)),
        p.cross(&m.column(2)),
    ])
}

impl Work {
    pub(super) fn new(n: usize) -> Self {
        let z = (V3::zeros(), V3::zeros());
        Work {
            rot: vec![Matrix3::identity(); n],
            pos: vec![V3::zeros(); n],
            axis: vec![V3::z(); n],
            om: vec![V3::zeros(); n],
            w: vec![z; n],
            alpha: vec![z; n],
            f: vec![z; n],
            jac: vec![z; n],
            ic: vec![(0.0, V3::zeros(), [0.0; 6]); n],
            tau: vec![0.0; n],
            cor: vec![z; n],
            uvec: vec![z; n],
            dd: vec![0.0; n],
            uj: vec![0.0; n],
            trig: JointTrig::new(n),
            rot_at: vec![None; n],
            matched: None,
            cache: vec![
                RotCache {
                    // no joint has NaN bits everywhere: the first call fills the cache
                    key: [f64::NAN.to_bits(); 7],
                    z: false,
                    r0: Matrix3::identity(),
                    r0k: Matrix3::zeros(),
                    r0k2: Matrix3::zeros(),
                };
                n
            ],
        }
    }

    /// The parent-to-child transforms at `q`: `R_i = R0 (I + s K + (1 - c) K^2)` with the
    /// products `R0 K`, `R0 K^2` cached per joint (recomputed whenever the chain handed in has
    /// another origin rotation or axis than the cached one, so any chain of the same size is
    /// handled correctly).
    #[inline(always)]
    pub(super) fn set_q(&mut self, chain: &SerialChain, q: &[f64]) {
        let n = chain.joints.len();
        // the arrays cut to n up front: the loop indexes them without bounds checks
        let q = &q[..n];
        let (cache, rot_at) = (&mut self.cache[..n], &mut self.rot_at[..n]);
        let (rot, pos, axis) = (&mut self.rot[..n], &mut self.pos[..n], &mut self.axis[..n]);
        for (i, j) in chain.joints.iter().enumerate() {
            let c = &mut cache[i];
            if !joint_key_is(j, &c.key) {
                let r0 = j.origin.rotation.to_rotation_matrix().into_inner();
                let k = j.axis.cross_matrix();
                c.key = joint_key(j);
                c.z = j.axis == V3::z();
                c.r0 = r0;
                c.r0k = r0 * k;
                c.r0k2 = r0 * (k * k);
                rot_at[i] = None;
                self.matched = None;
            }
            let b = q[i].to_bits();
            if rot_at[i] != Some(b) {
                rot[i] = joint_rotation(&c.r0, &c.r0k, &c.r0k2, self.trig.get(i, q[i]));
                rot_at[i] = Some(b);
            }
            pos[i] = j.origin.translation.vector;
            axis[i] = j.axis;
        }
    }

    /// Motion vector from the parent's frame into link `i`'s: `X_i m`.
    #[inline(always)]
    pub(super) fn motion_in(&self, i: usize, m: (V3, V3)) -> (V3, V3) {
        motion_by(&self.rot[i], &self.pos[i], m)
    }

    /// The forward pass of velocities and reference accelerations. `grav` selects
    /// `alpha_base = [0; -gravity]` (else zero).
    #[inline(always)]
    pub(super) fn forward(
        &mut self,
        chain: &SerialChain,
        qd: &[f64],
        v: &[f64],
        a: &[f64],
        grav: bool,
    ) {
        let z = (V3::zeros(), V3::zeros());
        let base_alpha = if grav {
            (V3::zeros(), -chain.gravity)
        } else {
            z
        };
        // the parent's values are carried in locals, not read back from the arrays just
        // written (a store-to-load round trip per joint on the critical path)
        let (mut om_p, mut w_p, mut al_p) = (V3::zeros(), z, base_alpha);
        // the arrays cut to n up front: the loop indexes them without bounds checks
        let n = self.rot.len();
        let (rot, pos, axis) = (&self.rot[..n], &self.pos[..n], &self.axis[..n]);
        let (om, ws, alpha) = (&mut self.om[..n], &mut self.w[..n], &mut self.alpha[..n]);
        let (qd, v, a) = (&qd[..n], &v[..n], &a[..n]);
        for i in 0..n {
            let s = axis[i];
            let w = motion_by(&rot[i], &pos[i], w_p);
            let al = motion_by(&rot[i], &pos[i], al_p);
            // (X w_p) x (S qd): motion cross product with (s qd; 0)
            let sq = s * qd[i];
            om_p = rot[i].tr_mul(&om_p) + sq;
            w_p = (w.0 + s * v[i], w.1);
            al_p = (al.0 + s * a[i] + w.0.cross(&sq), al.1 + w.1.cross(&sq));
            om[i] = om_p;
            ws[i] = w_p;
            alpha[i] = al_p;
        }
    }

    /// The full recursive pass: `tau = M a + C v + g` (without armature and friction) into
    /// `self.tau`.
    #[inline(always)]
    pub(super) fn rnea(
        &mut self,
        chain: &SerialChain,
        qd: &[f64],
        v: &[f64],
        a: &[f64],
        grav: bool,
    ) {
        self.rnea_with(chain, |i| &chain.links[i].0, qd, v, a, grav);
    }

    /// [`Work::rnea`] with link `i`'s 10 standard parameters taken from `params(i)` instead of
    /// the chain's inertials (the wrench is linear in them, so any vector works).
    #[inline(always)]
    pub(super) fn rnea_with<'p>(
        &mut self,
        chain: &SerialChain,
        params: impl Fn(usize) -> &'p [f64; N_LINK_PARAMS],
        qd: &[f64],
        v: &[f64],
        a: &[f64],
        grav: bool,
    ) {
        self.forward(chain, qd, v, a, grav);
        self.wrenches_with(params);
    }

    /// The backward half of [`Self::rnea_with`], after [`Self::forward`]: body wrenches with the
    /// given per-link parameters, summed down the chain into `tau`.
    #[inline(always)]
    pub(super) fn wrenches_with<'p>(&mut self, params: impl Fn(usize) -> &'p [f64; N_LINK_PARAMS]) {
        let n = self.rot.len();
        // the arrays cut to n up front: the loops index them without bounds checks
        let (om_s, w_s, alpha_s) = (&self.om[..n], &self.w[..n], &self.alpha[..n]);
        let f_s = &mut self.f[..n];
        for i in 0..n {
            let p = params(i);
            let om = om_s[i];
            let (wa, wl) = w_s[i];
            let (aa, al) = alpha_s[i];
            let m = p[0];
            let h = V3::new(p[1], p[2], p[3]);
            let jm = Matrix3::new(p[4], p[5], p[7], p[5], p[6], p[8], p[7], p[8], p[9]);
            let beta_a = aa + 0.5 * om.cross(&wa);
            let gamma = al + om.cross(&wl);
            let moment =
                h.cross(&gamma) + jm * beta_a + 0.5 * (om.cross(&(jm * wa)) + wa.cross(&(jm * om)));
            let force = m * gamma + beta_a.cross(&h) + 0.5 * (wa * om.dot(&h) + om * wa.dot(&h))
                - om.dot(&wa) * h;
            f_s[i] = (moment, force);
        }
        // the children's sum is carried in a local (not stored and read back)
        let mut carry = (V3::zeros(), V3::zeros());
        let (rot, pos, axis) = (&self.rot[..n], &self.pos[..n], &self.axis[..n]);
        let tau = &mut self.tau[..n];
        for i in (0..n).rev() {
            let f = add(f_s[i], carry);
            tau[i] = axis[i].dot(&f.0);
            if i > 0 {
                carry = force_by(&rot[i], &pos[i], f);
            }
        }
    }
}
