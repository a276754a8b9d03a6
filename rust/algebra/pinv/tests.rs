//! The kernels: compile-time and run-time sizes give the same bits, the reference velocity
//! solves its equations, and the rank test and Cholesky report the failing pivot ratio.

use super::*;

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
    fn vec(&mut self, len: usize) -> Vec<f64> {
        (0..len).map(|_| self.next()).collect()
    }
}

/// Everything the three kernels compute, for one random input of shape `(n, m2)`.
fn all_kernels<D: Dims>(d: D, seed: u64) -> (Result<(), f64>, Vec<Vec<f64>>) {
    let (n, m2) = (d.n(), d.m2());
    let mut rng = Rng(seed);
    let (jh, jd) = (rng.vec(m2 * n), rng.vec(m2 * n));
    let (psi, psi_dot, qd) = (rng.vec(n), rng.vec(n), rng.vec(n));
    let z_hat: Vec<f64> = rng.vec(m2 / 2).iter().map(|v| 1.5 + v).collect();
    let (z_hat_dot, xr_d, xr_dd) = (rng.vec(m2 / 2), rng.vec(m2), rng.vec(m2));
    let (kv, kp, dxd, dx) = (rng.vec(m2 * m2), rng.vec(m2 * m2), rng.vec(m2), rng.vec(m2));
    let (y_theta, k_s) = (rng.vec(n), rng.vec(n * n));
    let mut e = vec![0.0; m2];
    ImageError {
        kv: &kv,
        kp: &kp,
        dxd: &dxd,
        dx: &dx,
        e: &mut e,
    }
    .run(d);
    let mut bufs: Vec<Vec<f64>> = [m2 * m2, m2, m2, m2, m2, n, n, n, n, n]
        .iter()
        .map(|l| vec![0.0; *l])
        .collect();
    let [a, b, bd, lam, lam_d, tmp_n, tmp_n2, qd_r, qdd_r, s] = &mut bufs[..] else {
        unreachable!()
    };
    let res = Reference {
        jh: &jh,
        jd: &jd,
        psi: &psi,
        psi_dot: &psi_dot,
        z_hat: &z_hat,
        z_hat_dot: &z_hat_dot,
        xr_d: &xr_d,
        xr_dd: &xr_dd,
        qd: &qd,
        a,
        b,
        bd,
        lam,
        lam_d,
        tmp_n,
        tmp_n2,
        qd_r,
        qdd_r,
        s,
    }
    .run(d);
    let mut u = vec![0.0; n];
    Torque {
        y_theta: &y_theta,
        jh: &jh,
        w: &e,
        k_s: &k_s,
        s: &bufs[9],
        u: &mut u,
    }
    .run(d);
    bufs.push(e);
    bufs.push(u);
    (res, bufs)
}

#[test]
fn compile_time_and_run_time_sizes_give_identical_bits() {
    macro_rules! check {
        ($(($a:literal, $b:literal)),*) => {$(
            for seed in 0..5 {
                let fixed = all_kernels(Fixed::<$a, $b>, seed);
                let dynamic = all_kernels(Dynamic { n: $a, m2: $b }, seed);
                assert_eq!(fixed.0, dynamic.0);
                for (f, g) in fixed.1.iter().zip(&dynamic.1) {
                    let (fb, gb): (Vec<u64>, Vec<u64>) =
                        (f.iter().map(|v| v.to_bits()).collect(), g.iter().map(|v| v.to_bits()).collect());
                    assert_eq!(fb, gb, "shape ({}, {}), seed {seed}", $a, $b);
                }
            }
        )*};
    }
    check!((3, 2), (6, 4), (6, 6), (7, 6));
}

#[test]
fn the_reference_velocity_solves_its_defining_equations() {
    // Jhat qd_r = Z_hat xdot_r (the psi terms cancel), and qd_r - psi is in the row space
    // of Jhat: qd_r = Jhat^+ (Z_hat xdot_r - Jhat psi) + psi
    let (n, m2) = (6, 4);
    let (res, b) = all_kernels(Dynamic { n, m2 }, 11);
    assert!(res.is_ok());
    let mut rng = Rng(11);
    let jh = rng.vec(m2 * n);
    let _jd = rng.vec(m2 * n);
    let psi = rng.vec(n);
    let _ = (rng.vec(n), rng.vec(n));
    let z_hat: Vec<f64> = rng.vec(m2 / 2).iter().map(|v| 1.5 + v).collect();
    let _ = rng.vec(m2 / 2);
    let xr_d = rng.vec(m2);
    let qd_r = &b[7];
    for r in 0..m2 {
        let lhs: f64 = (0..n).map(|j| jh[j * m2 + r] * qd_r[j]).sum();
        let rhs = z_hat[r / 2] * xr_d[r];
        assert!((lhs - rhs).abs() < 1e-12, "row {r}: {lhs} vs {rhs}");
    }
    // qd_r - psi = Jhat' lambda
    let lam = &b[3];
    for j in 0..n {
        let v: f64 = (0..m2).map(|r| jh[j * m2 + r] * lam[r]).sum();
        assert!((qd_r[j] - psi[j] - v).abs() < 1e-12);
    }
}

