//! Rigid-body dynamics of a [`SerialChain`] by recursive spatial algebra in body frames
//! (motion vectors ordered `(angular; linear)`, about each link frame's origin).
//!
//! - [`Dynamics::mass_matrix`]: the composite rigid body algorithm, plus the armature.
//! - [`Dynamics::slotine_li`]: `M(q) a + C(q, qd) v + g(q) + F v` in one recursive
//!   Newton–Euler pass in the Niemeyer–Slotine form: the forward pass carries the velocity
//!   `nu_i = X_i nu_p + S_i qd_i`, the reference velocity `w_i = X_i w_p + S_i v_i` and the
//!   reference acceleration `alpha_i = X_i alpha_p + S_i a_i + (X_i w_p) x (S_i qd_i)`
//!   (`= J_i a + Jdot_i v`; gravity enters as `alpha_base = [0; -gravity]`); the body wrench is
//!   `f_i = I_i alpha_i + C_b(nu_i) w_i` with the skew-symmetric body Coriolis matrix
//!   `C_b(nu) w = 1/2 [nu x* (I w) + I (nu x w) + w x* (I nu)]`; the backward pass sums
//!   `f_p += X_i^T f_i` and projects `tau_i = S_i^T f_i`.
//! - The joint-space `C = sum_i J_i^T (I_i Jdot_i + C_b(nu_i) J_i)` so obtained makes
//!   `Mdot - 2C` skew-symmetric and equals the Christoffel-symbol matrix.
//! - [`Dynamics::regressor`]: the same pass with the body wrench written as
//!   `f_i = F_i pi_i`, linear in link `i`'s 10 standard parameters, projected onto the axes of
//!   joint `i` and its ancestors (the body Jacobian of link `i`).
//! - [`Dynamics::regressor_mul`] (`Y theta` for any `theta`: the Newton–Euler pass with the
//!   inertias built from `theta`) and [`Dynamics::regressor_tr_mul`] (`Y^T s`: block `i` is
//!   `F_i^T J_i s`), both O(n) without forming `Y`.
//! - [`Dynamics::forward_dynamics`]: the articulated-body algorithm, O(n);
//!   [`Dynamics::forward_dynamics_crba`]: CRBA, a bias pass and Cholesky (the reference).
//!
//! Every method works in the preallocated workspace and allocates nothing.

use nalgebra::{DMatrix, DVector, Matrix3, RowVector3, SMatrix, Vector3};

use std::sync::Arc;

use super::{
    joint_key, joint_key_is, joint_rotation, Geometry, JointTrig, Kinematics, SerialChain,
    N_LINK_PARAMS,
};
use crate::algebra::error::Cause;

type V3 = Vector3<f64>;

/// Index pairs `(r, s)` of the six inertia parameters `I_xx, I_xy, I_yy, I_xz, I_yz, I_zz`.
const INERTIA_PAIRS: [(usize, usize); 6] = [(0, 0), (0, 1), (1, 1), (0, 2), (1, 2), (2, 2)];

/// The per-joint recursive state.
#[derive(Debug, Clone)]
struct Work {
    /// Rotation of link `i`'s frame in its parent's frame (origin rotation times joint rotation).
    rot: Vec<Matrix3<f64>>,
    /// Origin of link `i`'s frame in its parent's frame.
    pos: Vec<V3>,
    /// Joint axis in link `i`'s frame.
    axis: Vec<V3>,
    /// Angular velocity (the Niemeyer–Slotine wrench needs only the angular part of the
    /// velocity `nu_i`), reference velocity and reference acceleration (angular, linear).
    om: Vec<V3>,
    w: Vec<(V3, V3)>,
    alpha: Vec<(V3, V3)>,
    /// Body wrenches (moment, force); the CRBA's column forces `Ic_i S_i`.
    f: Vec<(V3, V3)>,
    /// Axes of the joints `0..=i` in link `i`'s frame (the body Jacobian), updated in place.
    jac: Vec<(V3, V3)>,
    /// Composite inertias (mass, first moment, rotational inertia about the origin as its
    /// six entries `xx, xy, yy, xz, yz, zz`).
    ic: Vec<(f64, V3, [f64; 6])>,
    /// Scratch torque.
    tau: Vec<f64>,
    /// Per-joint constants of the rotation (see [`Work::set_q`]).
    cache: Vec<RotCache>,
    /// The bits of the angle `rot[i]` was computed at (`None`: not valid for the cached
    /// geometry).
    rot_at: Vec<Option<u64>>,
    /// The geometry of a [`Kinematics`] found equal to the cached one (joint by joint): its
    /// rotations are taken over without comparing again. Held (not just its address), so it
    /// cannot be freed and its address reused by another geometry.
    matched: Option<Arc<Geometry>>,
    /// The joint angles' sines and cosines.
    trig: JointTrig,
    /// Velocity-product accelerations `c_i = (X_i nu_p) x (S_i qd_i)` of the ABA.
    cor: Vec<(V3, V3)>,
    /// `U_i = I^A_i S_i` of the ABA.
    uvec: Vec<(V3, V3)>,
    /// `1 / D_i` with `D_i = S_i^T I^A_i S_i + armature_i`, and `u_i = tau_i - S_i^T p^A_i`, of
    /// the ABA.
    dd: Vec<f64>,
    uj: Vec<f64>,
}

