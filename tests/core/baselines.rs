//! The baseline controllers of `avservo::control::baselines`: closed-loop tracking of the paper's
//! circle in the sampled-data loop (ideal sensors), the kinematic identities they rest on (image
//! Jacobian rate vs a finite difference, pseudoinverses, damped inverse), configuration errors,
//! runtime failures, and an allocation-free `update`.
//!
//! Allocations are counted by the allocator of tests/core/common/alloc.rs.

use std::hint::black_box;

use avservo::algebra::filter::DifferenceFilter;
use avservo::algebra::trajectory::{Circle, Trajectory};
use avservo::control::baselines::*;
use avservo::control::paper::Measurement;
use avservo::control::sampled::FixedController;
use avservo::loops::sampled::{SampledOutcome, SampledRecord, SampledSim, Sampling};
use avservo::loops::sensors::{Actuators, CameraModel, EncoderModel};
use avservo::models::camera::paper::Camera;
use avservo::models::robot::Arm3;
use avservo::plants::plant::Plant;
use avservo::{Cause, Error, Scenario};
use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};

use crate::common::alloc::allocations_in;

// ---------------------------------------------------------------------------------------------
// Helpers
// ---------------------------------------------------------------------------------------------

fn paper() -> Scenario {
    Scenario::paper()
}

fn plant() -> Plant {
    let sc = paper();
    Plant {
        robot: sc.robot,
        camera: sc.camera,
    }
}

fn true_depth() -> IbvsDepth {
    let sc = paper();
    IbvsDepth::true_of(&sc.robot, &sc.camera)
}

fn exact_ibvs(depth: IbvsDepth) -> IbvsConfig {
    let sc = paper();
    IbvsConfig::new(sc.robot, sc.camera, depth, sc.trajectory)
}

fn estimated_ibvs(depth: IbvsDepth) -> IbvsConfig {
    let (r, c) = paper_estimates_model();
    IbvsConfig::new(r, c, depth, paper().trajectory)
}

fn exact_ct() -> ComputedTorqueConfig {
    let sc = paper();
    ComputedTorqueConfig::new(sc.robot, sc.camera, sc.trajectory)
}

/// The paper scenario's plant and initial state in the sampled loop with ideal sensors.
fn run<C: avservo::control::sampled::Controller>(
    rate_hz: f64,
    duration: f64,
    ctl: &mut C,
) -> SampledOutcome {
    let sc = paper();
    let sampling = Sampling {
        period: 1.0 / rate_hz,
        substeps: 2,
        camera: CameraModel::Ideal,
        encoders: EncoderModel::Ideal,
        actuators: Actuators::unlimited(),
        seed: 7,
    };
    let sim = SampledSim::build(
        plant(),
        sampling,
        sc.q0.as_slice(),
        sc.qd0.as_slice(),
        duration,
        None,
    )
    .unwrap();
    sim.run(ctl)
}

fn image_error(r: &SampledRecord, k: usize) -> f64 {
    let du = r.x[2 * k] - r.x_d[2 * k];
    let dv = r.x[2 * k + 1] - r.x_d[2 * k + 1];
    (du * du + dv * dv).sqrt()
}

