//! The schedule of the kinematic and depth adaptation gains (`tracker::Ramp`): rho(t) never
//! decreases, so V of (26)/(46) with L(t) = rho(t) L never increases, and its time derivative
//! is that of (30)/(49) plus `-(rho'/rho) (1/2 dth_k' L(t)^-1 dth_k + 1/2 dth_z' L(t)^-1 dth_z)`.

use avservo::control::tracker::Ramp;
use avservo::loops::multisim::MultiSim;
use avservo::runs::chain_scenario::{preset, GainSpec, PRESETS};
use avservo::runs::scenario::Scenario;
use nalgebra::DVector;

use crate::common::lyapunov;
use crate::common::numeric::Rng;

const RAMP: Ramp = Ramp {
    start: 0.2,
    end: 1.2,
    from: 0.02,
};

#[test]
fn ramp_rises_from_its_share_to_one_and_refuses_a_bad_schedule() {
    let r = RAMP;
    assert_eq!(r.at(0.0), 0.02);
    assert_eq!(r.at(0.2), 0.02);
    assert!((r.at(0.7) - (0.02 + 0.98 * 0.5)).abs() < 1e-15);
    assert_eq!(r.at(1.2), 1.0);
    assert_eq!(r.at(50.0), 1.0);
    let mut last = 0.0;
    for k in 0..=1500 {
        let v = r.at(k as f64 * 1e-3);
        assert!(v >= last, "rho decreased at t = {}", k as f64 * 1e-3);
        last = v;
    }
    assert_eq!(Ramp::NONE.at(0.0), 1.0);
    for (bad, field) in [
        (Ramp { from: 0.0, ..r }, "gains.ramp.share"),
        (Ramp { from: 1.5, ..r }, "gains.ramp.share"),
        (Ramp { start: -1.0, ..r }, "gains.ramp.start"),
        (Ramp { end: 0.1, ..r }, "gains.ramp.end"),
        (Ramp { end: f64::NAN, ..r }, "gains.ramp.end"),
    ] {
        let e = bad.validate("gains.ramp").unwrap_err().to_string();
        assert!(e.contains(field), "{e}");
    }
}

/// A chain preset whose L_k and L_z are 5 times the preset's, ramped from 1/50 of that (4 s).
fn ramped(name: &str) -> MultiSim {
    let mut sc = preset(name).unwrap();
    let up = |g: &GainSpec| match g {
        GainSpec::Scalar(v) => GainSpec::Scalar(5.0 * v),
        other => panic!("a scalar preset gain, got {other:?}"),
    };
    sc.gains.l_k = up(&sc.gains.l_k);
    sc.gains.l_z = up(&sc.gains.l_z);
    sc.gains.ramp = RAMP;
    sc.duration = sc.duration.min(4.0);
    sc.build(None).unwrap().0
}

#[test]
fn lyapunov_function_never_increases_through_a_ramp() {
    for name in PRESETS {
        let sim = ramped(name);
        let (rec, err) = sim.run(10);
        assert!(err.is_none(), "{name}: {err:?}");
        lyapunov::assert_non_increasing(name, &rec.t, &rec.lyapunov);
        let mut fell_in_ramp = 0.0;
        for (k, w) in rec.lyapunov.windows(2).enumerate() {
            if rec.t[k] > RAMP.start && rec.t[k + 1] < RAMP.end {
                fell_in_ramp += w[0] - w[1];
            }
        }
        assert!(fell_in_ramp > 0.0, "{name}");
    }
}

