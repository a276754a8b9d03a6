//! The baselines for any chain and m points (`avservo::control::baselines::chain`): the interaction
//! matrix and the stacked image Jacobian against finite differences of the projection, its
//! rate against a difference along the motion, closed-loop tracking of the chain presets in the
//! sampled-data loop (exact-model computed torque to sub-pixel, IBVS with the true depth),
//! agreement with the fixed-size computed torque on the paper's arm, configuration errors,
//! runtime failures, and an allocation-free `update`.

use std::hint::black_box;

use avservo::algebra::filter::DifferenceFilter;
use avservo::control::baselines::chain::*;
use avservo::control::baselines::{ComputedTorque, ComputedTorqueConfig};
use avservo::control::sampled::{Command, Controller};
use avservo::control::tracker::MultiMeasurement;
use avservo::loops::sampled::{SampledOutcome, SampledRecord, SampledSim, Sampling};
use avservo::loops::sensors::{Actuators, CameraModel, EncoderModel};
use avservo::models::camera::vision::PinholeCamera;
use avservo::plants::chain::ChainPlant;
use avservo::plants::plant::{Plant, PlantModel};
use avservo::runs::chain_scenario::{preset, ChainScenario};
use avservo::{Cause, Error, Scenario};
use nalgebra::{DMatrix, Vector3};

use crate::common::alloc::allocations_in;

// ---------------------------------------------------------------------------------------------
// Helpers
// ---------------------------------------------------------------------------------------------

fn sampling(rate_hz: f64) -> Sampling {
    Sampling {
        period: 1.0 / rate_hz,
        substeps: 2,
        camera: CameraModel::Ideal,
        encoders: EncoderModel::Ideal,
        actuators: Actuators::unlimited(),
        seed: 7,
    }
}

fn run<C: Controller>(
    sc: &ChainScenario,
    rate_hz: f64,
    duration: f64,
    ctl: &mut C,
) -> SampledOutcome {
    let sim = SampledSim::build(
        sc.plant(),
        sampling(rate_hz),
        &sc.q0,
        &sc.qd0,
        duration,
        None,
    )
    .unwrap();
    sim.run(ctl)
}

/// Per row, the largest image error over the points (px).
fn row_error(r: &SampledRecord, k: usize, m: usize) -> f64 {
    (0..m)
        .map(|i| {
            let (a, b) = (2 * m * k + 2 * i, 2 * m * k + 2 * i + 1);
            ((r.x[a] - r.x_d[a]).powi(2) + (r.x[b] - r.x_d[b]).powi(2)).sqrt()
        })
        .fold(0.0, f64::max)
}

/// Max and RMS over [t0, t1] of the row errors.
fn error_in(r: &SampledRecord, m: usize, t0: f64, t1: f64) -> (f64, f64) {
    let (mut max, mut ss, mut n) = (0.0f64, 0.0, 0usize);
    for k in 0..r.rows {
        if r.t[k] >= t0 && r.t[k] <= t1 {
            let e = row_error(r, k, m);
            max = max.max(e);
            ss += e * e;
            n += 1;
        }
    }
    assert!(n > 0);
    (max, (ss / n as f64).sqrt())
}

fn assert_clean(out: &SampledOutcome, rows: usize) {
    assert!(out.divergence.is_none(), "diverged: {:?}", out.divergence);
    let r = &out.record;
    assert_eq!(r.rows, rows);
    for (name, a) in [("q", &r.q), ("x", &r.x), ("u", &r.u), ("z_hat", &r.z_hat)] {
        assert!(
            a.iter().all(|v| v.is_finite()),
            "{name} has a non-finite value"
        );
    }
    assert!(r.lyapunov.iter().all(|v| v.is_nan()));
    assert!(r.s.iter().all(|v| v.is_nan()));
    // no estimates: zero columns
    assert!(r.theta_d.is_empty() && r.theta_k.is_empty() && r.theta_z.is_empty());
}

fn exact_ct(sc: &ChainScenario) -> ChainComputedTorque {
    ChainComputedTorque::new(ChainComputedTorqueConfig::exact(
        &sc.plant(),
        sc.trajectories(),
    ))
    .unwrap()
}

