//! The controller's side: the Slotine–Li regressor Y_d (39) and its O(n) products
//! `Y_d theta_d`, `Y_d' s` by the recursive Newton–Euler recursion on the parameters.

use nalgebra::{DMatrix, DVector, Matrix3, RowVector3, SMatrix};

use super::work::{motion_by, INERTIA_PAIRS, V3};
use super::Dynamics;
use super::{SerialChain, N_LINK_PARAMS};

impl Dynamics {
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
    pub(super) fn check_theta(&self, theta: &[f64]) {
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
    pub(super) fn forward_at(
        &mut self,
        chain: &SerialChain,
        q: &[f64],
        qd: &[f64],
        v: &[f64],
        a: &[f64],
    ) {
        self.work.set_q(chain, q);
        self.work.forward(chain, qd, v, a, true);
    }

    /// `Y theta` into `self.tau`, after [`Self::forward_at`] at the same state.
    #[inline(always)]
    pub(super) fn mul_after_forward(&mut self, v: &[f64], a: &[f64], theta: &[f64]) {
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
    pub(super) fn tr_mul_after_forward(&mut self, v: &[f64], a: &[f64], s: &[f64]) {
        let n = self.n;
        let wk = &self.work;
        let out = &mut self.yts.as_mut_slice()[..12 * n];
        // the arrays cut to n up front: the loop indexes them without bounds checks
        let (rot, pos, axis) = (&wk.rot[..n], &wk.pos[..n], &wk.axis[..n]);
        let (oms, ws, alphas) = (&wk.om[..n], &wk.w[..n], &wk.alpha[..n]);
        let mut sigma = (V3::zeros(), V3::zeros());
        for (i, &si) in s[..n].iter().enumerate() {
            let x = motion_by(&rot[i], &pos[i], sigma);
            sigma = (x.0 + axis[i] * si, x.1);
            let (sa, sl) = sigma;
            let om = oms[i];
            let (wa, wl) = ws[i];
            let beta_a = alphas[i].0 + 0.5 * om.cross(&wa);
            let gamma = alphas[i].1 + om.cross(&wl);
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
        let (arm, fric) = out[10 * n..].split_at_mut(n);
        for j in 0..n {
            arm[j] = a[j] * s[j];
            fric[j] = v[j] * s[j];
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
}
