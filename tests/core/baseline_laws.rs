//! Each baseline's control law against an implementation written here from its documented
//! formula, with the derivatives the law needs taken by finite differences of the models' own
//! projections and kinematics (not by the baselines' closed forms), at random states:
//!
//! - IBVS (the paper's arm and any chain): the interaction matrix at the depth the controller
//!   uses, set off the truth on purpose (a fixed depth, the nominal model's, a given model's,
//!   the latched initial one): `L(x)/z_hat` is the Jacobian of the nominal projection at the
//!   point that projects to the measured x at depth z_hat; the commanded point (or joint)
//!   velocity is its pseudoinverse times `xd_d - lambda (x - x_d)`, resolved through the nominal
//!   Jacobian; the inner loop's torque gives, on the nominal model's own forward dynamics, the
//!   commanded acceleration `qdd_ff + K_d (qd_cmd - qd)` (computed torque, the feed-forward the
//!   difference of successive commands) or holds the arm at rest against gravity plus
//!   `K_d (qd_cmd - qd)` (PD plus gravity);
//! - computed torque (the paper's arm and any chain): the torque gives, on the plant's own
//!   forward dynamics, `qdd = J^+ (xdd_cmd - Jdot qd) - k_null (I - J^+ J) qd` with J and
//!   `Jdot qd` by differences of the projection along the motion.

use avservo::control::baselines::chain::{
    ChainComputedTorque, ChainComputedTorqueConfig, ChainDepth, ChainIbvs, ChainIbvsConfig,
    ChainInnerLoop,
};
use avservo::control::baselines::{
    paper_estimates_model, ComputedTorque, ComputedTorqueConfig, Ibvs, IbvsConfig, IbvsDepth,
    InnerLoop,
};
use avservo::control::paper::Measurement;
use avservo::control::sampled::{Command, Controller, FixedController};
use avservo::control::tracker::MultiMeasurement;
use avservo::models::camera::paper::Camera;
use avservo::models::camera::vision::PinholeCamera;
use avservo::models::robot::chain::Kinematics;
use avservo::models::robot::Arm3;
use avservo::plants::chain::ChainPlant;
use avservo::plants::plant::{Plant, PlantModel};
use avservo::runs::chain_scenario::{preset, ChainScenario};
use avservo::Scenario;
use nalgebra::{DMatrix, DVector, Matrix2x3, Matrix3, Vector2, Vector3};

use crate::common::numeric::Rng;

const H: f64 = 1e-6;

fn close(label: &str, got: &[f64], want: &[f64], rel: f64) {
    assert_eq!(got.len(), want.len(), "{label}");
    let scale = want.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-12);
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!(
            (g - w).abs() <= rel * scale,
            "{label}[{i}]: {g} against {w} (scale {scale:.3e})"
        );
    }
}

// ------------------------------------------------------------------ the paper's arm and camera

/// The Jacobian of the paper camera's projection at base-frame point r (2x3), by central
/// differences.
fn projection_jacobian(cam: &Camera, r: &Vector3<f64>) -> Matrix2x3<f64> {
    let mut j = Matrix2x3::zeros();
    for k in 0..3 {
        let mut d = Vector3::zeros();
        d[k] = H;
        j.set_column(
            k,
            &((cam.project(&(r + d)) - cam.project(&(r - d))) / (2.0 * H)),
        );
    }
    j
}

/// The point of the paper camera at depth z that projects to x (z = d - r_x,
/// u = alpha_x r_y / z, v = alpha_y (h - r_z) / z).
fn back_project(cam: &Camera, x: &Vector2<f64>, z: f64) -> Vector3<f64> {
    let r = Vector3::new(
        cam.distance - z,
        x[0] * z / cam.alpha_x,
        cam.height - x[1] * z / cam.alpha_y,
    );
    assert!((cam.project(&r) - x).norm() < 1e-9 && (cam.depth(&r) - z).abs() < 1e-12);
    r
}

fn arm_jacobian(robot: &Arm3, q: &Vector3<f64>) -> Matrix3<f64> {
    let mut j = Matrix3::zeros();
    for k in 0..3 {
        let mut d = Vector3::zeros();
        d[k] = H;
        j.set_column(
            k,
            &((robot.forward_kinematics(&(q + d)) - robot.forward_kinematics(&(q - d)))
                / (2.0 * H)),
        );
    }
    j
}