/// `R0`, `R0 K`, `R0 K^2` of one joint (origin rotation `R0`, `K = [axis]x`), with the
/// origin quaternion and axis they were computed from.
#[derive(Debug, Clone)]
struct RotCache {
    key: [u64; 7],
    /// Whether the axis is `+z` exactly (the CRBA then reads components instead of products
    /// with it: the same values).
    z: bool,
    r0: Matrix3<f64>,
    r0k: Matrix3<f64>,
    r0k2: Matrix3<f64>,
}

#[inline(always)]
fn add(a: (V3, V3), b: (V3, V3)) -> (V3, V3) {
    (a.0 + b.0, a.1 + b.1)
}

/// `R S R^T` for a symmetric `S` (the upper triangle computed, then mirrored).
#[inline(always)]
fn congruence_sym(r: &Matrix3<f64>, s: &Matrix3<f64>) -> Matrix3<f64> {
    let t = r * s;
    let d =
        |i: usize, j: usize| t[(i, 0)] * r[(j, 0)] + t[(i, 1)] * r[(j, 1)] + t[(i, 2)] * r[(j, 2)];
    let (xx, xy, xz, yy, yz, zz) = (d(0, 0), d(0, 1), d(0, 2), d(1, 1), d(1, 2), d(2, 2));
    Matrix3::new(xx, xy, xz, xy, yy, yz, xz, yz, zz)
}

/// `[p]x M`, column by column.
#[inline(always)]
fn cross_cols(p: &V3, m: &Matrix3<f64>) -> Matrix3<f64> {
    Matrix3::from_columns(&[
        p.cross(&m.column(0)),
        p.cross(&m.column(1)),
        p.cross(&m.column(2)),
    ])
}

impl Work {
    fn new(n: usize) -> Self {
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
    fn set_q(&mut self, chain: &SerialChain, q: &[f64]) {
        for (i, j) in chain.joints.iter().enumerate() {
            let c = &mut self.cache[i];
            if !joint_key_is(j, &c.key) {
                let r0 = j.origin.rotation.to_rotation_matrix().into_inner();
                let k = j.axis.cross_matrix();
                c.key = joint_key(j);
                c.z = j.axis == V3::z();
                c.r0 = r0;
                c.r0k = r0 * k;
                c.r0k2 = r0 * (k * k);
                self.rot_at[i] = None;
                self.matched = None;
            }
            let b = q[i].to_bits();
            if self.rot_at[i] != Some(b) {
                self.rot[i] = joint_rotation(&c.r0, &c.r0k, &c.r0k2, self.trig.get(i, q[i]));
                self.rot_at[i] = Some(b);
            }
            self.pos[i] = j.origin.translation.vector;
            self.axis[i] = j.axis;
        }
    }

    /// Motion vector from the parent's frame into link `i`'s: `X_i m`.
    #[inline(always)]
    fn motion_in(&self, i: usize, m: (V3, V3)) -> (V3, V3) {
        let rt = self.rot[i].transpose();
        (rt * m.0, rt * (m.1 + m.0.cross(&self.pos[i])))
    }

    /// Force from link `i`'s frame into its parent's: `X_i^T f`.
    #[inline(always)]
    fn force_out(&self, i: usize, f: (V3, V3)) -> (V3, V3) {
        let rf = self.rot[i] * f.1;
        (self.rot[i] * f.0 + self.pos[i].cross(&rf), rf)
    }

    /// The forward pass of velocities and reference accelerations. `grav` selects
    /// `alpha_base = [0; -gravity]` (else zero).
    #[inline(always)]
    fn forward(&mut self, chain: &SerialChain, qd: &[f64], v: &[f64], a: &[f64], grav: bool) {
        let z = (V3::zeros(), V3::zeros());
        let base_alpha = if grav {
            (V3::zeros(), -chain.gravity)
        } else {
            z
        };
        // the parent's values are carried in locals, not read back from the arrays just
        // written (a store-to-load round trip per joint on the critical path)
        let (mut om_p, mut w_p, mut al_p) = (V3::zeros(), z, base_alpha);
        for i in 0..self.rot.len() {
            let s = self.axis[i];
            let w = self.motion_in(i, w_p);
            let al = self.motion_in(i, al_p);
            // (X w_p) x (S qd): motion cross product with (s qd; 0)
            let sq = s * qd[i];
            om_p = self.rot[i].tr_mul(&om_p) + sq;
            w_p = (w.0 + s * v[i], w.1);
            al_p = (al.0 + s * a[i] + w.0.cross(&sq), al.1 + w.1.cross(&sq));
            self.om[i] = om_p;
            self.w[i] = w_p;
            self.alpha[i] = al_p;
        }
    }

    /// The full recursive pass: `tau = M a + C v + g` (without armature and friction) into
    /// `self.tau`.
    #[inline(always)]
    fn rnea(&mut self, chain: &SerialChain, qd: &[f64], v: &[f64], a: &[f64], grav: bool) {
        self.rnea_with(chain, |i| &chain.links[i].0, qd, v, a, grav);
    }

    /// [`Work::rnea`] with link `i`'s 10 standard parameters taken from `params(i)` instead of
    /// the chain's inertials (the wrench is linear in them, so any vector works).
    #[inline(always)]
    fn rnea_with<'p>(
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
    fn wrenches_with<'p>(&mut self, params: impl Fn(usize) -> &'p [f64; N_LINK_PARAMS]) {
        let n = self.rot.len();
        for i in 0..n {
            let p = params(i);
            let om = self.om[i];
            let (wa, wl) = self.w[i];
            let (aa, al) = self.alpha[i];
            let m = p[0];
            let h = V3::new(p[1], p[2], p[3]);
            let jm = Matrix3::new(p[4], p[5], p[7], p[5], p[6], p[8], p[7], p[8], p[9]);
            let beta_a = aa + 0.5 * om.cross(&wa);
            let gamma = al + om.cross(&wl);
            let moment =
                h.cross(&gamma) + jm * beta_a + 0.5 * (om.cross(&(jm * wa)) + wa.cross(&(jm * om)));
            let force = m * gamma + beta_a.cross(&h) + 0.5 * (wa * om.dot(&h) + om * wa.dot(&h))
                - om.dot(&wa) * h;
            self.f[i] = (moment, force);
        }
        // the children's sum is carried in a local (not stored and read back)
        let mut carry = (V3::zeros(), V3::zeros());
        for i in (0..n).rev() {
            let f = add(self.f[i], carry);
            self.tau[i] = self.axis[i].dot(&f.0);
            if i > 0 {
                carry = self.force_out(i, f);
            }
        }
    }
}