fn exact_ibvs_config(sc: &ChainScenario) -> ChainIbvsConfig {
    let p = sc.plant();
    ChainIbvsConfig::new(
        p.chain.clone(),
        p.camera.clone(),
        p.points.clone(),
        ChainDepth::true_of(&p),
        sc.trajectories(),
    )
}

fn nominal_ibvs_config(sc: &ChainScenario, depth: ChainDepth) -> ChainIbvsConfig {
    let (chain, camera, points) = sc.nominal_model().unwrap();
    let depth = match depth {
        ChainDepth::Given { .. } => ChainDepth::true_of(&sc.plant()),
        d => d,
    };
    ChainIbvsConfig::new(chain, camera, points, depth, sc.trajectories())
}

fn field_of(e: Error) -> String {
    match e {
        Error::Config { field, .. } => field,
        other => panic!("expected a configuration error, got {other:?}"),
    }
}

/// A camera with a tilted, rolled orientation and an off-centre principal point.
fn tilted_camera() -> PinholeCamera {
    PinholeCamera::look_at(
        Vector3::new(1.7, -0.9, 1.1),
        Vector3::new(0.1, 0.2, 0.4),
        Vector3::new(0.2, 0.1, 1.0),
        [780.0, 820.0],
        [330.0, 225.0],
    )
    .unwrap()
}

// ---------------------------------------------------------------------------------------------
// Kinematic identities
// ---------------------------------------------------------------------------------------------

/// `L(x)/z` is the derivative of the projection: against central differences of
/// `PinholeCamera::observe` in every base direction, for several points and two cameras (the
/// preset's and a tilted one with another principal point); and `L rdot / z` is the camera's
/// own image velocity.
#[test]
fn interaction_matrix_matches_a_finite_difference_of_the_projection() {
    let cams = [preset("ur5-triangle").unwrap().camera, tilted_camera()];
    let pts = [
        Vector3::new(0.3, 0.1, 0.5),
        Vector3::new(-0.2, 0.4, 0.2),
        Vector3::new(0.5, -0.3, 0.9),
        Vector3::new(0.0, 0.0, 0.0),
    ];
    let h = 1e-6;
    let mut worst = 0.0f64;
    for cam in &cams {
        for r in &pts {
            let (z, x, _) = cam.observe(r, &Vector3::zeros());
            assert!(z > 0.3, "a point in front of the camera ({z} m)");
            let l = interaction_matrix(cam, x[0], x[1]) / z;
            for k in 0..3 {
                let mut e = Vector3::zeros();
                e[k] = h;
                let (_, xp, _) = cam.observe(&(r + e), &Vector3::zeros());
                let (_, xm, _) = cam.observe(&(r - e), &Vector3::zeros());
                let fd = (xp - xm) / (2.0 * h);
                let err = (l.column(k) - fd).amax() / fd.amax().max(1.0);
                worst = worst.max(err);
            }
            let rdot = Vector3::new(0.3, -0.7, 0.2);
            let (_, _, xdot) = cam.observe(r, &rdot);
            assert!((l * rdot - xdot).amax() < 1e-9 * xdot.amax().max(1.0));
        }
    }
    eprintln!("interaction matrix vs central difference: worst relative error {worst:.2e}");
    assert!(worst < 1e-7, "{worst}");
}

fn states() -> Vec<(Vec<f64>, Vec<f64>)> {
    vec![
        (
            vec![0.0, -1.2, 1.4, -1.8, -std::f64::consts::FRAC_PI_2, 0.0],
            vec![0.3, -0.2, 0.4, 0.1, -0.5, 0.6],
        ),
        (
            vec![0.4, -0.9, 1.1, -1.2, -1.3, 0.5],
            vec![-0.6, 0.5, 0.2, -0.9, 0.3, -0.4],
        ),
        (
            vec![-0.3, -1.5, 1.8, -2.0, -1.9, -0.7],
            vec![0.1, 0.8, -0.5, 0.4, 0.7, 0.2],
        ),
    ]
}

