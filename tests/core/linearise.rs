//! The closed loop linearised at a state (rust/loops/linearise.rs): its pieces (plant, measurement,
//! controller) compose into the whole loop by the chain rule, a depth parameter on a projection
//! bound is differenced on the inside only, and the rates of estimates a variant does not adapt
//! are zero; on the paper's arm and on a chain of three points, at a moving state.

use avservo::control::tracker::{CameraModel, RobotModel, Sizes};
use avservo::loops::continuous::Loop;
use avservo::loops::linearise::Linearisation;
use avservo::plants::plant::Coupled;
use avservo::runs::chain_scenario::preset;
use avservo::runs::scenario::Scenario;
use nalgebra::DMatrix;

/// Largest difference relative to the larger matrix's largest entry.
fn rel(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    (a - b).amax() / a.amax().max(b.amax()).max(1e-300)
}

/// A moving state near the start: q0 and the estimates, a joint speed on every joint.
fn moving<P: Coupled<R>, R: RobotModel, C: CameraModel<R>, S: Sizes>(
    sim: &Loop<P, R, C, S>,
) -> Vec<f64> {
    let mut s = sim.x0.as_slice().to_vec();
    let n = sim.layout.n;
    for i in 0..n {
        s[n + i] = 0.1 * (i as f64 + 1.0) * if i % 2 == 0 { 1.0 } else { -1.0 };
    }
    s
}

/// d[q, qd, x, xdot, theta]/ds of the controller's inputs through the true measurement.
fn inputs(lin: &Linearisation, n: usize, m2: usize, nt: usize) -> DMatrix<f64> {
    let len = 2 * n + nt;
    let mut w = DMatrix::zeros(2 * n + 2 * m2 + nt, len);
    for i in 0..2 * n {
        w[(i, i)] = 1.0;
    }
    w.view_mut((2 * n, 0), (2 * m2, 2 * n)).copy_from(&lin.jm);
    for i in 0..nt {
        w[(2 * n + 2 * m2 + i, 2 * n + i)] = 1.0;
    }
    w
}

/// The chain rule: jc = g W (the controller through the measurement), and the loop's rows are
/// [qd; qdd(q, qd, u(s)); rates(s)] with d qdd/ds = the plant's own columns + B du/ds.
fn composes<P: Coupled<R>, R: RobotModel, C: CameraModel<R>, S: Sizes>(
    sim: &Loop<P, R, C, S>,
    label: &str,
) {
    let l = sim.layout;
    let (n, len) = (l.n, l.len());
    let nt = len - 2 * n;
    let s = moving(sim);
    let side = vec![0.0; len];
    let lin = sim.linearise(0.013, &s, &side, [true; 3], true).unwrap();
    let m2 = lin.x0.len();
    assert_eq!(lin.a.shape(), (len, len));
    assert_eq!(lin.jc.shape(), (n + nt, len));
    assert_eq!(lin.jp.shape(), (2 * n, 3 * n));
    assert_eq!(lin.jm.shape(), (2 * m2, 2 * n));
    assert_eq!(lin.g.shape(), (n + nt, 2 * n + 2 * m2 + nt));
    let w = inputs(&lin, n, m2, nt);
    let e = rel(&lin.jc, &(&lin.g * &w));
    assert!(e < 1e-6, "{label}: jc vs g W: {e:.2e}");
    // the loop's rows from its pieces
    let mut whole = DMatrix::zeros(len, len);
    let ap = lin.jp.columns(0, 2 * n);
    let bp = lin.jp.columns(2 * n, n);
    let plant = ap * DMatrix::<f64>::identity(2 * n, len) + bp * lin.jc.rows(0, n);
    whole.rows_mut(0, 2 * n).copy_from(&plant);
    whole.rows_mut(2 * n, nt).copy_from(&lin.jc.rows(n, nt));
    let e = rel(&lin.a, &whole);
    assert!(e < 1e-6, "{label}: a vs its pieces: {e:.2e}");
    // the plant's kinematic rows are exact: d qd / d qd = I, nothing else
    let kin = lin.a.rows(0, n).into_owned();
    let mut want = DMatrix::zeros(n, len);
    for i in 0..n {
        want[(i, n + i)] = 1.0;
    }
    assert!(rel(&kin, &want) < 1e-9, "{label}: d qd/ds");
    // the values at the state are the loop's own vector field
    let mut ws = sim.work();
    let mut f = vec![0.0; len];
    sim.field(0.013, &s, &mut ws, &mut f).unwrap();
    assert_eq!(lin.f0, f, "{label}: f0");
    assert_eq!(lin.u0, ws.ctl.u(), "{label}: u0");
}