/// Preallocated workspace for the dynamics of one chain structure (its number of joints).
/// The chain handed to each method supplies the geometry and parameters; a nominal chain
/// (same structure, other inertials) may be used for the regressor.
///
/// # Panics
/// Every method panics if the chain's number of joints or the length of a joint-space vector
/// differs from the workspace's `n` (the Python bindings check lengths first).
#[derive(Debug, Clone)]
pub struct Dynamics {
    n: usize,
    work: Work,
    m: DMatrix<f64>,
    c: DMatrix<f64>,
    g: DVector<f64>,
    tau: DVector<f64>,
    y: DMatrix<f64>,
    /// `Y^T s` (length `12 n`).
    yts: DVector<f64>,
    qdd: DVector<f64>,
    /// Cholesky factor scratch.
    l: DMatrix<f64>,
    zeros: Vec<f64>,
    unit: Vec<f64>,
}

impl Dynamics {
    /// Workspace for `chain`'s structure.
    pub fn new(chain: &SerialChain) -> Self {
        let n = chain.dof();
        Dynamics {
            n,
            work: Work::new(n),
            m: DMatrix::zeros(n, n),
            c: DMatrix::zeros(n, n),
            g: DVector::zeros(n),
            tau: DVector::zeros(n),
            y: DMatrix::zeros(n, 12 * n),
            yts: DVector::zeros(12 * n),
            qdd: DVector::zeros(n),
            l: DMatrix::zeros(n, n),
            zeros: vec![0.0; n],
            unit: vec![0.0; n],
        }
    }

    /// Takes over the sines and cosines of a [`Kinematics`] just updated at the q the next
    /// call will use, and its joint rotations where its joint geometry is this workspace's
    /// (cached by an earlier call), so that call does not compute them again. An angle or a
    /// geometry that differs is still computed: the result never depends on this.
    #[inline(always)]
    pub fn share_joints(&mut self, kin: &Kinematics) {
        self.work.trig.copy_from(kin.trig());
        // and the joint rotations, where the geometry is the one cached here (the same
        // formula, so the same bits; a joint whose angle differs is recomputed)
        let wk = &mut self.work;
        if kin.dof() != self.n {
            return;
        }
        let known = wk
            .matched
            .as_ref()
            .is_some_and(|g| Arc::ptr_eq(g, kin.geometry()));
        if !known {
            if !(0..self.n).all(|i| *kin.local(i).2 == wk.cache[i].key) {
                return;
            }
            wk.matched = Some(Arc::clone(kin.geometry()));
        }
        for i in 0..self.n {
            let (r, at, _) = kin.local(i);
            if at.is_some() {
                wk.rot[i] = *r;
                wk.rot_at[i] = at;
            }
        }
    }

    /// Number of joints of the workspace.
    pub fn dof(&self) -> usize {
        self.n
    }

    #[inline(always)]
    fn check(&self, chain: &SerialChain, vs: &[&[f64]]) {
        assert_eq!(
            chain.dof(),
            self.n,
            "chain has {} joints, workspace {}",
            chain.dof(),
            self.n
        );
        for v in vs {
            assert_eq!(
                v.len(),
                self.n,
                "state vector of length {} for {} joints",
                v.len(),
                self.n
            );
        }
    }