#[test]
fn a_rank_deficient_jacobian_is_reported_with_its_pivot_ratio() {
    // two equal rows: A is singular
    let (n, m2) = (3, 2);
    let jh = [1.0, 1.0, 0.5, 0.5, -2.0, -2.0];
    let mut a = vec![0.0; m2 * m2];
    for r in 0..m2 {
        for c in 0..m2 {
            a[c * m2 + r] = (0..n).map(|j| jh[j * m2 + r] * jh[j * m2 + c]).sum();
        }
    }
    let ratio = cholesky_in_place(&mut a, m2).unwrap_err();
    assert!(ratio.abs() < RANK_TOLERANCE, "{ratio}");
}

#[test]
fn the_closed_form_2x2_factor_agrees_with_cholesky() {
    let (mut accepted, mut rejected) = (0, 0);
    for k in 0..4000 {
        // symmetric positive semi-definite 2x2 with condition numbers from 1 to ~1e-16
        let (s, c) = (k as f64 * 0.7).sin_cos();
        let big = 10f64.powf((k % 40) as f64 / 10.0 - 2.0);
        let small = big * 10f64.powf(-((k % 97) as f64) / 6.0);
        let (a00, a10, a11) = (
            c * c * big + s * s * small,
            c * s * (small - big),
            s * s * big + c * c * small,
        );
        let m = [a00, a10, a10, a11];
        let (mut f, mut l) = (m, m);
        match (spd_factor(&mut f, 2), cholesky_in_place(&mut l, 2)) {
            (Ok(()), Ok(())) => {
                accepted += 1;
                let (mut x, mut y) = ([1.0, -2.0], [1.0, -2.0]);
                spd_solve(&f, &mut x, 2);
                cholesky_solve(&l, &mut y, 2);
                // both solve A x = b: the residual is rounding, relative to the conditioning
                let r = [a00 * x[0] + a10 * x[1] - 1.0, a10 * x[0] + a11 * x[1] + 2.0];
                let scale = big / small;
                assert!(r[0].abs().max(r[1].abs()) < 1e-13 * scale.max(1.0), "{r:?}");
                assert!((x[0] - y[0]).abs() <= 1e-9 * y[0].abs().max(y[1].abs()) * scale);
            }
            (Err(p), Err(q)) => {
                rejected += 1;
                // both report a pivot ratio below the tolerance (their values differ by the
                // cancellation in det, which is of the order of eps / ratio)
                assert!(
                    p < RANK_TOLERANCE * 1.01 && q < RANK_TOLERANCE * 1.01,
                    "{p} {q}"
                );
            }
            (a, b) => {
                // only at the threshold itself may the two roundings of det differ
                let ratio = small / big;
                assert!(
                    (ratio / RANK_TOLERANCE - 1.0).abs() < 1e-3,
                    "{a:?} {b:?} at {ratio:e}"
                );
            }
        }
    }
    assert!(accepted > 1000 && rejected > 500, "{accepted} {rejected}");
    // a refusal at a pivot reports Cholesky's ratio bit for bit: a zero matrix,
    // a00 far below and exactly at the tolerance times the largest diagonal entry (at a
    // scale other than 1), against a diagonal entry of 1e3
    let edge = RANK_TOLERANCE * 4.0;
    for m in [
        [0.0; 4],
        [1e-12, 0.0, 0.0, 1e3],
        [3e-13, 1e-14, 1e-14, 1e3],
        [edge, 0.0, 0.0, 4.0],
        // and at the second pivot, exactly at the tolerance (det = tol * dmax * a00)
        [1.0, 0.0, 0.0, RANK_TOLERANCE],
        [2.0, 0.0, 0.0, 2.0 * RANK_TOLERANCE],
    ] {
        let (mut f, mut l) = (m, m);
        let (p, q) = (spd_factor(&mut f, 2), cholesky_in_place(&mut l, 2));
        assert!(p.is_err() && q.is_err(), "{m:?}: {p:?} {q:?}");
        let bits = |r: Result<(), f64>| r.unwrap_err().to_bits();
        assert_eq!(bits(p), bits(q), "{m:?}: {p:?} {q:?}");
    }
    // just above the tolerance both accept
    let (mut f, mut l) = ([edge * 1.5, 0.0, 0.0, 4.0], [edge * 1.5, 0.0, 0.0, 4.0]);
    assert_eq!(
        (spd_factor(&mut f, 2), cholesky_in_place(&mut l, 2)),
        (Ok(()), Ok(()))
    );
    for bad in [
        [0.0; 4],
        [f64::NAN, 0.0, 0.0, 1.0],
        [1.0, 1.0, 1.0, 1.0],
        [1.0, 0.0, 0.0, f64::NAN],
    ] {
        assert!(spd_factor(&mut bad.clone(), 2).is_err(), "{bad:?}");
    }
}

