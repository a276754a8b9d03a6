//! Configuration validation: every invalid scenario is rejected with Error::Config naming the
//! offending field (its dotted path), and the paper scenario and boundary cases are accepted.

use avservo::algebra::trajectory::Trajectory;
use avservo::control::paper::DepthBounds;
use avservo::loops::sim::{MAX_STEPS, MAX_TOTAL_STEPS};
use avservo::{Error, Scenario};
use nalgebra::{Matrix2, Matrix3, SMatrix, Vector3};

/// The field of the config error that building the simulation of `sc` returns.
fn config_field(sc: &Scenario) -> String {
    // a full recording (every step), as avservo.simulate does
    match sc
        .simulation()
        .and_then(|sim| sim.check_recording(1).map(|_| sim))
    {
        Err(Error::Config {
            field,
            expected,
            got,
        }) => {
            assert!(
                !expected.is_empty() && !got.is_empty(),
                "{field}: empty expected/got"
            );
            field
        }
        Err(other) => panic!("expected a config error, got {other:?}"),
        Ok(_) => panic!("an invalid scenario was accepted"),
    }
}

fn assert_field(label: &str, edit: impl FnOnce(&mut Scenario), field: &str) {
    let mut sc = Scenario::paper();
    edit(&mut sc);
    let got = config_field(&sc);
    assert_eq!(
        got, field,
        "{label}: the error names {got:?}, expected {field:?}"
    );
}

#[test]
fn paper_scenario_is_valid() {
    let sim = Scenario::paper()
        .simulation()
        .expect("the paper scenario is valid");
    assert_eq!(sim.n_steps, 20000);
    assert_eq!(sim.dt, 1e-3);
    assert!(Scenario::paper().tracker_state().is_ok());
    // its bounds give z_hat >= 0.1 m for every q (spec)
    let lb = Scenario::paper().theta_z_bounds.depth_lower_bound();
    assert!((lb - 0.1).abs() < 1e-12, "{lb}");
}

#[test]
fn step_and_duration() {
    assert_field("dt = 0", |s| s.dt = 0.0, "dt");
    assert_field("dt < 0", |s| s.dt = -1e-3, "dt");
    assert_field("dt NaN", |s| s.dt = f64::NAN, "dt");
    assert_field("dt inf", |s| s.dt = f64::INFINITY, "dt");
    assert_field("duration = 0", |s| s.duration = 0.0, "duration");
    assert_field("duration < 0", |s| s.duration = -20.0, "duration");
    assert_field("duration NaN", |s| s.duration = f64::NAN, "duration");
    assert_field("duration < dt", |s| s.duration = 1e-4, "duration");
    // each refused for its own reason (a negative or zero duration is not "shorter than a step")
    type Edit = fn(&mut Scenario);
    let why = |edit: Edit| {
        let mut sc = Scenario::paper();
        edit(&mut sc);
        match sc.simulation() {
            Err(Error::Config {
                field, expected, ..
            }) => format!("{field}: {expected}"),
            Err(other) => panic!("expected a config error, got {other:?}"),
            Ok(_) => panic!("an invalid scenario was accepted"),
        }
    };
    let not_positive: [(&str, Edit); 8] = [
        ("dt = 0", |s| s.dt = 0.0),
        ("dt < 0", |s| s.dt = -1e-3),
        ("dt NaN", |s| s.dt = f64::NAN),
        ("dt inf", |s| s.dt = f64::INFINITY),
        ("duration = 0", |s| s.duration = 0.0),
        ("duration < 0", |s| s.duration = -20.0),
        ("duration NaN", |s| s.duration = f64::NAN),
        ("duration inf", |s| s.duration = f64::INFINITY),
    ];
    for (label, edit) in not_positive {
        let want = if label.starts_with("dt") {
            "dt: a finite step > 0 (s)"
        } else {
            "duration: a finite length > 0 (s)"
        };
        assert_eq!(why(edit), want, "{label}");
    }
    assert_eq!(
        why(|s| s.duration = 1e-4),
        "duration: at least one step (duration >= dt)"
    );
    // the cap on integration steps of a run (MAX_TOTAL_STEPS), whatever is recorded
    assert_eq!(
        why(|s| s.duration = (MAX_TOTAL_STEPS as f64 + 1000.0) * s.dt),
        format!("duration: at most {MAX_TOTAL_STEPS} integration steps (duration / dt)")
    );
    let mut sc = Scenario::paper();
    sc.duration = sc.dt;
    assert_eq!(
        sc.simulation().unwrap().n_steps,
        1,
        "duration = dt is one step"
    );
    sc.duration = MAX_TOTAL_STEPS as f64 * sc.dt;
    assert_eq!(sc.simulation().unwrap().n_steps, MAX_TOTAL_STEPS);
    assert_field(
        "duration / dt > MAX_STEPS",
        |s| s.duration = (MAX_STEPS as f64 + 1000.0) * s.dt,
        "duration",
    );
    // exactly MAX_STEPS is accepted (building allocates nothing per step)
    let mut sc = Scenario::paper();
    sc.duration = MAX_STEPS as f64 * sc.dt;
    let sim = sc.simulation().unwrap();
    assert_eq!(sim.n_steps, MAX_STEPS);
    sim.check_recording(1).unwrap();
    // and a coarser recording lifts the cap
    sc.duration = 10.0 * MAX_STEPS as f64 * sc.dt;
    let sim = sc.simulation().unwrap();
    // too many rows: a full recording names the duration, a decimated one record_every
    for (every, want) in [(1, "duration"), (2, "record_every"), (9, "record_every")] {
        match sim.check_recording(every) {
            Err(Error::Config { field, .. }) => assert_eq!(field, want, "record_every {every}"),
            other => panic!("record_every {every}: {other:?}"),
        }
    }
    assert_eq!(sim.check_recording(10).unwrap(), MAX_STEPS + 1);
}