/// Max and RMS of |x - x_d| over the rows with t in [t0, t1].
fn error_in(r: &SampledRecord, t0: f64, t1: f64) -> (f64, f64) {
    let (mut max, mut ss, mut n) = (0.0f64, 0.0, 0usize);
    for k in 0..r.rows {
        if r.t[k] >= t0 && r.t[k] <= t1 {
            let e = image_error(r, k);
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
    for (name, a) in [
        ("q", &r.q),
        ("qd", &r.qd),
        ("x", &r.x),
        ("u", &r.u),
        ("z", &r.z),
        ("z_hat", &r.z_hat),
    ] {
        assert!(
            a.iter().all(|v| v.is_finite()),
            "{name} has a non-finite value"
        );
    }
    // no estimates (zero columns), no Lyapunov function; the path's velocity recorded
    assert!(r.theta_d.is_empty() && r.theta_k.is_empty() && r.theta_z.is_empty());
    assert!(r.lyapunov.iter().all(|v| v.is_nan()));
    let path = paper().trajectory;
    for (k, t) in r.t.iter().enumerate() {
        assert_eq!(&r.xd_d[2 * k..2 * k + 2], path.eval(*t).xd.as_slice());
    }
}

fn measurement(p: &Plant, t: f64, q: Vector3<f64>, qd: Vector3<f64>) -> Measurement {
    p.observe(t, &q, &qd).measurement
}

fn field_of(e: Error) -> String {
    match e {
        Error::Config { field, .. } => field,
        other => panic!("expected a configuration error, got {other:?}"),
    }
}

// ---------------------------------------------------------------------------------------------
// Closed loop on the paper scenario
// ---------------------------------------------------------------------------------------------

/// IBVS with the true depth and the exact nominal model (computed-torque inner loop with the
/// feed-forward): < 1 px within a second, then a residual of about 2e-4 px at 1 kHz (1e-4 at
/// 2 kHz) from the zero-order hold and the one-period lag of the feed-forward difference.
#[test]
fn ibvs_true_depth_exact_model_tracks_the_circle() {
    for (rate, steady_bound) in [(1000.0, 1e-3), (2000.0, 5e-4)] {
        let mut ctl = Ibvs::new(exact_ibvs(true_depth())).unwrap();
        let out = run(rate, 20.0, &mut ctl);
        assert_clean(&out, (20.0 * rate) as usize + 1);
        let r = &out.record;
        let e0 = image_error(r, 0);
        assert!((e0 - 40.9).abs() < 0.1, "initial error {e0}");
        let (after_1s, _) = error_in(r, 1.0, 20.0);
        assert!(after_1s < 1.0, "{rate} Hz: {after_1s} px after 1 s");
        let (steady, rms) = error_in(r, 5.0, 20.0);
        assert!(
            steady < steady_bound,
            "{rate} Hz: steady error {steady} px (rms {rms})"
        );
        // the depth it used is the true one
        for k in 0..r.rows {
            assert!((r.z_hat[k] - r.z[k]).abs() < 1e-12);
        }
    }
}

/// The same with the PD-plus-gravity inner loop: no model of the inertia, so the velocity loop
/// lags by M qdd / K_d and leaves about 0.13 px on the moving path.
#[test]
fn ibvs_pd_gravity_exact_model_tracks_the_circle() {
    let mut cfg = exact_ibvs(true_depth());
    cfg.inner = InnerLoop::pd_gravity_default();
    let out = run(1000.0, 20.0, &mut Ibvs::new(cfg).unwrap());
    assert_clean(&out, 20001);
    let (after_1s, _) = error_in(&out.record, 1.0, 20.0);
    assert!(after_1s < 1.0, "{after_1s} px after 1 s");
    let (steady, rms) = error_in(&out.record, 5.0, 20.0);
    assert!(steady < 0.3, "steady error {steady} px (rms {rms})");
    // and it is worse than the computed-torque inner loop by orders of magnitude
    assert!(steady > 1e-2, "steady error {steady} px");
}

/// The feed-forward matters: without it the computed-torque inner loop lags the command and
/// leaves about 0.06 px; with it, about 2e-4 px.
#[test]
fn ibvs_feedforward_reduces_the_tracking_error() {
    let mut cfg = exact_ibvs(true_depth());
    cfg.inner = InnerLoop::ComputedTorque {
        kd: Matrix3::identity() * 50.0,
        feedforward: None,
    };
    let out = run(1000.0, 20.0, &mut Ibvs::new(cfg).unwrap());
    assert_clean(&out, 20001);
    let (without, _) = error_in(&out.record, 5.0, 20.0);
    let out = run(
        1000.0,
        20.0,
        &mut Ibvs::new(exact_ibvs(true_depth())).unwrap(),
    );
    let (with, _) = error_in(&out.record, 5.0, 20.0);
    assert!(without < 0.2, "{without}");
    assert!(
        with * 50.0 < without,
        "with {with} px, without {without} px"
    );
}

/// Computed torque in the image with the exact model: the upper bound, about 2e-4 px at
/// 1 kHz and half that at 2 kHz (the error is the zero-order hold's, proportional to T).
#[test]
fn computed_torque_exact_model_is_the_upper_bound() {
    let mut steady = [0.0; 2];
    for (i, rate) in [1000.0, 2000.0].into_iter().enumerate() {
        let mut ctl = ComputedTorque::new(exact_ct()).unwrap();
        let out = run(rate, 20.0, &mut ctl);
        assert_clean(&out, (20.0 * rate) as usize + 1);
        let r = &out.record;
        let (after_1s, _) = error_in(r, 1.0, 20.0);
        assert!(after_1s < 1.0, "{rate} Hz: {after_1s} px after 1 s");
        let (s, rms) = error_in(r, 5.0, 20.0);
        assert!(s < 1e-3, "{rate} Hz: steady error {s} px (rms {rms})");
        steady[i] = s;
        for k in 0..r.rows {
            assert!((r.z_hat[k] - r.z[k]).abs() < 1e-12);
        }
        // the self-motion stays damped: the depth stays within a few cm of its initial value
        let (zmin, zmax) =
            r.z.iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &z| {
                    (a.min(z), b.max(z))
                });
        assert!(zmax - zmin < 0.05, "depth range [{zmin}, {zmax}]");
    }
    let ratio = steady[0] / steady[1];
    assert!(
        (1.5..3.0).contains(&ratio),
        "1 kHz {} px vs 2 kHz {} px",
        steady[0],
        steady[1]
    );
}

/// IBVS with the paper's wrong estimates (lengths 0.4 m, d 1.5 m, alpha 800 px) as its nominal
/// model: it does not converge on the moving path but keeps a bounded tracking error. Measured
/// at 1 kHz (the bands below bracket these): fixed (initial) depth 0.97 px max / 0.81 px rms
/// over [5, 20] s; the nominal model's current depth 1.08 / 0.78; the true depth 1.6 / 1.1.
#[test]
fn ibvs_with_the_paper_estimates_keeps_a_bounded_error() {
    for (depth, max_band, rms_band) in [
        (IbvsDepth::FixedInitial, (0.6, 1.5), (0.5, 1.2)),
        (IbvsDepth::Nominal, (0.6, 1.6), (0.5, 1.2)),
        (true_depth(), (1.0, 2.4), (0.7, 1.6)),
    ] {
        let mut ctl = Ibvs::new(estimated_ibvs(depth)).unwrap();
        let out = run(1000.0, 20.0, &mut ctl);
        assert_clean(&out, 20001);
        let r = &out.record;
        let (max, rms) = error_in(r, 5.0, 20.0);
        assert!(
            (max_band.0..max_band.1).contains(&max),
            "{depth:?}: max {max} px"
        );
        assert!(
            (rms_band.0..rms_band.1).contains(&rms),
            "{depth:?}: rms {rms} px"
        );
    }
    // the fixed depth is the nominal model's depth at q(0): 1.5 - 0.4 cos(0.3) (cos(-0.6) + 1)
    let sc = paper();
    let expected = 1.5 - 0.4 * sc.q0[0].cos() * ((sc.q0[1]).cos() + (sc.q0[1] + sc.q0[2]).cos());
    let mut ctl = Ibvs::new(estimated_ibvs(IbvsDepth::FixedInitial)).unwrap();
    let out = run(1000.0, 2.0, &mut ctl);
    assert!(out
        .record
        .z_hat
        .iter()
        .all(|z| (z - expected).abs() < 1e-12));
    assert_eq!(ctl.latched_depth(), Some(out.record.z_hat[0]));
}

/// Over a minute the wrong-model IBVS stays bounded: the error does not grow and the arm's
/// uncontrolled motion along the camera ray (the task is 2-D) stays small.
#[test]
fn ibvs_with_the_paper_estimates_stays_bounded_over_a_minute() {
    let mut ctl = Ibvs::new(estimated_ibvs(IbvsDepth::FixedInitial)).unwrap();
    let out = run(1000.0, 60.0, &mut ctl);
    assert_clean(&out, 60001);
    let r = &out.record;
    let (early, _) = error_in(r, 5.0, 20.0);
    let (late, _) = error_in(r, 45.0, 60.0);
    assert!(
        late < 1.5 && late < 1.3 * early,
        "early {early} px, late {late} px"
    );
    assert!(r.z.iter().all(|z| (1.0..1.6).contains(z)));
    let peak_u = r.u.iter().fold(0.0f64, |m, u| m.max(u.abs()));
    assert!(peak_u < 1e3, "peak torque {peak_u}");
}

// ---------------------------------------------------------------------------------------------
// Kinematic identities
// ---------------------------------------------------------------------------------------------

fn configurations() -> [(Vector3<f64>, Vector3<f64>); 4] {
    [
        (Vector3::new(0.3, -0.6, 0.6), Vector3::new(0.2, -0.4, 0.7)),
        (Vector3::new(-0.5, 0.3, 1.2), Vector3::new(-1.0, 0.5, 0.3)),
        (Vector3::new(0.1, -0.2, 0.9), Vector3::new(0.05, 0.0, -0.8)),
        (Vector3::new(0.7, 0.1, 1.6), Vector3::new(0.4, 0.9, -0.2)),
    ]
}

/// `Jdot_img qd` against a central difference of `J_img(q(t)) qd` along q(t) = q + t qd, with
/// the image point of the model at each q; and `J_img` itself against the difference of the
/// projection, and `J_img qd` against the camera's image velocity.
#[test]
fn image_jacobian_rate_matches_a_finite_difference() {
    for (robot, camera) in [(paper().robot, paper().camera), paper_estimates_model()] {
        let image = |q: &Vector3<f64>, qd: &Vector3<f64>| {
            let r = robot.forward_kinematics(q);
            let rdot = robot.jacobian(q) * qd;
            let (_, x, xdot) = camera.observe(&r, &rdot);
            (x, xdot)
        };
        for (q, qd) in configurations() {
            let (x, xdot) = image(&q, &qd);
            let ij = ImageJacobian::new(&robot, &camera, &q, &qd, &x, &xdot).unwrap();
            let z = camera.depth(&robot.forward_kinematics(&q));
            assert!((ij.z - z).abs() < 1e-15);
            // J_img qd = xdot
            assert!((ij.j * qd - xdot).norm() < 1e-9 * xdot.norm().max(1.0));
            // J_img = dx/dq
            let h = 1e-6;
            for i in 0..3 {
                let mut dq = Vector3::zeros();
                dq[i] = h;
                let col = (image(&(q + dq), &qd).0 - image(&(q - dq), &qd).0) / (2.0 * h);
                let err = (col - ij.j.column(i)).norm();
                assert!(err < 1e-5 * ij.j.norm(), "column {i}: {err}");
            }
            // Jdot_img qd = d/dt (J_img(q + t qd)) qd at t = 0
            let h = 1e-5;
            let jat = |t: f64| {
                let qt = q + qd * t;
                let (xt, xdt) = image(&qt, &qd);
                ImageJacobian::new(&robot, &camera, &qt, &qd, &xt, &xdt)
                    .unwrap()
                    .j
            };
            let fd = (jat(h) - jat(-h)) / (2.0 * h) * qd;
            let err = (fd - ij.jdot_qd).norm();
            assert!(
                err < 1e-6 * ij.jdot_qd.norm().max(1.0),
                "q {q:?}: exact {:?} vs difference {fd:?} ({err})",
                ij.jdot_qd
            );
            // and it is not trivially small
            assert!(ij.jdot_qd.norm() > 1.0);
        }
    }
}

/// `(L/z)^+` is the Moore-Penrose inverse of the point's image Jacobian: a right inverse whose
/// output is orthogonal to the camera ray (minimum norm), and the IBVS terms compose it with
/// the nominal Jacobian's inverse.
#[test]
fn point_velocity_pseudoinverse_identities() {
    let sc = paper();
    let p = plant();
    for (q, qd) in configurations() {
        let m = measurement(&p, 0.7, q, qd);
        let r = sc.robot.forward_kinematics(&q);
        let z = sc.camera.depth(&r);
        let l = interaction_matrix(&sc.camera, &m.x);
        let a = l / z;
        let ap = point_velocity_pinv(&l, z).unwrap();
        assert!((a * ap - Matrix2::identity()).amax() < 1e-12);
        let proj = ap * a;
        assert!((proj - proj.transpose()).amax() < 1e-12);
        assert!((proj * proj - proj).amax() < 1e-12);
        // the null space of L is the camera ray through the point
        let ray = r - Vector3::new(sc.camera.distance, 0.0, sc.camera.height);
        assert!((l * ray).norm() < 1e-9 * l.norm() * ray.norm());
        let v = ap * Vector2::new(12.0, -30.0);
        assert!(v.dot(&ray).abs() < 1e-12 * v.norm() * ray.norm());
        // the true camera's image velocity of the commanded point velocity is the command
        let xdot = sc.camera.image_velocity(&r, &v);
        assert!((xdot - Vector2::new(12.0, -30.0)).norm() < 1e-9);

        // the IBVS terms: (L/z) rdot_cmd = xdot_cmd and J_m qd_cmd = rdot_cmd (no damping here)
        let ctl = Ibvs::new(exact_ibvs(true_depth())).unwrap();
        let t = ctl.terms(&m).unwrap();
        assert_eq!(t.damping, 0.0);
        assert!((t.z - z).abs() < 1e-15);
        assert!((a * t.rdot_cmd - t.xdot_cmd).norm() < 1e-9 * t.xdot_cmd.norm());
        assert!((sc.robot.jacobian(&q) * t.qd_cmd - t.rdot_cmd).norm() < 1e-12);
        let des = sc.trajectory.eval(0.7);
        let expected = des.xd - (m.x - des.x) * 10.0;
        assert!((t.xdot_cmd - expected).norm() < 1e-12);
    }
}

/// The damped inverse of J_m: the exact inverse away from singularities (on the paper's path
/// the smallest singular value stays above the threshold), bounded near them.
#[test]
fn damped_jacobian_inverse() {
    let sc = paper();
    let dls = Dls::default();
    for (q, _) in configurations() {
        let j = sc.robot.jacobian(&q);
        let sv = j.svd(false, false).singular_values;
        let smin = sv.min();
        assert!((min_singular_value(&j) - smin).abs() < 1e-7, "{smin}");
        let (inv, mu) = dls.inverse(&j).unwrap();
        if smin >= dls.threshold {
            assert_eq!(mu, 0.0);
            assert!((j * inv - Matrix3::identity()).amax() < 1e-12);
            assert!((inv * j - Matrix3::identity()).amax() < 1e-12);
        }
    }
    // along the paper's runs the inverse is never damped: the smallest singular value of the
    // nominal J_m stays within [0.081, 0.153] m/rad (exact model) and [0.085, 0.182] (the 0.4 m links of the
    // paper's estimates, on their own path)
    for (cfg, band) in [
        (exact_ibvs(true_depth()), (0.075, 0.16)),
        (estimated_ibvs(IbvsDepth::FixedInitial), (0.08, 0.19)),
    ] {
        let robot = cfg.robot.clone();
        let out = run(1000.0, 20.0, &mut Ibvs::new(cfg).unwrap());
        let r = &out.record;
        let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
        for k in 0..r.rows {
            let q = Vector3::new(r.q[3 * k], r.q[3 * k + 1], r.q[3 * k + 2]);
            let s = min_singular_value(&robot.jacobian(&q));
            (lo, hi) = (lo.min(s), hi.max(s));
        }
        assert!(
            lo > band.0 && hi < band.1,
            "smin along the path: [{lo}, {hi}]"
        );
        assert!(lo > dls.threshold);
    }
    // stretched elbow (q3 = 0) and the point on the vertical axis (reach 0): singular J_m
    for q in [
        Vector3::new(0.3, -0.6, 0.0),
        Vector3::new(0.3, -0.6, 1e-4),
        Vector3::new(0.0, 1.0, 2.0 * (std::f64::consts::FRAC_PI_2 - 1.0)),
    ] {
        let j = sc.robot.jacobian(&q);
        let smin = min_singular_value(&j);
        assert!(smin < 1e-3, "{smin}");
        let (inv, mu) = dls.inverse(&j).unwrap();
        assert!(mu > 0.9 * dls.max_damping, "{mu}");
        let norm = inv.svd(false, false).singular_values.max();
        assert!(norm <= 1.0 / (2.0 * mu) * (1.0 + 1e-9), "|J^#| = {norm}");
        assert!(inv.iter().all(|v| v.is_finite()));
    }
    // a non-finite Jacobian has no inverse
    let mut bad = sc.robot.jacobian(&Vector3::new(0.3, -0.6, 0.6));
    bad[(1, 1)] = f64::NAN;
    assert!(dls.inverse(&bad).is_none());
}

/// Between a singularity and the threshold the damping follows
/// `mu^2 = (1 - (sigma_min / threshold)^2) max_damping^2`, and `J^# = J^T (J J^T + mu^2 I)^-1`
/// scales each singular direction by `sigma / (sigma^2 + mu^2)`: checked on `J = U S V^T` with
/// known singular values (a linear ramp `1 - sigma_min / threshold` differs by up to a quarter
/// of `max_damping^2`).
#[test]
fn damping_ramps_with_the_square_of_the_singular_value_ratio() {
    use nalgebra::Rotation3;
    let dls = Dls::default();
    let u = Rotation3::from_euler_angles(0.3, -0.7, 1.1).into_inner();
    let v = Rotation3::from_euler_angles(-1.2, 0.4, 0.9).into_inner();
    for r in [0.1, 0.3, 0.5, 0.7, 0.9] {
        let smin = r * dls.threshold;
        let sv = Vector3::new(0.6, 0.2, smin);
        let j = u * Matrix3::from_diagonal(&sv) * v.transpose();
        let (inv, mu) = dls.inverse(&j).unwrap();
        let mu2 = (1.0 - r * r) * dls.max_damping * dls.max_damping;
        // min_singular_value is accurate to about sqrt(eps) sigma_max (its doc comment)
        assert!(
            (mu - mu2.sqrt()).abs() < 1e-6 * dls.max_damping,
            "ratio {r}: mu {mu}, expected {}",
            mu2.sqrt()
        );
        let d = sv.map(|s| s / (s * s + mu2));
        let expected = v * Matrix3::from_diagonal(&d) * u.transpose();
        assert!(
            (inv - expected).amax() < 1e-6 * expected.amax(),
            "ratio {r}"
        );
    }
}

// ---------------------------------------------------------------------------------------------
// Configuration errors and runtime failures
// ---------------------------------------------------------------------------------------------

#[test]
fn bad_settings_are_config_errors() {
    let ibvs = |f: &dyn Fn(&mut IbvsConfig)| {
        let mut c = exact_ibvs(true_depth());
        f(&mut c);
        field_of(Ibvs::new(c).unwrap_err())
    };
    let not_spd = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0);
    let asym = Matrix3::new(1.0, 0.5, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0);
    assert_eq!(ibvs(&|c| c.lambda = 0.0), "baseline.lambda");
    assert_eq!(ibvs(&|c| c.lambda = -1.0), "baseline.lambda");
    assert_eq!(ibvs(&|c| c.lambda = f64::NAN), "baseline.lambda");
    assert_eq!(ibvs(&|c| c.lambda = f64::INFINITY), "baseline.lambda");
    assert_eq!(
        ibvs(&|c| c.inner = InnerLoop::PdGravity { kd: not_spd }),
        "baseline.inner.kd"
    );
    assert_eq!(
        ibvs(&|c| {
            c.inner = InnerLoop::ComputedTorque {
                kd: asym,
                feedforward: None,
            }
        }),
        "baseline.inner.kd"
    );
    assert_eq!(
        ibvs(&|c| {
            c.inner = InnerLoop::ComputedTorque {
                kd: Matrix3::identity(),
                feedforward: Some(DifferenceFilter { cutoff_hz: 0.0 }),
            }
        }),
        "baseline.inner.feedforward_cutoff_hz"
    );
    assert_eq!(ibvs(&|c| c.dls.threshold = 0.0), "baseline.dls.threshold");
    assert_eq!(
        ibvs(&|c| c.dls.max_damping = f64::NAN),
        "baseline.dls.max_damping"
    );
    assert_eq!(ibvs(&|c| c.depth = IbvsDepth::Fixed(0.0)), "baseline.depth");
    assert_eq!(
        ibvs(&|c| c.depth = IbvsDepth::Fixed(-1.0)),
        "baseline.depth"
    );
    assert_eq!(
        ibvs(&|c| {
            c.depth = IbvsDepth::Given {
                camera_distance: f64::NAN,
                link_lengths: [0.5; 3],
            }
        }),
        "baseline.depth.camera_distance"
    );
    assert_eq!(
        ibvs(&|c| {
            c.depth = IbvsDepth::Given {
                camera_distance: 2.0,
                link_lengths: [0.5, -0.5, 0.5],
            }
        }),
        "baseline.depth.link_lengths"
    );
    assert_eq!(
        ibvs(&|c| c.robot.link_lengths[2] = 0.0),
        "baseline.robot.link_lengths"
    );
    assert_eq!(ibvs(&|c| c.camera.alpha_y = 0.0), "baseline.camera.alpha_y");
    assert_eq!(
        ibvs(&|c| {
            c.trajectory = Trajectory::Circle(Circle {
                radius: -1.0,
                ..circle()
            })
        }),
        "baseline.trajectory.radius"
    );

    let ct = |f: &dyn Fn(&mut ComputedTorqueConfig)| {
        let mut c = exact_ct();
        f(&mut c);
        field_of(ComputedTorque::new(c).unwrap_err())
    };
    assert_eq!(
        ct(&|c| c.kp = Matrix2::new(1.0, 0.0, 0.0, 0.0)),
        "baseline.kp"
    );
    assert_eq!(
        ct(&|c| c.kv = Matrix2::new(1.0, 0.3, 0.0, 1.0)),
        "baseline.kv"
    );
    assert_eq!(
        ct(&|c| c.kv = Matrix2::identity() * f64::INFINITY),
        "baseline.kv"
    );
    assert_eq!(ct(&|c| c.k_null = -0.1), "baseline.k_null");
    assert_eq!(ct(&|c| c.k_null = f64::NAN), "baseline.k_null");
    assert_eq!(ct(&|c| c.robot.masses[0] = -1.0), "baseline.robot.masses");
    assert_eq!(ct(&|c| c.camera.distance = 0.0), "baseline.camera.distance");
    // the message says what is expected
    let mut c = exact_ibvs(true_depth());
    c.lambda = -2.0;
    let msg = Ibvs::new(c).unwrap_err().to_string();
    assert!(
        msg.contains("baseline.lambda") && msg.contains("> 0"),
        "{msg}"
    );
    // valid edge cases are accepted
    let mut c = exact_ct();
    c.k_null = 0.0;
    assert!(ComputedTorque::new(c).is_ok());
    assert!(Ibvs::new(exact_ibvs(IbvsDepth::Fixed(1.1))).is_ok());
}