/// `cholesky_in_place` for k = 3, 4 and 6 (A = Jhat Jhat' of (13)/(36) above the 2x2
/// closed form): the factor it keeps (L below the diagonal, 1 / L_jj on it) multiplies back
/// to A; a refusal reports the failing pivot over the largest diagonal entry bit for bit
/// (that entry the last, so the search must reach it); a pivot exactly at the tolerance is
/// refused, the next float above it accepted; a zero matrix is refused with ratio 0 and a
/// NaN one refused.
#[test]
fn cholesky_factors_spd_matrices_and_reports_the_failing_pivot_ratio() {
    let mut rng = Rng(0xC401);
    for k in [3, 4, 6] {
        // A = B B' + k I: SPD and well conditioned
        let b = rng.vec(k * k);
        let mut a = vec![0.0; k * k];
        for r in 0..k {
            for c in 0..k {
                let dot: f64 = (0..k).map(|j| b[j * k + r] * b[j * k + c]).sum();
                a[c * k + r] = dot + if r == c { k as f64 } else { 0.0 };
            }
        }
        let mut f = a.clone();
        cholesky_in_place(&mut f, k).unwrap();
        let l = |r: usize, c: usize| match r.cmp(&c) {
            std::cmp::Ordering::Less => 0.0,
            std::cmp::Ordering::Equal => 1.0 / f[c * k + c],
            std::cmp::Ordering::Greater => f[c * k + r],
        };
        for r in 0..k {
            for c in 0..=r {
                let llt: f64 = (0..k).map(|j| l(r, j) * l(c, j)).sum();
                let want = a[c * k + r];
                assert!(
                    (llt - want).abs() < 1e-13 * k as f64 * want.abs().max(1.0),
                    "k {k}: (L L')[{r}, {c}] = {llt}, A = {want}"
                );
            }
        }
        // refusals on diagonal matrices whose largest entry 5 is the last one
        let diag = |d: &[f64]| {
            let mut m = vec![0.0; k * k];
            for (i, v) in d.iter().enumerate() {
                m[i * k + i] = *v;
            }
            m
        };
        let mut d = vec![1.0; k];
        d[k - 1] = 5.0;
        let edge = RANK_TOLERANCE * 5.0;
        for (j, pivot) in [(0, 1e-14), (1, 3e-13), (k - 2, edge), (1, 0.0), (1, -2.0)] {
            let mut dj = d.clone();
            dj[j] = pivot;
            let r = cholesky_in_place(&mut diag(&dj), k);
            assert_eq!(
                r.map_err(f64::to_bits),
                Err((pivot / 5.0).to_bits()),
                "k {k}, pivot {j} = {pivot}"
            );
        }
        let mut above = d.clone();
        above[1] = f64::from_bits(edge.to_bits() + 1);
        assert_eq!(cholesky_in_place(&mut diag(&above), k), Ok(()), "k {k}");
        let zero = cholesky_in_place(&mut vec![0.0; k * k], k);
        assert_eq!(zero.map_err(f64::to_bits), Err(0.0f64.to_bits()), "k {k}");
        let mut nan = d.clone();
        nan[k - 1] = f64::NAN;
        assert!(cholesky_in_place(&mut diag(&nan), k).is_err(), "k {k}");
    }
}
