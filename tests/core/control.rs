//! The adaptive tracker (rust/control/paper.rs): qdd_r is the exact derivative of qd_r along the
//! closed loop, identity (17), the pseudoinverse of (13), the Lyapunov derivative (30)-(31)
//! by finite differences of V along the flow, the projection (24), failures, TrackerState.

use avservo::algebra::error::Cause;
use avservo::control::paper::{Estimates, Measurement};
use avservo::control::standalone::TrackerState;
use avservo::loops::sim::{estimates_of, q_of, qd_of, state_from, Simulation, State};
use avservo::models::camera::paper;
use avservo::models::robot::Arm3Kinematics;
use avservo::Scenario;
use nalgebra::{Matrix2x3, Vector2, Vector3};

use crate::common::numeric::d8;

/// Step of the differences along the flow (s). The flow's fastest time constants are about a
/// millisecond, so a step of 1e-5 s keeps the truncation error of d8 far below round-off.
const H: f64 = 1e-5;

fn paper_sim() -> Simulation {
    Scenario::paper()
        .simulation()
        .expect("the paper scenario is valid")
}

/// The closed-loop state at t = n dt of the paper run.
fn state_after(sim: &Simulation, n: usize) -> (f64, State) {
    let mut x = sim.state0();
    for k in 0..n {
        sim.step(k as f64 * sim.dt, &mut x)
            .expect("the paper run does not diverge");
    }
    (n as f64 * sim.dt, x)
}

/// Whether theta_z_hat lies strictly inside its bounds (so that Phi = I in (23)-(24)).
fn strictly_inside(sim: &Simulation, x: &State) -> bool {
    let tz = estimates_of(x).theta_z;
    let b = &sim.tracker.bounds;
    (0..3).all(|i| tz[i] > b.min[i] && tz[i] < b.max[i])
}

/// V of (26) at (t, x).
fn lyapunov_at(sim: &Simulation, t: f64, x: &State) -> f64 {
    let st = sim.stage(t, x).expect("stage");
    let m = sim.plant.robot.inertia(&q_of(x));
    sim.lyapunov_value(t, &m, &estimates_of(x), &st.control)
}

/// A 2x2 gain of the tracker in the paper's fixed size.
fn gain2(m: &nalgebra::DMatrix<f64>) -> nalgebra::Matrix2<f64> {
    nalgebra::Matrix2::from_column_slice(m.as_slice())
}

/// The bound of (31): -dxd' K_v dxd - alpha dx' K_p dx at (t, x).
fn bound_31(sim: &Simulation, t: f64, x: &State) -> f64 {
    let c = sim.stage(t, x).unwrap().control;
    let g = &sim.tracker.gains;
    let (kp, kv) = (gain2(&g.kp), gain2(&g.kv));
    -(c.dxd.dot(&(kv * c.dxd))) - g.alpha * c.dx.dot(&(kp * c.dx))
}

/// dV/dt along the flow by a central difference of V(t + s, x + s f(t, x)).
fn lyapunov_rate_fd(sim: &Simulation, t: f64, x: &State) -> f64 {
    let f = sim.stage(t, x).unwrap().derivative;
    d8(|s| lyapunov_at(sim, t + s, &(x + f * s)), H)
}

/// qdd_r returned by evaluate is d/dt qd_r along the closed-loop flow: compared with a central
/// difference of qd_r(t + s, x + s f(t, x)) at several states of the paper run where no bound
/// of the projection is active.
#[test]
fn qdd_r_is_the_derivative_of_qd_r_along_the_flow() {
    let sim = paper_sim();
    for n in [50, 300, 1700, 6000] {
        let (t, x) = state_after(&sim, n);
        assert!(
            strictly_inside(&sim, &x),
            "a projection bound is active at t = {t}: pick another state"
        );
        let st = sim.stage(t, &x).unwrap();
        let f = st.derivative;
        let qdd_r = st.control.qdd_r;
        let fd: Vector3<f64> = d8(|s| sim.stage(t + s, &(x + f * s)).unwrap().control.qd_r, H);
        let err = (qdd_r - fd).norm() / qdd_r.norm();
        eprintln!(
            "t = {t:.3}: |qdd_r| = {:.4e}, relative error against FD {err:.2e}",
            qdd_r.norm()
        );
        assert!(err < 1e-9, "t = {t}: qdd_r = {qdd_r:?}, FD {fd:?}");
        // Also the estimates' contribution matters here: dropping the rates of theta_k, theta_z
        // from the direction changes the derivative (so the check above sees them).
        let frozen = Estimates {
            theta_d: estimates_of(&f).theta_d,
            theta_k: Default::default(),
            theta_z: Default::default(),
        };
        let f_frozen = state_from(&q_of(&f), &qd_of(&f), &frozen);
        let fd_frozen: Vector3<f64> = d8(
            |s| sim.stage(t + s, &(x + f_frozen * s)).unwrap().control.qd_r,
            H,
        );
        assert!(
            (fd_frozen - fd).norm() > 1e3 * err * qdd_r.norm(),
            "the estimate rates did not contribute at t = {t}"
        );
    }
}

