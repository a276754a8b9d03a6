//! The Section IV tracker on generic chains (rust/control/multi.rs, rust/loops/multisim.rs): qdd_r
//! is the exact time derivative of qd_r (36) along the closed loop, for every null-space objective;
//! the presets converge and their Lyapunov function (46) never increases; dV/dt along the flow
//! equals (49) at random states, with and without the projection's term; runs are
//! bit-identical; bad set-ups, and set-ups that break the premises of V (46), are configuration
//! errors; a lost rank is a divergence, and a failed step reports the start of the step.

use avservo::algebra::error::{Cause, Error};
use avservo::control::multi::{MultiEstimates, MultiMeasurement, NullSpaceFn, Redundancy};
use avservo::control::tracker::{DynSizes, Tracker};
use avservo::loops::multisim::MultiSim;
use avservo::runs::chain_scenario::{preset, ChainScenario, PRESETS};
use nalgebra::{DMatrix, DVector};

use crate::common::numeric::{d8, Rng};

use crate::common::lyapunov;

fn build(sc: &ChainScenario) -> MultiSim {
    sc.build(None)
        .unwrap_or_else(|e| panic!("{}: {e}", sc.name))
        .0
}

/// qd_r along the closed-loop flow: x(t) = x + t f(x) (to first order the same curve; the
/// finite difference of qd_r along it is the total derivative qdd_r at t = 0).
fn check_qdd_r(sim: &MultiSim, label: &str, tol: f64) {
    let mut rng = Rng::new(0x0DD);
    let mut ws = sim.work();
    for trial in 0..5 {
        let x = lyapunov::random_state(sim, &mut rng);
        let t0 = 0.37;
        sim.derivative(t0, &x, &mut ws, 0).unwrap();
        let qdd_r = nalgebra::DVector::from_column_slice(ws.ctl.qdd_r());
        let f = {
            // the derivative is in ws.k[0]; re-evaluate to read it through the public API
            let mut w2 = sim.work();
            sim.derivative(t0, &x, &mut w2, 0).unwrap();
            let mut y = x.clone();
            // f = (advance with a tiny dt is not public); recover f from one Euler probe:
            // derivative leaves qd and rates in k[0], we rebuild it here from the workspace
            let l = sim.layout;
            let mut fv = DVector::zeros(l.len());
            fv.rows_mut(0, l.n).copy_from(&x.rows(l.n, l.n));
            y.fill(0.0);
            let _ = y;
            let qdd = w2
                .plant
                .dynamics
                .forward_dynamics(
                    &sim.plant.chain,
                    &x.as_slice()[0..l.n],
                    &x.as_slice()[l.n..2 * l.n],
                    w2.ctl.u(),
                )
                .unwrap()
                .clone();
            fv.rows_mut(l.n, l.n).copy_from(&qdd);
            fv.rows_mut(l.td().start, l.nd)
                .copy_from_slice(w2.ctl.rate_d());
            fv.rows_mut(l.tk().start, l.nk)
                .copy_from_slice(w2.ctl.rate_k());
            fv.rows_mut(l.tz().start, l.nz)
                .copy_from_slice(w2.ctl.rate_z());
            fv
        };
        let qd_r_at = |h: f64| -> DVector<f64> {
            let mut w = sim.work();
            let y = &x + &f * h;
            sim.derivative(t0 + h, &y, &mut w, 0).unwrap();
            nalgebra::DVector::from_column_slice(w.ctl.qd_r())
        };
        let fd = d8(qd_r_at, 1e-4);
        let err = (&fd - &qdd_r).amax() / (1.0 + qdd_r.amax());
        assert!(
            err < tol,
            "{label} trial {trial}: qdd_r vs finite difference: relative error {err:.2e}"
        );
    }
}

#[test]
fn qdd_r_is_the_exact_derivative_of_qd_r() {
    for name in PRESETS {
        let sc = preset(name).unwrap();
        check_qdd_r(&build(&sc), name, 1e-8);
    }
    // every null-space objective, on the redundant two-point PUMA
    let base = preset("puma560-two-points").unwrap();
    let mut sc = base.clone();
    sc.redundancy = Redundancy::RestPosture {
        gain: 3.0,
        q_rest: vec![0.1; 6],
    };
    check_qdd_r(&build(&sc), "rest posture", 1e-8);
    // manipulability differentiates its analytic gradient numerically (documented): looser
    sc.redundancy = Redundancy::Manipulability {
        gain: 50.0,
        link: 5,
        offset: sc.points[0].offset,
    };
    check_qdd_r(&build(&sc), "manipulability", 1e-6);
    // a user function with and without its Jacobian
    struct Quad(bool);
    impl NullSpaceFn for Quad {
        fn eval(&self, q: &[f64], psi: &mut [f64], jac: &mut DMatrix<f64>) -> Result<bool, Cause> {
            for i in 0..q.len() {
                psi[i] = -(q[i] - 0.2).sin();
                for k in 0..q.len() {
                    jac[(i, k)] = if i == k { -(q[i] - 0.2).cos() } else { 0.0 };
                }
            }
            Ok(self.0)
        }
    }
    for analytic in [true, false] {
        let mut s2 = base.clone();
        s2.redundancy = Redundancy::None;
        let sim = s2.build(Some(Box::new(Quad(analytic)))).unwrap().0;
        check_qdd_r(
            &sim,
            if analytic {
                "callback with Jacobian"
            } else {
                "callback, numerical"
            },
            if analytic { 1e-8 } else { 1e-6 },
        );
    }
}

