//! Criterion benchmarks of the generic chain dynamics (rust/chain): the Slotine–Li regressor
//! and its products `Y theta`, `Y^T s`, the Slotine–Li torque, forward dynamics (ABA, and
//! CRBA + Cholesky) and the mass matrix, for the UR5 and the PUMA 560. Successive calls
//! alternate between two configurations, so every call computes its joints' sines and cosines
//! (the workspaces remember those of the last q).

use std::cell::Cell;
use std::hint::black_box;

use avservo::models::robot::chain::dynamics::Dynamics;
use avservo::models::robot::chain::presets::{puma560, ur5};
use avservo::models::robot::chain::SerialChain;
use criterion::{criterion_group, criterion_main, Criterion};

/// A representative state of a 6-joint chain.
fn state(n: usize) -> [Vec<f64>; 5] {
    let f = |k: f64| {
        (0..n)
            .map(|i| (0.37 * (i as f64 + 1.0) * k).sin())
            .collect()
    };
    [f(1.0), f(2.0), f(3.0), f(4.0), f(5.0)]
}

/// Two configurations handed out in turn.
struct Alternate {
    qs: [Vec<f64>; 2],
    k: Cell<usize>,
}

impl Alternate {
    fn next(&self) -> &[f64] {
        self.k.set(1 - self.k.get());
        &self.qs[self.k.get()]
    }
}

fn bench_chain(c: &mut Criterion, name: &str, chain: &SerialChain) {
    let mut dynws = Dynamics::new(chain);
    let [q0, qd, v, a, u] = state(chain.dof());
    let q = Alternate {
        qs: [q0.clone(), q0.iter().map(|x| x + 1e-3).collect()],
        k: Cell::new(0),
    };
    c.bench_function(&format!("{name} regressor"), |b| {
        b.iter(|| {
            black_box(&mut dynws)
                .regressor(chain, black_box(q.next()), &qd, &v, &a)
                .len()
        })
    });
    c.bench_function(&format!("{name} slotine_li"), |b| {
        b.iter(|| black_box(&mut dynws).slotine_li(chain, black_box(q.next()), &qd, &v, &a)[0])
    });
    c.bench_function(&format!("{name} forward_dynamics"), |b| {
        b.iter(|| {
            black_box(&mut dynws)
                .forward_dynamics(chain, black_box(q.next()), &qd, &u)
                .map(|x| x[0])
        })
    });
    c.bench_function(&format!("{name} forward_dynamics_crba"), |b| {
        b.iter(|| {
            black_box(&mut dynws)
                .forward_dynamics_crba(chain, black_box(q.next()), &qd, &u)
                .map(|x| x[0])
        })
    });
    let theta: Vec<f64> = (0..chain.n_params())
        .map(|i| (0.7 * i as f64).sin())
        .collect();
    c.bench_function(&format!("{name} regressor_mul"), |b| {
        b.iter(|| {
            black_box(&mut dynws).regressor_mul(chain, black_box(q.next()), &qd, &v, &a, &theta)[0]
        })
    });
    c.bench_function(&format!("{name} regressor_tr_mul"), |b| {
        b.iter(|| {
            black_box(&mut dynws).regressor_tr_mul(chain, black_box(q.next()), &qd, &v, &a, &u)[0]
        })
    });
    c.bench_function(&format!("{name} regressor_mul_and_tr_mul"), |b| {
        b.iter(|| {
            let (m, t) = black_box(&mut dynws).regressor_mul_and_tr_mul(
                chain,
                black_box(q.next()),
                &qd,
                &v,
                &a,
                &theta,
                &u,
            );
            m[0] + t[0]
        })
    });
    c.bench_function(&format!("{name} mass_matrix"), |b| {
        b.iter(|| black_box(&mut dynws).mass_matrix(chain, black_box(q.next()))[(0, 0)])
    });
}

fn benches(c: &mut Criterion) {
    bench_chain(c, "ur5", &ur5().0);
    bench_chain(c, "puma560", &puma560().0);
}

criterion_group!(chain, benches);
criterion_main!(chain);
