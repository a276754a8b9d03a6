//! What a run's estimates learnt, re-evaluated after the run from its recorded rows: the
//! prediction errors that the analysis of Theorems 1 and 2 bounds, and the regressors whose
//! Gram matrices say which parameters the run's path excites.
//!
//! At every recorded row the controller's own tracker ([`Tracker::run`]) is evaluated again at
//! what the controller measured and the estimates it used there, which reproduces its reference
//! velocity qd_r (13)/(36) and the derivative qdd_r (14) of that row. Then:
//!
//! - the **estimate side** at those inputs and reference, for the recorded estimates and for
//!   any number of fixed estimate sets: `Y_d(q, qd, qd_r, qdd_r) theta_d_hat` of (19)/(39)
//!   (what the control law (20)/(40) compensates), the approximate Jacobian Jhat (8)/(34) and
//!   the estimated depths z_hat (6)/(44);
//! - the **true side**, from the plant's own model at its true state ([`TrueSide`]): the
//!   torque `M(q) qdd_r + C(q, qd) qd_r + g(q) (+ F qd_r)` that the same reference needed, the
//!   true depths z and the true Jacobian J with `z_i xdot_i = J_i qd` (5), column j being
//!   `z xdot` at `qd = e_j` (xdot is linear in qd: no finite difference);
//! - optionally the regressors themselves at the controller's inputs: the rows of Y_d (as
//!   `Y_d' e_i`), of Y_k (7) (as `Y_k' e_j`) and the depth rows Y_z,i (6)/(44).
//!
//! Nothing here runs in the control step, which stays as it is: this is an analysis of a
//! recorded run, and only it reads the plant.

use crate::algebra::error::{Cause, Error, Result};
use crate::control::multi::{MultiEstimates, MultiMeasurement};
use crate::control::tracker::{CameraModel, DynSizes, RobotModel, Sizes, Tracker};
use crate::plants::chain::ChainPlant;
use crate::plants::plant::{Plant, PlantModel};

/// The plant's side of the report: the plant model's exact view ([`PlantModel::observe`])
/// and its Slotine–Li torque.
pub trait TrueSide: PlantModel {
    /// `M(q) a + C(q, qd) v + g(q)` of the plant at `[q, qd, v, a]` (a chain adds its viscous
    /// friction `F v`, as its regressor does), into `out` (n).
    fn slotine_li(&self, ws: &mut Self::Ws, at: [&[f64]; 4], out: &mut [f64]);
}

fn vec3(v: &[f64]) -> nalgebra::Vector3<f64> {
    nalgebra::Vector3::new(v[0], v[1], v[2])
}

impl TrueSide for Plant {
    fn slotine_li(&self, _ws: &mut Self::Ws, at: [&[f64]; 4], out: &mut [f64]) {
        let [q, qd, v, a] = at.map(vec3);
        let r = &self.robot;
        let tau = r.inertia(&q) * a + r.coriolis(&q, &qd) * v + r.gravity_torque(&q);
        out[..3].copy_from_slice(tau.as_slice());
    }
}

impl TrueSide for ChainPlant {
    fn slotine_li(&self, ws: &mut Self::Ws, at: [&[f64]; 4], out: &mut [f64]) {
        let [q, qd, v, a] = at;
        out.copy_from_slice(ws.dynamics.slotine_li(&self.chain, q, qd, v, a).as_slice());
    }
}

/// The recorded rows of a run (T rows, row-major): what the controller measured and the
/// estimates it used, and the plant's true state.
#[derive(Debug, Clone, Copy)]
pub struct Rows<'a> {
    /// Time (T).
    pub t: &'a [f64],
    /// The controller's measurement: q, qd (T x n), x, xdot (T x 2m, `[u0, v0, u1, v1, ...]`).
    pub q: &'a [f64],
    pub qd: &'a [f64],
    pub x: &'a [f64],
    pub xdot: &'a [f64],
    /// The plant's true joint state (T x n).
    pub q_true: &'a [f64],
    pub qd_true: &'a [f64],
    /// The estimates used at each row (T x p, T x n_k, T x n_z).
    pub theta_d: &'a [f64],
    pub theta_k: &'a [f64],
    pub theta_z: &'a [f64],
}

/// A fixed set of estimates, evaluated at every row besides the recorded ones.
#[derive(Debug, Clone, PartialEq)]
pub struct EstimateSet {
    pub theta_d: Vec<f64>,
    pub theta_k: Vec<f64>,
    pub theta_z: Vec<f64>,
}

