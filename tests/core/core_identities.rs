//! Identities of the control core's small pieces against independent dense models, at random
//! arguments, with full (non-diagonal) and diagonal gains alike:
//! - V (26)/(46) of `Lyapunov::value` equals `1/2 s'Ms + 1/2 sum dth' L^-1 dth + 1/2 dx' (K_p +
//!   alpha K_v) dx` written with nalgebra's dense inverse;
//! - the projection (24) of `Bounds::project` against its definition, case by case, with
//!   theta exactly on a bound (where the clip leaves it), beyond it and inside; `Bounds::clip`
//!   and `Bounds::contains` against the box.
//!
//! These are the survivors of a mutation run (docs/mutants.md): every test gain of the whole-run
//! tests is diagonal, so the dense branch of V was never exercised.

use avservo::control::multi::MultiEstimates;
use avservo::control::tracker::{Bounds, Gains};
use avservo::loops::lyapunov::Lyapunov;
use nalgebra::{DMatrix, DVector};

use crate::common::numeric::Rng;

/// A random SPD matrix `A A' + c I` (full), or a random positive diagonal one.
fn spd(rng: &mut Rng, n: usize, diagonal: bool) -> DMatrix<f64> {
    if diagonal {
        return DMatrix::from_diagonal(&DVector::from_fn(n, |_, _| rng.range(0.2, 3.0)));
    }
    let a = DMatrix::from_fn(n, n, |_, _| rng.range(-1.0, 1.0));
    &a * a.transpose() + DMatrix::identity(n, n) * 0.3
}

fn random(rng: &mut Rng, n: usize, lo: f64, hi: f64) -> Vec<f64> {
    (0..n).map(|_| rng.range(lo, hi)).collect()
}

fn dense_v(gains: &Gains, mq: &DMatrix<f64>, s: &[f64], dth: [&[f64]; 3], dx: &[f64]) -> f64 {
    let s = DVector::from_column_slice(s);
    let dx = DVector::from_column_slice(dx);
    let mut v = (s.transpose() * mq * &s)[0];
    for (l, d) in [&gains.l_d, &gains.l_k, &gains.l_z].iter().zip(dth) {
        let d = DVector::from_column_slice(d);
        let inv = DMatrix::clone(l).try_inverse().unwrap();
        v += (d.transpose() * inv * &d)[0];
    }
    let w = &gains.kp + &gains.kv * gains.alpha;
    v += (dx.transpose() * w * &dx)[0];
    0.5 * v
}

#[test]
fn lyapunov_value_is_the_dense_quadratic_form_for_full_and_diagonal_gains() {
    let mut rng = Rng::new(0x1d_2024);
    // (n, m, p, n_k, n_z) of the paper and of chains with several points
    for &(n, m, p, nk, nz) in &[(3, 1, 10, 6, 3), (6, 2, 12, 9, 4), (7, 3, 8, 5, 6)] {
        for case in 0..24 {
            // every combination of full/diagonal over the four matrices appears
            let diag = |k: usize| (case >> k) & 1 == 1;
            let gains = Gains {
                kp: spd(&mut rng, 2 * m, diag(0)),
                kv: spd(&mut rng, 2 * m, diag(0)),
                alpha: rng.range(0.5, 5.0),
                l_d: spd(&mut rng, p, diag(1)),
                l_k: spd(&mut rng, nk, diag(2)),
                l_z: spd(&mut rng, nz, diag(3)),
                k_s: DMatrix::zeros(n, n),
                ramp: avservo::control::tracker::Ramp::NONE,
                depth_desired: false,
                predict_image: false,
                composite: 0.0,
            };
            let truth = (
                random(&mut rng, p, -2.0, 2.0),
                random(&mut rng, nk, -2.0, 2.0),
                random(&mut rng, nz, 0.5, 3.0),
            );
            let lyap = Lyapunov::new(&gains, &truth.0, &truth.1, &truth.2);
            let mq = spd(&mut rng, n, false);
            let mut s = random(&mut rng, n, -1.0, 1.0);
            let mut est = (
                random(&mut rng, p, -2.0, 2.0),
                random(&mut rng, nk, -2.0, 2.0),
                random(&mut rng, nz, 0.5, 3.0),
            );
            // exact zeros in s and in the estimate errors (skipped terms must stay skipped
            // only when they are zero)
            if case % 3 == 0 {
                s[case % n] = 0.0;
                est.0[case % p] = truth.0[case % p];
                est.1[case % nk] = truth.1[case % nk];
                est.2[case % nz] = truth.2[case % nz];
            }
            let dx = random(&mut rng, 2 * m, -50.0, 50.0);
            let got = lyap.value(
                0.0,
                mq.as_slice(),
                &s,
                &MultiEstimates {
                    theta_d: &est.0,
                    theta_k: &est.1,
                    theta_z: &est.2,
                },
                &dx,
            );
            let dth: Vec<Vec<f64>> = [(&truth.0, &est.0), (&truth.1, &est.1), (&truth.2, &est.2)]
                .iter()
                .map(|(t, e)| t.iter().zip(e.iter()).map(|(a, b)| a - b).collect())
                .collect();
            let want = dense_v(&gains, &mq, &s, [&dth[0], &dth[1], &dth[2]], &dx);
            assert!(
                (got - want).abs() <= 1e-12 * want.abs(),
                "n={n} m={m} case {case}: V = {got}, dense {want}"
            );
            assert_eq!(lyap.truth(), (&truth.0[..], &truth.1[..], &truth.2[..]));
        }
    }
}