    /// The composite rigid body algorithm into `self.m` (with armature). The composite
    /// inertias are kept as (mass, first moment, rotational inertia about the frame origin)
    /// and moved to the parent by `h' = R h + m p`,
    /// `J' = R J R^T - m [p]x^2 - [p]x [R h]x - [R h]x [p]x`, summed as the symmetric
    /// `R J R^T + m (|p|^2 1 - p p^T) + 2 (p . R h) 1 - (R h p^T + p (R h)^T)` (six entries).
    fn crba(&mut self, chain: &SerialChain, q: &[f64]) {
        let n = self.n;
        let wk = &mut self.work;
        wk.set_q(chain, q);
        for (ic, l) in wk.ic.iter_mut().zip(&chain.links) {
            let p = &l.0;
            *ic = (
                p[0],
                V3::new(p[1], p[2], p[3]),
                [p[4], p[5], p[6], p[7], p[8], p[9]],
            );
        }
        let ms = self.m.as_mut_slice();
        for i in (0..n).rev() {
            // column i: F_i = Ic_i S_i = [J s; s x h]; the columns i.. (in wk.f) are in frame i,
            // row i of the upper triangle is S_i^T F_k (k >= i), then every column moves to the
            // parent's frame at once (independent columns, not one column's chain of products;
            // each column meets the same products in the same order, so the same bits). The
            // lower triangle is mirrored below.
            let s = wk.axis[i];
            let (m, h, j6) = wk.ic[i];
            let [xx, xy, yy, xz, yz, zz] = j6;
            if wk.cache[i].z {
                // s = z: J s, s x h and s . f are a column and components (the products with
                // the zeros and the one give these values)
                let js = V3::new(xz, yz, zz);
                wk.f[i] = (js, V3::new(-h.y, h.x, 0.0));
                ms[i * n + i] = js.z + chain.joints[i].armature;
                for k in i + 1..n {
                    ms[k * n + i] = wk.f[k].0.z;
                }
            } else {
                let js = V3::new(
                    xx * s.x + xy * s.y + xz * s.z,
                    xy * s.x + yy * s.y + yz * s.z,
                    xz * s.x + yz * s.y + zz * s.z,
                );
                wk.f[i] = (js, s.cross(&h));
                ms[i * n + i] = s.dot(&js) + chain.joints[i].armature;
                for k in i + 1..n {
                    ms[k * n + i] = s.dot(&wk.f[k].0);
                }
            }
            if i > 0 {
                let (r, pv) = (wk.rot[i], wk.pos[i]);
                for f in &mut wk.f[i..n] {
                    // X_i^T f (`Work::force_out`)
                    let rf = r * f.1;
                    *f = (r * f.0 + pv.cross(&rf), rf);
                }
                let rh = r * h;
                // -m [p]x^2 - [p]x [g]x - [g]x [p]x = m (|p|^2 1 - p p') + 2 (p.g) 1 - (g p' + p g')
                // with g = R h: a symmetric sum, added to the symmetric R J R^T entry by entry
                let jm = Matrix3::new(xx, xy, xz, xy, yy, yz, xz, yz, zz);
                let jr = congruence_sym(&r, &jm);
                let diag = m * pv.norm_squared() + 2.0 * pv.dot(&rh);
                let e = |a: usize, b: usize| {
                    let d = if a == b { diag } else { 0.0 };
                    jr[(a, b)] + d - (m * pv[a] * pv[b] + (rh[a] * pv[b] + pv[a] * rh[b]))
                };
                let add = [e(0, 0), e(0, 1), e(1, 1), e(0, 2), e(1, 2), e(2, 2)];
                let parent = &mut wk.ic[i - 1];
                parent.0 += m;
                parent.1 += rh + m * pv;
                for (p, a) in parent.2.iter_mut().zip(add) {
                    *p += a;
                }
            }
        }
        for i in 0..n {
            for j in i + 1..n {
                ms[i * n + j] = ms[j * n + i];
            }
        }
    }

    /// M(q) incl. armature on the diagonal (n x n).
    pub fn mass_matrix(&mut self, chain: &SerialChain, q: &[f64]) -> &DMatrix<f64> {
        self.check(chain, &[q]);
        self.crba(chain, q);
        &self.m
    }

    /// Christoffel-consistent C(q, qd): `Mdot - 2C` is skew-symmetric and `C(q, qd) qd` is
    /// the Coriolis and centrifugal torque. Computed column by column (`n` velocity-only
    /// passes with `v = e_j`).
    pub fn coriolis_matrix(&mut self, chain: &SerialChain, q: &[f64], qd: &[f64]) -> &DMatrix<f64> {
        self.check(chain, &[q, qd]);
        self.work.set_q(chain, q);
        for j in 0..self.n {
            self.unit.fill(0.0);
            self.unit[j] = 1.0;
            self.work.rnea(chain, qd, &self.unit, &self.zeros, false);
            for k in 0..self.n {
                self.c[(k, j)] = self.work.tau[k];
            }
        }
        &self.c
    }

    /// Gravity torque g(q).
    pub fn gravity(&mut self, chain: &SerialChain, q: &[f64]) -> &DVector<f64> {
        self.check(chain, &[q]);
        self.work.set_q(chain, q);
        self.work
            .rnea(chain, &self.zeros, &self.zeros, &self.zeros, true);
        self.g.as_mut_slice().copy_from_slice(&self.work.tau);
        &self.g
    }

    /// Slotine–Li torque `M(q) a + C(q, qd) v + g(q) + F v` (`F = diag(friction)`), by one
    /// recursive Newton–Euler pass (Niemeyer–Slotine form), O(n), no allocation.
    pub fn slotine_li(
        &mut self,
        chain: &SerialChain,
        q: &[f64],
        qd: &[f64],
        v: &[f64],
        a: &[f64],
    ) -> &DVector<f64> {
        self.check(chain, &[q, qd, v, a]);
        self.work.set_q(chain, q);
        self.work.rnea(chain, qd, v, a, true);
        for (i, j) in chain.joints.iter().enumerate() {
            self.tau[i] = self.work.tau[i] + j.armature * a[i] + j.friction * v[i];
        }
        &self.tau
    }

