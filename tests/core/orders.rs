//! Convergence orders by step halving, on the paper's arm and on a chain of three points: the
//! continuous loop's classical RK4 (fourth order: the error falls 16-fold per halving of the
//! step), the sampled loop's RK4 plant between updates (fourth order in the plant step), and the
//! sampled loop's zero-order hold with its Euler update of the estimates (first order in the
//! control period, against the continuous loop). A wrong RK4 stage (say the fourth evaluated at
//! `x + h k1`) keeps the method consistent but drops it to second order, which these see.

use avservo::loops::continuous::Record;
use avservo::loops::sampled::SampledSim;
use avservo::Scenario;

use crate::common::sampled::{chain_loop, ideal, Hold};

/// The state a record ends in: q, qd and the estimates.
fn final_state(r: &Record) -> Vec<f64> {
    let k = r.rows - 1;
    let row = |v: &Vec<f64>| {
        let w = v.len() / r.rows;
        v[k * w..(k + 1) * w].to_vec()
    };
    [&r.q, &r.qd, &r.theta_d, &r.theta_k, &r.theta_z]
        .into_iter()
        .flat_map(row)
        .collect()
}

/// Largest difference of two states, each entry relative to the reference's magnitude (at
/// least 1e-3 of the state's largest entry, so that entries near zero do not dominate).
fn distance(a: &[f64], b: &[f64]) -> f64 {
    let scale = b.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs() / y.abs().max(1e-3 * scale))
        .fold(0.0, f64::max)
}

/// The orders `log2(e(h) / e(h/2))` of the errors against a reference, checked in `range`.
fn orders(label: &str, errors: &[f64], range: std::ops::Range<f64>) {
    let orders: Vec<f64> = errors.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
    let shown: Vec<String> = errors.iter().map(|e| format!("{e:.3e}")).collect();
    eprintln!("{label}: errors {shown:?}, orders {orders:.3?}");
    assert!(
        errors[0] > 1e-11,
        "{label}: the test must resolve the error: {errors:?}"
    );
    for o in &orders {
        assert!(
            range.contains(o),
            "{label}: order {o:.3} not in {range:?} ({errors:.3?})"
        );
    }
}

/// The orders at steps `h`, `h/2`, `h/4` of the states `end(step)`, against `end(h / 64)`.
fn halving(label: &str, end: impl Fn(f64) -> Vec<f64>, h: f64, range: std::ops::Range<f64>) {
    let reference = end(h / 64.0);
    let errors: Vec<f64> = [h, h / 2.0, h / 4.0]
        .iter()
        .map(|&dt| distance(&end(dt), &reference))
        .collect();
    orders(label, &errors, range);
}

fn paper_final(dt: f64, duration: f64) -> Vec<f64> {
    let mut sc = Scenario::paper();
    sc.dt = dt;
    sc.duration = duration;
    let out = sc.simulation().unwrap().run();
    assert!(out.divergence.is_none(), "{:?}", out.divergence);
    final_state(&out.record)
}

fn chain_final(dt: f64, duration: f64) -> Vec<f64> {
    let mut cs = avservo::runs::chain_scenario::preset("ur5-triangle").unwrap();
    cs.dt = dt;
    cs.duration = duration;
    let (sim, _) = cs.build(None).unwrap();
    let (rec, div) = sim.run(1);
    assert!(div.is_none(), "{div:?}");
    final_state(&rec)
}

/// The continuous loop's RK4 on the paper's arm: the state (q, qd and every estimate) after
/// 0.25 s at steps of 250, 125 and 62.5 us against 3.9 us; the paper's gains have a mode near
/// -1960 1/s, so the steps stay well inside RK4's asymptotic range.
#[test]
fn continuous_rk4_is_fourth_order_on_the_paper_arm() {
    halving(
        "continuous RK4, paper's arm",
        |dt| paper_final(dt, 0.25),
        2.5e-4,
        3.6..4.4,
    );
}

/// The same on the UR5 with three feature points (the Section IV loop): steps of 1, 0.5 and
/// 0.25 ms against 16 us over 0.5 s.
#[test]
fn continuous_rk4_is_fourth_order_on_a_chain() {
    halving(
        "continuous RK4, ur5-triangle",
        |dt| chain_final(dt, 0.5),
        1e-3,
        3.6..4.4,
    );
}

/// The sampled loop's plant on a chain: under a held torque the UR5's state after 0.4 s at 2, 4
/// and 8 plant steps per 50 ms period against 256 (the paper's arm: tests/core/sampled.rs).
#[test]
fn the_sampled_plant_is_integrated_at_fourth_order_on_a_chain() {
    let cs = avservo::runs::chain_scenario::preset("ur5-triangle").unwrap();
    let torque = vec![0.0, -20.0, -5.0, 0.0, 0.0, 0.0];
    let end = |substeps: usize| -> Vec<f64> {
        let sim = SampledSim::build(
            cs.plant(),
            ideal(20.0, substeps),
            &cs.q0,
            &cs.qd0,
            0.4,
            None,
        )
        .unwrap();
        let out = sim.run(&mut Hold(torque.clone()));
        assert!(out.divergence.is_none(), "{:?}", out.divergence);
        final_state(&out.record)
    };
    let reference = end(256);
    let errors: Vec<f64> = [2, 4, 8]
        .iter()
        .map(|&s| distance(&end(s), &reference))
        .collect();
    orders("sampled RK4 plant, ur5-triangle", &errors, 3.6..4.4);
}

/// The zero-order hold and the Euler update of the estimates are first order in the control
/// period: on the UR5 with three points, with ideal sensors, the sampled loop at 4, 8 and 16 kHz
/// (the plant always at 16 kHz) against the continuous loop at 62.5 us, after 0.3 s (the paper's
/// arm: tests/core/sampled.rs).
#[test]
fn the_sampled_loop_converges_at_first_order_on_a_chain() {
    let t_end = 0.3;
    let reference = chain_final(6.25e-5, t_end);
    let mut cs = avservo::runs::chain_scenario::preset("ur5-triangle").unwrap();
    cs.duration = t_end;
    let errors: Vec<f64> = [4000.0, 8000.0, 16000.0]
        .iter()
        .map(|&rate| {
            let mut l = chain_loop(&cs);
            let sub = (16000.0 / rate) as usize;
            let s =
                SampledSim::build(l.plant, ideal(rate, sub), &l.q0, &l.qd0, t_end, None).unwrap();
            let out = s.run(&mut l.controller);
            assert!(out.divergence.is_none(), "{:?}", out.divergence);
            distance(&final_state(&out.record), &reference)
        })
        .collect();
    orders(
        "sampled loop vs continuous, ur5-triangle",
        &errors,
        0.8..1.3,
    );
}
