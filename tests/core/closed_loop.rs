//! Whole runs: the paper scenario (spec "What an independent implementation shows"), the
//! paper's literal adaptation gains (a clean divergence error), determinism, and the standalone
//! TrackerState driving a plant it does not own.

use avservo::loops::sim::{Outcome, Record};
use avservo::plants::plant::Plant;
use avservo::{Error, Scenario};
use nalgebra::{Matrix3, SMatrix, Vector3};

fn image_error(r: &Record, k: usize) -> f64 {
    let du = r.x[2 * k] - r.x_d[2 * k];
    let dv = r.x[2 * k + 1] - r.x_d[2 * k + 1];
    (du * du + dv * dv).sqrt()
}

fn paper_run() -> Outcome {
    Scenario::paper().simulation().expect("valid").run()
}

/// Every array of the record, in a fixed order.
fn arrays(r: &Record) -> [(&'static str, &Vec<f64>); 15] {
    [
        ("t", &r.t),
        ("q", &r.q),
        ("qd", &r.qd),
        ("x", &r.x),
        ("xdot", &r.xdot),
        ("x_d", &r.x_d),
        ("xd_d", &r.xd_d),
        ("u", &r.u),
        ("theta_d", &r.theta_d),
        ("theta_k", &r.theta_k),
        ("theta_z", &r.theta_z),
        ("z", &r.z),
        ("z_hat", &r.z_hat),
        ("s", &r.s),
        ("lyapunov", &r.lyapunov),
    ]
}

/// The spec's claims for the paper scenario, all from one run.
#[test]
fn paper_scenario_converges_as_the_spec_says() {
    let out = paper_run();
    assert!(out.divergence.is_none(), "diverged: {:?}", out.divergence);
    let r = &out.record;
    // k = 0..20000 at dt = 1 ms
    assert_eq!(r.rows, 20001);
    assert_eq!(r.t.len(), 20001);
    for (name, a) in arrays(r) {
        assert_eq!(a.len() % r.rows, 0, "{name}");
        assert!(
            a.iter().all(|v| v.is_finite()),
            "{name} has a non-finite value"
        );
    }
    assert_eq!(r.t[0], 0.0);
    assert!((r.t[20000] - 20.0).abs() < 1e-9);
    // 40.9 px initially
    let e0 = image_error(r, 0);
    assert!((e0 - 40.9).abs() <= 0.1, "initial error {e0}");
    // below 1 px at every recorded t >= 0.5 s
    let mut worst_after = 0.0f64;
    for k in 0..r.rows {
        if r.t[k] >= 0.5 {
            let e = image_error(r, k);
            worst_after = worst_after.max(e);
            assert!(e < 1.0, "image error {e} px at t = {}", r.t[k]);
        }
    }
    // V non-increasing step to step, up to the RK4 allowance of 1e-6
    let mut max_increase = f64::NEG_INFINITY;
    for k in 1..r.rows {
        let inc = r.lyapunov[k] - r.lyapunov[k - 1];
        max_increase = max_increase.max(inc);
        assert!(inc <= 1e-6, "V increased by {inc} at t = {}", r.t[k]);
    }
    // peak torque about 7.8e3 N m
    let umax = r.u.iter().fold(0.0f64, |a, &b| a.max(b.abs()));
    assert!((7.5e3..=8.1e3).contains(&umax), "peak |u| = {umax}");
    // the recorded z and z_hat are positive, theta_z_hat within its bounds
    let b = Scenario::paper().theta_z_bounds;
    for k in 0..r.rows {
        assert!(r.z[k] > 0.0 && r.z_hat[k] > 0.0);
        for i in 0..3 {
            let v = r.theta_z[3 * k + i];
            assert!(v >= b.min[i] && v <= b.max[i]);
        }
    }
    eprintln!(
        "paper run: initial error {e0:.4} px, worst error for t >= 0.5 s {worst_after:.4} px, \
         largest step-to-step change of V {max_increase:e}, peak |u| {umax:.1} N m"
    );
}

/// Two runs of the same scenario are bit-identical in every recorded array.
#[test]
fn runs_are_bit_identical() {
    let a = paper_run();
    let b = paper_run();
    assert_eq!(a.divergence, b.divergence);
    assert_eq!(a.record.rows, b.record.rows);
    for ((name, x), (_, y)) in arrays(&a.record).into_iter().zip(arrays(&b.record)) {
        assert_eq!(x.len(), y.len(), "{name}");
        let bits_x: Vec<u64> = x.iter().map(|v| v.to_bits()).collect();
        let bits_y: Vec<u64> = y.iter().map(|v| v.to_bits()).collect();
        assert!(bits_x == bits_y, "{name} differs between two runs");
    }
}

/// The record of run() is what Simulation::step produces from x0, row by row (bitwise).
#[test]
fn run_record_matches_manual_stepping() {
    let sim = Scenario::paper().simulation().unwrap();
    let out = sim.run();
    let r = &out.record;
    let mut x = sim.state0();
    for k in 0..2000 {
        let t = k as f64 * sim.dt;
        let st = sim.step(t, &mut x).unwrap();
        assert_eq!(st.measurement.t.to_bits(), r.t[k].to_bits());
        for i in 0..3 {
            assert_eq!(st.measurement.q[i].to_bits(), r.q[3 * k + i].to_bits());
            assert_eq!(st.measurement.qd[i].to_bits(), r.qd[3 * k + i].to_bits());
            assert_eq!(st.control.u[i].to_bits(), r.u[3 * k + i].to_bits());
        }
        assert_eq!(st.control.z_hat.to_bits(), r.z_hat[k].to_bits());
        assert_eq!(st.z.to_bits(), r.z[k].to_bits());
    }
}

/// The paper's literal L_k = L_z = 10 I: the run must stop with a divergence error at a finite
/// time in (0, 20] s, and everything recorded before it must be finite (no NaN).
#[test]
fn literal_paper_gains_diverge_cleanly() {
    let mut sc = Scenario::paper();
    sc.gains.l_k = SMatrix::<f64, 6, 6>::identity() * 10.0;
    sc.gains.l_z = Matrix3::identity() * 10.0;
    let out = sc
        .simulation()
        .expect("the literal gains are valid SPD matrices")
        .run();
    let r = &out.record;
    match &out.divergence {
        Some(Error::Divergence { t, cause }) => {
            eprintln!(
                "literal L_k = L_z = 10 I: diverged at t = {t} s: {cause} ({} rows recorded)",
                r.rows
            );
            assert!(t.is_finite() && *t > 0.0 && *t <= 20.0, "t = {t}");
            assert!(!cause.is_empty());
            // The record stops at the last good step.
            assert!(r.rows >= 1);
            assert!(r.t[r.rows - 1] <= *t + 1e-12);
            assert!(*t - r.t[r.rows - 1] <= sc.dt + 1e-12);
        }
        other => panic!("expected a divergence error, got {other:?}"),
    }
    for (name, a) in arrays(r) {
        assert_eq!(a.len() % r.rows, 0, "{name}");
        if let Some(i) = a.iter().position(|v| !v.is_finite()) {
            panic!("{name}[{i}] = {} is not finite", a[i]);
        }
    }
}

/// RK4 step of the plant alone over dt with the torque u held (zero-order hold).
fn plant_rk4(
    plant: &Plant,
    q: &mut Vector3<f64>,
    qd: &mut Vector3<f64>,
    u: &Vector3<f64>,
    dt: f64,
) {
    let f = |q: &Vector3<f64>, qd: &Vector3<f64>| {
        (
            *qd,
            plant
                .acceleration(q, qd, u)
                .expect("M is positive definite"),
        )
    };
    let (a1, b1) = f(q, qd);
    let (a2, b2) = f(&(*q + a1 * (0.5 * dt)), &(*qd + b1 * (0.5 * dt)));
    let (a3, b3) = f(&(*q + a2 * (0.5 * dt)), &(*qd + b2 * (0.5 * dt)));
    let (a4, b4) = f(&(*q + a3 * dt), &(*qd + b3 * dt));
    *q += (a1 + (a2 + a3) * 2.0 + a4) * (dt / 6.0);
    *qd += (b1 + (b2 + b3) * 2.0 + b4) * (dt / 6.0);
}

/// Runs TrackerState against `plant` at the fixed period dt for 5 s, the plant integrated here
/// by RK4 with the torque held over each period; returns the initial error and the worst image
/// error at t >= 1 s.
fn drive_external_plant(plant: &Plant, dt: f64) -> (f64, f64) {
    let sc = Scenario::paper();
    let mut ctrl = sc.tracker_state().unwrap();
    let (mut q, mut qd) = (sc.q0, sc.qd0);
    let n = (5.0 / dt).round() as usize;
    let mut worst_after_1s = 0.0f64;
    let mut first = f64::NAN;
    for k in 0..=n {
        let t = k as f64 * dt;
        let m = plant.observe(t, &q, &qd).measurement;
        let out = ctrl
            .step(&m, dt)
            .unwrap_or_else(|c| panic!("controller failed at t = {t}: {}", c.describe()));
        let err = out.dx.norm();
        if k == 0 {
            first = err;
        }
        if t >= 1.0 {
            worst_after_1s = worst_after_1s.max(err);
            assert!(err < 2.0, "image error {err} px at t = {t} (dt = {dt})");
        }
        plant_rk4(plant, &mut q, &mut qd, &out.u, dt);
        assert!(
            q.iter().chain(qd.iter()).all(|v| v.is_finite()),
            "plant state not finite at t = {t} (dt = {dt})"
        );
    }
    (first, worst_after_1s)
}

/// TrackerState drives a plant it does not own, at 1 kHz. The plant is the paper's arm with a
/// heavier armature (10 kg m^2 per joint instead of 5; the controller knows neither, its
/// theta_d_hat starts at 0). With the paper's own plant the 1 kHz sampled loop is unstable: the
/// velocity feedback through K_v has a closed-loop pole near -1960 1/s, so lambda dt = 1.96 sits
/// at the limit (2) of a zero-order-hold / forward-Euler loop, while the simulator's RK4 (limit
/// 2.78) is fine; see `tracker_state_drives_the_paper_plant_at_2khz`.
#[test]
fn tracker_state_drives_an_external_plant_at_1khz() {
    let sc = Scenario::paper();
    let mut robot = sc.robot.clone();
    robot.armature = [10.0; 3];
    let plant = Plant {
        robot,
        camera: sc.camera.clone(),
    };
    let (first, worst) = drive_external_plant(&plant, 1e-3);
    eprintln!("TrackerState at 1 kHz (ZOH), armature 10: initial error {first:.3} px, worst error for t >= 1 s {worst:.4} px");
}

/// TrackerState against the paper's own plant, sampled at 2 kHz (see above for why not 1 kHz).
#[test]
fn tracker_state_drives_the_paper_plant_at_2khz() {
    let sc = Scenario::paper();
    let plant = Plant {
        robot: sc.robot.clone(),
        camera: sc.camera.clone(),
    };
    let (first, worst) = drive_external_plant(&plant, 5e-4);
    eprintln!("TrackerState at 2 kHz (ZOH), paper plant: initial error {first:.3} px, worst error for t >= 1 s {worst:.4} px");
}

/// The layout of the closed-loop state `[q, qd, theta_d, theta_k, theta_z]`: its blocks tile
/// it in order, and it is empty only with no joints and no estimates.
#[test]
fn the_state_layout_tiles_the_state() {
    use avservo::loops::continuous::Layout;
    let l = Layout {
        n: 6,
        nd: 46,
        nk: 29,
        nz: 8,
    };
    assert_eq!(l.len(), 12 + 46 + 29 + 8);
    assert_eq!((l.td(), l.tk(), l.tz()), (12..58, 58..87, 87..95));
    assert!(!l.is_empty());
    let none = Layout {
        n: 0,
        nd: 0,
        nk: 0,
        nz: 0,
    };
    assert!(none.is_empty());
    assert!(!Layout {
        n: 0,
        nd: 1,
        ..none
    }
    .is_empty());
}

/// `Layout::check_finite`, the check of the state after a step: a NaN or an infinity in any q
/// or qd entry is reported as the joint state, in any estimate as the estimates (the paper's
/// layout and a 6-joint one).
#[test]
fn a_non_finite_state_entry_is_named_by_its_part() {
    use avservo::algebra::error::Cause;
    use avservo::loops::continuous::Layout;
    let paper = Scenario::paper().simulation().expect("valid").layout;
    let six = Layout {
        n: 6,
        nd: 46,
        nk: 29,
        nz: 8,
    };
    for l in [paper, six] {
        let x = vec![0.5; l.len()];
        assert_eq!(l.check_finite(&x), Ok(()));
        for i in 0..l.len() {
            let part = if i < 2 * l.n {
                "q, qd"
            } else {
                "the estimates"
            };
            for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                let mut y = x.clone();
                y[i] = bad;
                assert_eq!(
                    l.check_finite(&y),
                    Err(Cause::NonFiniteState(part)),
                    "n = {}: entry {i} = {bad}",
                    l.n
                );
            }
        }
    }
}