/// A state near the paper's path and the true camera's measurement there, plus 3 px of error.
fn paper_state(rng: &mut Rng) -> Measurement {
    let sc = Scenario::paper();
    let truth = Plant {
        robot: sc.robot,
        camera: sc.camera,
    };
    let q = sc.q0 + rng.vec3(-0.15, 0.15);
    let qd = rng.vec3(-0.5, 0.5);
    let mut m = truth.observe(rng.range(0.0, 10.0), &q, &qd).measurement;
    m.x += rng.vec2(-3.0, 3.0);
    m
}

/// The depth each IBVS depth setting should use at a measurement (the nominal model is the
/// paper's estimates; `latched` the nominal depth of the first update).
fn ibvs_depth(depth: &IbvsDepth, m: &Measurement, latched: f64) -> f64 {
    let (robot, cam) = paper_estimates_model();
    match *depth {
        IbvsDepth::Given {
            camera_distance,
            link_lengths,
        } => {
            let given = Arm3 {
                link_lengths,
                ..Arm3::paper()
            };
            camera_distance - given.forward_kinematics(&m.q)[0]
        }
        IbvsDepth::Nominal => cam.depth(&robot.forward_kinematics(&m.q)),
        IbvsDepth::Fixed(z) => z,
        IbvsDepth::FixedInitial => latched,
    }
}

#[test]
fn ibvs_on_the_paper_arm_is_its_law_at_a_depth_off_the_truth() {
    let sc = Scenario::paper();
    let (robot, cam) = paper_estimates_model();
    let nominal = Plant {
        robot: robot.clone(),
        camera: cam.clone(),
    };
    let true_z = sc.camera.depth(&sc.robot.forward_kinematics(&sc.q0));
    let depths = [
        IbvsDepth::Fixed(0.7 * true_z),
        IbvsDepth::Nominal,
        IbvsDepth::Given {
            camera_distance: sc.camera.distance + 0.15,
            link_lengths: [0.3, 0.55, 0.35],
        },
        IbvsDepth::FixedInitial,
    ];
    let mut rng = Rng::new(31);
    for depth in depths {
        for inner in [
            InnerLoop::computed_torque_default(),
            InnerLoop::pd_gravity_default(),
        ] {
            let mut cfg = IbvsConfig::new(robot.clone(), cam.clone(), depth, sc.trajectory);
            cfg.inner = inner;
            cfg.lambda = 7.0;
            let mut ibvs = Ibvs::new(cfg).unwrap();
            let (mut latched, mut prev): (f64, Option<(f64, Vector3<f64>)>) = (f64::NAN, None);
            for step in 0..4 {
                let mut m = paper_state(&mut rng);
                if let Some((t, _)) = prev {
                    m.t = t + 1e-3;
                }
                let label = format!("{depth:?}, {inner:?}, update {step}");
                if step == 0 {
                    latched = cam.depth(&robot.forward_kinematics(&m.q));
                }
                let z = ibvs_depth(&depth, &m, latched);
                // the law, from its definition
                let des = sc.trajectory.eval(m.t);
                let xdot_cmd = des.xd - (m.x - des.x) * 7.0;
                let l_over_z = projection_jacobian(&cam, &back_project(&cam, &m.x, z));
                let rdot_cmd = l_over_z.pseudo_inverse(1e-12).unwrap() * xdot_cmd;
                let qd_cmd = arm_jacobian(&robot, &m.q).try_inverse().unwrap() * rdot_cmd;
                let terms = ibvs.terms(&m).unwrap();
                assert_eq!(terms.damping, 0.0, "{label}: away from singularities");
                assert!(
                    (terms.z - z).abs() < 1e-12 * z,
                    "{label}: depth {} against {z}",
                    terms.z
                );
                close(
                    &format!("{label}: xdot_cmd"),
                    terms.xdot_cmd.as_slice(),
                    xdot_cmd.as_slice(),
                    1e-12,
                );
                close(
                    &format!("{label}: rdot_cmd"),
                    terms.rdot_cmd.as_slice(),
                    rdot_cmd.as_slice(),
                    1e-7,
                );
                close(
                    &format!("{label}: qd_cmd"),
                    terms.qd_cmd.as_slice(),
                    qd_cmd.as_slice(),
                    1e-7,
                );
                let cmd = FixedController::update(&mut ibvs, &m, 1e-3).unwrap();
                assert!((cmd.z_hat - z).abs() < 1e-12 * z, "{label}: z_hat");
                let e = qd_cmd - m.qd;
                match inner {
                    InnerLoop::ComputedTorque { .. } => {
                        let ff = prev.map_or(Vector3::zeros(), |(_, p)| (qd_cmd - p) / 1e-3);
                        let qdd = nominal.acceleration(&m.q, &m.qd, &cmd.u).unwrap();
                        close(
                            &format!("{label}: qdd"),
                            qdd.as_slice(),
                            (ff + e * 50.0).as_slice(),
                            1e-6,
                        );
                    }
                    InnerLoop::PdGravity { .. } => {
                        // u - K_d e is the gravity torque: the arm at rest stays at rest (to the
                        // accuracy of qd_cmd here, relative to what K_d e alone accelerates)
                        let at_rest = |u: &Vector3<f64>| {
                            nominal.acceleration(&m.q, &Vector3::zeros(), u).unwrap()
                        };
                        let rest = at_rest(&(cmd.u - e * 300.0));
                        let scale = (at_rest(&cmd.u) - rest).norm();
                        assert!(
                            rest.norm() < 1e-6 * scale,
                            "{label}: u - K_d e holds the arm: {rest}"
                        );
                    }
                }
                prev = Some((m.t, qd_cmd));
            }
        }
    }
}

