//! The projection (24) and the clip of theta_z_hat in whole runs where a bound is active for a
//! long part of the run: the paper's scenario (Section III, `Simulation`) and two chains
//! (Section IV, `MultiSim`: `ur5`, one point with a rest-posture null space and joint damping;
//! `puma560-two-points`, two points with joint-limit avoidance).
//!
//! V (26)/(46) is non-increasing with the projection, (30)–(31)/(49)–(50), only if the true
//! theta_z lies in the box. So the box is tight around an initial estimate close to the truth:
//! the adaptation then drives components onto a bound, where they stay while the raw rate
//! points outward (the paper's own theta_z_hat(0) = [1.5, 0.4, 0.4] is 0.5 m from the truth
//! [2, 0.5, 0.5], so no box holding both is tight). Checked:
//! - V never increases from one step to the next (RK4 error aside);
//! - the rate of theta_z is zero exactly when (24) says so (the component on or beyond a bound
//!   and the raw rate (23)/(43) pointing outward), and equal to the raw rate bit for bit
//!   otherwise; the raw rate is the same tracker's with an unbounded box;
//! - the clip after each RK4 step keeps theta_z_hat inside the box;
//! - at recorded states where (24) freezes a component, dV/dt along the flow (a finite difference)
//!   equals (30)/(49) with its projection term `-dth_z' (I - Phi) Y_z' Zhat^-1 e`, which is
//!   < 0 there.

use std::sync::OnceLock;

use avservo::control::multi::{MultiEstimates, MultiMeasurement};
use avservo::control::paper::{Estimates, Measurement};
use avservo::loops::multisim::MultiSim;
use avservo::loops::sim::{state_from, Simulation};
use avservo::runs::chain_scenario::{preset, BoundsSpec};
use avservo::Scenario;
use nalgebra::{DVector, Vector2, Vector3};

use crate::common::lyapunov;

enum Sim {
    Paper(Box<Simulation>),
    Chain(Box<MultiSim>),
}

/// One run and the rates of theta_z at each of its recorded states.
struct Case {
    name: String,
    nz: usize,
    min: Vec<f64>,
    max: Vec<f64>,
    t: Vec<f64>,
    /// theta_z_hat at every step (row-major, nz per row).
    theta_z: Vec<f64>,
    /// V (26)/(46) at every step.
    v: Vec<f64>,
    /// The tracker's rate of theta_z (after (24)) and the raw rate (unbounded box).
    rate: Vec<f64>,
    raw: Vec<f64>,
    /// The closed-loop state of every step, `[q, qd, theta_d, theta_k, theta_z]`.
    states: Vec<Vec<f64>>,
    sim: Sim,
}

impl Case {
    fn rows(&self) -> usize {
        self.t.len()
    }
    fn row<'a>(&self, a: &'a [f64], k: usize) -> &'a [f64] {
        &a[self.nz * k..self.nz * (k + 1)]
    }
    /// Whether a component of step k sits on a bound (the clip puts it exactly there).
    fn on_bound(&self, k: usize) -> bool {
        let tz = self.row(&self.theta_z, k);
        (0..self.nz).any(|i| tz[i] == self.min[i] || tz[i] == self.max[i])
    }
}