/// A recorded row holds `record_columns()` numbers, and the memory estimate of a recording is
/// its rows times those numbers in f64 (the paper's arm and a 6-joint, 3-point chain).
#[test]
fn the_record_columns_are_the_numbers_of_a_recorded_row() {
    use avservo::runs::chain_scenario::preset;
    let mut paper = Scenario::paper();
    paper.duration = 0.01;
    let mut chain = preset("ur5-triangle").unwrap();
    chain.duration = 0.01;
    let chain = chain.build(None).expect("valid").0;
    let paper = paper.simulation().expect("valid");
    let runs = [
        (
            "paper",
            paper.record_columns(),
            paper.record_bytes(3),
            paper.rows(3),
            paper.run_recorded(1),
        ),
        (
            "ur5-triangle",
            chain.record_columns(),
            chain.record_bytes(3),
            chain.rows(3),
            chain.run_recorded(1),
        ),
    ];
    for (name, columns, bytes, rows, out) in runs {
        let r = &out.record;
        assert!(out.divergence.is_none(), "{name}");
        let numbers = arrays(r).iter().map(|(_, a)| a.len()).sum::<usize>();
        assert_eq!(numbers, r.rows * columns, "{name}: record_columns");
        assert_eq!(bytes, (rows * columns * 8) as f64, "{name}: record_bytes");
    }
}