/// Identity (17): (1/z_hat) Jhat s = Jhat qd / z_hat - xd_r, and qd_r = z_hat Jhat^+ xd_r is the
/// minimum-norm solution (psi = 0): it lies in the row space of Jhat. Jhat^+ from an SVD.
#[test]
fn identity_17_and_pseudoinverse() {
    let sim = paper_sim();
    for n in [0, 300, 1700] {
        let (t, x) = state_after(&sim, n);
        let st = sim.stage(t, &x).unwrap();
        let m = &st.measurement;
        let c = &st.control;
        let est = estimates_of(&x);
        let kin = Arm3Kinematics::new(&m.q, &m.qd);
        let jh: Matrix2x3<f64> = paper::jhat(&kin, &m.x, &est.theta_k);
        let des = sim.tracker.trajectory().eval(t);
        let xd_r = des.xd - (m.x - des.x) * sim.tracker.gains.alpha;
        let z_hat = (paper::depth_regressor(&kin) * est.theta_z)[0];
        assert!((z_hat - c.z_hat).abs() < 1e-14 * z_hat);
        let lhs = jh * c.s / z_hat;
        let rhs = jh * m.qd / z_hat - xd_r;
        assert!(
            (lhs - rhs).norm() < 1e-9 * (xd_r.norm() + rhs.norm()),
            "t = {t}: (17) {lhs:?} vs {rhs:?}"
        );
        // s = qd - qd_r
        assert_eq!(c.s, m.qd - c.qd_r);
        // qd_r against an SVD pseudoinverse
        let pinv = jh.pseudo_inverse(1e-15).unwrap();
        let qd_r = pinv * xd_r * z_hat;
        assert!(
            (qd_r - c.qd_r).norm() < 1e-10 * qd_r.norm(),
            "t = {t}: qd_r {:?} vs SVD {qd_r:?}",
            c.qd_r
        );
        // row space of Jhat: orthogonal to its null vector
        let null = jh.row(0).transpose().cross(&jh.row(1).transpose());
        assert!(null.normalize().dot(&c.qd_r).abs() < 1e-12 * c.qd_r.norm());
        // The image error reported is x - x_d.
        assert_eq!(c.dx, m.x - des.x);
        assert_eq!(c.x_d, des.x);
    }
}

/// Eq. (30)-(31) with Phi = I: dV/dt = -dxd' K_v dxd - alpha dx' K_p dx along the flow, with
/// dV/dt a central difference of Lyapunov::value, for the paper's estimates at several states
/// and for the exact estimates (the plant's truth) at the same configurations.
#[test]
fn lyapunov_derivative_matches_31() {
    let sim = paper_sim();
    let truth = sim.plant.truth();
    for n in [20, 300, 1700] {
        let (t, x) = state_after(&sim, n);
        let xt = state_from(&q_of(&x), &qd_of(&x), &truth);
        for (label, state) in [("paper estimates", x), ("exact estimates", xt)] {
            assert!(strictly_inside(&sim, &state));
            let vdot = lyapunov_rate_fd(&sim, t, &state);
            let b = bound_31(&sim, t, &state);
            let v = lyapunov_at(&sim, t, &state);
            eprintln!(
                "t = {t:.3}, {label}: V = {v:.6e}, dV/dt (FD) = {vdot:.6e}, bound (31) = {b:.6e}"
            );
            // Round-off of the difference quotient: ~ eps V / H (a few 1e-16 V / H).
            let tol = 1e-6 * b.abs() + 4e-15 * v / H;
            assert!(b <= 0.0);
            assert!(
                vdot <= b + tol,
                "{label} at t = {t}: dV/dt = {vdot} > bound {b}"
            );
            assert!(
                (vdot - b).abs() <= tol,
                "{label} at t = {t}: dV/dt = {vdot}, (30) with Phi = I gives {b}"
            );
        }
    }
}