#[test]
fn gains() {
    assert_field(
        "kp not symmetric",
        |s| s.gains.kp = Matrix2::new(0.3, 0.1, 0.0, 0.3),
        "gains.kp",
    );
    assert_field("kp NaN", |s| s.gains.kp[(0, 0)] = f64::NAN, "gains.kp");
    assert_field(
        "kv not positive definite",
        |s| s.gains.kv = Matrix2::new(0.03, 0.0, 0.0, -0.01),
        "gains.kv",
    );
    assert_field(
        "kv indefinite",
        |s| s.gains.kv = Matrix2::new(0.03, 0.1, 0.1, 0.03),
        "gains.kv",
    );
    assert_field("alpha = 0", |s| s.gains.alpha = 0.0, "gains.alpha");
    assert_field("alpha < 0", |s| s.gains.alpha = -0.1, "gains.alpha");
    assert_field("alpha NaN", |s| s.gains.alpha = f64::NAN, "gains.alpha");
    assert_field("l_d singular", |s| s.gains.l_d[(4, 4)] = 0.0, "gains.l_d");
    assert_field(
        "l_d not symmetric",
        |s| s.gains.l_d[(0, 9)] = 1.0,
        "gains.l_d",
    );
    assert_field("l_k negative", |s| s.gains.l_k[(5, 5)] = -1e-5, "gains.l_k");
    assert_field(
        "l_z not symmetric",
        |s| s.gains.l_z[(1, 0)] = 1e-4,
        "gains.l_z",
    );
    assert_field("l_z zero", |s| s.gains.l_z = Matrix3::zeros(), "gains.l_z");
    // a full SPD gain is accepted
    let mut sc = Scenario::paper();
    sc.gains.l_d = SMatrix::<f64, 10, 10>::identity() * 10.0;
    sc.gains.l_d[(0, 1)] = 1.0;
    sc.gains.l_d[(1, 0)] = 1.0;
    assert!(sc.simulation().is_ok());
}

