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

use nalgebra::{DMatrix, DVector};

use std::sync::Arc;

use super::{
    joint_key, joint_key_is, joint_rotation, Geometry, JointTrig, Kinematics, SerialChain,
    N_LINK_PARAMS,
};
use work::Work;

mod inertia;
mod regressor;
#[cfg(test)]
mod tests;
mod work;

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
        let (locals, ats) = kin.locals();
        let rots = wk.rot.iter_mut().zip(wk.rot_at.iter_mut());
        for ((rot, rot_at), (r, &at)) in rots.zip(locals.iter().zip(ats)).take(self.n) {
            if at.is_some() {
                *rot = *r;
                *rot_at = at;
            }
        }
    }

    /// Number of joints of the workspace.
    pub fn dof(&self) -> usize {
        self.n
    }

    #[inline(always)]
    pub(super) fn check(&self, chain: &SerialChain, vs: &[&[f64]]) {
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
}