/// The stacked `J_img` (2m x n) against central differences of the plant's projection of
/// every point in every joint, and `Jdot_img qd` against a central difference of
/// `J_img(q) qd` along `q(t) = q + t qd` (the image velocity at constant qd), for the three
/// points of `ur5-triangle`, the two of `puma560-two-points` (its camera and a tilted one).
#[test]
fn stacked_image_jacobian_and_its_rate_match_finite_differences() {
    let mut cases: Vec<ChainPlant> = Vec::new();
    for name in ["ur5-triangle", "puma560-two-points"] {
        let p = preset(name).unwrap().plant();
        let mut tilted = p.clone();
        tilted.camera = tilted_camera();
        cases.push(p);
        cases.push(tilted);
    }
    let (mut worst_j, mut worst_jd) = (0.0f64, 0.0f64);
    for plant in &cases {
        let (n, m) = (plant.dof(), plant.n_points());
        let mut ij = ImageJacobian::new(
            plant.chain.clone(),
            plant.camera.clone(),
            plant.points.clone(),
            "model",
        )
        .unwrap();
        let mut ws = plant.workspace();
        let obs = |ws: &mut _, q: &[f64], qd: &[f64]| {
            let (mut z, mut x, mut xd) = (vec![0.0; m], vec![0.0; 2 * m], vec![0.0; 2 * m]);
            PlantModel::observe(plant, ws, q, qd, &mut z, &mut x, &mut xd);
            (z, x, xd)
        };
        for (q, qd) in states() {
            let (z, x, xdot) = obs(&mut ws, &q, &qd);
            assert!(z.iter().all(|z| *z > 0.2));
            ij.depths(&q);
            for (a, b) in ij.model_depths().iter().zip(&z) {
                assert!((a - b).abs() < 1e-12);
            }
            ij.evaluate(&x, None, Some((&qd, &xdot))).unwrap();
            let j = ij.jacobian_matrix();
            assert_eq!(j.shape(), (2 * m, n));
            let h = 1e-6;
            for c in 0..n {
                let (mut qp, mut qm) = (q.clone(), q.clone());
                qp[c] += h;
                qm[c] -= h;
                let (_, xp, _) = obs(&mut ws, &qp, &qd);
                let (_, xm, _) = obs(&mut ws, &qm, &qd);
                for r in 0..2 * m {
                    let fd = (xp[r] - xm[r]) / (2.0 * h);
                    worst_j = worst_j.max((j[(r, c)] - fd).abs() / (1.0 + fd.abs()));
                }
            }
            // J qd is the image velocity
            let jq = &j * nalgebra::DVector::from_column_slice(&qd);
            for r in 0..2 * m {
                assert!((jq[r] - xdot[r]).abs() < 1e-9 * (1.0 + xdot[r].abs()));
            }
            // the rate: d/dt (J(q + t qd) qd) at t = 0
            let h = 1e-5;
            let shift =
                |s: f64| -> Vec<f64> { q.iter().zip(&qd).map(|(a, b)| a + s * b).collect() };
            let (_, _, xdp) = obs(&mut ws, &shift(h), &qd);
            let (_, _, xdm) = obs(&mut ws, &shift(-h), &qd);
            for r in 0..2 * m {
                let fd = (xdp[r] - xdm[r]) / (2.0 * h);
                worst_jd = worst_jd.max((ij.jdot_qd()[r] - fd).abs() / (1.0 + fd.abs()));
            }
        }
    }
    eprintln!(
        "stacked J_img vs central difference: worst relative error {worst_j:.2e}; \
         Jdot_img qd: {worst_jd:.2e}"
    );
    assert!(worst_j < 1e-6, "J_img {worst_j}");
    assert!(worst_jd < 1e-5, "Jdot_img qd {worst_jd}");
}

/// Jacobi's extreme eigenvalues against nalgebra's symmetric eigensolver.
#[test]
fn symmetric_eigen_extremes_match_nalgebra() {
    for k in [1usize, 2, 4, 6] {
        let a = DMatrix::from_fn(k, k + 2, |i, j| {
            ((i * 7 + j * 3) as f64 * 0.37).sin() + 0.1 * i as f64
        });
        let g = &a * a.transpose();
        let mut buf = g.as_slice().to_vec();
        let (lo, hi) = symmetric_eigen_extremes(&mut buf, k);
        let e = g.clone().symmetric_eigenvalues();
        let (elo, ehi) = (e.min(), e.max());
        assert!(
            (lo - elo).abs() < 1e-12 * ehi && (hi - ehi).abs() < 1e-12 * ehi,
            "{k}: {lo} {hi} vs {elo} {ehi}"
        );
    }
}

