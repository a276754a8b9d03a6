//! The Lyapunov function (26)/(46) of a simulated run, from the known truth (simulation only;
//! the controller never sees it):
//! `V = 1/2 s'Ms + 1/2 dth_d' L_d^-1 dth_d + 1/2 dth_k' L_k^-1 dth_k + 1/2 dth_z' L_z^-1 dth_z
//!      + 1/2 dx' (K_p + alpha K_v) dx`, with `dth = true - estimate`. One function for every
//! scenario and loop.

use nalgebra::DMatrix;

use crate::tracker::{Gains, MultiEstimates};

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
}

fn spd_inverse(m: &DMatrix<f64>) -> DMatrix<f64> {
    // gains are validated SPD before this is called
    m.clone()
        .cholesky()
        .map(|c| c.inverse())
        .unwrap_or_else(|| DMatrix::zeros(m.nrows(), m.ncols()))
}

/// `f' A f` for a square `A` (column-major) and `f(i)`, skipping zero entries of f.
#[inline]
fn quad(a: &DMatrix<f64>, f: impl Fn(usize) -> f64) -> f64 {
    let dim = a.nrows();
    let mut acc = 0.0;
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
        Lyapunov {
            truth_d: theta_d.to_vec(),
            truth_k: theta_k.to_vec(),
            truth_z: theta_z.to_vec(),
            l_d_inv: spd_inverse(&gains.l_d),
            l_k_inv: spd_inverse(&gains.l_k),
            l_z_inv: spd_inverse(&gains.l_z),
            kp_alpha_kv: &gains.kp + &gains.kv * gains.alpha,
        }
    }

    /// The truth `(theta_d, theta_k, theta_z)`.
    pub fn truth(&self) -> (&[f64], &[f64], &[f64]) {
        (&self.truth_d, &self.truth_k, &self.truth_z)
    }

    /// V at one instant from the plant's M(q) (`n x n` column-major), the sliding vector s
    /// (15)/(37), the estimates and the image error `dx = x - x_d` (2m), all at that instant.
    /// Allocation-free.
    pub fn value(&self, mq: &[f64], s: &[f64], est: &MultiEstimates, dx: &[f64]) -> f64 {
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
        v += quad(&self.l_d_inv, |i| self.truth_d[i] - est.theta_d[i]);
        v += quad(&self.l_k_inv, |i| self.truth_k[i] - est.theta_k[i]);
        v += quad(&self.l_z_inv, |i| self.truth_z[i] - est.theta_z[i]);
        v += quad(&self.kp_alpha_kv, |i| dx[i]);
        0.5 * v
    }
}
