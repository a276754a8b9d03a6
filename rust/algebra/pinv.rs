//! The small dense algebra of one Section IV evaluation: the image error `e` of (40), the
//! reference velocity (36) through the pseudoinverse of Jhat, its exact time derivative, and
//! the image term of the torque (40).
//!
//! Every kernel is written once over [`Dims`]. [`with_dims`] runs it with compile-time sizes
//! for the common shapes (`n` in 2..=7 joints, `2m` in 2..=6 image coordinates, `2m <= n`):
//! the loops then unroll and the bounds checks fold into one per slice, which makes the
//! evaluation markedly faster than with run-time sizes. Any other shape runs the same code with
//! run-time sizes. The arithmetic and its order do not depend on the instantiation, so both
//! give bit-identical results (tested).
//!
//! Matrices are column-major slices: entry `(r, c)` of an `rows x cols` matrix is at
//! `c * rows + r`.

/// Smallest admissible Cholesky pivot of `Jhat Jhat'`, relative to its largest diagonal entry,
/// before the pseudoinverse of (13)/(36) is declared lost (a `DivergenceError`).
pub const RANK_TOLERANCE: f64 = 1e-12;

/// The sizes of one evaluation: `n` joints and `m2 = 2m` image coordinates.
pub trait Dims: Copy {
    fn n(self) -> usize;
    fn m2(self) -> usize;
}

/// Sizes known at compile time.
#[derive(Debug, Clone, Copy)]
pub struct Fixed<const N: usize, const M2: usize>;

impl<const N: usize, const M2: usize> Dims for Fixed<N, M2> {
    #[inline(always)]
    fn n(self) -> usize {
        N
    }
    #[inline(always)]
    fn m2(self) -> usize {
        M2
    }
}

/// Sizes known at run time.
#[derive(Debug, Clone, Copy)]
pub struct Dynamic {
    pub n: usize,
    pub m2: usize,
}

impl Dims for Dynamic {
    #[inline(always)]
    fn n(self) -> usize {
        self.n
    }
    #[inline(always)]
    fn m2(self) -> usize {
        self.m2
    }
}

/// A kernel generic over the sizes (a closure cannot be generic, so kernels implement this).
pub trait Kernel {
    type Output;
    fn run<D: Dims>(self, d: D) -> Self::Output;
}

/// Runs `k` with compile-time sizes when `(n, m2)` is a common shape, else with run-time sizes.
/// (Always inlined, so the kernels are compiled for the caller's instruction set, see
/// [`crate::algebra::isa`].)
#[inline(always)]
pub fn with_dims<K: Kernel>(n: usize, m2: usize, k: K) -> K::Output {
    macro_rules! shapes {
        ($(($a:literal, $b:literal)),*) => {
            match (n, m2) {
                $(($a, $b) => k.run(Fixed::<$a, $b>),)*
                _ => k.run(Dynamic { n, m2 }),
            }
        };
    }
    shapes!(
        (2, 2),
        (3, 2),
        (4, 2),
        (4, 4),
        (5, 2),
        (5, 4),
        (6, 2),
        (6, 4),
        (6, 6),
        (7, 2),
        (7, 4),
        (7, 6)
    )
}

#[inline(always)]
fn dot(x: &[f64], y: &[f64], len: usize) -> f64 {
    let (x, y) = (&x[..len], &y[..len]);
    let mut acc = 0.0;
    for k in 0..len {
        acc += x[k] * y[k];
    }
    acc
}

/// `e = K_v dxd + K_p dx` (40), `2m x 2m` gains.
pub struct ImageError<'a> {
    pub kv: &'a [f64],
    pub kp: &'a [f64],
    pub dxd: &'a [f64],
    pub dx: &'a [f64],
    pub e: &'a mut [f64],
}

impl Kernel for ImageError<'_> {
    type Output = ();
    #[inline(always)]
    fn run<D: Dims>(self, d: D) {
        let m2 = d.m2();
        let (kv, kp) = (&self.kv[..m2 * m2], &self.kp[..m2 * m2]);
        let (dxd, dx, e) = (&self.dxd[..m2], &self.dx[..m2], &mut self.e[..m2]);
        for k in 0..m2 {
            let mut acc = 0.0;
            for j in 0..m2 {
                acc += kv[j * m2 + k] * dxd[j] + kp[j * m2 + k] * dx[j];
            }
            e[k] = acc;
        }
    }
}