// ---------------------------------------------------------------------------------------------
// Closed loop on the chain presets (ideal sensors)
// ---------------------------------------------------------------------------------------------

/// Computed torque in the image with the exact model tracks both multi-point presets to
/// sub-pixel: the 25 px initial error settles within 2 s, and the residual on the moving
/// pattern is the zero-order hold's (measured at 1 kHz: 1.1e-4 px on `ur5-triangle`, 3.5e-4 px
/// on `puma560-two-points`).
#[test]
fn computed_torque_exact_model_tracks_the_chain_presets() {
    for name in ["ur5-triangle", "puma560-two-points"] {
        let sc = preset(name).unwrap();
        let m = sc.points.len();
        let out = run(&sc, 1000.0, 10.0, &mut exact_ct(&sc));
        assert_clean(&out, 10001);
        let r = &out.record;
        let e0 = row_error(r, 0, m);
        let (after_2s, _) = error_in(r, m, 2.0, 10.0);
        let (steady, rms) = error_in(r, m, 5.0, 10.0);
        eprintln!("{name}: computed torque, exact model: {e0:.3} px at t = 0, max {after_2s:.2e} px after 2 s, steady max {steady:.2e} rms {rms:.2e} px");
        assert!(e0 > 20.0, "{e0}");
        assert!(after_2s < 0.1, "{name}: {after_2s} px after 2 s");
        assert!(steady < 1e-3, "{name}: steady {steady} px");
        // the depths it reports are the true ones
        for (a, b) in r.z_hat.iter().zip(&r.z) {
            assert!((a - b).abs() < 1e-12);
        }
    }
}

/// IBVS with the true depths on the exact model (computed-torque inner loop with the
/// feed-forward) tracks both presets; the PD + gravity inner loop too, with a larger lag.
#[test]
fn ibvs_true_depth_exact_model_tracks_the_chain_presets() {
    for name in ["ur5-triangle", "puma560-two-points"] {
        let sc = preset(name).unwrap();
        let m = sc.points.len();
        let mut ctl = Watch(
            ChainIbvs::new(exact_ibvs_config(&sc)).unwrap(),
            f64::INFINITY,
            0.0,
        );
        let out = run(&sc, 1000.0, 10.0, &mut ctl);
        assert_clean(&out, 10001);
        let r = &out.record;
        let (after_1s, _) = error_in(r, m, 1.0, 10.0);
        let (steady, rms) = error_in(r, m, 5.0, 10.0);
        eprintln!("{name}: IBVS, true depth, exact model: max {after_1s:.2e} px after 1 s, steady max {steady:.2e} rms {rms:.2e} px; min sigma ratio {:.4}, max damping {:.1e}", ctl.1, ctl.2);
        assert!(after_1s < 1.0, "{name}: {after_1s} px after 1 s");
        assert!(steady < 1e-3, "{name}: steady {steady} px");
        for (a, b) in r.z_hat.iter().zip(&r.z) {
            assert!((a - b).abs() < 1e-12);
        }
        let mut cfg = exact_ibvs_config(&sc);
        cfg.inner = ChainInnerLoop::pd_gravity_default(&sc.robot, &sc.q0).unwrap();
        let out = run(&sc, 1000.0, 10.0, &mut ChainIbvs::new(cfg).unwrap());
        assert_clean(&out, 10001);
        let (pd_after_1s, _) = error_in(&out.record, m, 1.0, 10.0);
        let (pd, pd_rms) = error_in(&out.record, m, 5.0, 10.0);
        eprintln!("{name}: IBVS, PD + gravity: max {pd_after_1s:.2e} px after 1 s, steady max {pd:.2e} rms {pd_rms:.2e} px");
        assert!(
            pd < 0.1 && pd > 10.0 * steady,
            "{name}: PD + gravity {pd} px"
        );
    }
}

/// A controller that records the conditioning IBVS saw.
struct Watch(ChainIbvs, f64, f64);