/// The summary of a run (what batches return instead of the record) is the record's own
/// statistics of the worst point's image error and the torque, for every point count, and
/// says when and why a run diverged.
#[test]
fn the_summary_is_the_statistics_of_the_record() {
    use avservo::runs::chain_scenario::preset;
    let mut sc = preset("ur5-triangle").unwrap();
    sc.duration = 0.3;
    let sim = sc.build(None).unwrap().0;
    let (rec, err) = sim.run(1);
    assert!(err.is_none());
    let tail_from = 0.2;
    let s = sim.run_summary(tail_from);
    let m = 3;
    let e: Vec<f64> = (0..rec.rows)
        .map(|k| {
            (0..m)
                .map(|i| {
                    let j = 2 * (m * k + i);
                    (rec.x[j] - rec.x_d[j]).hypot(rec.x[j + 1] - rec.x_d[j + 1])
                })
                .fold(0.0, f64::max)
        })
        .collect();
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * b.abs().max(1.0);
    assert_eq!(s.steps, rec.rows);
    assert!(
        close(s.final_error, e[rec.rows - 1]),
        "{} {}",
        s.final_error,
        e[rec.rows - 1]
    );
    assert!(close(s.peak_error, e.iter().cloned().fold(0.0, f64::max)));
    let rms = (e.iter().map(|v| v * v).sum::<f64>() / e.len() as f64).sqrt();
    assert!(close(s.rms_error, rms), "{} {rms}", s.rms_error);
    let tail = (0..rec.rows)
        .filter(|&k| rec.t[k] >= tail_from - 1e-12)
        .map(|k| e[k])
        .fold(0.0, f64::max);
    assert!(close(s.tail_peak_error, tail));
    let umax = rec.u.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    assert!(close(s.peak_torque, umax));
    assert!(!s.diverged() && s.t_diverged.is_nan() && s.cause.is_none());
    // a run that stops early: the summary says when and why, like the record's error
    sc.dt = 0.05;
    let sim = sc.build(None).unwrap().0;
    let (_, err) = sim.run(1);
    let s = sim.run_summary(tail_from);
    match err {
        Some(Error::Divergence { t, cause }) => {
            assert!(s.diverged() && s.t_diverged == t && s.cause.as_deref() == Some(&cause[..]));
        }
        other => panic!("expected a divergence at dt = 0.05, got {other:?}"),
    }
}