/// The documented psi of each built-in null-space objective (`Redundancy`), written here
/// independently as a user callback on the controller's nominal chain: the built-in objective
/// and its callback give the same qd_r (36) at random states of the redundant two-point PUMA
/// (2m = 4 < n = 6, so psi enters qd_r through I - Jhat^+ Jhat), and the same qdd_r where the
/// callback also returns the Jacobian (rest posture, joint limits):
/// - rest posture `psi = -gain (q - q_rest)`;
/// - joint limits `psi_i = -gain (q_i - mid_i) / (n range_i^2)`, zero on a joint without two
///   finite limits or with lower = upper (the gradient of `H = 1/(2n) sum ((q_i - mid_i) /
///   range_i)^2`; the nominal chain here has one joint of each kind);
/// - manipulability `psi = +gain grad w`, `w = sqrt(det(J J'))`, the gradient by a central
///   difference of w (J the point's translational Jacobian on the nominal chain).
#[test]
fn built_in_null_space_objectives_are_their_definitions() {
    use avservo::models::robot::chain::{Kinematics, SerialChain};
    use nalgebra::{Matrix3, Vector3};
    #[derive(Clone)]
    enum Def {
        Rest(f64, Vec<f64>),
        Limits(f64, SerialChain),
        Manip(f64, usize, Vector3<f64>, SerialChain),
    }
    fn manipulability(chain: &SerialChain, link: usize, offset: &Vector3<f64>, q: &[f64]) -> f64 {
        let n = q.len();
        let mut kin = Kinematics::new(chain);
        kin.update(q);
        let mut pj = vec![0.0; 3 * n];
        kin.point_jacobian(link, offset, &mut pj);
        let j = nalgebra::DMatrix::from_column_slice(3, n, &pj);
        let a: Matrix3<f64> = Matrix3::from_iterator((&j * j.transpose()).iter().copied());
        a.determinant().sqrt()
    }
    impl NullSpaceFn for Def {
        fn eval(&self, q: &[f64], psi: &mut [f64], jac: &mut DMatrix<f64>) -> Result<bool, Cause> {
            let n = q.len();
            jac.fill(0.0);
            match self {
                Def::Rest(gain, q_rest) => {
                    for i in 0..n {
                        psi[i] = -gain * (q[i] - q_rest[i]);
                        jac[(i, i)] = -gain;
                    }
                    Ok(true)
                }
                Def::Limits(gain, chain) => {
                    for i in 0..n {
                        let (lo, hi) = (chain.joints[i].lower, chain.joints[i].upper);
                        if lo.is_finite() && hi.is_finite() && hi > lo {
                            let c = gain / (n as f64 * (hi - lo).powi(2));
                            psi[i] = -c * (q[i] - (lo + hi) / 2.0);
                            jac[(i, i)] = -c;
                        } else {
                            psi[i] = 0.0;
                        }
                    }
                    Ok(true)
                }
                Def::Manip(gain, link, offset, chain) => {
                    let h = 1e-6;
                    let mut qp = q.to_vec();
                    for k in 0..n {
                        qp[k] = q[k] + h;
                        let wp = manipulability(chain, *link, offset, &qp);
                        qp[k] = q[k] - h;
                        let wm = manipulability(chain, *link, offset, &qp);
                        qp[k] = q[k];
                        psi[k] = gain * (wp - wm) / (2.0 * h);
                    }
                    Ok(false)
                }
            }
        }
    }
    let mut base = preset("puma560-two-points").unwrap();
    // joints without limits, with one limit only, and locked (lower == upper) take no part in
    // the joint-limit objective
    let joints = &mut base.estimate.robot.joints;
    (joints[0].lower, joints[0].upper) = (f64::NEG_INFINITY, f64::INFINITY);
    (joints[1].lower, joints[1].upper) = (f64::NEG_INFINITY, 1.0);
    (joints[2].lower, joints[2].upper) = (0.2, 0.2);
    let nominal = build(&base).tracker.chain().clone();
    let n = nominal.dof();
    // some joints of the PUMA preset have finite limits, and the test needs one at least
    assert!(nominal
        .joints
        .iter()
        .any(|j| j.lower.is_finite() && j.upper.is_finite()));
    let offset = base.points[1].offset;
    let q_rest: Vec<f64> = (0..n).map(|i| 0.1 * i as f64 - 0.2).collect();
    let cases = [
        (
            Redundancy::RestPosture {
                gain: 3.0,
                q_rest: q_rest.clone(),
            },
            Def::Rest(3.0, q_rest),
            true,
        ),
        (
            Redundancy::JointLimits { gain: 40.0 },
            Def::Limits(40.0, nominal.clone()),
            true,
        ),
        (
            Redundancy::Manipulability {
                gain: 50.0,
                link: 4,
                offset,
            },
            Def::Manip(50.0, 4, offset, nominal.clone()),
            false,
        ),
    ];
    for (objective, def, exact) in cases {
        let mut sc = base.clone();
        sc.redundancy = objective.clone();
        let builtin = build(&sc);
        sc.redundancy = Redundancy::None;
        let user = sc.build(Some(Box::new(def))).unwrap().0;
        let none = build(&sc);
        let mut rng = Rng::new(0x4E5);
        let (mut wb, mut wu, mut wn) = (builtin.work(), user.work(), none.work());
        for trial in 0..4 {
            let x = lyapunov::random_state(&builtin, &mut rng);
            let t = rng.range(0.0, 2.0);
            builtin.derivative(t, &x, &mut wb, 0).unwrap();
            user.derivative(t, &x, &mut wu, 0).unwrap();
            none.derivative(t, &x, &mut wn, 0).unwrap();
            let (qb, qu, qn) = (wb.ctl.qd_r(), wu.ctl.qd_r(), wn.ctl.qd_r());
            // psi must move qd_r here, or the comparison would not see it
            let effect: f64 = qu
                .iter()
                .zip(qn)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            let scale = 1.0 + qu.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            assert!(
                effect > 1e-3 * scale,
                "{objective:?} trial {trial}: psi moves qd_r by {effect:e}"
            );
            let tol = if exact { 1e-12 } else { 1e-7 } * scale;
            for j in 0..n {
                assert!(
                    (qb[j] - qu[j]).abs() <= tol,
                    "{objective:?} trial {trial}: qd_r[{j}] built-in {} vs definition {}",
                    qb[j],
                    qu[j]
                );
            }
            if exact {
                let (db, du) = (wb.ctl.qdd_r(), wu.ctl.qdd_r());
                let scale = 1.0 + du.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                for j in 0..n {
                    assert!(
                        (db[j] - du[j]).abs() <= 1e-12 * scale,
                        "{objective:?} trial {trial}: qdd_r[{j}] built-in {} vs definition {}",
                        db[j],
                        du[j]
                    );
                }
            }
        }
    }
}