#[test]
fn depth_bounds_and_estimates() {
    assert_field(
        "min >= max",
        |s| s.theta_z_bounds.min[1] = 0.6,
        "theta_z_bounds",
    );
    assert_field(
        "min > max",
        |s| s.theta_z_bounds.max[0] = 1.0,
        "theta_z_bounds",
    );
    assert_field(
        "bounds NaN",
        |s| s.theta_z_bounds.max[2] = f64::NAN,
        "theta_z_bounds",
    );
    // min d = 1.0 with l max 0.6: z_hat can reach 1.0 - 0.6 - 0.6 < 0
    assert_field(
        "z_hat <= 0 allowed",
        |s| s.theta_z_bounds.min[0] = 1.0,
        "theta_z_bounds",
    );
    let b = DepthBounds {
        min: Vector3::new(1.0, 0.25, 0.25),
        max: Vector3::new(3.0, 0.6, 0.6),
    };
    assert!(b.depth_lower_bound() < 0.0);
    // initial theta_z estimate outside the bounds
    let mut sc = Scenario::paper();
    // theta_z = [camera distance, l2, l3]: the field the user set is named
    sc.estimate.theta_z[0] = 1.2;
    assert_eq!(config_field(&sc), "estimate.camera_distance");
    let mut sc = Scenario::paper();
    sc.estimate.theta_z[2] = 0.7;
    assert_eq!(config_field(&sc), "estimate.link_lengths[2]");
    assert_field(
        "theta_d estimate NaN",
        |s| s.estimate.theta_d[0] = f64::NAN,
        "estimate.theta_d",
    );
    assert_field(
        "theta_k estimate inf",
        |s| s.estimate.theta_k[3] = f64::INFINITY,
        "estimate.theta_k",
    );
    assert_field(
        "estimate gravity NaN",
        |s| s.estimate_gravity = f64::NAN,
        "estimate.gravity_acceleration",
    );
}

/// What V (26) needs of plant and controller together (Simulation::new): equal gravity, the
/// true theta_z in the projection box, and a diagonal L_z; each a config error naming it.
#[test]
fn preconditions_of_the_lyapunov_function() {
    assert_field(
        "estimate gravity differs from the plant's",
        |s| s.estimate_gravity = 9.80665,
        "estimate.gravity_acceleration",
    );
    assert_field(
        "plant gravity differs from the estimate's",
        |s| s.robot.gravity = 0.0,
        "estimate.gravity_acceleration",
    );
    let mut sc = Scenario::paper();
    sc.estimate_gravity = 9.81 * (1.0 + 1e-13);
    assert!(sc.simulation().is_ok(), "equal to 1e-12 relative");
    sc.robot.gravity = 0.0;
    sc.estimate_gravity = 0.0;
    assert!(sc.simulation().is_ok(), "no gravity on either side");
    // true theta_z = [d, l2, l3] = [2, 0.5, 0.5]; the box is [1.3, 3] x [0.25, 0.6]^2
    assert_field(
        "true camera distance above the box",
        |s| s.camera.distance = 3.2,
        "theta_z_bounds",
    );
    assert_field(
        "true l3 above the box",
        |s| s.robot.link_lengths[2] = 0.65,
        "theta_z_bounds",
    );
    assert_field(
        "true l2 below the box",
        |s| s.robot.link_lengths[1] = 0.2,
        "theta_z_bounds",
    );
    let mut sc = Scenario::paper();
    sc.theta_z_bounds.max[0] = 2.0;
    assert!(
        sc.simulation().is_ok(),
        "the truth on the boundary is inside"
    );
    let mut sc = Scenario::paper();
    sc.theta_z_bounds.max[0] = 1.99;
    let e = sc.simulation().unwrap_err().to_string();
    assert!(e.contains("the true d (camera distance) = 2"), "{e}");
    // a full SPD L_z: the projection argument of (30) needs L_z diagonal
    assert_field(
        "l_z not diagonal",
        |s| {
            s.gains.l_z[(0, 1)] = 1e-4;
            s.gains.l_z[(1, 0)] = 1e-4;
        },
        "gains.l_z",
    );
    let mut sc = Scenario::paper();
    sc.gains.l_z[(0, 1)] = 1e-4;
    sc.gains.l_z[(1, 0)] = 1e-4;
    assert!(sc.tracker().is_err(), "refused by the tracker itself");
    let e = sc.tracker().unwrap_err().to_string();
    assert!(e.contains("diagonal") && e.contains("(30)"), "{e}");
}

#[test]
fn initial_state() {
    assert_field("q0 NaN", |s| s.q0[1] = f64::NAN, "q0");
    assert_field("q0 inf", |s| s.q0[0] = f64::NEG_INFINITY, "q0");
    assert_field("qd0 NaN", |s| s.qd0[2] = f64::NAN, "qd0");
}

