//! Criterion benchmarks of the hot path: one controller evaluation at a mid-run state, one
//! 1 ms RK4 step of the closed loop (four evaluations), and the whole 20 s paper run.

use std::hint::black_box;

use avservo::loops::sim::{estimates_of, q_of, qd_of, Simulation, State};
use avservo::Scenario;
use criterion::{criterion_group, criterion_main, Criterion};

/// The paper simulation and its state after `n` steps (a representative mid-run state).
fn mid_run(n: usize) -> (Simulation, f64, State) {
    let sim = Scenario::paper()
        .simulation()
        .expect("the paper scenario is valid");
    let mut x = sim.state0();
    for k in 0..n {
        sim.step(k as f64 * sim.dt, &mut x)
            .expect("the paper run does not diverge");
    }
    let t = n as f64 * sim.dt;
    (sim, t, x)
}

fn bench_evaluate(c: &mut Criterion) {
    let (sim, t, x) = mid_run(3000);
    let m = sim.plant.observe(t, &q_of(&x), &qd_of(&x)).measurement;
    let est = estimates_of(&x);
    c.bench_function("AdaptiveTracker::evaluate", |b| {
        b.iter(|| sim.tracker.evaluate(black_box(&m), black_box(&est)))
    });
}

fn bench_step(c: &mut Criterion) {
    let (sim, t, x) = mid_run(3000);
    let mut ws = sim.work();
    c.bench_function("Simulation::step (1 ms RK4)", |b| {
        b.iter(|| {
            let mut y = black_box(x);
            let st = sim.step_in(black_box(t), &mut y, &mut ws);
            black_box((st.is_ok(), y))
        })
    });
}

fn bench_run(c: &mut Criterion) {
    let sim = Scenario::paper()
        .simulation()
        .expect("the paper scenario is valid");
    let mut group = c.benchmark_group("whole run");
    group.sample_size(20);
    group.bench_function("Simulation::run (20 s, 20000 steps)", |b| {
        b.iter(|| black_box(&sim).run())
    });
    group.finish();
}

criterion_group!(benches, bench_evaluate, bench_step, bench_run);
criterion_main!(benches);
