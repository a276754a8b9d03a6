//! Finite or failed (issue 15): a run never records a non-finite V, and the standalone
//! controller leaves its estimates unchanged when an evaluation is not finite.

use avservo::Scenario;

#[test]
fn an_infinite_v_stops_the_run_and_names_v() {
    let mut sc = Scenario::paper();
    sc.duration = 0.05;
    // M(q) is finite (1e300 on the diagonal), V = s' M s / 2 + ... overflows
    sc.robot.armature = [1e300; 3];
    let sim = sc.simulation().unwrap();
    let out = sim.run();
    match out.divergence {
        Some(avservo::Error::Divergence { t, cause }) => {
            assert_eq!(t, 0.0);
            assert!(cause.contains("Lyapunov function V"), "{cause}");
        }
        other => panic!("expected a divergence naming V, got {other:?}"),
    }
    assert!(out.record.lyapunov.iter().all(|v| v.is_finite()));
    // a large but representable V runs to the end
    sc.robot.armature = [1e6; 3];
    let out = sc.simulation().unwrap().run();
    assert!(out.divergence.is_none(), "{:?}", out.divergence);
    assert!(out.record.lyapunov.iter().all(|v| v.is_finite()));
}

#[test]
fn a_failed_step_leaves_the_estimates_unchanged() {
    let sc = Scenario::paper();
    let sim = sc.simulation().unwrap();
    let mut ctl = sc.tracker_state().unwrap();
    let mut m = sim.plant.observe(0.0, &sc.q0, &sc.qd0).measurement;
    ctl.step(&m, 1e-3).unwrap();
    let before = ctl.estimates();
    // a huge joint velocity: u overflows
    m.qd[0] = 1e300;
    assert!(ctl.step(&m, 1e-3).is_err());
    assert_eq!(ctl.estimates(), before);
    // finite outputs whose Euler step overflows the estimates (a huge dt)
    m.qd[0] = 0.0;
    m.x[0] += 1e4;
    let e = ctl.step(&m, f64::MAX).unwrap_err();
    assert!(e.describe().contains("not finite"), "{}", e.describe());
    assert_eq!(ctl.estimates(), before);
    // and the controller still works
    assert!(ctl.step(&m, 1e-3).is_ok());
    assert_ne!(ctl.estimates(), before);
}