/// The paper's scenario with theta_z_hat(0) = [1.99, 0.499, 0.501] and the box
/// truth +- [0.02, 0.002, 0.002] (the truth is [2, 0.5, 0.5]).
fn paper_case() -> Case {
    let mut sc = Scenario::paper();
    let truth = Vector3::new(2.0, 0.5, 0.5);
    let w = Vector3::new(0.02, 0.002, 0.002);
    sc.estimate.theta_z = Vector3::new(1.99, 0.499, 0.501);
    sc.theta_z_bounds.min = truth - w;
    sc.theta_z_bounds.max = truth + w;
    let sim = sc.simulation().expect("a valid scenario");
    let out = sim.run();
    assert!(out.divergence.is_none(), "paper: {:?}", out.divergence);
    let r = out.record;
    let mut raw_tracker = sim.tracker.clone();
    raw_tracker.bounds.min.fill(f64::NEG_INFINITY);
    raw_tracker.bounds.max.fill(f64::INFINITY);
    let (mut rate, mut raw, mut states) = (Vec::new(), Vec::new(), Vec::new());
    for k in 0..r.rows {
        let v3 = |a: &[f64], w: usize| Vector3::from_column_slice(&a[w * k..w * k + 3]);
        let v2 = |a: &[f64]| Vector2::from_column_slice(&a[2 * k..2 * k + 2]);
        let m = Measurement {
            t: r.t[k],
            q: v3(&r.q, 3),
            qd: v3(&r.qd, 3),
            x: v2(&r.x),
            xdot: v2(&r.xdot),
        };
        let est = Estimates {
            theta_d: nalgebra::SVector::from_column_slice(&r.theta_d[10 * k..10 * k + 10]),
            theta_k: nalgebra::SVector::from_column_slice(&r.theta_k[6 * k..6 * k + 6]),
            theta_z: v3(&r.theta_z, 3),
        };
        let c = sim.tracker.evaluate(&m, &est).expect("evaluate");
        let c_raw = raw_tracker.evaluate(&m, &est).expect("evaluate, unbounded");
        rate.extend_from_slice(c.rates.theta_z.as_slice());
        raw.extend_from_slice(c_raw.rates.theta_z.as_slice());
        states.push(state_from(&m.q, &m.qd, &est).as_slice().to_vec());
    }
    Case {
        name: "paper".into(),
        nz: 3,
        min: sim.tracker.bounds.min.as_slice().to_vec(),
        max: sim.tracker.bounds.max.as_slice().to_vec(),
        t: r.t,
        theta_z: r.theta_z,
        v: r.lyapunov,
        rate,
        raw,
        states,
        sim: Sim::Paper(Box::new(sim)),
    }
}

/// A chain preset with theta_z_hat(0) = the true theta_z and the box theta_z(0) +- `relative`
/// of it.
fn chain_case(name: &str, relative: f64) -> Case {
    let base = preset(name).unwrap();
    let (sim0, _) = base.build(None).unwrap();
    let (_, _, truth) = sim0.truth();
    let mut sc = base.clone();
    // theta_z's entries are uncertain quantities themselves (offsets, camera position)
    for (i, q) in sim0.tracker.camera.theta_z_names().iter().enumerate() {
        sc.estimate.initial.retain(|(n, _)| n != q);
        sc.estimate.initial.push((q.clone(), truth[i]));
    }
    sc.bounds = BoundsSpec::Relative {
        relative,
        absolute: 0.0,
    };
    let (sim, init) = sc.build(None).expect("a valid scenario");
    assert_eq!(init.theta_z, truth, "{name}: theta_z(0) is the truth");
    let (r, err) = sim.run(1);
    assert!(err.is_none(), "{name}: {err:?}");
    let l = sim.layout;
    let (n, m2) = (l.n, 2 * sim.plant.points.len());
    let mut raw_tracker = sim.tracker.clone();
    raw_tracker.bounds.min.fill(f64::NEG_INFINITY);
    raw_tracker.bounds.max.fill(f64::INFINITY);
    let (mut ws, mut ws_raw) = (sim.tracker.workspace(), raw_tracker.workspace());
    let (mut rate, mut raw, mut states) = (Vec::new(), Vec::new(), Vec::new());
    for k in 0..r.rows {
        let meas = MultiMeasurement {
            t: r.t[k],
            q: &r.q[n * k..n * (k + 1)],
            qd: &r.qd[n * k..n * (k + 1)],
            x: &r.x[m2 * k..m2 * (k + 1)],
            xdot: &r.xdot[m2 * k..m2 * (k + 1)],
        };
        let est = MultiEstimates {
            theta_d: &r.theta_d[l.nd * k..l.nd * (k + 1)],
            theta_k: &r.theta_k[l.nk * k..l.nk * (k + 1)],
            theta_z: &r.theta_z[l.nz * k..l.nz * (k + 1)],
        };
        sim.tracker
            .evaluate(&meas, &est, &mut ws)
            .expect("evaluate");
        raw_tracker
            .evaluate(&meas, &est, &mut ws_raw)
            .expect("evaluate, unbounded");
        rate.extend_from_slice(ws.rate_z());
        raw.extend_from_slice(ws_raw.rate_z());
        states.push([meas.q, meas.qd, est.theta_d, est.theta_k, est.theta_z].concat());
    }
    Case {
        name: name.into(),
        nz: l.nz,
        min: sim.tracker.bounds.min.as_slice().to_vec(),
        max: sim.tracker.bounds.max.as_slice().to_vec(),
        t: r.t,
        theta_z: r.theta_z,
        v: r.lyapunov,
        rate,
        raw,
        states,
        sim: Sim::Chain(Box::new(sim)),
    }
}