#[test]
fn computed_torque_on_the_paper_arm_is_its_law() {
    let sc = Scenario::paper();
    let plant = Plant {
        robot: sc.robot.clone(),
        camera: sc.camera.clone(),
    };
    let mut cfg = ComputedTorqueConfig::new(sc.robot.clone(), sc.camera.clone(), sc.trajectory);
    cfg.kp = nalgebra::Matrix2::new(90.0, 5.0, 5.0, 120.0);
    cfg.kv = nalgebra::Matrix2::new(18.0, 0.0, 0.0, 25.0);
    cfg.k_null = 7.0;
    let (kp, kv) = (cfg.kp, cfg.kv);
    let mut ct = ComputedTorque::new(cfg).unwrap();
    let image = |q: &Vector3<f64>| plant.observe(0.0, q, &Vector3::zeros()).measurement.x;
    let mut rng = Rng::new(32);
    for k in 0..8 {
        let q = sc.q0 + rng.vec3(-0.15, 0.15);
        let qd = rng.vec3(-0.5, 0.5);
        let m = plant.observe(rng.range(0.0, 10.0), &q, &qd).measurement;
        let mut j = Matrix2x3::zeros();
        for c in 0..3 {
            let mut d = Vector3::zeros();
            d[c] = H;
            j.set_column(c, &((image(&(q + d)) - image(&(q - d))) / (2.0 * H)));
        }
        // Jdot qd: the second derivative of the image along q + s qd
        let s = 1e-4;
        let jdot_qd = (image(&(q + qd * s)) - image(&q) * 2.0 + image(&(q - qd * s))) / (s * s);
        let des = sc.trajectory.eval(m.t);
        let xdd_cmd = des.xdd - kv * (m.xdot - des.xd) - kp * (m.x - des.x);
        let jp = j.pseudo_inverse(1e-12).unwrap();
        let qdd = jp * (xdd_cmd - jdot_qd) - (Matrix3::identity() - jp * j) * qd * 7.0;
        let cmd = FixedController::update(&mut ct, &m, 1e-3).unwrap();
        let got = plant.acceleration(&q, &qd, &cmd.u).unwrap();
        close(
            &format!("state {k}: qdd"),
            got.as_slice(),
            qdd.as_slice(),
            1e-5,
        );
    }
}

// ------------------------------------------------------------------------------------ chains

fn pinhole_jacobian(cam: &PinholeCamera, r: &Vector3<f64>) -> Matrix2x3<f64> {
    let x = |r: Vector3<f64>| cam.observe(&r, &Vector3::zeros()).1;
    let mut j = Matrix2x3::zeros();
    for k in 0..3 {
        let mut d = Vector3::zeros();
        d[k] = H;
        j.set_column(k, &((x(r + d) - x(r - d)) / (2.0 * H)));
    }
    j
}

/// The base-frame point at depth z that the camera sees at image point (u, v).
fn pinhole_back_project(cam: &PinholeCamera, u: f64, v: f64, z: f64) -> Vector3<f64> {
    let r = cam.rotation;
    let p = cam.position
        + (r.column(0) * ((u - cam.u0) / cam.alpha_x)
            + r.column(1) * ((v - cam.v0) / cam.alpha_y)
            + r.column(2))
            * z;
    let (zp, x, _) = cam.observe(&p, &Vector3::zeros());
    assert!((x - Vector2::new(u, v)).norm() < 1e-9 && (zp - z).abs() < 1e-12);
    p
}