/// The reference velocity (36) and its derivative. With `A = Jhat Jhat'`,
/// `b = Z_hat xdot_r - Jhat psi` and `lambda = A^-1 b`: `qd_r = Jhat' lambda + psi`; and
/// `lambda_dot = A^-1 (b_dot - Jhat_dot Jhat' lambda - Jhat Jhat_dot' lambda)`,
/// `qdd_r = Jhat_dot' lambda + Jhat' lambda_dot + psi_dot`; `s = qd - qd_r`.
pub struct Reference<'a> {
    /// Jhat and its derivative (`2m x n`).
    pub jh: &'a [f64],
    pub jd: &'a [f64],
    pub psi: &'a [f64],
    pub psi_dot: &'a [f64],
    /// Per point (m).
    pub z_hat: &'a [f64],
    pub z_hat_dot: &'a [f64],
    /// xdot_r and its derivative (2m).
    pub xr_d: &'a [f64],
    pub xr_dd: &'a [f64],
    pub qd: &'a [f64],
    /// Scratch: the Cholesky factor of A (`2m x 2m`, see [`cholesky_in_place`]), b, b_dot,
    /// lambda, lambda_dot.
    pub a: &'a mut [f64],
    pub b: &'a mut [f64],
    pub bd: &'a mut [f64],
    pub lam: &'a mut [f64],
    pub lam_d: &'a mut [f64],
    /// Scratch: Jhat' lambda and Jhat_dot' lambda (n).
    pub tmp_n: &'a mut [f64],
    pub tmp_n2: &'a mut [f64],
    pub qd_r: &'a mut [f64],
    pub qdd_r: &'a mut [f64],
    pub s: &'a mut [f64],
}

impl Kernel for Reference<'_> {
    /// `Err(pivot ratio)` when A is (numerically) singular: see [`cholesky_in_place`].
    type Output = Result<(), f64>;
    #[inline(always)]
    fn run<D: Dims>(self, d: D) -> Result<(), f64> {
        let (n, m2) = (d.n(), d.m2());
        let (jh, jd) = (&self.jh[..m2 * n], &self.jd[..m2 * n]);
        let (psi, psi_dot, qd) = (&self.psi[..n], &self.psi_dot[..n], &self.qd[..n]);
        let (xr_d, xr_dd) = (&self.xr_d[..m2], &self.xr_dd[..m2]);
        let (z_hat, z_hat_dot) = (&self.z_hat[..m2 / 2], &self.z_hat_dot[..m2 / 2]);
        let a = &mut self.a[..m2 * m2];
        let (b, bd) = (&mut self.b[..m2], &mut self.bd[..m2]);
        let (lam, lam_d) = (&mut self.lam[..m2], &mut self.lam_d[..m2]);
        let (tmp_n, tmp_n2) = (&mut self.tmp_n[..n], &mut self.tmp_n2[..n]);
        let (qd_r, qdd_r, s) = (&mut self.qd_r[..n], &mut self.qdd_r[..n], &mut self.s[..n]);
        // with a square Jhat (2m = n) psi cancels and is zero (see `multi::Redundancy`): its
        // terms are skipped (a compile-time branch for the fixed shapes)
        let redundant = m2 < n;
        for r in 0..m2 {
            // (`c` over `0..m2`, the upper ones skipped, not over `0..=r`: an inclusive range
            // hides from LLVM that `c < m2`, and every index below kept its bounds check)
            for c in 0..m2 {
                if c > r {
                    continue;
                }
                let mut acc = 0.0;
                for j in 0..n {
                    acc += jh[j * m2 + r] * jh[j * m2 + c];
                }
                a[c * m2 + r] = acc;
                a[r * m2 + c] = acc;
            }
            let i = r / 2;
            b[r] = z_hat[i] * xr_d[r];
            bd[r] = z_hat_dot[i] * xr_d[r] + z_hat[i] * xr_dd[r];
            if redundant {
                let (mut jp, mut jdp, mut jpd) = (0.0, 0.0, 0.0);
                for j in 0..n {
                    jp += jh[j * m2 + r] * psi[j];
                    jdp += jd[j * m2 + r] * psi[j];
                    jpd += jh[j * m2 + r] * psi_dot[j];
                }
                b[r] -= jp;
                bd[r] = bd[r] - jdp - jpd;
            }
        }
        spd_factor(a, m2)?;
        lam.copy_from_slice(b);
        spd_solve(a, lam, m2);
        for j in 0..n {
            let (mut acc, mut accd) = (0.0, 0.0);
            for r in 0..m2 {
                acc += jh[j * m2 + r] * lam[r];
                accd += jd[j * m2 + r] * lam[r];
            }
            qd_r[j] = if redundant { acc + psi[j] } else { acc };
            tmp_n[j] = acc;
            tmp_n2[j] = accd;
        }
        for r in 0..m2 {
            let mut acc = bd[r];
            for j in 0..n {
                acc -= jd[j * m2 + r] * tmp_n[j] + jh[j * m2 + r] * tmp_n2[j];
            }
            lam_d[r] = acc;
        }
        spd_solve(a, lam_d, m2);
        for j in 0..n {
            let mut acc = if redundant {
                tmp_n2[j] + psi_dot[j]
            } else {
                tmp_n2[j]
            };
            for r in 0..m2 {
                acc += jh[j * m2 + r] * lam_d[r];
            }
            qdd_r[j] = acc;
            s[j] = qd[j] - qd_r[j];
        }
        Ok(())
    }
}