/// (49), two-sided: at random states (q, qd, estimates inside the box, t) the
/// finite-difference dV/dt along the closed-loop flow, V of (46) by `MultiSim::lyapunov`,
/// equals `-dth_z' (I - Phi) Y_z(q, xdot)' Zhat^-1 e - dxd' K_v dxd - alpha dx' K_p dx`
/// `- s' (K_s + F) s` (F the plant's viscous friction, zero except on the PUMA 560), to
/// `1e-6 |Vdot| + 4e-15 V / H` (the method of tests/core/control.rs `lyapunov_derivative_matches_31`).
/// For every preset: 1, 2 and 3 points, with a null space (2m < n: rest posture, joint limits,
/// none on paper-chain) and without (ur5-triangle, 2m = n). Eight states strictly inside the
/// box (Phi = I), then one per theta_z component with that component put on the bound its raw
/// rate points to (Phi != I wherever it stays frozen there).
#[test]
fn lyapunov_derivative_matches_49_at_random_states() {
    for name in PRESETS {
        let sim = build(&preset(name).unwrap());
        let mut rng = Rng::new(0x49);
        let l = sim.layout;
        let b = sim.tracker.bounds.clone();
        let (mut worst, mut n_frozen, mut largest_term): (f64, usize, f64) = (0.0, 0, 0.0);
        let mut check = |x: &DVector<f64>, t: f64, label: &str| {
            let vd = lyapunov::chain_vdot(&sim, t, x);
            let fd = lyapunov::chain_vdot_fd(&sim, t, x);
            let (a, tol) = (vd.analytic(), vd.tolerance());
            assert!(
                (fd - a).abs() <= tol,
                "{name} {label} t = {t:.3}: dV/dt (FD) = {fd:.9e}, (49) = {a:.9e} (bound {:.6e}, projection term {:.3e}, {} frozen), tolerance {tol:.1e}",
                vd.bound,
                vd.projection,
                vd.frozen
            );
            assert!(
                vd.projection <= 0.0 && vd.bound <= 0.0,
                "{name} {label}: {vd:?}"
            );
            worst = worst.max((fd - a).abs() / a.abs());
            n_frozen += vd.frozen;
            largest_term = largest_term.max(-vd.projection / tol);
            vd
        };
        for trial in 0..8 {
            let x = lyapunov::random_state(&sim, &mut rng);
            let t = rng.range(0.0, sc_duration(&sim));
            let vd = check(&x, t, &format!("trial {trial}"));
            assert_eq!(vd.frozen, 0, "{name}: strictly inside, nothing frozen");
        }
        for p in 0..l.nz {
            let mut x = lyapunov::random_state(&sim, &mut rng);
            let t = rng.range(0.0, sc_duration(&sim));
            // the raw rate of component p at this interior state: the tracker's rate
            let mut ws = sim.work();
            sim.derivative(t, &x, &mut ws, 0).unwrap();
            let raw = ws.ctl.rate_z()[p];
            x[l.tz().start + p] = if raw >= 0.0 { b.max[p] } else { b.min[p] };
            check(&x, t, &format!("theta_z[{p}] on a bound"));
        }
        eprintln!(
            "{name}: largest relative difference FD vs (49) {worst:.1e}; {n_frozen} frozen components over {} bound states, their term up to {largest_term:.1e} times the tolerance",
            l.nz
        );
        assert!(
            n_frozen > 0,
            "{name}: the projection term was never exercised"
        );
    }
}

fn sc_duration(sim: &MultiSim) -> f64 {
    sim.n_steps as f64 * sim.dt
}

fn max_error_after(rec: &avservo::loops::multisim::MultiRecord, m: usize, t_from: f64) -> f64 {
    let mut worst: f64 = 0.0;
    for k in 0..rec.rows {
        if rec.t[k] < t_from {
            continue;
        }
        for i in 0..m {
            let du = rec.x[k * 2 * m + 2 * i] - rec.x_d[k * 2 * m + 2 * i];
            let dv = rec.x[k * 2 * m + 2 * i + 1] - rec.x_d[k * 2 * m + 2 * i + 1];
            worst = worst.max((du * du + dv * dv).sqrt());
        }
    }
    worst
}

#[test]
fn presets_converge_and_their_lyapunov_function_never_increases() {
    for name in PRESETS {
        let sc = preset(name).unwrap();
        let sim = build(&sc);
        let (rec, err) = sim.run(10);
        assert!(err.is_none(), "{name}: {err:?}");
        let m = sc.points.len();
        let e0 = max_error_after(&rec, m, 0.0);
        let late = max_error_after(&rec, m, 0.5 * sc.duration);
        // the image error shrinks from 25-41 px to well under a pixel and stays there (measured
        // worst in the second half: 0.10-0.31 px over the presets)
        eprintln!(
            "{name}: error {e0:.2} px at the start, {late:.3} px at worst in the second half"
        );
        assert!(
            late < 1.0,
            "{name}: error {e0:.2} px at the start, {late:.3} px in the second half"
        );
        lyapunov::assert_non_increasing(name, &rec.t, &rec.lyapunov);
    }
}

#[test]
fn runs_are_bit_identical() {
    let sc = preset("ur5-triangle").unwrap();
    let mut sc = sc;
    sc.duration = 1.0;
    let a = build(&sc).run(1).0;
    let b = build(&sc).run(1).0;
    assert_eq!(a, b);
}

#[test]
fn bad_setups_are_config_errors() {
    // 2m <= n
    let mut sc = preset("paper-chain").unwrap();
    sc.points.push(sc.points[0]);
    sc.estimate.points.push(sc.estimate.points[0]);
    sc.trajectory.push(sc.trajectory[0]);
    let e = sc.build(None).expect_err("two points on three joints");
    assert!(
        matches!(&e, Error::Config { field, .. } if field == "points"),
        "{e}"
    );
    assert!(e.to_string().contains("2m <= n"), "{e}");
    // coincident points: Jhat loses rank at q0
    let mut sc = preset("puma560-two-points").unwrap();
    sc.points[1] = sc.points[0];
    sc.estimate.points[1] = sc.estimate.points[0];
    // (offsets known, so that the controller's two points coincide too)
    sc.uncertain = vec!["camera_position".into(), "intrinsics".into()];
    sc.estimate.initial.retain(|(n, _)| {
        n.starts_with("camera") || n.starts_with("alpha") || n == "u0" || n == "v0"
    });
    let e = sc.build(None).expect_err("coincident points");
    assert!(e.to_string().contains("full row rank"), "{e}");
    // bounds that allow z_hat <= 0
    let mut sc = preset("ur5").unwrap();
    sc.bounds = avservo::runs::chain_scenario::BoundsSpec::Relative {
        relative: 3.0,
        absolute: 0.0,
    };
    let e = sc.build(None).expect_err("loose bounds");
    assert!(e.to_string().contains("z_hat"), "{e}");
    // gains of the wrong size
    let mut sc = preset("ur5-triangle").unwrap();
    sc.gains.kp = avservo::runs::chain_scenario::GainSpec::Diagonal(vec![1.0; 4]);
    let e = sc.build(None).expect_err("kp size");
    assert!(e.to_string().contains("gains.kp"), "{e}");
    // unknown initial name
    let mut sc = preset("ur5").unwrap();
    sc.estimate.initial.push(("nope".into(), 1.0));
    let e = sc.build(None).expect_err("name");
    assert!(e.to_string().contains("estimate.initial"), "{e}");
}