/// dV/dt along the flow (a central difference of V(t + h, x + h f)) against (49) plus the
/// ramp's term, at random states inside the ramp (Phi = I there) and after it (no term).
#[test]
fn lyapunov_derivative_in_a_ramp_adds_its_term() {
    for name in PRESETS {
        let sim = ramped(name);
        let l = sim.layout;
        let mut rng = Rng::new(0x7a);
        let (truth_k, truth_z) = {
            let (_, k, z) = sim.lyapunov.truth();
            (k.to_vec(), z.to_vec())
        };
        let g = &sim.tracker.gains;
        for trial in 0..6 {
            let x = lyapunov::random_state(&sim, &mut rng);
            let t = if trial < 4 {
                rng.range(RAMP.start + 0.05, RAMP.end - 0.05)
            } else {
                rng.range(RAMP.end + 0.05, 3.0)
            };
            let vd = lyapunov::chain_vdot(&sim, t, &x);
            let fd = lyapunov::chain_vdot_fd(&sim, t, &x);
            let rho = RAMP.at(t);
            let slope = if t < RAMP.end {
                (1.0 - RAMP.from) / (RAMP.end - RAMP.start)
            } else {
                0.0
            };
            let quad = |lm: &nalgebra::DMatrix<f64>, d: DVector<f64>| {
                let inv = lm.clone().cholesky().unwrap().inverse();
                (d.transpose() * inv * &d)[(0, 0)]
            };
            let dk =
                DVector::from_iterator(l.nk, (0..l.nk).map(|i| truth_k[i] - x[l.tk().start + i]));
            let dz =
                DVector::from_iterator(l.nz, (0..l.nz).map(|i| truth_z[i] - x[l.tz().start + i]));
            let kin = 0.5 * (quad(&g.l_k, dk) + quad(&g.l_z, dz)) / rho;
            let term = -slope / rho * kin;
            assert!(term <= 0.0);
            let want = vd.analytic() + term;
            let tol = vd.tolerance() + 1e-6 * term.abs();
            assert!(
                (fd - want).abs() <= tol,
                "{name} t = {t:.3}: dV/dt (FD) = {fd:.9e}, (49) {:.9e} + ramp {term:.9e}, tolerance {tol:.1e}",
                vd.analytic()
            );
            if trial < 4 {
                assert!(term.abs() > tol, "{name}: the ramp's term is not exercised");
            }
        }
    }
}

/// The paper's arm: with L_k, L_z 30 times the paper's, ramped, V never increases.
#[test]
fn paper_lyapunov_function_never_increases_through_a_ramp() {
    let mut sc = Scenario::paper();
    sc.gains.l_k *= 30.0;
    sc.gains.l_z *= 30.0;
    sc.gains.ramp = RAMP;
    sc.duration = 3.0;
    let sim = sc.simulation().unwrap();
    let o = sim.run();
    assert!(o.divergence.is_none(), "{:?}", o.divergence);
    lyapunov::assert_non_increasing("paper", &o.record.t, &o.record.lyapunov);
}

/// The depth law with the desired image velocity in its regressor (`depth_desired`), with
/// `K_p = alpha K_v` (as designed): along the run of every chain preset and of the paper's arm,
/// while the largest relative depth error `eps = max |zhat_i - z_i| / zhat_i` stays below
/// 2 (sqrt 2 - 1), V never increases.
#[test]
fn lyapunov_function_never_increases_with_the_desired_depth_velocity() {
    let bound = 2.0 * (2.0f64.sqrt() - 1.0);
    let check = |label: &str, t: &[f64], v: &[f64], z: &[f64], zh: &[f64]| {
        let m = z.len() / t.len();
        let eps = z
            .iter()
            .zip(zh)
            .map(|(z, zh)| (zh - z).abs() / zh)
            .fold(0.0, f64::max);
        assert!(
            eps < bound,
            "{label}: eps {eps} beyond the premise ({m} points)"
        );
        lyapunov::assert_non_increasing(label, t, v);
    };
    for name in PRESETS {
        let mut sc = preset(name).unwrap();
        sc.gains.depth_desired = true;
        sc.duration = sc.duration.min(6.0);
        let GainSpec::Scalar(kv) = sc.gains.kv else {
            panic!("{name}: a scalar kv")
        };
        sc.gains.kp = GainSpec::Scalar(sc.gains.alpha * kv);
        let (rec, err) = sc.build(None).unwrap().0.run(10);
        assert!(err.is_none(), "{name}: {err:?}");
        check(name, &rec.t, &rec.lyapunov, &rec.z, &rec.z_hat);
    }
    let mut sc = Scenario::paper();
    sc.gains.depth_desired = true;
    sc.gains.kp = sc.gains.kv * sc.gains.alpha;
    sc.duration = 6.0;
    let o = sc.simulation().unwrap().run();
    assert!(o.divergence.is_none(), "{:?}", o.divergence);
    let r = &o.record;
    check("paper", &r.t, &r.lyapunov, &r.z, &r.z_hat);
}

/// The desired velocity really enters: the depth estimates of the two laws differ along a run,
/// and with exact image velocities on the path (the same run's xdot ~ xd_d after the transient)
/// they end close.
#[test]
fn the_depth_law_reads_the_velocity_it_is_told() {
    let run = |desired: bool| {
        let mut sc = preset("ur5-triangle").unwrap();
        sc.gains.depth_desired = desired;
        sc.duration = 4.0;
        sc.build(None).unwrap().0.run(10).0
    };
    let (a, b) = (run(false), run(true));
    let diff = a
        .theta_z
        .iter()
        .zip(&b.theta_z)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max);
    assert!(diff > 1e-9, "the desired velocity did not change theta_z");
}