impl Controller for Watch {
    fn n_estimates(&self) -> (usize, usize, usize) {
        (0, 0, 0)
    }
    fn update(&mut self, m: &MultiMeasurement, p: f64, cmd: &mut Command) -> Result<(), Cause> {
        let r = self.0.update(m, p, cmd);
        let t = self.0.terms();
        self.1 = self.1.min(t.ratio);
        self.2 = self.2.max(t.damping);
        r
    }
}

/// IBVS on the controller's nominal model (the scenario's initial estimates: offsets 20 %
/// short, the camera 5 cm off, the intrinsics 12 % low) with each depth: it runs, and keeps a
/// bounded error on the moving pattern. The damped inverse never acts on these paths (the
/// ratio of J_img's extreme singular values stays far above its 0.01 threshold).
#[test]
fn ibvs_on_the_nominal_model_keeps_a_bounded_error() {
    for name in ["ur5-triangle", "puma560-two-points"] {
        let sc = preset(name).unwrap();
        let m = sc.points.len();
        for (label, depth) in [
            ("true", ChainDepth::true_of(&sc.plant())),
            ("estimated", ChainDepth::Nominal),
            ("fixed", ChainDepth::FixedInitial),
        ] {
            let mut w = Watch(
                ChainIbvs::new(nominal_ibvs_config(&sc, depth)).unwrap(),
                f64::INFINITY,
                0.0,
            );
            let out = run(&sc, 1000.0, 10.0, &mut w);
            assert_clean(&out, 10001);
            let (steady, rms) = error_in(&out.record, m, 5.0, 10.0);
            eprintln!("{name}: IBVS, nominal model, {label} depth: steady max {steady:.3} rms {rms:.3} px; min sigma ratio {:.3}, max damping {:.1e}", w.1, w.2);
            assert!((0.05..0.5).contains(&steady), "{name} {label}: {steady} px");
            assert!(
                w.1 > 0.005 && w.2 == 0.0,
                "{name} {label}: ratio {} damping {}",
                w.1,
                w.2
            );
        }
    }
}

/// On the paper's arm built as a chain (`paper-chain`: the same arm, camera, path and initial
/// state as the paper's scenario), the generic computed torque reproduces the fixed-size one
/// of `avservo::control::baselines` run on the paper's `Plant`: the two image trajectories agree to
/// rounding over 5 s (measured 1.7e-13 px; the chain's recursive dynamics and the hand-derived
/// ones agree to rounding).
#[test]
fn computed_torque_on_the_paper_arm_equals_the_fixed_size_one() {
    let sc = preset("paper-chain").unwrap();
    let out_chain = run(&sc, 1000.0, 5.0, &mut exact_ct(&sc));
    assert_clean(&out_chain, 5001);
    let ps = Scenario::paper();
    let plant = Plant {
        robot: ps.robot.clone(),
        camera: ps.camera.clone(),
    };
    let sim = SampledSim::build(
        plant,
        sampling(1000.0),
        ps.q0.as_slice(),
        ps.qd0.as_slice(),
        5.0,
        None,
    )
    .unwrap();
    let mut fixed = ComputedTorque::new(ComputedTorqueConfig::new(
        ps.robot,
        ps.camera,
        ps.trajectory,
    ))
    .unwrap();
    let out_fixed = sim.run(&mut fixed);
    assert_clean(&out_fixed, 5001);
    let (a, b) = (&out_chain.record, &out_fixed.record);
    let dx =
        a.x.iter()
            .zip(&b.x)
            .map(|(p, q)| (p - q).abs())
            .fold(0.0, f64::max);
    let du =
        a.u.iter()
            .zip(&b.u)
            .map(|(p, q)| (p - q).abs())
            .fold(0.0, f64::max);
    eprintln!("paper arm: generic vs fixed-size computed torque: max |dx| {dx:.2e} px, max |du| {du:.2e} N m");
    assert!(a.x_d.iter().zip(&b.x_d).all(|(p, q)| (p - q).abs() < 1e-9));
    assert!(dx < 1e-9, "{dx} px");
}

// ---------------------------------------------------------------------------------------------
// Configuration errors, runtime failures
// ---------------------------------------------------------------------------------------------

type Edit<C> = Box<dyn Fn(&mut C)>;