/// `Tracker::build` again from the parts of `t`, each given part in place of its own.
fn rebuild(
    t: &avservo::control::multi::MultiTracker,
    bounds: Option<avservo::control::tracker::Bounds>,
    trajectories: Option<Vec<avservo::algebra::trajectory::Trajectory>>,
    redundancy: Option<Redundancy>,
    sizes: Option<DynSizes>,
) -> avservo::Result<avservo::control::multi::MultiTracker> {
    Tracker::build(
        t.robot.clone(),
        t.camera.clone(),
        t.gains.clone(),
        bounds.unwrap_or_else(|| t.bounds.clone()),
        "bounds",
        trajectories.unwrap_or_else(|| t.trajectories.clone()),
        redundancy.unwrap_or_else(|| t.redundancy.clone()),
        None,
        sizes.unwrap_or_else(|| t.dims()),
    )
}

/// `Tracker::build` (public: any models, any `Sizes`) refuses sizes that are not its models'.
#[test]
fn sizes_other_than_the_models_are_a_config_error_naming_both() {
    let t = build(&preset("ur5-triangle").unwrap()).tracker;
    let d = t.dims();
    assert_eq!((d.n, d.m), (6, 3));
    let rebuild = |sizes: DynSizes| rebuild(&t, None, None, None, Some(sizes));
    assert!(rebuild(d).is_ok());
    let want = format!("n = 6, m = 3, p = {}, n_k = {}, n_z = {}", d.p, d.nk, d.nz);
    let bumps: [fn(&mut DynSizes); 5] = [
        |s| s.n += 1,
        |s| s.m -= 1,
        |s| s.p += 1,
        |s| s.nk += 1,
        |s| s.nz += 1,
    ];
    for bump in bumps {
        let mut wrong = d;
        bump(&mut wrong);
        match rebuild(wrong) {
            Err(Error::Config {
                field,
                expected,
                got,
            }) => {
                assert_eq!(field, "points");
                assert!(expected.contains(&want), "{expected}");
                assert_eq!(got, wrong.to_string());
            }
            other => panic!(
                "{wrong:?} accepted or not a config error: {:?}",
                other.err()
            ),
        }
    }
}

/// `Gains::validate` (every tracker's gains): K_s is refused unless n x n in both dimensions,
/// and a non-zero K_s must be SPD.
#[test]
fn joint_damping_must_be_n_by_n_and_zero_or_spd() {
    let t = build(&preset("ur5-triangle").unwrap()).tracker;
    let d = t.dims();
    t.gains.validate("gains", d).unwrap();
    let refused = |k_s: DMatrix<f64>| {
        let mut g = t.gains.clone();
        g.k_s = k_s;
        match g.validate("gains", d) {
            Err(Error::Config { field, got, .. }) => {
                assert_eq!(field, "gains.k_s");
                got
            }
            other => panic!("accepted: {other:?}"),
        }
    };
    assert_eq!(refused(DMatrix::zeros(6, 5)), "6x5");
    assert_eq!(refused(DMatrix::zeros(5, 6)), "5x6");
    assert_eq!(
        refused(-DMatrix::identity(6, 6)),
        "a matrix that is not positive definite"
    );
    let mut g = t.gains.clone();
    g.k_s = DMatrix::identity(6, 6) * 0.1;
    g.validate("gains", d).unwrap();
}

/// `Bounds::validate` (the box of the projection (24), checked by `Tracker::build` for any
/// models): n_z entries in min and in max, each finite with min < max, the refusal naming the
/// entry.
#[test]
fn projection_bounds_are_nz_finite_entries_with_min_below_max() {
    use avservo::control::tracker::Bounds;
    let name = |i: usize| format!("theta_z[{i}]");
    let b = |min: &[f64], max: &[f64]| Bounds {
        min: DVector::from_column_slice(min),
        max: DVector::from_column_slice(max),
    };
    let refusal = |bounds: Bounds| match bounds.validate("bounds", 2, &name) {
        Err(Error::Config { field, got, .. }) => {
            assert_eq!(field, "bounds");
            got
        }
        other => panic!("{bounds:?} accepted: {other:?}"),
    };
    b(&[0.5, -1.0], &[0.6, 1.0])
        .validate("bounds", 2, &name)
        .unwrap();
    assert_eq!(refusal(b(&[0.5], &[0.6, 1.0])), "1 and 2");
    assert_eq!(refusal(b(&[0.5, 0.5], &[0.6])), "2 and 1");
    assert_eq!(refusal(b(&[0.5, 1.0], &[0.6, 1.0])), "theta_z[1] in [1, 1]");
    assert_eq!(
        refusal(b(&[0.7, -1.0], &[0.6, 1.0])),
        "theta_z[0] in [0.7, 0.6]"
    );
    assert_eq!(
        refusal(b(&[0.5, f64::NAN], &[0.6, 1.0])),
        "theta_z[1] in [NaN, 1]"
    );
    assert_eq!(
        refusal(b(&[0.5, -1.0], &[f64::INFINITY, 1.0])),
        "theta_z[0] in [0.5, inf]"
    );
    assert_eq!(
        refusal(b(&[f64::NEG_INFINITY, -1.0], &[0.6, 1.0])),
        "theta_z[0] in [-inf, 0.6]"
    );
    // and Tracker::build asks it, for any models
    let t = build(&preset("ur5-triangle").unwrap()).tracker;
    let mut bad = t.bounds.clone();
    bad.max[0] = bad.min[0];
    let r = rebuild(&t, Some(bad.clone()), None, None, None);
    assert!(
        matches!(&r, Err(Error::Config { field, expected, .. }) if field == "bounds" && expected.contains("min < max")),
        "{:?}",
        r.err()
    );
    // naming the entry by the camera model's own name of it
    let got = match r {
        Err(Error::Config { got, .. }) => got,
        _ => unreachable!(),
    };
    let entry = &t.camera.theta_z_names()[0];
    assert!(!entry.is_empty());
    assert_eq!(got, format!("{entry} in [{0}, {0}]", bad.min[0]));
}