/// The model's point positions (3m) at q.
fn points_at(
    chain: &avservo::models::robot::chain::SerialChain,
    points: &[avservo::models::camera::vision::FeaturePoint],
    q: &[f64],
) -> Vec<Vector3<f64>> {
    let mut kin = Kinematics::new(chain);
    kin.update(q);
    points
        .iter()
        .map(|p| kin.point(p.link, &p.offset))
        .collect()
}

/// The stacked image Jacobian `[L_i(x_i)/z_i J_p,i(q)]` (2m x n) of a model at the measured
/// image points x and depths z, each block by central differences (of the projection at the
/// back-projected point, and of the model's point positions).
fn stacked_jacobian(
    chain: &avservo::models::robot::chain::SerialChain,
    cam: &PinholeCamera,
    points: &[avservo::models::camera::vision::FeaturePoint],
    q: &[f64],
    x: &[f64],
    z: &[f64],
) -> DMatrix<f64> {
    let (n, m) = (q.len(), points.len());
    let mut jp = vec![DMatrix::zeros(3, n); m];
    for k in 0..n {
        let (mut qp, mut qm) = (q.to_vec(), q.to_vec());
        qp[k] += H;
        qm[k] -= H;
        let (a, b) = (points_at(chain, points, &qp), points_at(chain, points, &qm));
        for i in 0..m {
            jp[i].set_column(k, &((a[i] - b[i]) / (2.0 * H)));
        }
    }
    let mut j = DMatrix::zeros(2 * m, n);
    for i in 0..m {
        let l = pinhole_jacobian(
            cam,
            &pinhole_back_project(cam, x[2 * i], x[2 * i + 1], z[i]),
        );
        let block = DMatrix::from_column_slice(2, 3, l.as_slice()) * &jp[i];
        j.view_mut((2 * i, 0), (2, n)).copy_from(&block);
    }
    j
}

/// A state near the scenario's start and the true plant's measurement there, plus 2 px.
fn chain_state(sc: &ChainScenario, rng: &mut Rng) -> (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>) {
    let plant = sc.plant();
    let n = sc.q0.len();
    let q: Vec<f64> = sc.q0.iter().map(|v| v + rng.range(-0.1, 0.1)).collect();
    let qd: Vec<f64> = (0..n).map(|_| rng.range(-0.4, 0.4)).collect();
    let m = sc.points.len();
    let mut ws = plant.workspace();
    let (mut z, mut x, mut xdot) = (vec![0.0; m], vec![0.0; 2 * m], vec![0.0; 2 * m]);
    PlantModel::observe(&plant, &mut ws, &q, &qd, &mut z, &mut x, &mut xdot);
    for v in x.iter_mut() {
        *v += rng.range(-2.0, 2.0);
    }
    (q, qd, x, xdot)
}