    /// The regressor `Y_d(q, qd, v, a)`, `n x 12n`, with columns
    /// `[link 0 (10 params), ..., link n-1 (10 params), armature 0..n-1, friction 0..n-1]`,
    /// such that `Y_d * chain.parameters() == slotine_li(...)`. Reads only the chain's joint
    /// origins, axes and gravity, never its inertials. One recursive pass, no allocation.
    pub fn regressor(
        &mut self,
        chain: &SerialChain,
        q: &[f64],
        qd: &[f64],
        v: &[f64],
        a: &[f64],
    ) -> &DMatrix<f64> {
        self.check(chain, &[q, qd, v, a]);
        self.forward_at(chain, q, qd, v, a);
        let n = self.n;
        let wk = &mut self.work;
        let y = &mut self.y;
        y.as_mut_slice().fill(0.0);
        for i in 0..n {
            // body Jacobian of link i: the ancestors' axes carried into frame i
            for j in 0..i {
                wk.jac[j] = wk.motion_in(i, wk.jac[j]);
            }
            wk.jac[i] = (wk.axis[i], V3::zeros());
            // F_i, the body wrench per parameter, as the matrices that map a joint axis
            // (s_a; s_l) in frame i to the row block S^T F_i (see the module docs):
            // mass: s_l . gamma; first moments: gamma x s_a + L^T s_l; rotational inertia: G s_a.
            let om = wk.om[i];
            let wa = wk.w[i].0;
            let beta_a = wk.alpha[i].0 + 0.5 * om.cross(&wa);
            let gamma = wk.alpha[i].1 + om.cross(&wk.w[i].1);
            let gx = gamma.cross_matrix();
            let sym = 0.5 * (om * wa.transpose() + wa * om.transpose());
            let lt = sym - beta_a.cross_matrix() - Matrix3::from_diagonal_element(om.dot(&wa));
            let wo = om.cross_matrix();
            let ww = wa.cross_matrix();
            let mut g = SMatrix::<f64, 6, 3>::zeros();
            for (k, &(r, c)) in INERTIA_PAIRS.iter().enumerate() {
                let row = if r == c {
                    let mut e = RowVector3::zeros();
                    e[r] = beta_a[r];
                    e - 0.5 * (wa[r] * wo.row(r) + om[r] * ww.row(r))
                } else {
                    let mut e = RowVector3::zeros();
                    e[r] = beta_a[c];
                    e[c] = beta_a[r];
                    e - 0.5
                        * (wa[r] * wo.row(c)
                            + wa[c] * wo.row(r)
                            + om[r] * ww.row(c)
                            + om[c] * ww.row(r))
                };
                g.set_row(k, &row);
            }
            let col = N_LINK_PARAMS * i;
            for j in 0..=i {
                let (sa, sl) = wk.jac[j];
                y[(j, col)] = sl.dot(&gamma);
                let h = gx * sa + lt * sl;
                y[(j, col + 1)] = h.x;
                y[(j, col + 2)] = h.y;
                y[(j, col + 3)] = h.z;
                let e = g * sa;
                for k in 0..6 {
                    y[(j, col + 4 + k)] = e[k];
                }
            }
        }
        for j in 0..n {
            y[(j, 10 * n + j)] = a[j];
            y[(j, 11 * n + j)] = v[j];
        }
        &self.y
    }

    /// `regressor(q, qd, v, a) * theta` for any `theta` of length `12 n` (in the regressor's
    /// column order; not necessarily physical, e.g. a controller's estimate), without building
    /// the regressor: one recursive Newton–Euler pass (as [`Self::slotine_li`]) with link `i`'s
    /// spatial inertia built from `theta[10 i..10 i + 10]`, plus `theta[10 n + j] a_j`
    /// (armature) and `theta[11 n + j] v_j` (viscous friction). O(n), no allocation. Reads only
    /// the chain's joint origins, axes and gravity. Returns a buffer shared with
    /// [`Self::slotine_li`].
    ///
    /// # Panics
    /// If `theta.len() != 12 n` (and as the other methods).
    pub fn regressor_mul(
        &mut self,
        chain: &SerialChain,
        q: &[f64],
        qd: &[f64],
        v: &[f64],
        a: &[f64],
        theta: &[f64],
    ) -> &DVector<f64> {
        self.check(chain, &[q, qd, v, a]);
        self.check_theta(theta);
        self.forward_at(chain, q, qd, v, a);
        self.mul_after_forward(v, a, theta);
        &self.tau
    }

    /// `regressor(q, qd, v, a)^T * s` (length `12 n`) without building the regressor, in
    /// O(n): with `sigma_i = J_i s` (the body twist of link `i` at joint velocity `s`),
    /// block `i` is `F_i^T sigma_i` (`F_i`, 6 x 10, the per-parameter body wrench of link `i`),
    /// then the armature entries `a_j s_j` and the friction entries `v_j s_j`. No allocation.
    /// Reads only the chain's joint origins, axes and gravity.
    pub fn regressor_tr_mul(
        &mut self,
        chain: &SerialChain,
        q: &[f64],
        qd: &[f64],
        v: &[f64],
        a: &[f64],
        s: &[f64],
    ) -> &DVector<f64> {
        self.check(chain, &[q, qd, v, a, s]);
        self.forward_at(chain, q, qd, v, a);
        self.tr_mul_after_forward(v, a, s);
        &self.yts
    }