/// `Tracker::build` (for any models) refuses each bad setting by its field: more than n/2
/// points, a path count other than m (named `trajectory` for one point), and the null-space
/// objective's gain, rest posture, link and offset.
#[test]
fn tracker_build_refuses_each_bad_setting_naming_it() {
    use nalgebra::Vector3;
    // 4 points on 6 joints: 2m = 8 > n
    let mut sc = preset("ur5-triangle").unwrap();
    let mut extra = sc.points[0];
    extra.offset += Vector3::new(0.03, -0.02, 0.01);
    let mut est_extra = sc.estimate.points[0];
    est_extra.offset += Vector3::new(0.03, -0.02, 0.01);
    sc.points.push(extra);
    sc.estimate.points.push(est_extra);
    sc.trajectory.push(sc.trajectory[0]);
    let e = sc.build(None).expect_err("4 points on 6 joints");
    assert!(e.to_string().contains("2m <= n"), "{e}");

    let field_of = |t: &avservo::control::multi::MultiTracker, trajectories: Vec<_>, redundancy| {
        match rebuild(t, None, Some(trajectories), Some(redundancy), None) {
            Err(Error::Config { field, .. }) => field,
            other => panic!("accepted: {:?}", other.err()),
        }
    };
    let three = build(&preset("ur5-triangle").unwrap()).tracker;
    let one = build(&preset("paper-chain").unwrap()).tracker;
    let none = Redundancy::None;
    let paths = |t: &avservo::control::multi::MultiTracker, k: usize| vec![t.trajectories[0]; k];
    assert_eq!(
        field_of(&three, paths(&three, 2), none.clone()),
        "trajectories"
    );
    assert_eq!(field_of(&one, paths(&one, 2), none.clone()), "trajectory");
    let rest = |gain: f64, q_rest: Vec<f64>| Redundancy::RestPosture { gain, q_rest };
    let manip = |link: usize, offset: Vector3<f64>| Redundancy::Manipulability {
        gain: 0.1,
        link,
        offset,
    };
    let p3 = || paths(&three, 3);
    let cases = [
        (rest(-1.0, vec![0.0; 6]), "redundancy.gain"),
        (rest(f64::INFINITY, vec![0.0; 6]), "redundancy.gain"),
        (rest(0.1, vec![0.0; 5]), "redundancy.q_rest"),
        (
            rest(0.1, vec![0.0, 0.0, f64::NAN, 0.0, 0.0, 0.0]),
            "redundancy.q_rest",
        ),
        (manip(6, Vector3::zeros()), "redundancy.link"),
        (
            manip(5, Vector3::new(0.0, f64::NAN, 0.0)),
            "redundancy.link",
        ),
    ];
    for (r, want) in cases {
        assert_eq!(field_of(&three, p3(), r.clone()), want, "{r:?}");
    }
    // the same objectives with good values are accepted
    for r in [rest(0.1, vec![0.0; 6]), manip(5, Vector3::zeros())] {
        rebuild(&three, None, Some(p3()), Some(r), None).unwrap();
    }
}

/// A fresh workspace (documented zeroed) reads zeros of the tracker's sizes before its first
/// evaluation, for the paper's fixed sizes and for a chain's run-time ones.
#[test]
fn a_fresh_workspace_reads_zeros_of_the_right_sizes() {
    fn check<R, C, S>(t: &Tracker<R, C, S>)
    where
        R: avservo::control::tracker::RobotModel,
        C: avservo::control::tracker::CameraModel<R>,
        S: avservo::control::tracker::Sizes,
    {
        let ws = t.workspace();
        let d = t.dims();
        let results: [(&str, &[f64], usize); 11] = [
            ("u", ws.u(), d.n),
            ("qd_r", ws.qd_r(), d.n),
            ("qdd_r", ws.qdd_r(), d.n),
            ("s", ws.s(), d.n),
            ("x_d", ws.x_d(), 2 * d.m),
            ("dx", ws.dx(), 2 * d.m),
            ("xd_d", ws.xd_d(), 2 * d.m),
            ("dxd", ws.dxd(), 2 * d.m),
            ("rate_d", ws.rate_d(), d.p),
            ("rate_k", ws.rate_k(), d.nk),
            ("rate_z", ws.rate_z(), d.nz),
        ];
        for (name, v, len) in results {
            assert_eq!(v.len(), len, "{d}: {name}");
            assert!(v.iter().all(|x| *x == 0.0), "{d}: {name} = {v:?}");
        }
    }
    check(&avservo::Scenario::paper().tracker().unwrap());
    check(&build(&preset("ur5-triangle").unwrap()).tracker);
}

fn config_field(sc: &ChainScenario) -> String {
    match sc.build(None) {
        Err(Error::Config { field, .. }) => field,
        Err(other) => panic!("{}: expected a config error, got {other}", sc.name),
        Ok(_) => panic!("{}: an inconsistent scenario was accepted", sc.name),
    }
}

/// What V (46) needs of plant and controller together (MultiSim::new), for every preset:
/// the nominal gravity equal to the plant's, the true theta_z in the projection box, and a
/// diagonal L_z; each a config error naming it.
#[test]
fn preconditions_of_the_lyapunov_function() {
    for name in PRESETS {
        let base = preset(name).unwrap();
        // paper-chain with (0, 0, -5) used to build and run, with V rising by 1e-2 in a step
        let mut sc = base.clone();
        sc.estimate.robot.gravity = nalgebra::Vector3::new(0.0, 0.0, -5.0);
        assert_eq!(
            config_field(&sc),
            "estimate.robot.gravity_acceleration",
            "{name}"
        );
        let mut sc = base.clone();
        sc.robot.gravity[0] = 1e-3;
        assert_eq!(
            config_field(&sc),
            "estimate.robot.gravity_acceleration",
            "{name}"
        );
        let mut sc = base.clone();
        sc.estimate.robot.gravity *= 1.0 + 1e-13;
        assert!(sc.build(None).is_ok(), "{name}: equal to 1e-12 relative");
        // the box moved off the truth (and the initial estimate kept inside it)
        let mut sc = base.clone();
        let (sim, init) = base.build(None).unwrap();
        let (_, _, tz) = sim.truth();
        let i = (0..tz.len())
            .max_by(|a, b| {
                let d = |k: usize| (tz[k] - init.theta_z[k]).abs();
                d(*a).total_cmp(&d(*b))
            })
            .unwrap();
        let (lo, hi) = (tz[i].min(init.theta_z[i]), tz[i].max(init.theta_z[i]));
        let mid = 0.5 * (lo + hi);
        let (mut min, mut max) = (
            sim.tracker.bounds.min.as_slice().to_vec(),
            sim.tracker.bounds.max.as_slice().to_vec(),
        );
        if init.theta_z[i] < tz[i] {
            max[i] = mid;
        } else {
            min[i] = mid;
        }
        sc.bounds = avservo::runs::chain_scenario::BoundsSpec::Explicit { min, max };
        assert_eq!(config_field(&sc), "bounds", "{name}");
        let e = sc.build(None).err().unwrap().to_string();
        assert!(e.contains("premise of (24)"), "{name}: {e}");
        // a full SPD L_z
        let mut sc = base.clone();
        let nz = init.theta_z.len();
        let mut l = DMatrix::identity(nz, nz) * 1e-2;
        l[(0, 1)] = 1e-3;
        l[(1, 0)] = 1e-3;
        sc.gains.l_z = avservo::runs::chain_scenario::GainSpec::Full(l);
        assert_eq!(config_field(&sc), "gains.l_z", "{name}");
    }
}

