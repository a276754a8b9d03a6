//! Identifiable base parameters of a chain's regressor.
//!
//! The 12 n columns of [`super::dynamics::Dynamics::regressor`] are linearly dependent (a
//! link's mass at the base never moves, armature adds to a base-axis inertia, parallel axes
//! group parameters, ...). The base parameters are a maximal independent subset of columns
//! `Y_b = Y[:, independent]` and the map `theta_b = K theta` with `Y theta = Y_b K theta` for
//! every state. They are found numerically: regressors stacked at random states, a
//! Householder QR with column pivoting (largest remaining column norm first, the earlier of
//! two within a relative 1e-9), the rank from a relative tolerance on the diagonal of R, and
//! `K = [I | R11^-1 R12]` in pivoted order.

use nalgebra::{DMatrix, DVector};

use super::dynamics::Dynamics;
use super::SerialChain;
use crate::algebra::error::{Error, Result};

/// The base parameters: `theta_b = K theta`, with `Y theta = Y[:, independent] theta_b`.
#[derive(Debug, Clone, PartialEq)]
pub struct BaseParameters {
    /// Indices (into the regressor's columns, ascending) of the independent columns.
    pub independent: Vec<usize>,
    /// `p_b x p`: `theta_b = K theta`.
    pub k: DMatrix<f64>,
    /// A readable name per base parameter, e.g. `joint2.I_zz + 0.0225 joint3.m + ...`.
    pub names: Vec<String>,
}

/// SplitMix64: a small deterministic generator for the sample states.
struct SplitMix(u64);

impl SplitMix {
    fn unit(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
}

/// A coefficient with 4 significant figures, trailing zeros trimmed.
fn sig4(x: f64) -> String {
    let a = x.abs();
    if (1e-3..1e5).contains(&a) {
        let decimals = (3 - a.log10().floor() as i32).max(0) as usize;
        let s = format!("{a:.decimals$}");
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    } else {
        format!("{a:.3e}")
    }
}

/// Terms listed in a name before `+ ...`.
const NAME_TERMS: usize = 3;

/// How many chains' base parameters [`BaseParameters::cached`] keeps.
const CACHE_LEN: usize = 16;

/// The last [`CACHE_LEN`] results of [`BaseParameters::new`], keyed by the chain's exact
/// numbers (its `Debug` text, which prints every f64 so that it round-trips) and the arguments.
static CACHE: std::sync::Mutex<Vec<(String, BaseParameters)>> = std::sync::Mutex::new(Vec::new());

impl BaseParameters {
    /// [`Self::new`], remembered for the last few chains: a scenario is built many times over
    /// (its stiffness check, its gain design, its runs), and the QR over some hundred stacked
    /// regressors is most of a build. The same chain and arguments give the same result, bit for
    /// bit (the numbers are deterministic); errors are not kept.
    pub fn cached(chain: &SerialChain, samples: usize, seed: u64, tol: f64) -> Result<Self> {
        let key = format!("{chain:?}|{samples}|{seed}|{:x}", tol.to_bits());
        if let Ok(cache) = CACHE.lock() {
            if let Some((_, b)) = cache.iter().find(|(k, _)| *k == key) {
                return Ok(b.clone());
            }
        }
        let b = Self::new(chain, samples, seed, tol)?;
        if let Ok(mut cache) = CACHE.lock() {
            if cache.len() >= CACHE_LEN {
                cache.remove(0);
            }
            cache.push((key, b.clone()));
        }
        Ok(b)
    }