    /// Panics unless `theta` has the regressor's `12 n` entries.
    #[inline(always)]
    fn check_theta(&self, theta: &[f64]) {
        let n = self.n;
        assert_eq!(
            theta.len(),
            12 * n,
            "parameter vector of length {} for {} joints (expected {})",
            theta.len(),
            n,
            12 * n
        );
    }

    /// The joint transforms at q and the forward pass of velocities and reference
    /// accelerations (with gravity) that the regressor and its products start from.
    #[inline(always)]
    fn forward_at(&mut self, chain: &SerialChain, q: &[f64], qd: &[f64], v: &[f64], a: &[f64]) {
        self.work.set_q(chain, q);
        self.work.forward(chain, qd, v, a, true);
    }

    /// `Y theta` into `self.tau`, after [`Self::forward_at`] at the same state.
    #[inline(always)]
    fn mul_after_forward(&mut self, v: &[f64], a: &[f64], theta: &[f64]) {
        let n = self.n;
        let links = &theta[..N_LINK_PARAMS * n];
        self.work.wrenches_with(|i| {
            <&[f64; N_LINK_PARAMS]>::try_from(&links[N_LINK_PARAMS * i..N_LINK_PARAMS * (i + 1)])
                .expect("10 parameters per link")
        });
        let (arm, fric) = theta[N_LINK_PARAMS * n..].split_at(n);
        let tau = self.tau.as_mut_slice();
        for i in 0..n {
            tau[i] = self.work.tau[i] + arm[i] * a[i] + fric[i] * v[i];
        }
    }

    /// `Y' s` into `self.yts`, after [`Self::forward_at`] at the same state.
    #[inline(always)]
    fn tr_mul_after_forward(&mut self, v: &[f64], a: &[f64], s: &[f64]) {
        let n = self.n;
        let wk = &self.work;
        let out = self.yts.as_mut_slice();
        let mut sigma = (V3::zeros(), V3::zeros());
        for (i, &si) in s.iter().enumerate() {
            let x = wk.motion_in(i, sigma);
            sigma = (x.0 + wk.axis[i] * si, x.1);
            let (sa, sl) = sigma;
            let om = wk.om[i];
            let (wa, wl) = wk.w[i];
            let beta_a = wk.alpha[i].0 + 0.5 * om.cross(&wa);
            let gamma = wk.alpha[i].1 + om.cross(&wl);
            // sigma^T f with f = I(pi) alpha + C_b(nu, pi) w, coefficient by coefficient
            // (the moment and force of Work::rnea_with)
            let gh =
                gamma.cross(&sa) + sl.cross(&beta_a) + 0.5 * (sl.dot(&wa) * om + sl.dot(&om) * wa)
                    - om.dot(&wa) * sl;
            // J terms: sa^T J beta + 1/2 (sa x om)^T J wa + 1/2 (sa x wa)^T J om
            let x1 = 0.5 * sa.cross(&om);
            let x2 = 0.5 * sa.cross(&wa);
            let col = N_LINK_PARAMS * i;
            out[col] = sl.dot(&gamma);
            out[col + 1] = gh.x;
            out[col + 2] = gh.y;
            out[col + 3] = gh.z;
            for (k, &(r, c)) in INERTIA_PAIRS.iter().enumerate() {
                out[col + 4 + k] = if r == c {
                    sa[r] * beta_a[r] + x1[r] * wa[r] + x2[r] * om[r]
                } else {
                    sa[r] * beta_a[c]
                        + sa[c] * beta_a[r]
                        + x1[r] * wa[c]
                        + x1[c] * wa[r]
                        + x2[r] * om[c]
                        + x2[c] * om[r]
                };
            }
        }
        for j in 0..n {
            out[10 * n + j] = a[j] * s[j];
            out[11 * n + j] = v[j] * s[j];
        }
    }