#[test]
fn bad_settings_are_config_errors_naming_the_field() {
    let sc = preset("ur5-triangle").unwrap();
    let bad_ibvs: Vec<(&str, Edit<ChainIbvsConfig>)> = vec![
        ("baseline.lam", Box::new(|c| c.lambda = vec![10.0; 5])),
        ("baseline.lam", Box::new(|c| c.lambda[2] = -1.0)),
        (
            "baseline.fixed_depth",
            Box::new(|c| c.depth = ChainDepth::Fixed(vec![1.0, 1.0])),
        ),
        (
            "baseline.fixed_depth",
            Box::new(|c| c.depth = ChainDepth::Fixed(vec![1.0, 0.0, 1.0])),
        ),
        (
            "baseline.kd",
            Box::new(|c| {
                c.inner = ChainInnerLoop::PdGravity {
                    kd: DMatrix::identity(3, 3),
                }
            }),
        ),
        (
            "baseline.kd",
            Box::new(|c| {
                c.inner = ChainInnerLoop::ComputedTorque {
                    kd: -DMatrix::identity(6, 6),
                    feedforward: None,
                }
            }),
        ),
        (
            "baseline.feedforward_cutoff_hz",
            Box::new(|c| {
                c.inner = ChainInnerLoop::ComputedTorque {
                    kd: DMatrix::identity(6, 6),
                    feedforward: Some(DifferenceFilter { cutoff_hz: 0.0 }),
                }
            }),
        ),
        (
            "baseline.dls.threshold",
            Box::new(|c| c.dls.threshold = 0.0),
        ),
        (
            "baseline.dls.max_damping",
            Box::new(|c| c.dls.max_damping = f64::NAN),
        ),
        (
            "baseline.trajectory",
            Box::new(|c| {
                c.trajectory.pop();
            }),
        ),
        (
            "baseline.nominal.points[1].link",
            Box::new(|c| c.points[1].link = 6),
        ),
        (
            "baseline.nominal.camera.alpha_x",
            Box::new(|c| c.camera.alpha_x = 0.0),
        ),
        (
            "baseline.depth",
            Box::new(|c| {
                if let ChainDepth::Given { points, .. } = &mut c.depth {
                    points.pop();
                }
            }),
        ),
    ];
    for (field, f) in bad_ibvs {
        let mut c = exact_ibvs_config(&sc);
        f(&mut c);
        assert_eq!(field_of(ChainIbvs::new(c).unwrap_err()), field);
    }
    let bad_ct: Vec<(&str, Edit<ChainComputedTorqueConfig>)> = vec![
        ("baseline.kp", Box::new(|c| c.kp = DMatrix::identity(2, 2))),
        ("baseline.kv", Box::new(|c| c.kv[(0, 1)] = 3.0)),
        ("baseline.k_null", Box::new(|c| c.k_null = -1.0)),
        (
            "baseline.model.points[0].offset",
            Box::new(|c| c.points[0].offset.x = f64::NAN),
        ),
    ];
    for (field, f) in bad_ct {
        let mut c = ChainComputedTorqueConfig::exact(&sc.plant(), sc.trajectories());
        f(&mut c);
        assert_eq!(field_of(ChainComputedTorque::new(c).unwrap_err()), field);
    }
    assert_eq!(
        field_of(ChainInnerLoop::pd_gravity_default(&sc.robot, &[0.0; 5]).unwrap_err()),
        "q0"
    );
}

fn measurement_at<'a>(
    plant: &ChainPlant,
    t: f64,
    q: &'a [f64],
    qd: &'a [f64],
    x: &'a mut Vec<f64>,
    xd: &'a mut Vec<f64>,
) -> MultiMeasurement<'a> {
    let m = plant.n_points();
    let mut z = vec![0.0; m];
    x.resize(2 * m, 0.0);
    xd.resize(2 * m, 0.0);
    let mut ws = plant.workspace();
    PlantModel::observe(plant, &mut ws, q, qd, &mut z, x, xd);
    MultiMeasurement {
        t,
        q,
        qd,
        x,
        xdot: xd,
    }
}