/// A component with side +1 is differenced at s + h and s + 2h, never below s.
fn one_sided<P: Coupled<R>, R: RobotModel, C: CameraModel<R>, S: Sizes>(
    sim: &Loop<P, R, C, S>,
    label: &str,
) {
    let l = sim.layout;
    let len = l.len();
    let s = moving(sim);
    let j = l.tz().start;
    for d in [1.0, -1.0] {
        let mut side = vec![0.0; len];
        side[j] = d;
        let lin = sim.linearise(0.0, &s, &side, [true; 3], false).unwrap();
        let h = 1e-6 * s[j].abs().max(1.0);
        let mut ws = sim.work();
        let (mut f1, mut f2) = (vec![0.0; len], vec![0.0; len]);
        let (mut p1, mut p2) = (s.clone(), s.clone());
        p1[j] += d * h;
        p2[j] += 2.0 * d * h;
        sim.field(0.0, &p1, &mut ws, &mut f1).unwrap();
        sim.field(0.0, &p2, &mut ws, &mut f2).unwrap();
        for i in 0..len {
            let want = (f2[i] - f1[i]) / (d * h);
            assert_eq!(lin.a[(i, j)], want, "{label}: side {d}, row {i}");
        }
    }
}

/// A variant that adapts nothing has no rates: the estimates' rows are zero.
fn unadapted<P: Coupled<R>, R: RobotModel, C: CameraModel<R>, S: Sizes>(
    sim: &Loop<P, R, C, S>,
    label: &str,
) {
    let l = sim.layout;
    let (n, len) = (l.n, l.len());
    let s = moving(sim);
    let all = sim
        .linearise(0.0, &s, &vec![0.0; len], [true; 3], true)
        .unwrap();
    let none = sim
        .linearise(0.0, &s, &vec![0.0; len], [false, true, false], true)
        .unwrap();
    for (r, on) in [(l.td(), false), (l.tk(), true), (l.tz(), false)] {
        for i in r {
            let row = none.a.row(i);
            if on {
                assert_eq!(row, all.a.row(i), "{label}: adapted row {i}");
            } else {
                assert!(row.iter().all(|v| *v == 0.0), "{label}: unadapted row {i}");
                assert!(none.f0[i] == 0.0 && none.g.row(n + i - 2 * n).iter().all(|v| *v == 0.0));
            }
        }
    }
    // the joints' rows do not depend on which estimates adapt
    assert_eq!(
        none.a.rows(0, 2 * n),
        all.a.rows(0, 2 * n),
        "{label}: joint rows"
    );
}

#[test]
fn the_paper_loop_linearised_composes_from_its_pieces() {
    let sim = Scenario::paper().simulation().unwrap();
    composes(&sim, "paper");
    one_sided(&sim, "paper");
    unadapted(&sim, "paper");
}

#[test]
fn a_chain_loop_linearised_composes_from_its_pieces() {
    let sim = preset("ur5-triangle").unwrap().build(None).unwrap().0;
    composes(&sim, "ur5-triangle");
    one_sided(&sim, "ur5-triangle");
    unadapted(&sim, "ur5-triangle");
}

#[test]
fn a_state_of_the_wrong_length_is_refused_by_name() {
    let sim = Scenario::paper().simulation().unwrap();
    let e = sim
        .linearise(0.0, &[0.0; 3], &[0.0; 3], [true; 3], false)
        .unwrap_err();
    assert!(e.to_string().contains("invalid state"), "{e}");
}
