//! The small loops of one evaluation: the null-space saturation, `m v` without allocation.

use nalgebra::DMatrix;

/// The soft speed limit of the null-space motion `nu = (I - Jhat^+ Jhat) psi` of (36):
/// `psi <- c psi` with `c = 1 / sqrt(1 + |nu|^2 / v^2)`, so that the null-space term of qd_r
/// becomes `c nu`, of norm below `v` (and `nu` itself while `|nu| << v`), still in the null
/// space of Jhat. `psi_dot <- c psi_dot + c_dot psi` with `c_dot = -c^3 (nu' nu_dot) / v^2` is
/// its exact time derivative, so qdd_r (14) stays the exact derivative of qd_r.
///
/// Decision: the proof does not need psi. (47)–(49) use only `Jhat qd_r = Z_hat xdot_r`, which
/// holds for any psi, and the exactness of qdd_r in (45). So Vdot (49)–(50) is the same with
/// the limited psi, and a bounded `c nu` keeps qd_r bounded (what the convergence argument
/// needs of psi). Limiting `nu` rather than psi does not slow an objective whose gradient lies
/// mostly in the range of Jhat'.
#[inline(always)]
pub(super) fn saturate_null_space(
    v: f64,
    nu: &[f64],
    nu_dot: &[f64],
    psi: &mut [f64],
    psi_dot: &mut [f64],
) {
    let (mut nn, mut nd) = (0.0, 0.0);
    for (a, b) in nu.iter().zip(nu_dot) {
        nn += a * a;
        nd += a * b;
    }
    let inv_v2 = 1.0 / (v * v);
    let c = 1.0 / (1.0 + nn * inv_v2).sqrt();
    let c_dot = -c * c * c * nd * inv_v2;
    for (p, pd) in psi.iter_mut().zip(psi_dot.iter_mut()) {
        *pd = c * *pd + c_dot * *p;
        *p *= c;
    }
}

/// Whether a square matrix is diagonal.
#[inline]
pub(super) fn is_diagonal(m: &DMatrix<f64>) -> bool {
    let n = m.nrows();
    for j in 0..n {
        for i in 0..n {
            if i != j && m[(i, j)] != 0.0 {
                return false;
            }
        }
    }
    true
}

/// Whether every entry of `v` is finite (branch-free: one pass, no early exit).
#[inline(always)]
pub(crate) fn all_finite(v: &[f64]) -> bool {
    v.iter().fold(true, |ok, x| ok & x.is_finite())
}

/// `out = m v` (no allocation); `diag` is `Some(the diagonal of m)` when `m` is diagonal, and
/// then the product costs one multiply per entry.
#[inline(always)]
pub(super) fn mat_vec(m: &DMatrix<f64>, v: &[f64], out: &mut [f64], diag: Option<&[f64]>) {
    // on the column-major slice (nalgebra's (i, j) indexing costs more than the product here)
    let k = out.len();
    let ms = &m.as_slice()[..k * k];
    let v = &v[..k];
    if let Some(d) = diag {
        for ((o, d), x) in out.iter_mut().zip(&d[..k]).zip(v) {
            *o = d * x;
        }
        return;
    }
    for (i, o) in out.iter_mut().enumerate() {
        let mut acc = 0.0;
        for (j, vj) in v.iter().enumerate() {
            acc += ms[j * k + i] * vj;
        }
        *o = acc;
    }
}