    /// [`Self::regressor_mul`] and [`Self::regressor_tr_mul`] at the same state, sharing the
    /// joint transforms and the forward pass: `(Y theta, Y' s)`. No allocation.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    pub fn regressor_mul_and_tr_mul(
        &mut self,
        chain: &SerialChain,
        q: &[f64],
        qd: &[f64],
        v: &[f64],
        a: &[f64],
        theta: &[f64],
        s: &[f64],
    ) -> (&DVector<f64>, &DVector<f64>) {
        self.check(chain, &[q, qd, v, a, s]);
        self.check_theta(theta);
        self.forward_at(chain, q, qd, v, a);
        self.mul_after_forward(v, a, theta);
        self.tr_mul_after_forward(v, a, s);
        (&self.tau, &self.yts)
    }

    /// `qdd = M^-1 (u - C qd - g - F qd)` (the plant) by the articulated-body algorithm
    /// (Featherstone), O(n), in body frames: joint `i`'s articulated inertia
    /// `D_i = S_i^T I^A_i S_i + armature_i`, joint force `u_i - friction_i qd_i`, gravity as
    /// the base acceleration `[0; -gravity]`. The same qdd as [`Self::forward_dynamics_crba`]
    /// (the Coriolis forces are the true ones, `= C(q, qd) qd` of the Christoffel form).
    /// `Err(Cause::InertiaNotPositive)` if M(q) is not (numerically) positive definite: some
    /// `D_i <= n eps (tr A_i + armature_i)` (`A_i` the rotational block of `I^A_i`, an upper
    /// bound of `D_i`), or NaN. No allocation.
    #[inline(always)]
    pub fn forward_dynamics(
        &mut self,
        chain: &SerialChain,
        q: &[f64],
        qd: &[f64],
        u: &[f64],
    ) -> Result<&DVector<f64>, Cause> {
        self.check(chain, &[q, qd, u]);
        let n = self.n;
        let wk = &mut self.work;
        wk.set_q(chain, q);
        // pass 1: velocities, velocity-product accelerations, rigid inertias and bias forces
        let mut nu_p = (V3::zeros(), V3::zeros());
        for (i, &qdi) in qd.iter().enumerate() {
            let s = wk.axis[i];
            let sq = s * qdi;
            let xv = wk.motion_in(i, nu_p);
            let (om, vl) = (xv.0 + sq, xv.1);
            nu_p = (om, vl);
            wk.cor[i] = (xv.0.cross(&sq), xv.1.cross(&sq));
            let p = &chain.links[i].0;
            let m = p[0];
            let h = V3::new(p[1], p[2], p[3]);
            let jm = Matrix3::new(p[4], p[5], p[7], p[5], p[6], p[8], p[7], p[8], p[9]);
            // I nu = (J om + h x v; m v - h x om), bias nu x* (I nu)
            let mo = jm * om + h.cross(&vl);
            let fo = m * vl - h.cross(&om);
            wk.f[i] = (om.cross(&mo) + vl.cross(&fo), om.cross(&fo));
        }
        // pass 2: articulated inertias `[A B; B^T C]` (6x6 symmetric, about link i's origin,
        // in link i's frame) and bias forces, leaf to root; the child's contribution (in the
        // parent's frame) is carried to the next iteration
        let tiny_rel = n as f64 * f64::EPSILON;
        let mut carry = (Matrix3::zeros(), Matrix3::zeros(), Matrix3::zeros());
        let mut carry_f = (V3::zeros(), V3::zeros());
        for i in (0..n).rev() {
            let s = wk.axis[i];
            let p = &chain.links[i].0;
            let am = carry.0 + Matrix3::new(p[4], p[5], p[7], p[5], p[6], p[8], p[7], p[8], p[9]);
            let bm = carry.1 + V3::new(p[1], p[2], p[3]).cross_matrix();
            let mut cm = carry.2;
            for k in 0..3 {
                cm[(k, k)] += p[0];
            }
            let ua = am * s;
            let ul = bm.tr_mul(&s);
            let arm = chain.joints[i].armature;
            let d = s.dot(&ua) + arm;
            let tiny = tiny_rel * (am.trace() + arm);
            if d.is_nan() || d <= tiny {
                return Err(Cause::InertiaNotPositive);
            }
            let pa = add(wk.f[i], carry_f);
            let uj = u[i] - chain.joints[i].friction * qd[i] - s.dot(&pa.0);
            let dinv = 1.0 / d;
            wk.uvec[i] = (ua, ul);
            wk.dd[i] = dinv;
            wk.uj[i] = uj;
            if i > 0 {
                let uas = ua * dinv;
                let a2 = am - uas * ua.transpose();
                let b2 = bm - uas * ul.transpose();
                let c2 = cm - (ul * dinv) * ul.transpose();
                let (ca, cl) = wk.cor[i];
                let k = uj * dinv;
                let pa2 = (
                    pa.0 + a2 * ca + b2 * cl + ua * k,
                    pa.1 + b2.tr_mul(&ca) + c2 * cl + ul * k,
                );
                // X^T I X: rotate into the parent's axes, then shift the origin by p
                // (P = [p]x): A' = R A R^T + P B_r^T - B' P, B' = B_r + P C_r, C' = R C R^T
                let r = wk.rot[i];
                let p = wk.pos[i];
                let ar = congruence_sym(&r, &a2);
                let br = r * b2 * r.transpose();
                let cr = congruence_sym(&r, &c2);
                let bn = br + cross_cols(&p, &cr);
                let an = ar
                    + cross_cols(&p, &br.transpose())
                    + cross_cols(&p, &bn.transpose()).transpose();
                carry = (an, bn, cr);
                carry_f = wk.force_out(i, pa2);
            }
        }
        // pass 3: accelerations, root to leaf
        let mut acc = (V3::zeros(), -chain.gravity);
        for i in 0..n {
            let x = wk.motion_in(i, acc);
            let ap = add(x, wk.cor[i]);
            let (ua, ul) = wk.uvec[i];
            let qdd = (wk.uj[i] - ua.dot(&ap.0) - ul.dot(&ap.1)) * wk.dd[i];
            self.qdd.as_mut_slice()[i] = qdd;
            acc = (ap.0 + wk.axis[i] * qdd, ap.1);
        }
        Ok(&self.qdd)
    }

    /// `qdd = M^-1 (u - C qd - g - F qd)` (the plant), by the composite rigid body algorithm,
    /// a bias Newton–Euler pass and an in-place Cholesky factorisation (the reference for
    /// [`Self::forward_dynamics`], O(n^3)).
    /// `Err(Cause::InertiaNotPositive)` if M(q) is not (numerically) positive definite: a
    /// pivot `<= n eps max_k M_kk` (or NaN).
    pub fn forward_dynamics_crba(
        &mut self,
        chain: &SerialChain,
        q: &[f64],
        qd: &[f64],
        u: &[f64],
    ) -> Result<&DVector<f64>, Cause> {
        self.check(chain, &[q, qd, u]);
        let n = self.n;
        self.crba(chain, q);
        self.work.rnea(chain, qd, qd, &self.zeros, true);
        for i in 0..n {
            self.qdd[i] = u[i] - self.work.tau[i] - chain.joints[i].friction * qd[i];
        }
        // Cholesky M = L L^T in the lower triangle of l
        // (numerically: a pivot below n eps max_k M_kk counts as a failure)
        let l = &mut self.l;
        l.copy_from(&self.m);
        let mut max_diag: f64 = 0.0;
        for j in 0..n {
            max_diag = max_diag.max(l[(j, j)]);
        }
        let tiny = n as f64 * f64::EPSILON * max_diag;
        for j in 0..n {
            let mut d = l[(j, j)];
            for k in 0..j {
                d -= l[(j, k)] * l[(j, k)];
            }
            if d.is_nan() || d <= tiny {
                return Err(Cause::InertiaNotPositive);
            }
            let d = d.sqrt();
            l[(j, j)] = d;
            for i in j + 1..n {
                let mut s = l[(i, j)];
                for k in 0..j {
                    s -= l[(i, k)] * l[(j, k)];
                }
                l[(i, j)] = s / d;
            }
        }
        // L y = b, then L^T x = y, in place in qdd
        let x = &mut self.qdd;
        for i in 0..n {
            let mut s = x[i];
            for k in 0..i {
                s -= l[(i, k)] * x[k];
            }
            x[i] = s / l[(i, i)];
        }
        for i in (0..n).rev() {
            let mut s = x[i];
            for k in i + 1..n {
                s -= l[(k, i)] * x[k];
            }
            x[i] = s / l[(i, i)];
        }
        Ok(&self.qdd)
    }
}