#[test]
fn runtime_failures_are_causes() {
    let sc = preset("ur5-triangle").unwrap();
    let plant = sc.plant();
    let mut cmd = Command::new(6, 3, (0, 0, 0));
    let (mut x, mut xd) = (Vec::new(), Vec::new());
    let m = measurement_at(&plant, 0.0, &sc.q0, &sc.qd0, &mut x, &mut xd);
    let mut ibvs = ChainIbvs::new(exact_ibvs_config(&sc)).unwrap();
    let mut ct = exact_ct(&sc);
    assert!(ibvs.update(&m, 1e-3, &mut cmd).is_ok());
    assert!(ct.update(&m, 1e-3, &mut cmd).is_ok());
    // a NaN pixel
    let mut xbad = m.x.to_vec();
    xbad[3] = f64::NAN;
    let bad = MultiMeasurement { x: &xbad, ..m };
    assert!(matches!(
        ibvs.update(&bad, 1e-3, &mut cmd),
        Err(Cause::NonFiniteInput(_))
    ));
    assert!(matches!(
        ct.update(&bad, 1e-3, &mut cmd),
        Err(Cause::NonFiniteInput(_))
    ));
    // the wrong number of points
    let short = MultiMeasurement {
        x: &m.x[..4],
        xdot: &m.xdot[..4],
        ..m
    };
    assert!(matches!(
        ibvs.update(&short, 1e-3, &mut cmd),
        Err(Cause::WrongLength(_))
    ));
    // a model whose points are behind its camera: the depth it would use is not positive
    let mut far = sc.plant();
    far.camera.position = plant.camera.position + plant.camera.rotation.column(2) * 3.0;
    let mut ct_far =
        ChainComputedTorque::new(ChainComputedTorqueConfig::exact(&far, sc.trajectories()))
            .unwrap();
    assert!(
        matches!(ct_far.update(&m, 1e-3, &mut cmd), Err(Cause::DepthNotPositive(z)) if z < 0.0)
    );
    // two points on top of each other: J_img loses rank (computed torque refuses, IBVS damps)
    let mut twin = sc.plant();
    twin.points[2] = twin.points[1];
    let (mut x2, mut xd2) = (Vec::new(), Vec::new());
    let m2 = measurement_at(&twin, 0.0, &sc.q0, &sc.qd0, &mut x2, &mut xd2);
    let mut ct_twin =
        ChainComputedTorque::new(ChainComputedTorqueConfig::exact(&twin, sc.trajectories()))
            .unwrap();
    assert!(matches!(
        ct_twin.update(&m2, 1e-3, &mut cmd),
        Err(Cause::JacobianRankLost(_))
    ));
    let mut ib_twin = ChainIbvs::new(ChainIbvsConfig::new(
        twin.chain.clone(),
        twin.camera.clone(),
        twin.points.clone(),
        ChainDepth::Nominal,
        sc.trajectories(),
    ))
    .unwrap();
    assert!(ib_twin.update(&m2, 1e-3, &mut cmd).is_ok());
    let t = ib_twin.terms();
    assert!(t.ratio < 1e-6 && t.damping > 0.0, "{t:?}");
    assert!(cmd.u.iter().all(|u| u.is_finite()));
}

#[test]
fn fixed_initial_depths_latch_and_reset() {
    let sc = preset("puma560-two-points").unwrap();
    let plant = sc.plant();
    let mut ctl = ChainIbvs::new(nominal_ibvs_config(&sc, ChainDepth::FixedInitial)).unwrap();
    assert!(ctl.latched_depths().is_none());
    let mut cmd = Command::new(6, 2, (0, 0, 0));
    let (mut x, mut xd) = (Vec::new(), Vec::new());
    let m0 = measurement_at(&plant, 0.0, &sc.q0, &sc.qd0, &mut x, &mut xd);
    ctl.update(&m0, 1e-3, &mut cmd).unwrap();
    let z0 = ctl.latched_depths().unwrap().to_vec();
    // the nominal model's depths at q0 (its camera is 5 cm off: not the true ones)
    let (chain, camera, points) = sc.nominal_model().unwrap();
    let mut ij = ImageJacobian::new(chain, camera, points, "n").unwrap();
    assert_eq!(ij.depths(&sc.q0), &z0[..]);
    let truth: Vec<f64> = (0..2)
        .map(|i| {
            plant.camera.depth(&{
                let mut k = avservo::models::robot::chain::Kinematics::new(&plant.chain);
                k.update(&sc.q0);
                k.point(plant.points[i].link, &plant.points[i].offset)
            })
        })
        .collect();
    assert!(
        z0.iter().zip(&truth).all(|(a, b)| (a - b).abs() > 1e-3),
        "{z0:?} vs {truth:?}"
    );
    let q1: Vec<f64> = sc.q0.iter().map(|v| v + 0.2).collect();
    let (mut x1, mut xd1) = (Vec::new(), Vec::new());
    let m1 = measurement_at(&plant, 0.1, &q1, &sc.qd0, &mut x1, &mut xd1);
    ctl.update(&m1, 1e-3, &mut cmd).unwrap();
    assert_eq!(ctl.latched_depths().unwrap(), &z0[..]);
    assert_eq!(cmd.z_hat, z0);
    ctl.reset();
    assert!(ctl.latched_depths().is_none());
    ctl.update(&m1, 1e-3, &mut cmd).unwrap();
    assert_ne!(ctl.latched_depths().unwrap(), &z0[..]);
}