#[test]
fn ibvs_on_chains_is_its_law_at_depths_off_the_truth() {
    for name in ["ur5-triangle", "puma560-two-points"] {
        let sc = preset(name).unwrap();
        let (chain, cam, points) = sc.nominal_model().unwrap();
        let nominal = ChainPlant {
            chain: chain.clone(),
            camera: cam.clone(),
            points: points.clone(),
        };
        let (n, m) = (chain.dof(), points.len());
        let true_z: Vec<f64> = points_at(&sc.robot, &sc.points, &sc.q0)
            .iter()
            .map(|r| sc.camera.depth(r))
            .collect();
        let mut shifted = sc.plant();
        shifted.camera.position += Vector3::new(0.05, -0.04, 0.1);
        let depths = [
            ChainDepth::Fixed(
                true_z
                    .iter()
                    .enumerate()
                    .map(|(i, z)| z * (0.7 + 0.1 * i as f64))
                    .collect(),
            ),
            ChainDepth::Nominal,
            ChainDepth::true_of(&shifted),
            ChainDepth::FixedInitial,
        ];
        let mut rng = Rng::new(33);
        let lambda: Vec<f64> = (0..2 * m).map(|r| 6.0 + r as f64).collect();
        for depth in depths {
            for pd in [false, true] {
                let mut cfg = ChainIbvsConfig::new(
                    chain.clone(),
                    cam.clone(),
                    points.clone(),
                    depth.clone(),
                    sc.trajectories(),
                );
                cfg.lambda = lambda.clone();
                if pd {
                    cfg.inner = ChainInnerLoop::pd_gravity_default(&chain, &sc.q0).unwrap();
                }
                let kd = match &cfg.inner {
                    ChainInnerLoop::ComputedTorque { kd, .. }
                    | ChainInnerLoop::PdGravity { kd } => kd.clone(),
                };
                let mut ibvs = ChainIbvs::new(cfg).unwrap();
                let mut cmd = Command::new(n, m, (0, 0, 0));
                let mut latched = vec![];
                let mut prev: Option<(f64, DVector<f64>)> = None;
                for step in 0..3 {
                    let t = 1.0 + 1e-3 * step as f64;
                    let (q, qd, x, xdot) = chain_state(&sc, &mut rng);
                    let label = format!("{name}, {depth:?}, PD {pd}, update {step}");
                    let nominal_z: Vec<f64> = points_at(&chain, &points, &q)
                        .iter()
                        .map(|r| cam.depth(r))
                        .collect();
                    if step == 0 {
                        latched = nominal_z.clone();
                    }
                    let z: Vec<f64> = match &depth {
                        ChainDepth::Fixed(z) => z.clone(),
                        ChainDepth::Nominal => nominal_z,
                        ChainDepth::Given {
                            chain,
                            camera,
                            points,
                        } => points_at(chain, points, &q)
                            .iter()
                            .map(|r| camera.depth(r))
                            .collect(),
                        ChainDepth::FixedInitial => latched.clone(),
                    };
                    let mut xdot_cmd = DVector::zeros(2 * m);
                    for (i, path) in sc.trajectories().iter().enumerate() {
                        let d = path.eval(t);
                        for k in 0..2 {
                            xdot_cmd[2 * i + k] =
                                d.xd[k] - lambda[2 * i + k] * (x[2 * i + k] - d.x[k]);
                        }
                    }
                    let j = stacked_jacobian(&chain, &cam, &points, &q, &x, &z);
                    let qd_cmd = j.clone().pseudo_inverse(1e-12).unwrap() * &xdot_cmd;
                    let meas = MultiMeasurement {
                        t,
                        q: &q,
                        qd: &qd,
                        x: &x,
                        xdot: &xdot,
                    };
                    ibvs.update(&meas, 1e-3, &mut cmd).unwrap();
                    let terms = ibvs.terms();
                    assert_eq!(terms.damping, 0.0, "{label}: away from singularities");
                    close(&format!("{label}: z"), &terms.z, &z, 1e-12);
                    close(&format!("{label}: z_hat"), &cmd.z_hat, &z, 1e-12);
                    close(
                        &format!("{label}: xdot_cmd"),
                        &terms.xdot_cmd,
                        xdot_cmd.as_slice(),
                        1e-12,
                    );
                    close(
                        &format!("{label}: qd_cmd"),
                        &terms.qd_cmd,
                        qd_cmd.as_slice(),
                        1e-6,
                    );
                    let e = &qd_cmd - DVector::from_column_slice(&qd);
                    let mut ws = nominal.workspace();
                    if pd {
                        let hold: Vec<f64> = (DVector::from_column_slice(&cmd.u) - &kd * &e)
                            .iter()
                            .copied()
                            .collect();
                        let zeros = vec![0.0; n];
                        let mut rest = vec![0.0; n];
                        nominal
                            .acceleration(&mut ws, &q, &zeros, &hold, &mut rest)
                            .unwrap();
                        let mut moved = vec![0.0; n];
                        nominal
                            .acceleration(&mut ws, &q, &zeros, &cmd.u, &mut moved)
                            .unwrap();
                        let scale = moved
                            .iter()
                            .zip(&rest)
                            .map(|(a, b)| (a - b).abs())
                            .fold(0.0, f64::max);
                        let worst = rest.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                        assert!(
                            worst < 1e-6 * scale,
                            "{label}: u - K_d e holds the arm: {rest:?}"
                        );
                    } else {
                        let ff = prev
                            .as_ref()
                            .map_or(DVector::zeros(n), |(t0, p)| (&qd_cmd - p) / (t - t0));
                        let want = ff + &kd * &e;
                        let mut qdd = vec![0.0; n];
                        nominal
                            .acceleration(&mut ws, &q, &qd, &cmd.u, &mut qdd)
                            .unwrap();
                        close(&format!("{label}: qdd"), &qdd, want.as_slice(), 1e-5);
                    }
                    prev = Some((t, qd_cmd));
                }
            }
        }
    }
}