fn circle() -> Circle {
    match paper().trajectory {
        Trajectory::Circle(c) => c,
    }
}

#[test]
fn runtime_failures_are_causes() {
    let p = plant();
    let sc = paper();
    let good = measurement(&p, 0.0, sc.q0, sc.qd0);
    let mut nan_q = good;
    nan_q.q[1] = f64::NAN;
    let mut nan_x = good;
    nan_x.xdot[0] = f64::INFINITY;
    let mut ibvs = Ibvs::new(exact_ibvs(IbvsDepth::Nominal)).unwrap();
    let mut ct = ComputedTorque::new(exact_ct()).unwrap();
    for m in [&nan_q, &nan_x] {
        assert!(matches!(
            ibvs.update(m, 1e-3),
            Err(Cause::NonFiniteInput(_))
        ));
        assert!(matches!(ct.update(m, 1e-3), Err(Cause::NonFiniteInput(_))));
    }
    // a nominal camera closer than the point: z <= 0
    let mut cfg = exact_ibvs(IbvsDepth::Nominal);
    cfg.camera.distance = 0.5;
    let mut near = Ibvs::new(cfg).unwrap();
    assert!(matches!(
        near.update(&good, 1e-3),
        Err(Cause::DepthNotPositive(z)) if z < 0.0
    ));
    let mut cfg = exact_ct();
    cfg.camera.distance = 0.5;
    let mut near = ComputedTorque::new(cfg).unwrap();
    assert!(matches!(
        near.update(&good, 1e-3),
        Err(Cause::DepthNotPositive(_))
    ));
    // the arm pointing straight up: the point on the base axis, J_m (and J_img) of rank 1
    let up = measurement(
        &p,
        0.0,
        Vector3::new(0.2, std::f64::consts::FRAC_PI_2, 0.0),
        Vector3::zeros(),
    );
    assert!(matches!(
        ct.update(&up, 1e-3),
        Err(Cause::JacobianRankLost(_))
    ));
    // IBVS damps its inverse there and still returns a finite torque
    let cmd = ibvs.update(&up, 1e-3).unwrap();
    assert!(cmd.u.iter().all(|v| v.is_finite()));
    // a good update: no estimates, no s, the desired point of the path
    let cmd = ct.update(&good, 1e-3).unwrap();
    assert!(cmd.estimates.is_none() && cmd.s.is_none());
    assert_eq!(cmd.x_d, sc.trajectory.eval(0.0).x);
    assert!(cmd.u.iter().all(|v| v.is_finite()));
}