    /// Numerically, from the regressors of `chain` at `samples` random states
    /// `(q, qd, v, a)` drawn with `seed` (q uniform within the joint limits intersected with
    /// `[-pi, pi]`, the rates uniform in `[-2, 2]`, the accelerations in `[-5, 5]`): QR with
    /// column pivoting, rank where `|R_kk| <= tol |R_00|` (e.g. `tol = 1e-10`).
    pub fn new(chain: &SerialChain, samples: usize, seed: u64, tol: f64) -> Result<Self> {
        chain.validate("chain")?;
        let n = chain.dof();
        let p = chain.n_params();
        if samples * n < p {
            return Err(Error::config(
                "samples",
                format!(
                    "at least {} states ({p} parameters, {n} rows per state)",
                    p.div_ceil(n)
                ),
                samples,
            ));
        }
        if !(tol.is_finite() && tol > 0.0 && tol < 1.0) {
            return Err(Error::config("tol", "a relative tolerance in (0, 1)", tol));
        }
        let mut rng = SplitMix(seed);
        let mut dynws = Dynamics::new(chain);
        let rows = samples * n;
        let mut a = DMatrix::zeros(rows, p);
        let (mut q, mut qd, mut v, mut acc) =
            (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        for s in 0..samples {
            for (i, j) in chain.joints.iter().enumerate() {
                let lo = j.lower.max(-std::f64::consts::PI);
                let hi = j.upper.min(std::f64::consts::PI);
                q[i] = if lo < hi { rng.range(lo, hi) } else { j.lower };
                qd[i] = rng.range(-2.0, 2.0);
                v[i] = rng.range(-2.0, 2.0);
                acc[i] = rng.range(-5.0, 5.0);
            }
            let y = dynws.regressor(chain, &q, &qd, &v, &acc);
            a.view_mut((s * n, 0), (n, p)).copy_from(y);
        }
        // Householder QR with column pivoting on the largest remaining column norm; a column
        // takes the pivot from an earlier one only by more than TIE of its squared norm, so
        // that columns equal in exact arithmetic (parallel axes, grouped masses) are taken in
        // their order, not by the last bits of the trigonometry.
        const TIE: f64 = 1e-9;
        let mut perm: Vec<usize> = (0..p).collect();
        let mut rank = 0;
        let mut r00 = 0.0;
        let kmax = rows.min(p);
        let mut hv = DVector::zeros(rows);
        for k in 0..kmax {
            let (mut best, mut best_norm) = (k, -1.0);
            for c in k..p {
                let nrm = a.view((k, c), (rows - k, 1)).norm_squared();
                if nrm > best_norm * (1.0 + TIE) {
                    best_norm = nrm;
                    best = c;
                }
            }
            let nrm = best_norm.sqrt();
            if k == 0 {
                r00 = nrm;
                if r00 == 0.0 {
                    break;
                }
            }
            if nrm <= tol * r00 {
                break;
            }
            a.swap_columns(k, best);
            perm.swap(k, best);
            // reflector mapping a[k.., k] onto -sign(a_kk) |.| e_1
            let akk = a[(k, k)];
            let alpha = if akk >= 0.0 { -nrm } else { nrm };
            for r in k..rows {
                hv[r] = a[(r, k)];
            }
            hv[k] -= alpha;
            let hn2 = hv.rows(k, rows - k).norm_squared();
            if hn2 > 0.0 {
                for c in k..p {
                    let mut d = 0.0;
                    for r in k..rows {
                        d += hv[r] * a[(r, c)];
                    }
                    let f = 2.0 * d / hn2;
                    for r in k..rows {
                        a[(r, c)] -= f * hv[r];
                    }
                }
            }
            a[(k, k)] = alpha;
            for r in k + 1..rows {
                a[(r, k)] = 0.0;
            }
            rank = k + 1;
        }
        if rank == 0 {
            return Err(Error::config(
                "chain",
                "a regressor of non-zero rank",
                "an all-zero regressor",
            ));
        }
        // X = R11^-1 R12 (back substitution), K in pivoted order = [I | X]
        let mut x = DMatrix::zeros(rank, p - rank);
        for c in 0..p - rank {
            for r in (0..rank).rev() {
                let mut s = a[(r, rank + c)];
                for t in r + 1..rank {
                    s -= a[(r, t)] * x[(t, c)];
                }
                x[(r, c)] = s / a[(r, r)];
            }
        }
        // rows sorted by the independent column index
        let mut order: Vec<usize> = (0..rank).collect();
        order.sort_by_key(|&r| perm[r]);
        let independent: Vec<usize> = order.iter().map(|&r| perm[r]).collect();
        let mut k = DMatrix::zeros(rank, p);
        for (row, &r) in order.iter().enumerate() {
            k[(row, perm[r])] = 1.0;
            for c in 0..p - rank {
                k[(row, perm[rank + c])] = x[(r, c)];
            }
        }
        // names
        let all = chain.parameter_names();
        let names = (0..rank)
            .map(|row| {
                let mut s = all[independent[row]].clone();
                let mut terms: Vec<(usize, f64)> = (0..p)
                    .filter(|&c| c != independent[row] && k[(row, c)].abs() > 1e-9)
                    .map(|c| (c, k[(row, c)]))
                    .collect();
                // largest first, equal ones (to 9 significant digits) in column order
                let key = |v: f64| {
                    let scale = 10f64.powi(v.abs().log10().floor() as i32 - 8);
                    (v.abs() / scale).round() * scale
                };
                terms.sort_by(|a, b| key(b.1).total_cmp(&key(a.1)).then(a.0.cmp(&b.0)));
                for (t, &(c, coef)) in terms.iter().enumerate() {
                    if t == NAME_TERMS {
                        s.push_str(" + ...");
                        break;
                    }
                    s.push_str(if coef < 0.0 { " - " } else { " + " });
                    if (coef.abs() - 1.0).abs() > 5e-5 {
                        s.push_str(&sig4(coef));
                        s.push(' ');
                    }
                    s.push_str(&all[c]);
                }
                s
            })
            .collect();
        Ok(BaseParameters {
            independent,
            k,
            names,
        })
    }

    /// Number of base parameters.
    pub fn len(&self) -> usize {
        self.independent.len()
    }

    /// Whether there are none (never, for a validated chain).
    pub fn is_empty(&self) -> bool {
        self.independent.is_empty()
    }

    /// `theta_b = K theta` (`theta` of length `12 n`).
    pub fn project(&self, theta: &[f64]) -> DVector<f64> {
        assert_eq!(theta.len(), self.k.ncols(), "theta of the wrong length");
        &self.k * DVector::from_column_slice(theta)
    }

    /// Copies the independent columns of a full regressor into `out` (`n x p_b`), no
    /// allocation.
    pub fn reduce(&self, y_full: &DMatrix<f64>, out: &mut DMatrix<f64>) {
        assert_eq!(
            out.ncols(),
            self.independent.len(),
            "out has the wrong number of columns"
        );
        assert_eq!(
            out.nrows(),
            y_full.nrows(),
            "out has the wrong number of rows"
        );
        for (j, &c) in self.independent.iter().enumerate() {
            out.column_mut(j).copy_from(&y_full.column(c));
        }
    }
}