#[test]
fn computed_torque_on_chains_is_its_law() {
    for name in ["ur5-triangle", "puma560-two-points"] {
        let sc = preset(name).unwrap();
        let plant = sc.plant();
        let (n, m) = (plant.chain.dof(), plant.points.len());
        let mut cfg = ChainComputedTorqueConfig::exact(&plant, sc.trajectories());
        cfg.kp = DMatrix::from_fn(2 * m, 2 * m, |i, k| {
            if i == k {
                80.0 + 5.0 * i as f64
            } else {
                1.0
            }
        });
        cfg.kv = DMatrix::from_fn(
            2 * m,
            2 * m,
            |i, k| if i == k { 15.0 + i as f64 } else { 0.0 },
        );
        cfg.k_null = 6.0;
        let (kp, kv) = (cfg.kp.clone(), cfg.kv.clone());
        let mut ct = ChainComputedTorque::new(cfg).unwrap();
        let mut cmd = Command::new(n, m, (0, 0, 0));
        let mut ws = plant.workspace();
        let mut image = |q: &[f64]| {
            let (mut z, mut x, mut xd) = (vec![0.0; m], vec![0.0; 2 * m], vec![0.0; 2 * m]);
            PlantModel::observe(
                &plant,
                &mut ws,
                q,
                &vec![0.0; q.len()],
                &mut z,
                &mut x,
                &mut xd,
            );
            DVector::from_vec(x)
        };
        let mut rng = Rng::new(34);
        for k in 0..5 {
            let t = rng.range(0.0, 10.0);
            let q: Vec<f64> = sc.q0.iter().map(|v| v + rng.range(-0.1, 0.1)).collect();
            let qd: Vec<f64> = (0..n).map(|_| rng.range(-0.4, 0.4)).collect();
            let mut j = DMatrix::zeros(2 * m, n);
            for c in 0..n {
                let (mut a, mut b) = (q.clone(), q.clone());
                a[c] += H;
                b[c] -= H;
                j.set_column(c, &((image(&a) - image(&b)) / (2.0 * H)));
            }
            let s = 1e-4;
            let along =
                |f: f64| -> Vec<f64> { q.iter().zip(&qd).map(|(a, b)| a + f * b).collect() };
            let jdot_qd = (image(&along(s)) - image(&q) * 2.0 + image(&along(-s))) / (s * s);
            let (z, x, xdot) = {
                let (mut z, mut x, mut xd) = (vec![0.0; m], vec![0.0; 2 * m], vec![0.0; 2 * m]);
                let mut w = plant.workspace();
                PlantModel::observe(&plant, &mut w, &q, &qd, &mut z, &mut x, &mut xd);
                (z, x, xd)
            };
            let _ = z;
            let (mut ev, mut ep, mut xdd) = (
                DVector::zeros(2 * m),
                DVector::zeros(2 * m),
                DVector::zeros(2 * m),
            );
            for (i, path) in sc.trajectories().iter().enumerate() {
                let d = path.eval(t);
                for c in 0..2 {
                    ev[2 * i + c] = xdot[2 * i + c] - d.xd[c];
                    ep[2 * i + c] = x[2 * i + c] - d.x[c];
                    xdd[2 * i + c] = d.xdd[c];
                }
            }
            let xdd_cmd = xdd - &kv * ev - &kp * ep;
            let jp = j.clone().pseudo_inverse(1e-12).unwrap();
            let qdv = DVector::from_column_slice(&qd);
            let qdd = &jp * (xdd_cmd - jdot_qd) - (DMatrix::identity(n, n) - &jp * &j) * &qdv * 6.0;
            let meas = MultiMeasurement {
                t,
                q: &q,
                qd: &qd,
                x: &x,
                xdot: &xdot,
            };
            ct.update(&meas, 1e-3, &mut cmd).unwrap();
            let mut got = vec![0.0; n];
            let mut w = plant.workspace();
            plant
                .acceleration(&mut w, &q, &qd, &cmd.u, &mut got)
                .unwrap();
            close(
                &format!("{name}, state {k}: qdd"),
                &got,
                qdd.as_slice(),
                1e-5,
            );
        }
    }
}