/// What [`evaluate`] returns, row-major. S = 1 + the number of fixed sets: set 0 is the
/// recorded estimates, set 1 + i the i-th fixed set.
#[derive(Debug, Clone, PartialEq)]
pub struct Report {
    pub rows: usize,
    pub sizes: DynSizes,
    /// qd_r (13)/(36) and qdd_r (14) of every row (T x n).
    pub qd_r: Vec<f64>,
    pub qdd_r: Vec<f64>,
    /// The plant's `M qdd_r + C qd_r + g (+ F qd_r)` at its true state (T x n).
    pub required: Vec<f64>,
    /// True depths (T x m) and Jacobians J (T x 2m x n) of the plant at its true state.
    pub z: Vec<f64>,
    pub jacobian: Vec<f64>,
    /// Per set: `Y_d theta_d` (S x T x n), z_hat (S x T x m), Jhat (S x T x 2m x n).
    pub compensated: Vec<f64>,
    pub z_hat: Vec<f64>,
    pub jhat: Vec<f64>,
    /// With `regressors`: Y_d (T x n x p), Y_k (T x 2m x n_k), the depth rows Y_z,i
    /// (T x m x n_z); empty otherwise.
    pub y_d: Vec<f64>,
    pub y_k: Vec<f64>,
    pub y_z: Vec<f64>,
}

fn check_len(field: &str, v: &[f64], rows: usize, cols: usize) -> Result<()> {
    if v.len() != rows * cols {
        return Err(Error::config(
            field,
            format!("{rows} rows of {cols} numbers"),
            format!("{} numbers", v.len()),
        ));
    }
    Ok(())
}