/// The projection (24): with theta_z_hat on a bound and the raw rate (23) pointing outward, the
/// rate of that component is zero, and dV/dt (FD) equals (30), i.e. the bound (31) plus the
/// non-positive term -dth_z' (I - Phi) (1/z_hat) Y_z' xdot' e.
#[test]
fn projection_keeps_lyapunov_decreasing() {
    let sim = paper_sim();
    let (t, x) = state_after(&sim, 300);
    let truth = sim.plant.truth();
    let g = &sim.tracker.gains;
    let st = sim.stage(t, &x).unwrap();
    let raw = st.control.rates.theta_z; // no bound active here: this is the raw rate
    assert!(strictly_inside(&sim, &x));
    for i in 0..3 {
        assert!(raw[i] != 0.0);
        let mut est = estimates_of(&x);
        let b = &sim.tracker.bounds;
        est.theta_z[i] = if raw[i] > 0.0 { b.max[i] } else { b.min[i] };
        let xb = state_from(&q_of(&x), &qd_of(&x), &est);
        let sb = sim.stage(t, &xb).unwrap();
        assert_eq!(
            sb.control.rates.theta_z[i], 0.0,
            "component {i} not projected"
        );
        for j in (0..3).filter(|j| *j != i) {
            assert!(
                sb.control.rates.theta_z[j] != 0.0,
                "component {j} projected without being on a bound"
            );
        }
        // The (30) extra term for component i.
        let m = &sb.measurement;
        let c = &sb.control;
        let kin = Arm3Kinematics::new(&m.q, &m.qd);
        let yz = paper::depth_regressor(&kin);
        let e = gain2(&g.kv) * c.dxd + gain2(&g.kp) * c.dx;
        let dth = truth.theta_z[i] - est.theta_z[i];
        let extra = -dth * yz[i] * m.xdot.dot(&e) / c.z_hat;
        assert!(
            extra <= 0.0,
            "component {i}: the (I - Phi) term {extra} is positive"
        );
        let vdot = lyapunov_rate_fd(&sim, t, &xb);
        let bnd = bound_31(&sim, t, &xb);
        let v = lyapunov_at(&sim, t, &xb);
        let tol = 1e-6 * bnd.abs() + 4e-15 * v / H;
        eprintln!("theta_z[{i}] on its bound: dV/dt = {vdot:.6e}, (31) bound {bnd:.6e}, (I - Phi) term {extra:.6e}");
        assert!(vdot <= bnd + tol);
        assert!(
            (vdot - (bnd + extra)).abs() <= tol,
            "component {i}: dV/dt = {vdot}, (30) gives {}",
            bnd + extra
        );
    }
    // Bounds::project directly: inward rates pass, outward ones on a bound are zeroed.
    let b = &sim.tracker.bounds;
    let mut r = [1.0, -1.0, 0.0];
    b.project(b.max.as_slice(), &mut r);
    assert_eq!(r, [0.0, -1.0, 0.0]);
    let mut r = [1.0, -1.0, -0.0];
    b.project(b.min.as_slice(), &mut r);
    assert_eq!(r, [1.0, 0.0, 0.0]);
}

/// evaluate fails without panicking on non-finite inputs, a non-positive z_hat and a Jhat that
/// lost rank.
#[test]
fn evaluate_reports_failures() {
    let sim = paper_sim();
    let sc = Scenario::paper();
    let obs = sim.plant.observe(0.0, &sc.q0, &sc.qd0);
    let m = obs.measurement;
    let est = sc.estimate;
    assert!(sim.tracker.evaluate(&m, &est).is_ok());
    let mut bad = m;
    bad.q[1] = f64::NAN;
    assert!(matches!(
        sim.tracker.evaluate(&bad, &est),
        Err(Cause::NonFiniteInput(_))
    ));
    let mut bad = m;
    bad.xdot[0] = f64::INFINITY;
    assert!(matches!(
        sim.tracker.evaluate(&bad, &est),
        Err(Cause::NonFiniteInput(_))
    ));
    let mut bad = m;
    bad.t = f64::NAN;
    assert!(matches!(
        sim.tracker.evaluate(&bad, &est),
        Err(Cause::NonFiniteInput(_))
    ));
    let mut e = est;
    e.theta_d[3] = f64::NAN;
    assert!(matches!(
        sim.tracker.evaluate(&m, &e),
        Err(Cause::NonFiniteInput(_))
    ));
    // z_hat = 0.1 - 0.6 c1 c2 - 0.6 c1 c23 < 0 at q0
    let mut e = est;
    e.theta_z = Vector3::new(0.1, 0.6, 0.6);
    match sim.tracker.evaluate(&m, &e) {
        Err(Cause::DepthNotPositive(z)) => assert!(z <= 0.0),
        other => panic!("expected DepthNotPositive, got {other:?}"),
    }
    // theta_k = 0: Jhat = 0
    let mut e = est;
    e.theta_k = Default::default();
    assert!(matches!(
        sim.tracker.evaluate(&m, &e),
        Err(Cause::JacobianRankLost(_))
    ));
    // A divergence error from a cause carries t and a sentence.
    match Cause::DepthNotPositive(-0.5).at(1.25) {
        avservo::Error::Divergence { t, cause } => {
            assert_eq!(t, 1.25);
            assert!(cause.contains("z_hat"), "{cause}");
        }
        other => panic!("{other:?}"),
    }
}