/// The runs, computed once for all the tests of this file.
fn cases() -> &'static [Case] {
    static CASES: OnceLock<Vec<Case>> = OnceLock::new();
    CASES.get_or_init(|| {
        vec![
            paper_case(),
            chain_case("ur5", 3e-4),
            chain_case("puma560-two-points", 1e-3),
        ]
    })
}

/// A bound is active for a long part of every run (measured: 45.6 % of the steps for the
/// paper, 55.1 % for ur5, 61.5 % for puma560-two-points), and V never increases from one step
/// to the next. V decreases at every step of these runs (by at least 7.0e-8 for the paper with
/// V(0) = 7.7e3, 6.6e-7 and 1.2e-6 for the chains with V(0) = 55 and 177); the tolerance
/// 1e-12 V(0) is the scale of RK4's error on V.
///
/// The step-to-step check alone cannot see a missing projection or clip, and does not
/// (measured with each planted): without (24) the flow's Vdot is the bound (31)/(50) <= 0, and
/// the clip only moves theta_z_hat toward a box that holds the truth. The projection's effect
/// on V is checked by `lyapunov_derivative_on_a_bound_matches_30_and_49`; without the clip the
/// active fraction below fails (the components sit beyond the bounds, never on them).
#[test]
fn lyapunov_function_never_increases_while_bounds_are_active() {
    for c in cases() {
        let active = (0..c.rows()).filter(|&k| c.on_bound(k)).count();
        let fraction = active as f64 / c.rows() as f64;
        let v0 = c.v[0];
        let tol = 1e-12 * v0;
        let (k_worst, rise) =
            c.v.windows(2)
                .map(|w| w[1] - w[0])
                .enumerate()
                .max_by(|a, b| a.1.total_cmp(&b.1))
                .unwrap();
        eprintln!(
            "{}: a bound active in {:.1} % of {} steps; V(0) = {v0:.4e}, largest step-to-step change {rise:.3e} (at t = {:.3} s), tolerance {tol:.1e}",
            c.name,
            100.0 * fraction,
            c.rows(),
            c.t[k_worst + 1]
        );
        assert!(
            fraction > 0.3,
            "{}: a bound is active in only {:.1} % of the steps",
            c.name,
            100.0 * fraction
        );
        for (k, w) in c.v.windows(2).enumerate() {
            assert!(
                w[1] - w[0] <= tol,
                "{}: V rose by {:.3e} (tolerance {tol:.1e}) at t = {} s, a bound active: {}",
                c.name,
                w[1] - w[0],
                c.t[k + 1],
                c.on_bound(k)
            );
        }
    }
}

/// (24) at every recorded state: the rate of component i is exactly zero when theta_i is on
/// (or beyond) its max and the raw rate is >= 0, or on (or beyond) its min and the raw rate is
/// <= 0; otherwise it is the raw rate, bit for bit. Components are frozen for a large part of
/// the run, and they do leave the bounds again (the raw rate turns inward within an RK4 step,
/// so a recorded state on a bound always has an outward raw rate in these runs).
#[test]
fn rate_is_zero_exactly_when_a_bound_is_active_and_the_raw_rate_points_outward() {
    for c in cases() {
        let (mut frozen_steps, mut leaving) = (0usize, 0usize);
        for k in 0..c.rows() {
            let (tz, rate, raw) = (c.row(&c.theta_z, k), c.row(&c.rate, k), c.row(&c.raw, k));
            let mut frozen_here = false;
            for i in 0..c.nz {
                let frozen =
                    (tz[i] >= c.max[i] && raw[i] >= 0.0) || (tz[i] <= c.min[i] && raw[i] <= 0.0);
                if frozen {
                    frozen_here = true;
                    assert!(
                        rate[i] == 0.0,
                        "{} t = {}: theta_z[{i}] = {} on a bound [{}, {}] with outward raw rate {:e}, but rate {:e}",
                        c.name,
                        c.t[k],
                        tz[i],
                        c.min[i],
                        c.max[i],
                        raw[i],
                        rate[i]
                    );
                } else {
                    assert!(
                        rate[i].to_bits() == raw[i].to_bits(),
                        "{} t = {}: theta_z[{i}] = {} in [{}, {}] not frozen, rate {:e} != raw {:e}",
                        c.name,
                        c.t[k],
                        tz[i],
                        c.min[i],
                        c.max[i],
                        rate[i],
                        raw[i]
                    );
                }
            }
            frozen_steps += frozen_here as usize;
            if k + 1 < c.rows() {
                let next = c.row(&c.theta_z, k + 1);
                leaving += (0..c.nz)
                    .filter(|&i| {
                        (tz[i] == c.min[i] || tz[i] == c.max[i])
                            && next[i] > c.min[i]
                            && next[i] < c.max[i]
                    })
                    .count();
            }
        }
        let fraction = frozen_steps as f64 / c.rows() as f64;
        eprintln!(
            "{}: a rate zeroed by (24) in {:.1} % of the steps; a component left a bound {leaving} times",
            c.name,
            100.0 * fraction
        );
        assert!(
            fraction > 0.3,
            "{}: (24) froze a component in only {:.1} % of the steps",
            c.name,
            100.0 * fraction
        );
        assert!(leaving > 0, "{}: no component ever left a bound", c.name);
    }
}