#[test]
fn a_singular_jhat_is_a_rank_error() {
    // the paper arm pointing straight up: joint 1 does not move the point, joints 2 and 3 move
    // it the same way, so the 2x3 Jhat has rank 1
    let sc = preset("paper-chain").unwrap();
    let sim = build(&sc);
    let mut ws = sim.tracker.workspace();
    let q = [0.0, std::f64::consts::FRAC_PI_2, 0.0];
    let qd = [0.0; 3];
    let mut pw = sim.plant.workspace();
    sim.plant.observe(&q, &qd, &mut pw);
    let l = sim.layout;
    let x0 = sim.x0.as_slice();
    let meas = MultiMeasurement {
        t: 0.0,
        q: &q,
        qd: &qd,
        x: pw.x.as_slice(),
        xdot: pw.xdot.as_slice(),
    };
    let est = MultiEstimates {
        theta_d: &x0[l.td()],
        theta_k: &x0[l.tk()],
        theta_z: &x0[l.tz()],
    };
    let r = sim.tracker.evaluate(&meas, &est, &mut ws);
    assert!(matches!(r, Err(Cause::JacobianRankLost(_))), "{r:?}");
    assert!(r.unwrap_err().at(1.0).to_string().contains("lost rank"));
}

#[test]
fn wrong_lengths_are_errors_not_panics() {
    let sim = build(&preset("ur5").unwrap());
    let mut ws = sim.tracker.workspace();
    let l = sim.layout;
    let x0 = sim.x0.as_slice();
    let (q, qd) = (&x0[0..l.n], &x0[l.n..2 * l.n]);
    let est = MultiEstimates {
        theta_d: &x0[l.td()],
        theta_k: &x0[l.tk()],
        theta_z: &x0[l.tz()],
    };
    let img = [0.0; 2];
    let meas = MultiMeasurement {
        t: 0.0,
        q: &q[..5],
        qd,
        x: &img,
        xdot: &img,
    };
    let r = sim.tracker.evaluate(&meas, &est, &mut ws);
    assert!(matches!(r, Err(Cause::WrongLength(_))), "{r:?}");
    let meas = MultiMeasurement {
        t: 0.0,
        q,
        qd,
        x: &img[..1],
        xdot: &img,
    };
    assert!(matches!(
        sim.tracker.evaluate(&meas, &est, &mut ws),
        Err(Cause::WrongLength(_))
    ));
    let short = MultiEstimates {
        theta_d: &x0[l.td()][..3],
        ..est
    };
    let meas = MultiMeasurement {
        t: 0.0,
        q,
        qd,
        x: &img,
        xdot: &img,
    };
    assert!(matches!(
        sim.tracker.evaluate(&meas, &short, &mut ws),
        Err(Cause::WrongLength(_))
    ));
}

/// An estimated depth of exactly zero (the paper's z_hat is linear in theta_z, so theta_z = 0
/// gives z_hat = 0) is refused as a depth that is not positive, like a negative one, before
/// Z_hat^-1 is formed.
#[test]
fn a_zero_or_negative_estimated_depth_is_refused_by_name() {
    let sc = avservo::Scenario::paper();
    let t = sc.tracker().unwrap();
    let mut ws = t.workspace();
    let (q, qd) = (sc.q0.as_slice(), [0.0; 3]);
    let (x, xdot) = ([300.0, 200.0], [0.0; 2]);
    let meas = MultiMeasurement {
        t: 0.0,
        q,
        qd: &qd,
        x: &x,
        xdot: &xdot,
    };
    let (td, tk) = (vec![1.0; 10], vec![1.0; 6]);
    // the middle of the box gives positive depths everywhere; its negative, negative ones
    let mid: Vec<f64> = (0..3)
        .map(|i| -0.5 * (t.bounds.min[i] + t.bounds.max[i]))
        .collect();
    for tz in [vec![0.0; 3], mid] {
        let est = MultiEstimates {
            theta_d: &td,
            theta_k: &tk,
            theta_z: &tz,
        };
        match t.run(&meas, &est, &mut ws) {
            Err(Cause::DepthNotPositive(z)) => {
                assert!(z < 0.0 || (tz[0] == 0.0 && z == 0.0), "{tz:?}: z_hat = {z}")
            }
            other => panic!("theta_z = {tz:?}: {other:?}"),
        }
    }
}

/// Every input of an evaluation is checked: a wrong length in any one of q, qd, x, xdot,
/// theta_d, theta_k, theta_z is `WrongLength`, and a NaN or an infinity in any one of t, q, qd,
/// x, xdot, theta_d, theta_k, theta_z is `NonFiniteInput` naming its group; the unchanged
/// inputs evaluate. (Each check alone: a test that breaks two fields at once would pass with
/// one check missing.)
#[test]
fn each_input_is_checked_for_length_and_finiteness() {
    let sim = build(&preset("ur5").unwrap());
    let mut ws = sim.tracker.workspace();
    let l = sim.layout;
    let x0 = sim.x0.as_slice();
    let (q, qd) = (x0[0..l.n].to_vec(), x0[l.n..2 * l.n].to_vec());
    let mut pw = sim.plant.workspace();
    sim.plant.observe(&q, &qd, &mut pw);
    let fields: [Vec<f64>; 7] = [
        q,
        qd,
        pw.x.as_slice().to_vec(),
        pw.xdot.as_slice().to_vec(),
        x0[l.td()].to_vec(),
        x0[l.tk()].to_vec(),
        x0[l.tz()].to_vec(),
    ];
    let eval = |t: f64, f: &[Vec<f64>; 7], ws: &mut avservo::control::multi::MultiWorkspace| {
        let meas = MultiMeasurement {
            t,
            q: &f[0],
            qd: &f[1],
            x: &f[2],
            xdot: &f[3],
        };
        let est = MultiEstimates {
            theta_d: &f[4],
            theta_k: &f[5],
            theta_z: &f[6],
        };
        sim.tracker.evaluate(&meas, &est, ws)
    };
    assert!(eval(0.0, &fields, &mut ws).is_ok());
    let groups = [
        "the joint measurement",
        "the joint measurement",
        "the image measurement",
        "the image measurement",
        "an estimate",
        "an estimate",
        "an estimate",
    ];
    for k in 0..7 {
        for len in [fields[k].len() - 1, fields[k].len() + 1] {
            let mut f = fields.clone();
            f[k].resize(len, 0.5);
            let r = eval(0.0, &f, &mut ws);
            assert!(matches!(r, Err(Cause::WrongLength(_))), "field {k}: {r:?}");
        }
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let mut f = fields.clone();
            let last = f[k].len() - 1;
            f[k][last] = bad;
            match eval(0.0, &f, &mut ws) {
                Err(Cause::NonFiniteInput(what)) => {
                    assert!(what.starts_with(groups[k]), "field {k}: {what}")
                }
                other => panic!("field {k} = {bad}: {other:?}"),
            }
        }
    }
    for bad in [f64::NAN, f64::INFINITY] {
        match eval(bad, &fields, &mut ws) {
            Err(Cause::NonFiniteInput(what)) => assert!(what.contains("(t, q, qd)"), "{what}"),
            other => panic!("t = {bad}: {other:?}"),
        }
    }
}

