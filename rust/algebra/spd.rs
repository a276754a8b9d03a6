//! Small dense symmetric positive definite algebra in place, on column-major slices: the
//! Cholesky factor, solves with it and the inverse. Allocation-free (the caller owns every
//! buffer), for the composite adaptation's gain matrix ([`crate::control::composite`]).

/// Overwrites the lower triangle of the `n x n` SPD matrix `a` (column-major) with its
/// Cholesky factor `L` (`a = L L'`); the strict upper triangle is left as it was. `false` when
/// a pivot is not positive (the matrix is not positive definite to working precision).
pub fn cholesky(a: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= a[k * n + j] * a[k * n + j];
        }
        if !(d > 0.0 && d.is_finite()) {
            return false;
        }
        let d = d.sqrt();
        a[j * n + j] = d;
        for i in j + 1..n {
            let mut s = a[j * n + i];
            for k in 0..j {
                s -= a[k * n + i] * a[k * n + j];
            }
            a[j * n + i] = s / d;
        }
    }
    true
}

/// Solves `L L' x = b` in place (`b` becomes x) with the factor of [`cholesky`].
pub fn solve(l: &[f64], n: usize, b: &mut [f64]) {
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= l[k * n + i] * b[k];
        }
        b[i] = s / l[i * n + i];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in i + 1..n {
            s -= l[i * n + k] * b[k];
        }
        b[i] = s / l[i * n + i];
    }
}

/// The inverse of `a` (`n x n` SPD, column-major) into `out`, through `work` (`n x n`) and the
/// column `col` (n). `false` when `a` is not positive definite (then `out` is unspecified).
pub fn inverse(a: &[f64], n: usize, work: &mut [f64], col: &mut [f64], out: &mut [f64]) -> bool {
    work[..n * n].copy_from_slice(&a[..n * n]);
    if !cholesky(work, n) {
        return false;
    }
    for j in 0..n {
        col.fill(0.0);
        col[j] = 1.0;
        solve(work, n, col);
        out[j * n..(j + 1) * n].copy_from_slice(col);
    }
    // exactly symmetric (the two triangles differ by round-off)
    for j in 0..n {
        for i in j + 1..n {
            let v = 0.5 * (out[j * n + i] + out[i * n + j]);
            out[j * n + i] = v;
            out[i * n + j] = v;
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_inverse_of_an_spd_matrix_times_the_matrix_is_the_identity() {
        let n = 4;
        // B' B + I, B fixed
        let b: Vec<f64> = (0..n * n).map(|k| ((k * 7 % 5) as f64) - 1.5).collect();
        let mut a = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                let mut s = if i == j { 1.0 } else { 0.0 };
                for k in 0..n {
                    s += b[i * n + k] * b[j * n + k];
                }
                a[j * n + i] = s;
            }
        }
        let (mut work, mut col, mut inv) = (vec![0.0; n * n], vec![0.0; n], vec![0.0; n * n]);
        assert!(inverse(&a, n, &mut work, &mut col, &mut inv));
        for i in 0..n {
            for j in 0..n {
                let mut s = 0.0;
                for k in 0..n {
                    s += a[k * n + i] * inv[j * n + k];
                }
                let want = if i == j { 1.0 } else { 0.0 };
                assert!((s - want).abs() < 1e-12, "({i}, {j}): {s}");
            }
        }
        // not positive definite
        let mut neg = a.clone();
        neg[0] = -1.0;
        assert!(!inverse(&neg, n, &mut work, &mut col, &mut inv));
    }
}