#[test]
fn plant() {
    assert_field(
        "negative mass",
        |s| s.robot.masses[1] = -1.0,
        "robot.masses",
    );
    assert_field("negative com", |s| s.robot.com[0] = -0.1, "robot.com");
    assert_field(
        "zero l2",
        |s| s.robot.link_lengths[1] = 0.0,
        "robot.link_lengths",
    );
    assert_field(
        "negative armature",
        |s| s.robot.armature[2] = -5.0,
        "robot.armature",
    );
    assert_field(
        "gravity NaN",
        |s| s.robot.gravity = f64::NAN,
        "robot.gravity",
    );
    assert_field(
        "camera distance 0",
        |s| s.camera.distance = 0.0,
        "camera.distance",
    );
    assert_field(
        "camera distance < 0",
        |s| s.camera.distance = -2.0,
        "camera.distance",
    );
    assert_field(
        "camera alpha_y 0",
        |s| s.camera.alpha_y = 0.0,
        "camera.alpha_y",
    );
}

#[test]
fn trajectory() {
    let neg = |s: &mut Scenario| {
        let Trajectory::Circle(c) = &mut s.trajectory;
        c.radius = -30.0;
    };
    assert_field("negative radius", neg, "trajectory.radius");
    let nan = |s: &mut Scenario| {
        let Trajectory::Circle(c) = &mut s.trajectory;
        c.omega = f64::NAN;
    };
    assert_field("omega NaN", nan, "trajectory.omega");
}

/// The error's message names the field, what was expected and what was given.
#[test]
fn error_message_is_actionable() {
    let mut sc = Scenario::paper();
    sc.gains.alpha = -0.1;
    let e = sc.simulation().unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("gains.alpha") && msg.contains("-0.1") && msg.contains("> 0"),
        "{msg}"
    );
}

/// `check_spd` (every gain matrix of every controller): the shape first (both dimensions),
/// then symmetry within 1e-12 of the largest entry, then positive definiteness; each refusal
/// says which.
#[test]
fn spd_check_is_shape_then_symmetry_within_its_tolerance_then_definiteness() {
    use avservo::control::tracker::check_spd;
    use nalgebra::DMatrix;
    let refusal = |m: &DMatrix<f64>, n: usize| match check_spd("g", m, n) {
        Err(Error::Config { field, got, .. }) => {
            assert_eq!(field, "g");
            got
        }
        other => panic!("{m} accepted as {n}x{n}: {other:?}"),
    };
    // one dimension right is not enough
    assert_eq!(refusal(&DMatrix::identity(3, 2), 3), "a 3x2 matrix");
    assert_eq!(refusal(&DMatrix::identity(2, 3), 3), "a 2x3 matrix");
    assert_eq!(refusal(&DMatrix::identity(3, 3), 2), "a 3x3 matrix");
    check_spd("g", &DMatrix::identity(3, 3), 3).unwrap();
    // asymmetry up to 1e-12 of the largest entry is rounding; more is not symmetric, at any
    // scale of the matrix
    for scale in [1.0, 1e6, 1e-6] {
        let with = |asym: f64| DMatrix::from_row_slice(2, 2, &[1.0, 0.5 + asym, 0.5, 1.0]) * scale;
        check_spd("g", &with(0.0), 2).unwrap();
        check_spd("g", &with(1e-13), 2).unwrap_or_else(|e| panic!("scale {scale}: {e}"));
        let got = refusal(&with(1e-11), 2);
        assert_eq!(got, "a matrix that is not symmetric", "scale {scale}");
        // positive definite from its lower triangle alone (Cholesky reads only that)
        assert_eq!(refusal(&with(0.5), 2), "a matrix that is not symmetric");
    }
    // exactly at the tolerance: accepted
    let edge = DMatrix::from_row_slice(2, 2, &[1.0, 1e-12, 0.0, 1.0]);
    check_spd("g", &edge, 2).unwrap();
    let past = DMatrix::from_row_slice(2, 2, &[1.0, 1.0000001e-12, 0.0, 1.0]);
    assert_eq!(refusal(&past, 2), "a matrix that is not symmetric");
    // symmetric but indefinite
    let indefinite = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
    assert_eq!(
        refusal(&indefinite, 2),
        "a matrix that is not positive definite"
    );
}
