//! The true chain's side: M(q) by the composite rigid body algorithm, C(q, qd), g(q) and the
//! forward dynamics the plant integrates.

use nalgebra::{DMatrix, DVector, Matrix3};

use super::work::{add, congruence_sym, cross_cols, force_by, motion_by, V3};
use super::Dynamics;
use super::SerialChain;
use crate::algebra::error::Cause;

impl Dynamics {
    /// The composite rigid body algorithm into `self.m` (with armature). The composite
    /// inertias are kept as (mass, first moment, rotational inertia about the frame origin)
    /// and moved to the parent by `h' = R h + m p`,
    /// `J' = R J R^T - m [p]x^2 - [p]x [R h]x - [R h]x [p]x`, summed as the symmetric
    /// `R J R^T + m (|p|^2 1 - p p^T) + 2 (p . R h) 1 - (R h p^T + p (R h)^T)` (six entries).
    pub(super) fn crba(&mut self, chain: &SerialChain, q: &[f64]) {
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
                    // X_i^T f (`force_by`)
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
        // the arrays cut to n up front: the loops index them without bounds checks
        let (rot, pos, axis) = (&wk.rot[..n], &wk.pos[..n], &wk.axis[..n]);
        let (links, joints) = (&chain.links[..n], &chain.joints[..n]);
        let (cor, f) = (&mut wk.cor[..n], &mut wk.f[..n]);
        let (uvec, dd, ujs) = (&mut wk.uvec[..n], &mut wk.dd[..n], &mut wk.uj[..n]);
        let (qd, u) = (&qd[..n], &u[..n]);
        // pass 1: velocities, velocity-product accelerations, rigid inertias and bias forces
        let mut nu_p = (V3::zeros(), V3::zeros());
        for (i, &qdi) in qd.iter().enumerate() {
            let s = axis[i];
            let sq = s * qdi;
            let xv = motion_by(&rot[i], &pos[i], nu_p);
            let (om, vl) = (xv.0 + sq, xv.1);
            nu_p = (om, vl);
            cor[i] = (xv.0.cross(&sq), xv.1.cross(&sq));
            let p = &links[i].0;
            let m = p[0];
            let h = V3::new(p[1], p[2], p[3]);
            let jm = Matrix3::new(p[4], p[5], p[7], p[5], p[6], p[8], p[7], p[8], p[9]);
            // I nu = (J om + h x v; m v - h x om), bias nu x* (I nu)
            let mo = jm * om + h.cross(&vl);
            let fo = m * vl - h.cross(&om);
            f[i] = (om.cross(&mo) + vl.cross(&fo), om.cross(&fo));
        }
        // pass 2: articulated inertias `[A B; B^T C]` (6x6 symmetric, about link i's origin,
        // in link i's frame) and bias forces, leaf to root; the child's contribution (in the
        // parent's frame) is carried to the next iteration
        let tiny_rel = n as f64 * f64::EPSILON;
        let mut carry = (Matrix3::zeros(), Matrix3::zeros(), Matrix3::zeros());
        let mut carry_f = (V3::zeros(), V3::zeros());
        for i in (0..n).rev() {
            let s = axis[i];
            let p = &links[i].0;
            let am = carry.0 + Matrix3::new(p[4], p[5], p[7], p[5], p[6], p[8], p[7], p[8], p[9]);
            let bm = carry.1 + V3::new(p[1], p[2], p[3]).cross_matrix();
            let mut cm = carry.2;
            for k in 0..3 {
                cm[(k, k)] += p[0];
            }
            let ua = am * s;
            let ul = bm.tr_mul(&s);
            let arm = joints[i].armature;
            let d = s.dot(&ua) + arm;
            let tiny = tiny_rel * (am.trace() + arm);
            if d.is_nan() || d <= tiny {
                return Err(Cause::InertiaNotPositive);
            }
            let pa = add(f[i], carry_f);
            let uj = u[i] - joints[i].friction * qd[i] - s.dot(&pa.0);
            let dinv = 1.0 / d;
            uvec[i] = (ua, ul);
            dd[i] = dinv;
            ujs[i] = uj;
            if i > 0 {
                let uas = ua * dinv;
                let a2 = am - uas * ua.transpose();
                let b2 = bm - uas * ul.transpose();
                let c2 = cm - (ul * dinv) * ul.transpose();
                let (ca, cl) = cor[i];
                let k = uj * dinv;
                let pa2 = (
                    pa.0 + a2 * ca + b2 * cl + ua * k,
                    pa.1 + b2.tr_mul(&ca) + c2 * cl + ul * k,
                );
                // X^T I X: rotate into the parent's axes, then shift the origin by p
                // (P = [p]x): A' = R A R^T + P B_r^T - B' P, B' = B_r + P C_r, C' = R C R^T
                let r = rot[i];
                let p = pos[i];
                let ar = congruence_sym(&r, &a2);
                let br = r * b2 * r.transpose();
                let cr = congruence_sym(&r, &c2);
                let bn = br + cross_cols(&p, &cr);
                let an = ar
                    + cross_cols(&p, &br.transpose())
                    + cross_cols(&p, &bn.transpose()).transpose();
                carry = (an, bn, cr);
                carry_f = force_by(&rot[i], &pos[i], pa2);
            }
        }
        // pass 3: accelerations, root to leaf
        let qdd_out = &mut self.qdd.as_mut_slice()[..n];
        let mut acc = (V3::zeros(), -chain.gravity);
        for i in 0..n {
            let x = motion_by(&rot[i], &pos[i], acc);
            let ap = add(x, cor[i]);
            let (ua, ul) = uvec[i];
            let qdd = (ujs[i] - ua.dot(&ap.0) - ul.dot(&ap.1)) * dd[i];
            qdd_out[i] = qdd;
            acc = (ap.0 + axis[i] * qdd, ap.1);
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