/// The torque of (40) from `Y_d theta_d`: `u = Y_d theta_d - Jhat' w - K_s s` with
/// `w = Z_hat^-1 e`.
pub struct Torque<'a> {
    pub y_theta: &'a [f64],
    pub jh: &'a [f64],
    pub w: &'a [f64],
    /// `n x n`.
    pub k_s: &'a [f64],
    pub s: &'a [f64],
    pub u: &'a mut [f64],
}

impl Kernel for Torque<'_> {
    type Output = ();
    #[inline(always)]
    fn run<D: Dims>(self, d: D) {
        let (n, m2) = (d.n(), d.m2());
        let (jh, k_s) = (&self.jh[..m2 * n], &self.k_s[..n * n]);
        let (y_theta, w, s) = (&self.y_theta[..n], &self.w[..m2], &self.s[..n]);
        let u = &mut self.u[..n];
        for j in 0..n {
            let mut acc = y_theta[j];
            acc -= dot(&jh[j * m2..], w, m2);
            for k in 0..n {
                acc -= k_s[k * n + j] * s[k];
            }
            u[j] = acc;
        }
    }
}

/// Factors the SPD `k x k` matrix `A = Jhat Jhat'` in place for [`spd_solve`]: for one point
/// (`k = 2`) its closed-form inverse (one division instead of two square roots and two
/// divisions), otherwise its Cholesky factor ([`cholesky_in_place`]). Both accept and refuse the
/// same matrices: the Cholesky pivots of a 2x2 are `a00` and `det / a00`, tested against the
/// same [`RANK_TOLERANCE`] times the largest diagonal entry, with the same ratio reported.
#[allow(clippy::neg_cmp_op_on_partial_ord)] // `!(x > 0)` is also true for NaN, on purpose
#[inline(always)]
pub fn spd_factor(a: &mut [f64], k: usize) -> Result<(), f64> {
    if k != 2 {
        return cholesky_in_place(a, k);
    }
    let a = &mut a[..4];
    let (a00, a10, a11) = (a[0], a[1], a[3]);
    let dmax = a00.max(a11);
    if !(dmax > 0.0) {
        return Err(0.0);
    }
    if !(a00 > RANK_TOLERANCE * dmax) {
        return Err(a00 / dmax);
    }
    let det = a00 * a11 - a10 * a10;
    if !(det > RANK_TOLERANCE * dmax * a00) {
        return Err(det / (a00 * dmax));
    }
    let inv = 1.0 / det;
    a[0] = a11 * inv;
    a[1] = -a10 * inv;
    a[2] = a[1];
    a[3] = a00 * inv;
    Ok(())
}

/// Solves `A x = b` in place with the factor from [`spd_factor`].
#[inline(always)]
pub fn spd_solve(f: &[f64], b: &mut [f64], k: usize) {
    if k != 2 {
        return cholesky_solve(f, b, k);
    }
    let (f, b) = (&f[..4], &mut b[..2]);
    let (b0, b1) = (b[0], b[1]);
    b[0] = f[0] * b0 + f[2] * b1;
    b[1] = f[1] * b0 + f[3] * b1;
}

#[allow(clippy::neg_cmp_op_on_partial_ord)] // `!(x > 0)` is also true for NaN, on purpose
/// In-place Cholesky of a small SPD `k x k` matrix (the lower triangle); `Err(pivot ratio)` if
/// a pivot is not positive or falls below [`RANK_TOLERANCE`] times the largest diagonal entry.
/// The diagonal keeps the reciprocals `1 / L_jj` (the solves then multiply instead of divide).
#[inline(always)]
pub fn cholesky_in_place(a: &mut [f64], k: usize) -> Result<(), f64> {
    let a = &mut a[..k * k];
    let mut dmax = 0.0f64;
    for i in 0..k {
        dmax = dmax.max(a[i * k + i]);
    }
    if !(dmax > 0.0) {
        return Err(0.0);
    }
    for j in 0..k {
        let mut d = a[j * k + j];
        for c in 0..j {
            d -= a[c * k + j] * a[c * k + j];
        }
        if !(d > RANK_TOLERANCE * dmax) {
            return Err(d / dmax);
        }
        let inv = 1.0 / d.sqrt();
        a[j * k + j] = inv;
        for i in j + 1..k {
            let mut v = a[j * k + i];
            for c in 0..j {
                v -= a[c * k + i] * a[c * k + j];
            }
            a[j * k + i] = v * inv;
        }
    }
    Ok(())
}

/// Solves `L L' x = b` in place with the factor from [`cholesky_in_place`] (whose diagonal
/// holds `1 / L_jj`).
#[inline(always)]
pub fn cholesky_solve(l: &[f64], b: &mut [f64], k: usize) {
    let (l, b) = (&l[..k * k], &mut b[..k]);
    for i in 0..k {
        let mut v = b[i];
        for c in 0..i {
            v -= l[c * k + i] * b[c];
        }
        b[i] = v * l[i * k + i];
    }
    for i in (0..k).rev() {
        let mut v = b[i];
        for c in i + 1..k {
            v -= l[i * k + c] * b[c];
        }
        b[i] = v * l[i * k + i];
    }
}

#[cfg(test)]
mod tests;