/// Re-evaluates a recorded run (see the module docs) with the controller's tracker and the
/// plant's model. `sets` are fixed estimates evaluated at every row besides the recorded ones;
/// `regressors` adds Y_d, Y_k and Y_z. Fails with a `ConfigError` for arrays of the wrong
/// sizes, and with a divergence at the row's t when the tracker refuses a row or a value is
/// not finite.
pub fn evaluate<R, C, S, P>(
    tracker: &Tracker<R, C, S>,
    plant: &P,
    rows: &Rows,
    sets: &[EstimateSet],
    regressors: bool,
) -> Result<Report>
where
    R: RobotModel,
    C: CameraModel<R>,
    S: Sizes,
    P: TrueSide,
{
    let sizes = tracker.dims();
    let DynSizes { n, m, p, nk, nz } = sizes;
    let m2 = 2 * m;
    let t_rows = rows.t.len();
    if plant.dof() != n || plant.n_points() != m {
        return Err(Error::config(
            "plant",
            format!("a plant of {n} joints and {m} points like the controller"),
            format!("{} joints, {} points", plant.dof(), plant.n_points()),
        ));
    }
    for (field, v, cols) in [
        ("rows.q", rows.q, n),
        ("rows.qd", rows.qd, n),
        ("rows.x", rows.x, m2),
        ("rows.xdot", rows.xdot, m2),
        ("rows.q_true", rows.q_true, n),
        ("rows.qd_true", rows.qd_true, n),
        ("rows.theta_d", rows.theta_d, p),
        ("rows.theta_k", rows.theta_k, nk),
        ("rows.theta_z", rows.theta_z, nz),
    ] {
        check_len(field, v, t_rows, cols)?;
    }
    for (i, s) in sets.iter().enumerate() {
        for (what, v, len) in [
            ("theta_d", &s.theta_d, p),
            ("theta_k", &s.theta_k, nk),
            ("theta_z", &s.theta_z, nz),
        ] {
            if v.len() != len || v.iter().any(|x| !x.is_finite()) {
                return Err(Error::config(
                    format!("sets[{i}].{what}"),
                    format!("{len} finite numbers"),
                    format!("{} numbers", v.len()),
                ));
            }
        }
    }
    let n_sets = 1 + sets.len();
    let mut out = Report {
        rows: t_rows,
        sizes,
        qd_r: Vec::with_capacity(t_rows * n),
        qdd_r: Vec::with_capacity(t_rows * n),
        required: vec![0.0; t_rows * n],
        z: vec![0.0; t_rows * m],
        jacobian: vec![0.0; t_rows * m2 * n],
        compensated: vec![0.0; n_sets * t_rows * n],
        z_hat: vec![0.0; n_sets * t_rows * m],
        jhat: vec![0.0; n_sets * t_rows * m2 * n],
        y_d: vec![0.0; if regressors { t_rows * n * p } else { 0 }],
        y_k: vec![0.0; if regressors { t_rows * m2 * nk } else { 0 }],
        y_z: vec![0.0; if regressors { t_rows * m * nz } else { 0 }],
    };
    let mut ws = tracker.workspace();
    let mut cws = tracker.camera.workspace();
    let mut pws = plant.workspace();
    let (zeros_n, zeros_k, zeros_z) = (vec![0.0; n], vec![0.0; nk], vec![0.0; nz]);
    let mut unit = vec![0.0; n.max(m2)];
    let (mut qd_r, mut qdd_r) = (vec![0.0; n], vec![0.0; n]);
    let (mut zs, mut xs, mut xds) = (vec![0.0; m], vec![0.0; m2], vec![0.0; m2]);
    let mut row_k = vec![0.0; nk];
    let mut row_z = vec![0.0; nz];
    let row = |k: usize, cols: usize| k * cols..(k + 1) * cols;
    for k in 0..t_rows {
        let t = rows.t[k];
        let (q, qd) = (&rows.q[row(k, n)], &rows.qd[row(k, n)]);
        let (x, xdot) = (&rows.x[row(k, m2)], &rows.xdot[row(k, m2)]);
        let meas = MultiMeasurement { t, q, qd, x, xdot };
        let est = MultiEstimates {
            theta_d: &rows.theta_d[row(k, p)],
            theta_k: &rows.theta_k[row(k, nk)],
            theta_z: &rows.theta_z[row(k, nz)],
        };
        tracker.run(&meas, &est, &mut ws).map_err(|c| c.at(t))?;
        qd_r.copy_from_slice(ws.qd_r());
        qdd_r.copy_from_slice(ws.qdd_r());
        for s in 0..n_sets {
            let (td, tk, tz) = match s {
                0 => (est.theta_d, est.theta_k, est.theta_z),
                _ => {
                    let e = &sets[s - 1];
                    (&e.theta_d[..], &e.theta_k[..], &e.theta_z[..])
                }
            };
            let (y_theta, _) =
                tracker
                    .robot
                    .products(&mut ws.robot, q, qd, &qd_r, &qdd_r, td, &zeros_n);
            let base = s * t_rows + k;
            out.compensated[base * n..(base + 1) * n].copy_from_slice(y_theta);
            tracker.camera.regressors(&ws.robot, qd, x, tz, &mut cws);
            tracker
                .camera
                .jacobians(&ws.robot, x, xdot, tk, tz, &zeros_z, &zeros_k, &mut cws);
            out.z_hat[base * m..(base + 1) * m].copy_from_slice(tracker.camera.z_hat(&cws));
            let jh = tracker.camera.jhat(&cws);
            let dst = &mut out.jhat[base * m2 * n..(base + 1) * m2 * n];
            for r in 0..m2 {
                for j in 0..n {
                    dst[r * n + j] = jh[j * m2 + r];
                }
            }
        }
        if regressors {
            for i in 0..n {
                unit[..n].fill(0.0);
                unit[i] = 1.0;
                let (_, yt_e) = tracker.robot.products(
                    &mut ws.robot,
                    q,
                    qd,
                    &qd_r,
                    &qdd_r,
                    est.theta_d,
                    &unit[..n],
                );
                out.y_d[(k * n + i) * p..(k * n + i + 1) * p].copy_from_slice(yt_e);
            }
            for r in 0..m2 {
                unit[..m2].fill(0.0);
                unit[r] = 1.0;
                tracker
                    .camera
                    .y_k_tr_mul(&ws.robot, &cws, x, &unit[..m2], &mut row_k);
                out.y_k[(k * m2 + r) * nk..(k * m2 + r + 1) * nk].copy_from_slice(&row_k);
            }
            for i in 0..m {
                unit[..m].fill(0.0);
                unit[i] = 1.0;
                tracker.camera.y_z_tr_mul(&cws, &unit[..m], &mut row_z);
                out.y_z[(k * m + i) * nz..(k * m + i + 1) * nz].copy_from_slice(&row_z);
            }
        }
        out.qd_r.extend_from_slice(&qd_r);
        out.qdd_r.extend_from_slice(&qdd_r);
        let (qt, qdt) = (&rows.q_true[row(k, n)], &rows.qd_true[row(k, n)]);
        plant.slotine_li(
            &mut pws,
            [qt, qdt, &qd_r, &qdd_r],
            &mut out.required[k * n..(k + 1) * n],
        );
        let jac = &mut out.jacobian[k * m2 * n..(k + 1) * m2 * n];
        for j in 0..n {
            unit[..n].fill(0.0);
            unit[j] = 1.0;
            plant.observe(&mut pws, qt, &unit[..n], &mut zs, &mut xs, &mut xds);
            for i in 0..m {
                for c in 0..2 {
                    jac[(2 * i + c) * n + j] = zs[i] * xds[2 * i + c];
                }
            }
        }
        out.z[k * m..(k + 1) * m].copy_from_slice(&zs);
        row_finite(&out, k, sets.len()).map_err(|c| c.at(t))?;
    }
    Ok(out)
}