/// A failed step reports the start of the step (the convention of every loop): a run whose
/// RK4 update fails in step k (found by stepping by hand) reports exactly t = k dt, and its
/// record ends with the row of t_k.
#[test]
fn a_failed_step_reports_its_start_time() {
    let mut sc = preset("ur5").unwrap();
    // K_v 25 times the preset's: the damping term is far too stiff for RK4 at 1 kHz, and a
    // depth estimate goes through zero within a few steps (in the fifth, measured)
    sc.gains.kv = avservo::runs::chain_scenario::GainSpec::Scalar(0.05);
    sc.duration = 1.0;
    let sim = build(&sc);
    let mut ws = sim.work();
    let mut x = sim.x0.clone();
    let mut failed = None;
    for k in 0..=sim.n_steps {
        let t = k as f64 * sim.dt;
        sim.derivative(t, &x, &mut ws, 0)
            .unwrap_or_else(|c| panic!("the first stage of step {k} failed: {}", c.describe()));
        if sim.advance(t, &mut x, &mut ws).is_err() {
            failed = Some(k);
            break;
        }
    }
    let k = failed.expect("the coarse run diverges");
    assert!(
        k > 0,
        "diverged in the first step: pick a scenario that fails later"
    );
    let (rec, err) = sim.run(1);
    match err {
        Some(Error::Divergence { t, .. }) => {
            assert_eq!(t, k as f64 * sim.dt, "the failure of step {k}");
            assert_eq!(rec.rows, k + 1);
            assert_eq!(*rec.t.last().unwrap(), t);
        }
        other => panic!("expected a divergence, got {other:?}"),
    }
}

/// `Loop::assemble` checks the initial state against the controller's sizes and the plant's
/// joints itself: a scenario always builds a right state, so only a direct call reaches it.
/// A state one number short or long is refused naming the state, a 3-joint plant under a
/// 6-joint controller naming the plant.
#[test]
fn the_loop_refuses_a_state_or_plant_of_other_sizes() {
    use avservo::loops::continuous::Loop;
    use avservo::plants::plant::PlantModel;
    let sim = build(&preset("ur5").unwrap());
    let other = build(&preset("paper-chain").unwrap());
    assert_ne!(other.plant.dof(), sim.plant.dof());
    let assemble = |plant: &MultiSim, x0: DVector<f64>| {
        Loop::assemble(
            plant.plant.clone(),
            sim.tracker.clone(),
            x0,
            sim.dt,
            0.01,
            sim.lyapunov.clone(),
        )
    };
    assert_eq!(assemble(&sim, sim.x0.clone()).unwrap().n_steps, 10);
    let len = sim.x0.len();
    let short = DVector::from_column_slice(&sim.x0.as_slice()[..len - 1]);
    let long = DVector::from_fn(len + 1, |i, _| if i < len { sim.x0[i] } else { 0.0 });
    let state = ("q0, qd0 or estimate", format!("a state of {len} numbers"));
    let joints = ("plant", "a plant of 6 joints, the controller's".to_string());
    for (label, plant, x0, (want_field, want)) in [
        ("one number short", &sim, short, state.clone()),
        ("one number long", &sim, long, state),
        ("a 3-joint plant", &other, sim.x0.clone(), joints),
    ] {
        match assemble(plant, x0) {
            Err(Error::Config {
                field, expected, ..
            }) => {
                assert_eq!(field, want_field, "{label}");
                assert_eq!(expected, want, "{label}");
            }
            Err(e) => panic!("{label}: {e}"),
            Ok(_) => panic!("{label}: accepted"),
        }
    }
}

/// A point on the UR5's first two links has a translational Jacobian of rank 1 or 2 at every
/// q, so `w = sqrt(det(J J'))` is zero everywhere and so is its gradient: the built-in
/// manipulability gradient is zero up to rounding there and never NaN (2,000 random q and
/// offsets per link).
#[test]
fn manipulability_gradient_of_a_rank_deficient_point_is_zero_not_nan() {
    use avservo::control::tracker::RobotModel;
    use nalgebra::Vector3;
    let t = build(&preset("ur5").unwrap()).tracker;
    let mut ws = t.robot.workspace();
    let mut rng = Rng::new(7);
    let mut out = vec![0.0; 6];
    for link in 0..2 {
        let mut exact_zeros = 0;
        for _ in 0..2000 {
            let q: Vec<f64> = (0..6).map(|_| rng.range(-3.0, 3.0)).collect();
            let off = Vector3::new(
                rng.range(-0.1, 0.1),
                rng.range(-0.1, 0.1),
                rng.range(-0.1, 0.1),
            );
            t.robot
                .manipulability_gradient(&mut ws, &q, link, &off, 1.0, &mut out)
                .unwrap();
            // (a NaN fails the comparison)
            assert!(
                out.iter().all(|v| v.abs() <= 1e-8),
                "link {link}, q {q:?}: gradient {out:?}"
            );
            exact_zeros += usize::from(out.iter().all(|&v| v == 0.0));
        }
        // the singular branch itself is taken (det <= 0 or no inverse)
        assert!(exact_zeros > 100, "link {link}: {exact_zeros}");
    }
}

/// The paper's tracker (its scenario's models, gains and paths) built again with another
/// projection box or null-space objective.
fn paper_tracker_with(
    bounds: Option<avservo::control::tracker::Bounds>,
    redundancy: Option<Redundancy>,
) -> avservo::Result<()> {
    use avservo::control::tracker::PaperSizes;
    let t = avservo::Scenario::paper().tracker().unwrap();
    Tracker::build(
        t.robot,
        t.camera,
        t.gains.clone(),
        bounds.unwrap_or_else(|| t.bounds.clone()),
        "theta_z_bounds",
        t.trajectories.clone(),
        redundancy.unwrap_or_else(|| t.redundancy.clone()),
        None,
        PaperSizes,
    )
    .map(|_| ())
}