/// evaluate at the initial state of the paper: qd = 0 so s = -qd_r, the image error is the
/// spec's 40.9 px, and the torque is the spec's peak (about 7.8e3 N m in joint 1).
#[test]
fn evaluate_at_the_paper_initial_state() {
    let sim = paper_sim();
    let st = sim.stage(0.0, &sim.state0()).unwrap();
    let c = st.control;
    assert!(
        (c.dx.norm() - 40.9).abs() < 0.05,
        "|dx(0)| = {}",
        c.dx.norm()
    );
    assert_eq!(c.x_d, Vector2::new(280.0, 250.0));
    assert_eq!(c.s, -c.qd_r);
    // z_hat(0) = 1.5 - 0.4 c1 c2 - 0.4 c1 c23 with the initial estimates
    let q = sim.state0().fixed_rows::<3>(0).into_owned();
    let (c1, c2, c23) = (q[0].cos(), q[1].cos(), (q[1] + q[2]).cos());
    assert!((c.z_hat - (1.5 - 0.4 * c1 * c2 - 0.4 * c1 * c23)).abs() < 1e-14);
    let umax = c.u.amax();
    assert!((7.5e3..8.1e3).contains(&umax), "|u(0)| = {umax}");
    // theta_d_hat(0) = 0, so u(0) is only the -(1/z_hat) Jhat' e term.
    let est = estimates_of(&sim.state0());
    let kin = Arm3Kinematics::new(&st.measurement.q, &st.measurement.qd);
    let jh = paper::jhat(&kin, &st.measurement.x, &est.theta_k);
    let g = &sim.tracker.gains;
    let u = -(jh.transpose() * (gain2(&g.kv) * c.dxd + gain2(&g.kp) * c.dx)) / c.z_hat;
    assert!((u - c.u).norm() < 1e-9 * u.norm());
}

/// TrackerState::step advances the estimates by one Euler step of the returned rates and clips
/// theta_z_hat into the bounds.
#[test]
fn tracker_state_step_is_euler_with_clipping() {
    let sc = Scenario::paper();
    let sim = paper_sim();
    let (t, x) = state_after(&sim, 300);
    let obs = sim.plant.observe(t, &q_of(&x), &qd_of(&x));
    let m: Measurement = obs.measurement;
    let est = estimates_of(&x);
    let mut ts = TrackerState::new(sc.tracker().unwrap(), est).unwrap();
    let dt = 1e-3;
    let out = ts.step(&m, dt).unwrap();
    assert_eq!(out, sim.tracker.evaluate(&m, &est).unwrap());
    assert_eq!(ts.estimates().theta_d, est.theta_d + out.rates.theta_d * dt);
    assert_eq!(ts.estimates().theta_k, est.theta_k + out.rates.theta_k * dt);
    assert_eq!(ts.estimates().theta_z, est.theta_z + out.rates.theta_z * dt);
    // A step long enough to cross a bound ends on the bound.
    let b = sc.theta_z_bounds.clone();
    let r = out.rates.theta_z;
    let i = 0;
    let mut e = est;
    let target = if r[i] > 0.0 { b.max[i] } else { b.min[i] };
    e.theta_z[i] = target - r[i] * 1e-3; // one millisecond away from the bound
    let mut ts = TrackerState::new(sc.tracker().unwrap(), e).unwrap();
    ts.step(&m, 1.0).unwrap();
    assert_eq!(ts.estimates().theta_z[i], target);
    // Estimates outside the bounds are rejected at construction.
    let mut e = est;
    e.theta_z[1] = 0.1;
    assert!(matches!(
        TrackerState::new(sc.tracker().unwrap(), e),
        Err(avservo::Error::Config { .. })
    ));
}
