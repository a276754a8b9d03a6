//! The Lyapunov function (26)/(46) of a simulated run, from the known truth (simulation only;
//! the controller never sees it):
//! `V = 1/2 s'Ms + 1/2 dth_d' L_d^-1 dth_d + 1/2 dth_k' L_k^-1 dth_k + 1/2 dth_z' L_z^-1 dth_z
//!      + 1/2 dx' (K_p + alpha K_v) dx`, with `dth = true - estimate`. One function for every
//! scenario and loop.

use nalgebra::DMatrix;

use crate::control::tracker::{Gains, MultiEstimates, Ramp};

/// V (26)/(46) for one run: the true parameters in the controller's parameterisation and the
/// inverted gains.
#[derive(Debug, Clone, PartialEq)]
pub struct Lyapunov {
    truth_d: Vec<f64>,
    truth_k: Vec<f64>,
    truth_z: Vec<f64>,
    l_d_inv: DMatrix<f64>,
    l_k_inv: DMatrix<f64>,
    l_z_inv: DMatrix<f64>,
    kp_alpha_kv: DMatrix<f64>,
    /// The schedule of L_k, L_z: V uses `L(t)^-1 = L^-1 / rho(t)`.
    ramp: Ramp,
    /// Whether each of the four is diagonal (then its form costs one product per entry).
    diagonal: [bool; 4],
}

fn spd_inverse(m: &DMatrix<f64>) -> DMatrix<f64> {
    // gains are validated SPD before this is called
    m.clone()
        .cholesky()
        .map(|c| c.inverse())
        .unwrap_or_else(|| DMatrix::zeros(m.nrows(), m.ncols()))
}

fn is_diagonal(m: &DMatrix<f64>) -> bool {
    m.iter()
        .enumerate()
        .all(|(k, v)| k % (m.nrows() + 1) == 0 || *v == 0.0)
}

/// `f' A f` for a square `A` (column-major) and `f(i)`, skipping zero entries of f; one product
/// per entry when `A` is diagonal.
#[inline]
fn quad(a: &DMatrix<f64>, diagonal: bool, f: impl Fn(usize) -> f64) -> f64 {
    let dim = a.nrows();
    let mut acc = 0.0;
    if diagonal {
        for i in 0..dim {
            let fi = f(i);
            acc += fi * a[(i, i)] * fi;
        }
        return acc;
    }
    for i in 0..dim {
        let fi = f(i);
        if fi == 0.0 {
            continue;
        }
        for j in 0..dim {
            acc += fi * a[(i, j)] * f(j);
        }
    }
    acc
}

impl Lyapunov {
    /// For a tracker's gains and the truth `(theta_d, theta_k, theta_z)`.
    pub fn new(gains: &Gains, theta_d: &[f64], theta_k: &[f64], theta_z: &[f64]) -> Self {
        let (l_d_inv, l_k_inv, l_z_inv) = (
            spd_inverse(&gains.l_d),
            spd_inverse(&gains.l_k),
            spd_inverse(&gains.l_z),
        );
        let kp_alpha_kv = &gains.kp + &gains.kv * gains.alpha;
        let diagonal = [
            is_diagonal(&l_d_inv),
            is_diagonal(&l_k_inv),
            is_diagonal(&l_z_inv),
            is_diagonal(&kp_alpha_kv),
        ];
        Lyapunov {
            truth_d: theta_d.to_vec(),
            truth_k: theta_k.to_vec(),
            truth_z: theta_z.to_vec(),
            l_d_inv,
            l_k_inv,
            l_z_inv,
            kp_alpha_kv,
            ramp: gains.ramp,
            diagonal,
        }
    }

    /// The truth `(theta_d, theta_k, theta_z)`.
    pub fn truth(&self) -> (&[f64], &[f64], &[f64]) {
        (&self.truth_d, &self.truth_k, &self.truth_z)
    }

    /// V at time `t` from the plant's M(q) (`n x n` column-major), the sliding vector s
    /// (15)/(37), the estimates and the image error `dx = x - x_d` (2m), all at that instant
    /// (with a [`Ramp`], L_k and L_z are those of `t`). Allocation-free.
    pub fn value(&self, t: f64, mq: &[f64], s: &[f64], est: &MultiEstimates, dx: &[f64]) -> f64 {
        let dg = self.diagonal;
        let kin = quad(&self.l_k_inv, dg[1], |i| self.truth_k[i] - est.theta_k[i])
            + quad(&self.l_z_inv, dg[2], |i| self.truth_z[i] - est.theta_z[i]);
        self.with_kinematic(t, mq, s, est, dx, kin)
    }

    /// V from the kinematic and depth estimates' term `kin` (`dth' L^-1 dth` over both, or in
    /// the composite adaptation's metric), in the order of (26)/(46).
    #[inline]
    fn with_kinematic(
        &self,
        t: f64,
        mq: &[f64],
        s: &[f64],
        est: &MultiEstimates,
        dx: &[f64],
        kin: f64,
    ) -> f64 {
        let n = s.len();
        let mut v = 0.0;
        for i in 0..n {
            if s[i] == 0.0 {
                continue;
            }
            for j in 0..n {
                v += s[i] * mq[j * n + i] * s[j];
            }
        }
        let dg = self.diagonal;
        v += quad(&self.l_d_inv, dg[0], |i| self.truth_d[i] - est.theta_d[i]);
        v += kin / self.ramp.at(t);
        v += quad(&self.kp_alpha_kv, dg[3], |i| dx[i]);
        0.5 * v
    }

    /// [`Self::value`] with the kinematic and depth terms in the metric `info` when given
    /// (`1/2 dth' info dth / rho(t)` over (theta_k, theta_z) stacked, `(n_k + n_z)^2`
    /// column-major: the composite adaptation's `P^-1`, [`crate::control::composite`]).
    pub fn value_in(
        &self,
        t: f64,
        mq: &[f64],
        s: &[f64],
        est: &MultiEstimates,
        dx: &[f64],
        info: Option<&[f64]>,
    ) -> f64 {
        let Some(p_inv) = info else {
            return self.value(t, mq, s, est, dx);
        };
        let nk = self.truth_k.len();
        let k = nk + self.truth_z.len();
        let dk = || self.truth_k.iter().zip(est.theta_k).map(|(a, b)| a - b);
        let dz = || self.truth_z.iter().zip(est.theta_z).map(|(a, b)| a - b);
        // dth' P^-1 dth column by column (contiguous; the columns' sums are independent)
        let mut kin = 0.0;
        // (k = 0: nothing uncertain on the kinematic and depth side, no term)
        for (col, dj) in p_inv.chunks_exact(k.max(1)).zip(dk().chain(dz())) {
            let (ck, cz) = col.split_at(nk);
            let mut acc = 0.0;
            for (p, di) in ck.iter().zip(dk()) {
                acc += p * di;
            }
            for (p, di) in cz.iter().zip(dz()) {
                acc += p * di;
            }
            kin += acc * dj;
        }
        self.with_kinematic(t, mq, s, est, dx, kin)
    }
}