#[cfg(test)]
mod tests {
    //! What [`Dynamics::share_joints`] takes over (its private state): the results are the same
    //! bits either way (tests/core/chain.rs and `shared_joints_never_change_the_dynamics`), so
    //! only the workspace shows whether a fitting rotation was taken and a foreign one refused.
    use super::*;
    use crate::models::robot::chain::presets;
    use nalgebra::UnitQuaternion;

    fn taken(d: &Dynamics, kin: &Kinematics) -> Vec<bool> {
        (0..d.n)
            .map(|i| {
                let (r, at, _) = kin.local(i);
                d.work.rot_at[i] == at && d.work.rot[i] == *r
            })
            .collect()
    }

    #[test]
    fn share_joints_takes_the_rotations_of_the_same_geometry_only() {
        let (chain, _) = presets::ur5();
        let n = chain.dof();
        let q = [0.1, -1.0, 1.2, -0.5, 0.7, 0.3];
        let fresh = || {
            let mut d = Dynamics::new(&chain);
            d.gravity(&chain, &[0.0; 6]); // fills its geometry cache
            d
        };
        // the same geometry: every rotation and its angle taken, the geometry remembered
        let mut kin = Kinematics::new(&chain);
        kin.update(&q);
        let mut d = fresh();
        assert!(d.work.matched.is_none());
        d.share_joints(&kin);
        assert_eq!(taken(&d, &kin), vec![true; n]);
        assert!(d
            .work
            .matched
            .as_ref()
            .is_some_and(|g| Arc::ptr_eq(g, kin.geometry())));
        // another geometry: nothing taken, nothing remembered
        let refuses = |geometry: &SerialChain| {
            let mut kin = Kinematics::new(geometry);
            kin.update(&q);
            let mut d = fresh();
            d.share_joints(&kin);
            assert_eq!(taken(&d, &kin), vec![false; n]);
            assert!(d.work.matched.is_none());
        };
        let turned = |j: &mut crate::models::robot::chain::Joint| {
            j.origin.rotation =
                UnitQuaternion::from_euler_angles(0.1, 0.0, 0.0) * j.origin.rotation;
        };
        // every joint's origin rotated
        let mut other = chain.clone();
        other.joints.iter_mut().for_each(turned);
        refuses(&other);
        // one joint of another geometry is enough to take nothing
        let mut one = chain.clone();
        turned(&mut one.joints[3]);
        refuses(&one);
        // a chain of other joints: nothing taken, no panic
        let (puma, _) = presets::puma560();
        let short = SerialChain {
            joints: puma.joints[..4].to_vec(),
            links: puma.links[..4].to_vec(),
            gravity: puma.gravity,
        };
        let mut kin_short = Kinematics::new(&short);
        kin_short.update(&[0.1, 0.2, 0.3, 0.4]);
        let mut d = fresh();
        let before = d.work.rot.clone();
        d.share_joints(&kin_short);
        assert_eq!(d.work.rot, before);
        assert!(d.work.matched.is_none());
    }
}