/// `Err` naming the first value of row `k` of the report that is not finite.
fn row_finite(out: &Report, k: usize, n_fixed: usize) -> std::result::Result<(), Cause> {
    let DynSizes { n, m, p, nk, nz } = out.sizes;
    let t_rows = out.rows;
    let slice = |v: &[f64], r: usize, cols: usize| -> bool {
        v.get(r * cols..(r + 1) * cols)
            .is_none_or(|s| s.iter().all(|x| x.is_finite()))
    };
    let mut checks = vec![
        (
            "the re-evaluated qd_r or qdd_r",
            slice(&out.qd_r, k, n) && slice(&out.qdd_r, k, n),
        ),
        (
            "the plant's torque M qdd_r + C qd_r + g",
            slice(&out.required, k, n),
        ),
        (
            "the plant's depths or Jacobian",
            slice(&out.z, k, m) && slice(&out.jacobian, k, 2 * m * n),
        ),
        (
            "a regressor",
            slice(&out.y_d, k, n * p)
                && slice(&out.y_k, k, 2 * m * nk)
                && slice(&out.y_z, k, m * nz),
        ),
    ];
    for s in 0..=n_fixed {
        let r = s * t_rows + k;
        checks.push((
            "the compensated torque Y_d theta_d",
            slice(&out.compensated, r, n),
        ));
        checks.push((
            "the estimated depths or Jacobian",
            slice(&out.z_hat, r, m) && slice(&out.jhat, r, 2 * m * n),
        ));
    }
    match checks.iter().find(|(_, ok)| !ok) {
        Some((what, _)) => Err(Cause::NotFinite(what)),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// On the paper's run: the re-evaluation reproduces the recorded s = qd - qd_r; with the
    /// true parameters as a fixed set, the compensated torque is the plant's and Jhat is J
    /// (identities that a wrong row, set or transposition breaks); the true depths are the
    /// recorded ones.
    #[test]
    fn the_truth_predicts_the_plant_on_the_paper_run() {
        let mut sc = crate::Scenario::paper();
        sc.duration = 0.05;
        let sim = sc.simulation().unwrap();
        let rec = sim.run().record;
        let truth = sim.plant.truth();
        let rows = Rows {
            t: &rec.t,
            q: &rec.q,
            qd: &rec.qd,
            x: &rec.x,
            xdot: &rec.xdot,
            q_true: &rec.q,
            qd_true: &rec.qd,
            theta_d: &rec.theta_d,
            theta_k: &rec.theta_k,
            theta_z: &rec.theta_z,
        };
        let set = EstimateSet {
            theta_d: truth.theta_d.as_slice().to_vec(),
            theta_k: truth.theta_k.as_slice().to_vec(),
            theta_z: truth.theta_z.as_slice().to_vec(),
        };
        let r = evaluate(&sim.tracker, &sim.plant, &rows, &[set], true).unwrap();
        let t_rows = rec.rows;
        assert_eq!(r.rows, t_rows);
        let close = |a: f64, b: f64, tol: f64| (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()));
        for k in 0..t_rows {
            for i in 0..3 {
                let s = rec.qd[3 * k + i] - r.qd_r[3 * k + i];
                assert!(close(s, rec.s[3 * k + i], 1e-12), "s at row {k}");
                let c = r.compensated[(t_rows + k) * 3 + i];
                assert!(
                    close(c, r.required[3 * k + i], 1e-10),
                    "Y_d theta_d at row {k}"
                );
                // Y_d theta_d of the recorded estimates, from the regressor's rows
                let y = &r.y_d[(3 * k + i) * 10..(3 * k + i + 1) * 10];
                let yth: f64 = y
                    .iter()
                    .zip(&rec.theta_d[10 * k..10 * k + 10])
                    .map(|(a, b)| a * b)
                    .sum();
                assert!(
                    close(yth, r.compensated[3 * k + i], 1e-10),
                    "Y_d rows at row {k}"
                );
            }
            for e in 0..6 {
                assert!(close(
                    r.jhat[(t_rows + k) * 6 + e],
                    r.jacobian[6 * k + e],
                    1e-10
                ));
            }
            assert!(close(r.z[k], rec.z[k], 1e-14));
            assert!(close(r.z_hat[k], rec.z_hat[k], 1e-14));
        }
    }
}