/// The fixed initial depth is latched at the first update and kept; `reset` unlatches it and
/// clears the feed-forward history.
#[test]
fn fixed_initial_depth_latches_and_resets() {
    let p = plant();
    let sc = paper();
    let mut ctl = Ibvs::new(exact_ibvs(IbvsDepth::FixedInitial)).unwrap();
    assert_eq!(ctl.latched_depth(), None);
    let m0 = measurement(&p, 0.0, sc.q0, sc.qd0);
    let z0 = p.observe(0.0, &sc.q0, &sc.qd0).z;
    let c0 = ctl.update(&m0, 1e-3).unwrap();
    assert!((c0.z_hat - z0).abs() < 1e-12);
    let q1 = sc.q0 + Vector3::new(0.1, 0.1, -0.2);
    let m1 = measurement(&p, 1e-3, q1, sc.qd0);
    let c1 = ctl.update(&m1, 1e-3).unwrap();
    assert_eq!(c1.z_hat, c0.z_hat);
    assert!((p.observe(0.0, &q1, &sc.qd0).z - z0).abs() > 1e-3);
    // the same controller restarted reproduces the first command
    ctl.reset();
    assert_eq!(ctl.latched_depth(), None);
    let again = ctl.update(&m0, 1e-3).unwrap();
    assert_eq!(again, c0);
    // the same depth known at construction gives the same commands
    let (r, c) = (sc.robot.clone(), sc.camera.clone());
    let mut fixed = Ibvs::new(exact_ibvs(IbvsDepth::fixed_at(&r, &c, &sc.q0))).unwrap();
    assert_eq!(fixed.update(&m0, 1e-3).unwrap(), c0);
    // a fresh controller at m1 latches m1's depth
    let mut fresh = Ibvs::new(exact_ibvs(IbvsDepth::FixedInitial)).unwrap();
    let c = fresh.update(&m1, 1e-3).unwrap();
    assert!((c.z_hat - p.observe(0.0, &q1, &sc.qd0).z).abs() < 1e-12);
}