/// The paper's arm model has no joint limits and no point Jacobians, so the tracker refuses the
/// joint-limit and manipulability objectives for it by name (instead of driving psi with limits
/// or a gradient it cannot evaluate); a rest posture, which needs neither, is accepted.
#[test]
fn the_paper_tracker_refuses_objectives_its_arm_model_cannot_evaluate() {
    let rebuild = |redundancy: Redundancy| paper_tracker_with(None, Some(redundancy));
    let rest = Redundancy::RestPosture {
        gain: 1.0,
        q_rest: vec![0.1, 0.2, 0.3],
    };
    assert!(rebuild(rest).is_ok());
    let refused = [
        (
            Redundancy::JointLimits { gain: 1.0 },
            "joint_limits needs finite joint limits",
        ),
        (
            Redundancy::Manipulability {
                gain: 1.0,
                link: 2,
                offset: nalgebra::Vector3::zeros(),
            },
            "manipulability needs a serial chain",
        ),
    ];
    for (redundancy, why) in refused {
        match rebuild(redundancy.clone()) {
            Err(Error::Config {
                field, expected, ..
            }) => {
                assert_eq!(field, "redundancy");
                assert!(expected.contains(why), "{expected}");
            }
            other => panic!("accepted {redundancy:?}: {:?}", other.err()),
        }
    }
}

/// `Tracker::build` for the paper's models asks the camera model itself: a box whose
/// entry is empty is refused naming it by the paper camera's name (`d`, `l2`, `l3`), and a
/// box allowing z_hat <= 0 somewhere by the depth condition of `DepthBounds::validate`.
#[test]
fn the_paper_tracker_checks_its_box_through_the_camera_model() {
    let t = avservo::Scenario::paper().tracker().unwrap();
    let rebuild =
        |bounds: avservo::control::tracker::Bounds| paper_tracker_with(Some(bounds), None);
    assert!(rebuild(t.bounds.clone()).is_ok());
    for (i, name) in ["d", "l2", "l3"].into_iter().enumerate() {
        let mut empty = t.bounds.clone();
        empty.max[i] = empty.min[i];
        match rebuild(empty) {
            Err(Error::Config { field, got, .. }) => {
                assert_eq!(field, "theta_z_bounds");
                assert!(got.starts_with(&format!("{name} in [")), "{got}");
            }
            other => panic!("entry {i}: {:?}", other.err()),
        }
    }
    // d down to 0: z_hat can reach 0
    let mut shallow = t.bounds.clone();
    shallow.min[0] = 0.0;
    match rebuild(shallow) {
        Err(Error::Config {
            field, expected, ..
        }) => {
            assert_eq!(field, "theta_z_bounds");
            assert!(
                expected.contains("z_hat = Y_z(q) theta_z > 0"),
                "{expected}"
            );
        }
        other => panic!("accepted a box with z_hat <= 0: {:?}", other.err()),
    }
}

/// The null-space speed limit (`Tracker::with_max_null_speed`, eq. (36)'s psi scaled): on the
/// redundant two-point PUMA with a rest posture far from the start (so that the limit binds at
/// every random state), the null-space term of qd_r, `qd_r - qd_r(psi = 0)`, is the unlimited
/// one `nu` times `1 / sqrt(1 + |nu|^2 / v^2)` (norm below v, same direction); qdd_r stays the
/// exact derivative of qd_r; and dV/dt along the flow is still (49), which has no psi in it.
/// A limit that is not > 0 is a config error naming `redundancy.max_speed`.
#[test]
fn a_null_space_speed_limit_keeps_qdd_r_exact_and_v_as_49() {
    let base = preset("puma560-two-points").unwrap();
    let mut free = base.clone();
    free.redundancy = Redundancy::RestPosture {
        gain: 3.0,
        q_rest: vec![1.0; 6],
    };
    let v = 0.05;
    let mut limited = free.clone();
    limited.max_null_speed = Some(v);
    let mut plain = free.clone();
    plain.redundancy = Redundancy::None;
    let (sf, sl, sp) = (build(&free), build(&limited), build(&plain));
    assert_eq!(sl.tracker.max_null_speed(), v);
    assert_eq!(sf.tracker.max_null_speed(), f64::INFINITY);
    let qd_r = |sim: &MultiSim, t: f64, x: &DVector<f64>| {
        let mut ws = sim.work();
        sim.derivative(t, x, &mut ws, 0).unwrap();
        DVector::from_column_slice(ws.ctl.qd_r())
    };
    let mut rng = Rng::new(0x5A7);
    let mut smallest = f64::INFINITY;
    for trial in 0..8 {
        let x = lyapunov::random_state(&sl, &mut rng);
        let t = rng.range(0.0, sc_duration(&sl));
        let q0 = qd_r(&sp, t, &x);
        let nu = qd_r(&sf, t, &x) - &q0;
        let nu_s = qd_r(&sl, t, &x) - &q0;
        let c = 1.0 / (1.0 + nu.norm_squared() / (v * v)).sqrt();
        smallest = smallest.min(c);
        assert!(
            nu_s.norm() < v,
            "trial {trial}: |nu_s| = {:.3e}",
            nu_s.norm()
        );
        assert!(
            (&nu_s - &nu * c).amax() <= 1e-12 * (1.0 + nu.amax()),
            "trial {trial}: limited {nu_s} vs c nu {}",
            &nu * c
        );
        let vd = lyapunov::chain_vdot(&sl, t, &x);
        let fd = lyapunov::chain_vdot_fd(&sl, t, &x);
        assert!(
            (fd - vd.analytic()).abs() <= vd.tolerance(),
            "trial {trial}: dV/dt (FD) = {fd:.9e}, (49) = {:.9e}",
            vd.analytic()
        );
    }
    assert!(smallest < 0.5, "the limit never bound (c >= {smallest:.2})");
    check_qdd_r(&sl, "rest posture, limited", 1e-8);
    let mut manip = limited.clone();
    manip.redundancy = Redundancy::Manipulability {
        gain: 50.0,
        link: 5,
        offset: manip.points[0].offset,
    };
    check_qdd_r(&build(&manip), "manipulability, limited", 1e-6);
    for bad in [0.0, -1.0, f64::NAN] {
        let mut sc = limited.clone();
        sc.max_null_speed = Some(bad);
        assert_eq!(config_field(&sc), "redundancy.max_speed", "{bad}");
    }
}