/// `run_recorded(every)` keeps t_0, every `every`-th step and the last step, each row bit for
/// bit the full record's row of that step, and exactly `rows(every)` of them (50 steps: a
/// divisor, non-divisors, the whole run, more than the run).
#[test]
fn a_decimated_record_is_every_kth_row_of_the_full_one_and_the_last() {
    let mut sc = Scenario::paper();
    sc.duration = 0.05;
    let sim = sc.simulation().expect("valid");
    let n = sim.n_steps;
    assert_eq!(n, 50);
    let full = sim.run_recorded(1);
    assert!(full.divergence.is_none());
    assert_eq!(full.record.rows, n + 1);
    for every in [2, 7, 10, 49, 50, 51, 200] {
        let out = sim.run_recorded(every);
        assert!(out.divergence.is_none(), "every {every}");
        let ks: Vec<usize> = (0..=n).filter(|k| k % every == 0 || *k == n).collect();
        let r = &out.record;
        assert_eq!(r.rows, ks.len(), "every {every}: rows");
        assert_eq!(sim.rows(every), ks.len(), "every {every}: Loop::rows");
        for ((name, a), (_, f)) in arrays(r).into_iter().zip(arrays(&full.record)) {
            let w = f.len() / full.record.rows;
            assert_eq!(a.len(), ks.len() * w, "every {every}: {name} length");
            for (i, &k) in ks.iter().enumerate() {
                let (got, want) = (&a[i * w..(i + 1) * w], &f[k * w..(k + 1) * w]);
                assert!(
                    got.iter()
                        .zip(want)
                        .all(|(g, h)| g.to_bits() == h.to_bits()),
                    "every {every}: {name} of row {i} is not step {k}'s"
                );
            }
        }
    }
}