// ---------------------------------------------------------------------------------------------
// No allocation
// ---------------------------------------------------------------------------------------------

/// (t, q, x, xdot) of one measurement.
type Sample = (f64, Vec<f64>, Vec<f64>, Vec<f64>);

#[test]
fn update_allocates_nothing() {
    let sc = preset("ur5-triangle").unwrap();
    let plant = sc.plant();
    let qd = [0.1, -0.05, 0.08, 0.2, -0.1, 0.3];
    let meas: Vec<Sample> = (0..1000)
        .map(|k| {
            let t = k as f64 * 1e-3;
            let q: Vec<f64> = sc.q0.iter().zip(&qd).map(|(a, b)| a + b * t).collect();
            let (mut x, mut xd) = (Vec::new(), Vec::new());
            let _ = measurement_at(&plant, t, &q, &qd, &mut x, &mut xd);
            (t, q, x, xd)
        })
        .collect();
    let mut ibvs_all = Vec::new();
    for depth in [
        ChainDepth::true_of(&plant),
        ChainDepth::Nominal,
        ChainDepth::Fixed(vec![1.5, 1.6, 1.7]),
        ChainDepth::FixedInitial,
    ] {
        for inner in [
            ChainInnerLoop::computed_torque_default(6),
            ChainInnerLoop::ComputedTorque {
                kd: DMatrix::identity(6, 6) * 30.0,
                feedforward: Some(DifferenceFilter { cutoff_hz: 20.0 }),
            },
            ChainInnerLoop::ComputedTorque {
                kd: DMatrix::identity(6, 6) * 30.0,
                feedforward: None,
            },
            ChainInnerLoop::pd_gravity_default(&sc.robot, &sc.q0).unwrap(),
        ] {
            let mut c = nominal_ibvs_config(&sc, depth.clone());
            c.inner = inner;
            ibvs_all.push(ChainIbvs::new(c).unwrap());
        }
    }
    let mut ct = exact_ct(&sc);
    let mut twin = plant.clone();
    twin.points[2] = twin.points[1];
    let mut ct_twin =
        ChainComputedTorque::new(ChainComputedTorqueConfig::exact(&twin, sc.trajectories()))
            .unwrap();
    let mut cmd = Command::new(6, 3, (0, 0, 0));
    let (n, (ok, errs)) = allocations_in(|| {
        let (mut ok, mut errs) = (0usize, 0usize);
        for (t, q, x, xd) in &meas {
            let m = MultiMeasurement {
                t: *t,
                q,
                qd: &qd,
                x,
                xdot: xd,
            };
            for c in ibvs_all.iter_mut() {
                ok += black_box(c.update(black_box(&m), 1e-3, &mut cmd)).is_ok() as usize;
            }
            ok += black_box(ct.update(black_box(&m), 1e-3, &mut cmd)).is_ok() as usize;
            errs += black_box(ct_twin.update(black_box(&m), 1e-3, &mut cmd)).is_err() as usize;
            let bad = MultiMeasurement { x: &x[..4], ..m };
            errs += black_box(ct.update(&bad, 1e-3, &mut cmd)).is_err() as usize;
        }
        (ok, errs)
    });
    assert_eq!(ok, 1000 * 17);
    assert_eq!(errs, 2000);
    assert_eq!(n, 0, "baseline updates allocated {n} times");
}