// ---------------------------------------------------------------------------------------------
// No allocation in update
// ---------------------------------------------------------------------------------------------

#[test]
fn counter_detects_allocations() {
    let (n, v) = allocations_in(|| black_box(Vec::<f64>::with_capacity(8)));
    assert!(n >= 1, "the counting allocator saw {n} allocations");
    drop(v);
}

#[test]
fn update_allocates_nothing() {
    let p = plant();
    let sc = paper();
    let ms: Vec<Measurement> = (0..100)
        .map(|k| {
            let t = k as f64 * 1e-3;
            measurement(
                &p,
                t,
                sc.q0 + Vector3::new(0.1, -0.05, 0.08) * t,
                Vector3::new(0.1, -0.05, 0.08),
            )
        })
        .collect();
    let mut bad = ms[3];
    bad.x[1] = f64::NAN;
    let up = measurement(
        &p,
        0.0,
        Vector3::new(0.2, std::f64::consts::FRAC_PI_2, 0.0),
        Vector3::zeros(),
    );
    let mut ibvs_all: Vec<Ibvs> = Vec::new();
    for depth in [
        true_depth(),
        IbvsDepth::Nominal,
        IbvsDepth::Fixed(1.1),
        IbvsDepth::FixedInitial,
    ] {
        for inner in [
            InnerLoop::computed_torque_default(),
            InnerLoop::ComputedTorque {
                kd: Matrix3::identity() * 30.0,
                feedforward: Some(DifferenceFilter { cutoff_hz: 20.0 }),
            },
            InnerLoop::ComputedTorque {
                kd: Matrix3::identity() * 30.0,
                feedforward: None,
            },
            InnerLoop::pd_gravity_default(),
        ] {
            let mut c = estimated_ibvs(depth);
            c.inner = inner;
            ibvs_all.push(Ibvs::new(c).unwrap());
        }
    }
    let mut ct = ComputedTorque::new(exact_ct()).unwrap();
    let (n, (ok, errs)) = allocations_in(|| {
        let (mut ok, mut errs) = (0usize, 0usize);
        for m in &ms {
            for ctl in ibvs_all.iter_mut() {
                ok += black_box(ctl.update(black_box(m), 1e-3)).is_ok() as usize;
            }
            ok += black_box(ct.update(black_box(m), 1e-3)).is_ok() as usize;
        }
        for ctl in ibvs_all.iter_mut() {
            errs += black_box(ctl.update(&bad, 1e-3)).is_err() as usize;
            ok += black_box(ctl.update(&up, 1e-3)).is_ok() as usize;
        }
        errs += black_box(ct.update(&bad, 1e-3)).is_err() as usize;
        errs += black_box(ct.update(&up, 1e-3)).is_err() as usize;
        (ok, errs)
    });
    assert_eq!(ok, 100 * 17 + 16);
    assert_eq!(errs, 18);
    assert_eq!(n, 0, "baseline updates allocated {n} times");
}

