//! The hot path allocates nothing: Simulation::step, AdaptiveTracker::evaluate (also when it
//! fails) and TrackerState::step, counted by a global allocator.
//!
//! Only allocations made by the current thread while its flag is set are counted, and the
//! measured regions are serialised by a mutex, so other test threads of this binary cannot
//! disturb a count.

use std::hint::black_box;

use crate::common::alloc::allocations_in;

use avservo::loops::sim::{estimates_of, q_of, qd_of, Simulation};
use avservo::Scenario;

fn paper_sim() -> Simulation {
    Scenario::paper().simulation().unwrap()
}

/// The counter sees allocations (so a zero below means something).
#[test]
fn counter_detects_allocations() {
    let (n, v) = allocations_in(|| {
        let v: Vec<f64> = black_box(Vec::with_capacity(16));
        let b = black_box(Box::new(1.0f64));
        (v, b)
    });
    assert!(n >= 2, "the counting allocator saw {n} allocations");
    drop(v);
    // A run allocates its record.
    let sim = paper_sim();
    let mut short = sim.clone();
    short.n_steps = 10;
    let (n, out) = allocations_in(|| short.run());
    assert!(n > 0 && out.record.rows == 11);
}

#[test]
fn simulation_step_allocates_nothing() {
    let sim = paper_sim();
    let mut x = sim.state0();
    // a run keeps one set of buffers (the convenience `step` makes its own)
    let mut ws = sim.work();
    for k in 0..10 {
        sim.step_in(k as f64 * sim.dt, &mut x, &mut ws).unwrap();
    }
    let (n, ok) = allocations_in(|| {
        let mut ok = true;
        for k in 10..1010 {
            ok &= black_box(sim.step_in(black_box(k as f64 * sim.dt), &mut x, &mut ws)).is_ok();
        }
        ok
    });
    assert!(ok, "a step failed");
    assert_eq!(n, 0, "1000 calls of Simulation::step allocated {n} times");
    // stage and the Lyapunov function too
    let (n, _) = allocations_in(|| {
        for _ in 0..1000 {
            let st = sim
                .stage_in(black_box(1.01), black_box(&x), &mut ws)
                .unwrap();
            let v = sim.lyapunov_value(
                1.01,
                &sim.plant.robot.inertia(&st.measurement.q),
                &estimates_of(&x),
                &st.control,
            );
            black_box(v);
        }
    });
    assert_eq!(n, 0, "stage + Lyapunov::value allocated {n} times");
}

#[test]
fn evaluate_allocates_nothing() {
    let sim = paper_sim();
    let mut x = sim.state0();
    for k in 0..300 {
        sim.step(k as f64 * sim.dt, &mut x).unwrap();
    }
    let m = sim.plant.observe(0.3, &q_of(&x), &qd_of(&x)).measurement;
    let est = estimates_of(&x);
    black_box(sim.tracker.evaluate(&m, &est).unwrap());
    let (n, ok) = allocations_in(|| {
        let mut ok = true;
        for _ in 0..1000 {
            ok &= black_box(sim.tracker.evaluate(black_box(&m), black_box(&est))).is_ok();
        }
        ok
    });
    assert!(ok);
    assert_eq!(
        n, 0,
        "1000 calls of AdaptiveTracker::evaluate allocated {n} times"
    );
    // The failure paths return a Cause without allocating either.
    let mut bad = m;
    bad.q[0] = f64::NAN;
    let mut bad_est = est;
    bad_est.theta_z[0] = 0.01;
    let mut rank_est = est;
    rank_est.theta_k = Default::default();
    let (n, errs) = allocations_in(|| {
        let mut errs = 0;
        for _ in 0..100 {
            errs += black_box(sim.tracker.evaluate(&bad, &est)).is_err() as usize;
            errs += black_box(sim.tracker.evaluate(&m, &bad_est)).is_err() as usize;
            errs += black_box(sim.tracker.evaluate(&m, &rank_est)).is_err() as usize;
        }
        errs
    });
    assert_eq!(errs, 300);
    assert_eq!(n, 0, "failing evaluations allocated {n} times");
}

#[test]
fn tracker_state_step_allocates_nothing() {
    let sc = Scenario::paper();
    let sim = paper_sim();
    let mut ts = sc.tracker_state().unwrap();
    let (q, qd) = (sc.q0, sc.qd0);
    for k in 0..10 {
        let m = sim.plant.observe(k as f64 * 1e-3, &q, &qd).measurement;
        ts.step(&m, 1e-3).unwrap();
    }
    let (n, ok) = allocations_in(|| {
        let mut ok = true;
        for k in 10..1010 {
            let m = sim
                .plant
                .observe(black_box(k as f64 * 1e-3), &q, &qd)
                .measurement;
            ok &= black_box(ts.step(&m, 1e-6)).is_ok();
        }
        ok
    });
    assert!(ok);
    assert_eq!(
        n, 0,
        "1000 calls of TrackerState::step (+ Plant::observe) allocated {n} times"
    );
}