/// The clip after each RK4 step (`Simulation::advance_in`, `MultiSim::advance`): theta_z_hat
/// lies in the box at every recorded step (an RK4 step that starts inside the box can end
/// beyond a bound: (24) only stops a component that is already on it).
#[test]
fn clip_keeps_theta_z_inside_the_box() {
    for c in cases() {
        for k in 0..c.rows() {
            for (i, &v) in c.row(&c.theta_z, k).iter().enumerate() {
                let (lo, hi) = (c.min[i], c.max[i]);
                assert!(
                    v >= lo && v <= hi,
                    "{} t = {}: theta_z[{i}] = {v} outside [{lo}, {hi}] (by {:e})",
                    c.name,
                    c.t[k],
                    (v - hi).max(lo - v)
                );
            }
        }
    }
}

/// At recorded states where (24) freezes a component (twelve spread over each run), the
/// finite-difference dV/dt along the flow equals (30)/(49) with the projection's term; that
/// term is <= 0, and well above the tolerance at some of these states (so a missing
/// projection, which leaves the flow's Vdot at the bound (31)/(50), is seen).
#[test]
fn lyapunov_derivative_on_a_bound_matches_30_and_49() {
    for c in cases() {
        let frozen: Vec<usize> = (0..c.rows())
            .filter(|&k| {
                let (tz, raw) = (c.row(&c.theta_z, k), c.row(&c.raw, k));
                (0..c.nz).any(|i| lyapunov::frozen(tz[i], raw[i], c.min[i], c.max[i]))
            })
            .collect();
        assert!(!frozen.is_empty(), "{}: no frozen state", c.name);
        let (mut largest, mut worst): (f64, f64) = (0.0, 0.0);
        for j in 0..12 {
            let k = frozen[j * (frozen.len() - 1) / 11];
            let t = c.t[k];
            let (vd, fd) = match &c.sim {
                Sim::Paper(sim) => {
                    let x = avservo::loops::sim::State::from_column_slice(&c.states[k]);
                    (
                        lyapunov::paper_vdot(sim, t, &x),
                        lyapunov::paper_vdot_fd(sim, t, &x),
                    )
                }
                Sim::Chain(sim) => {
                    let x = DVector::from_column_slice(&c.states[k]);
                    (
                        lyapunov::chain_vdot(sim, t, &x),
                        lyapunov::chain_vdot_fd(sim, t, &x),
                    )
                }
            };
            let tol = vd.tolerance();
            assert!(vd.frozen > 0, "{} t = {t}: no component frozen", c.name);
            assert!(
                vd.projection <= 0.0,
                "{} t = {t}: the (I - Phi) term {:e} is positive",
                c.name,
                vd.projection
            );
            assert!(
                (fd - vd.analytic()).abs() <= tol,
                "{} t = {t}: dV/dt (FD) = {fd:e}, (30)/(49) = {:e} (bound {:e}, projection term {:e}), tolerance {tol:.1e}",
                c.name,
                vd.analytic(),
                vd.bound,
                vd.projection
            );
            largest = largest.max(-vd.projection / tol);
            worst = worst.max((fd - vd.analytic()).abs() / vd.analytic().abs());
        }
        eprintln!(
            "{}: the projection term is up to {largest:.1e} times the tolerance; largest relative difference FD vs (30)/(49) {worst:.1e}",
            c.name
        );
        assert!(
            largest > 10.0,
            "{}: the projection term is never significant",
            c.name
        );
    }
}