/// The arm models the baselines are given are the ones they use: an IBVS built from the
/// paper's estimates differs from the exact one in its torque.
#[test]
fn the_nominal_model_is_the_one_given() {
    let p = plant();
    let sc = paper();
    let m = measurement(&p, 0.3, sc.q0, Vector3::new(0.1, 0.2, -0.1));
    let mut exact = Ibvs::new(exact_ibvs(true_depth())).unwrap();
    let mut wrong = Ibvs::new(estimated_ibvs(true_depth())).unwrap();
    let (a, b) = (
        exact.update(&m, 1e-3).unwrap(),
        wrong.update(&m, 1e-3).unwrap(),
    );
    assert_eq!(a.z_hat, b.z_hat); // same (true) depth
    assert!((a.u - b.u).norm() > 1.0);
    let (r, c): (Arm3, Camera) = paper_estimates_model();
    assert_eq!(r.link_lengths, [0.4; 3]);
    assert_eq!((c.distance, c.alpha_x, c.alpha_y), (1.5, 800.0, 800.0));
    assert_eq!(r.masses, sc.robot.masses);
}

/// The paper-sized baselines run in the loop through the blanket adapter of
/// `FixedController`, which refuses a measurement of any other size (3 joints and 1 point or
/// nothing), whichever of the two is wrong.
#[test]
fn the_fixed_size_adapter_refuses_other_sizes() {
    use avservo::control::multi::MultiMeasurement;
    use avservo::control::sampled::{Command, Controller};
    let mut ctl = Ibvs::new(exact_ibvs(true_depth())).unwrap();
    assert_eq!(Controller::n_estimates(&ctl), (0, 0, 0));
    let (q6, q3, x1, x2) = (
        [0.1; 6],
        [0.1, 0.2, 0.3],
        [240.0, 250.0],
        [240.0, 250.0, 1.0, 2.0],
    );
    for (q, x) in [(&q6[..], &x1[..]), (&q3[..], &x2[..]), (&q6[..], &x2[..])] {
        let m = MultiMeasurement {
            t: 0.0,
            q,
            qd: q,
            x,
            xdot: x,
        };
        let mut cmd = Command::new(q.len(), x.len() / 2, (0, 0, 0));
        assert!(
            matches!(
                Controller::update(&mut ctl, &m, 1e-3, &mut cmd),
                Err(Cause::WrongLength(_))
            ),
            "{} joints, {} points",
            q.len(),
            x.len() / 2
        );
    }
    // the right size runs
    let m = MultiMeasurement {
        t: 0.0,
        q: &q3,
        qd: &q3,
        x: &x1,
        xdot: &x1,
    };
    let mut cmd = Command::new(3, 1, (0, 0, 0));
    Controller::update(&mut ctl, &m, 1e-3, &mut cmd).unwrap();
    assert!(!cmd.has_estimates);
}