/// (24) by its definition: component i of the rate is zeroed iff theta_i is on or beyond a
/// bound and the rate does not point back into the box.
fn projected(theta: f64, rate: f64, lo: f64, hi: f64) -> f64 {
    let out_hi = theta >= hi && rate > 0.0;
    let out_lo = theta <= lo && rate < 0.0;
    if out_hi || out_lo {
        0.0
    } else {
        rate
    }
}

#[test]
fn projection_zeroes_exactly_the_outward_rates_on_or_beyond_a_bound() {
    let lo = [0.5, -1.0, 2.0, 0.1];
    let hi = [1.5, 1.0, 2.5, 0.2];
    let bounds = Bounds {
        min: DVector::from_column_slice(&lo),
        max: DVector::from_column_slice(&hi),
    };
    let mut rng = Rng::new(24);
    let mut frozen = 0;
    let mut kept_on_bound = 0;
    for _ in 0..4000 {
        let mut theta = [0.0; 4];
        let mut rate = [0.0; 4];
        for i in 0..4 {
            let w = hi[i] - lo[i];
            // on a bound exactly (as the clip leaves it), beyond, or inside
            theta[i] = match rng.next_u64() % 5 {
                0 => lo[i],
                1 => hi[i],
                2 => lo[i] - rng.range(0.0, w),
                3 => hi[i] + rng.range(0.0, w),
                _ => rng.range(lo[i], hi[i]),
            };
            rate[i] = rng.range(-1.0, 1.0);
        }
        let mut got = rate;
        bounds.project(&theta, &mut got);
        for i in 0..4 {
            let want = projected(theta[i], rate[i], lo[i], hi[i]);
            assert_eq!(
                got[i], want,
                "component {i}: theta {} in [{}, {}], rate {}",
                theta[i], lo[i], hi[i], rate[i]
            );
            if want == 0.0 {
                frozen += 1;
            } else if theta[i] == lo[i] || theta[i] == hi[i] {
                kept_on_bound += 1;
            }
        }
    }
    // both branches of (24) were exercised, on the bound itself too
    assert!(
        frozen > 1000 && kept_on_bound > 500,
        "{frozen} {kept_on_bound}"
    );
}

#[test]
fn clip_and_contains_are_the_box() {
    let lo = [0.5, -1.0, 2.0];
    let hi = [1.5, 1.0, 2.5];
    let bounds = Bounds {
        min: DVector::from_column_slice(&lo),
        max: DVector::from_column_slice(&hi),
    };
    let mut rng = Rng::new(7);
    for _ in 0..2000 {
        let theta: Vec<f64> = (0..3)
            .map(|i| rng.range(lo[i] - 1.0, hi[i] + 1.0))
            .collect();
        let inside = (0..3).all(|i| lo[i] <= theta[i] && theta[i] <= hi[i]);
        assert_eq!(bounds.contains(&theta), inside, "{theta:?}");
        let mut c = theta.clone();
        bounds.clip(&mut c);
        for i in 0..3 {
            assert_eq!(c[i], theta[i].max(lo[i]).min(hi[i]));
        }
        assert!(bounds.contains(&c));
    }
    // the box's own corners are inside
    assert!(bounds.contains(&lo) && bounds.contains(&hi));
}
