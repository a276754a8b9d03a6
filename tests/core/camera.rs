//! The camera and the parameterisations of Property 4 (rust/models/camera/paper.rs, Arm3Kinematics)
//! against finite differences and against the true geometry.

use avservo::models::camera::paper::{self, Camera, ThetaK, ThetaZ};
use avservo::models::robot::{Arm3, Arm3Kinematics};
use nalgebra::{Matrix2x3, Vector2, Vector3};

use crate::common::numeric::{d8, Rng};

/// Random kinematic parameters: scale x length in [100, 900] px m, lengths in [0.1, 1] m.
fn random_theta_k(rng: &mut Rng) -> ThetaK {
    ThetaK::from_fn(|i, _| {
        if i < 4 {
            rng.range(100.0, 900.0)
        } else {
            rng.range(0.1, 1.0)
        }
    })
}

const H: f64 = 0.01;

/// The paper's arm and camera, and random pairs (unequal scale factors, any camera height,
/// the camera far enough that the depth stays positive).
fn setups() -> Vec<(String, Arm3, Camera)> {
    let mut rng = Rng::new(0xCA11);
    let mut v = vec![(
        "paper".to_string(),
        Arm3::paper(),
        Camera {
            distance: 2.0,
            height: 0.5,
            alpha_x: 1000.0,
            alpha_y: 1000.0,
        },
    )];
    for i in 0..3 {
        let mut arm = Arm3::paper();
        arm.link_lengths = [
            rng.range(0.1, 1.0),
            rng.range(0.2, 1.0),
            rng.range(0.2, 1.0),
        ];
        let reach = arm.link_lengths[1] + arm.link_lengths[2];
        let cam = Camera {
            distance: reach + rng.range(0.3, 2.0),
            height: rng.range(-0.5, 1.5),
            alpha_x: rng.range(500.0, 1500.0),
            alpha_y: rng.range(500.0, 1500.0),
        };
        v.push((format!("random #{i}"), arm, cam));
    }
    v
}

fn truth(arm: &Arm3, cam: &Camera) -> (ThetaK, ThetaZ) {
    let [_, l2, l3] = arm.link_lengths;
    (cam.theta_k(l2, l3), cam.theta_z(l2, l3))
}

// ---------------------------------------------------------------------------------------------

/// The parameter vectors in the spec's order.
#[test]
fn parameter_vectors_in_spec_order() {
    let cam = Camera {
        distance: 2.5,
        height: 0.3,
        alpha_x: 900.0,
        alpha_y: 1100.0,
    };
    let tk = cam.theta_k(0.4, 0.7);
    let expected = [
        900.0 * 0.4,
        900.0 * 0.7,
        1100.0 * 0.4,
        1100.0 * 0.7,
        0.4,
        0.7,
    ];
    for i in 0..6 {
        assert_eq!(tk[i], expected[i], "theta_k[{i}]");
    }
    assert_eq!(cam.theta_z(0.4, 0.7), ThetaZ::new(2.5, 0.4, 0.7));
}

/// Projection and depth by the spec's formulas, and the paper's initial image point.
#[test]
fn projection_matches_spec() {
    let cam = Camera {
        distance: 2.0,
        height: 0.5,
        alpha_x: 1000.0,
        alpha_y: 1000.0,
    };
    let r = Vector3::new(0.3, -0.2, 0.9);
    let z = 2.0 - 0.3;
    assert_eq!(cam.depth(&r), z);
    let x = cam.project(&r);
    assert!((x - Vector2::new(1000.0 * -0.2 / z, 1000.0 * (0.5 - 0.9) / z)).amax() < 1e-12);
    // The spec's q(0) = [0.3, -0.6, 0.6]: about (239.09, 250.26), 40.9 px from x_d(0) = (280, 250).
    let x0 = cam.project(&Arm3::paper().forward_kinematics(&Vector3::new(0.3, -0.6, 0.6)));
    assert!(
        (x0 - Vector2::new(239.09, 250.26)).amax() < 0.01,
        "x(0) = {x0:?}"
    );
    assert!(((x0 - Vector2::new(280.0, 250.0)).norm() - 40.9).abs() < 0.05);
}

/// Eq. (4): image_velocity is the time derivative of project(forward_kinematics(q(t))) along
/// a smooth joint path.
#[test]
fn image_velocity_matches_finite_difference_along_path() {
    let mut rng = Rng::new(1);
    for (name, arm, cam) in setups() {
        for _ in 0..20 {
            let q0 = rng.vec3(-0.8, 0.8);
            let amp = rng.vec3(-0.6, 0.6);
            let w = rng.vec3(0.5, 2.0);
            let path = |t: f64| q0 + amp.component_mul(&Vector3::from_fn(|i, _| (w[i] * t).sin()));
            let path_dot =
                |t: f64| amp.component_mul(&Vector3::from_fn(|i, _| w[i] * (w[i] * t).cos()));
            for k in 0..10 {
                let t = 0.3 * k as f64;
                let q = path(t);
                let r = arm.forward_kinematics(&q);
                assert!(cam.depth(&r) > 0.1);
                let rdot = arm.jacobian(&q) * path_dot(t);
                let xdot = cam.image_velocity(&r, &rdot);
                let fd = d8(|s| cam.project(&arm.forward_kinematics(&path(t + s))), H);
                let scale = xdot.norm().max(cam.alpha_x.max(cam.alpha_y) * 1e-3);
                assert!(
                    (xdot - fd).norm() < 1e-9 * scale,
                    "{name}: xdot = {xdot:?}, FD {fd:?}"
                );
            }
        }
    }
}

/// Eq. (6): Y_z(q) theta_z = z with the true theta_z.
#[test]
fn depth_regressor_times_theta_z_is_depth() {
    let mut rng = Rng::new(2);
    for (name, arm, cam) in setups() {
        let (_, tz) = truth(&arm, &cam);
        for _ in 0..1000 {
            let q = rng.vec3(-3.2, 3.2);
            let kin = Arm3Kinematics::new(&q, &Vector3::zeros());
            let z = cam.depth(&arm.forward_kinematics(&q));
            let zy = (paper::depth_regressor(&kin) * tz)[0];
            assert!(
                (z - zy).abs() < 1e-14 * cam.distance,
                "{name}: z = {z}, Y_z theta_z = {zy}"
            );
        }
    }
}

/// Property 4, eqs. (5)-(7): Y_k(q, qd, x) theta_k = J(q) qd = z xdot with the true theta_k,
/// x the true image point and xdot its true velocity.
#[test]
fn kinematic_regressor_times_theta_k_is_z_xdot() {
    let mut rng = Rng::new(3);
    for (name, arm, cam) in setups() {
        let (tk, _) = truth(&arm, &cam);
        for _ in 0..1000 {
            let q = rng.vec3(-1.2, 1.2);
            let qd = rng.vec3(-3.0, 3.0);
            let r = arm.forward_kinematics(&q);
            let z = cam.depth(&r);
            assert!(z > 0.0);
            let x = cam.project(&r);
            let xdot = cam.image_velocity(&r, &(arm.jacobian(&q) * qd));
            let kin = Arm3Kinematics::new(&q, &qd);
            let yk = paper::kinematic_regressor(&kin, &qd, &x) * tk;
            let zx = xdot * z;
            assert!(
                (yk - zx).norm() < 1e-12 * (zx.norm() + cam.alpha_x),
                "{name}: Y_k theta_k = {yk:?}, z xdot = {zx:?}"
            );
            // And the true Jacobian's structure: jhat with the true theta_k is J(q) = L(x) J_m(q).
            let j = paper::jhat(&kin, &x, &tk);
            assert!((j * qd - zx).norm() < 1e-12 * (zx.norm() + cam.alpha_x));
        }
    }
}

/// Eq. (8): Jhat(q, x, theta_k) qd = Y_k(q, qd, x) theta_k for arbitrary theta_k and x.
#[test]
fn jhat_times_qd_is_regressor_times_theta() {
    let mut rng = Rng::new(4);
    for _ in 0..2000 {
        let q = rng.vec3(-3.2, 3.2);
        let qd = rng.vec3(-3.0, 3.0);
        let x = rng.vec2(-500.0, 500.0);
        let th = random_theta_k(&mut rng);
        let kin = Arm3Kinematics::new(&q, &qd);
        let a = paper::jhat(&kin, &x, &th) * qd;
        let b = paper::kinematic_regressor(&kin, &qd, &x) * th;
        assert!(
            (a - b).norm() <= 1e-12 * (a.norm() + 1.0),
            "Jhat qd = {a:?}, Y_k theta = {b:?}"
        );
        // Jhat depends on q only (not on qd): built with another qd it is the same matrix.
        let kin2 = Arm3Kinematics::new(&q, &rng.vec3(-3.0, 3.0));
        assert_eq!(paper::jhat(&kin2, &x, &th), paper::jhat(&kin, &x, &th));
    }
}

/// jhat_dot is the time derivative of Jhat along (q + qd t, x + xdot t, theta + theta_dot t).
#[test]
fn jhat_dot_matches_finite_difference() {
    let mut rng = Rng::new(5);
    for _ in 0..500 {
        let q = rng.vec3(-3.2, 3.2);
        let qd = rng.vec3(-2.0, 2.0);
        let x = rng.vec2(-500.0, 500.0);
        let xdot = rng.vec2(-300.0, 300.0);
        let th = random_theta_k(&mut rng);
        let thd = ThetaK::from_fn(|i, _| {
            if i < 4 {
                rng.range(-50.0, 50.0)
            } else {
                rng.range(-0.5, 0.5)
            }
        });
        let kin = Arm3Kinematics::new(&q, &qd);
        let jd = paper::jhat_dot(&kin, &x, &xdot, &th, &thd);
        let fd: Matrix2x3<f64> = d8(
            |t| {
                let k = Arm3Kinematics::new(&(q + qd * t), &qd);
                paper::jhat(&k, &(x + xdot * t), &(th + thd * t))
            },
            H,
        );
        let scale = paper::jhat(&kin, &x, &th).amax() * (1.0 + qd.amax()) + jd.amax();
        assert!((jd - fd).amax() < 1e-10 * scale, "jhat_dot = {jd}, FD {fd}");
    }
}

/// Arm3Kinematics: e_j by the spec's formulas, W_j = d e_j / dq (FD), and Wdot_j = d W_j / dt
/// along qd (FD).
#[test]
fn arm_kinematics_derivatives_match_finite_differences() {
    let mut rng = Rng::new(6);
    for _ in 0..500 {
        let q = rng.vec3(-3.2, 3.2);
        let qd = rng.vec3(-3.0, 3.0);
        let k = Arm3Kinematics::new(&q, &qd);
        let (s1, c1) = q[0].sin_cos();
        let (s2, c2) = q[1].sin_cos();
        let (s23, c23) = (q[1] + q[2]).sin_cos();
        assert!((k.e2 - Vector3::new(c1 * c2, s1 * c2, s2)).amax() < 1e-15);
        assert!((k.e3 - Vector3::new(c1 * c23, s1 * c23, s23)).amax() < 1e-15);
        for col in 0..3 {
            let ej = Vector3::ith(col, 1.0);
            let f2 = d8(|t| Arm3Kinematics::new(&(q + ej * t), &qd).e2, H);
            let f3 = d8(|t| Arm3Kinematics::new(&(q + ej * t), &qd).e3, H);
            assert!((k.w2.column(col) - f2).amax() < 1e-12, "W2 column {col}");
            assert!((k.w3.column(col) - f3).amax() < 1e-12, "W3 column {col}");
        }
        let f2 = d8(|t| Arm3Kinematics::new(&(q + qd * t), &qd).w2, H);
        let f3 = d8(|t| Arm3Kinematics::new(&(q + qd * t), &qd).w3, H);
        let scale = qd.amax();
        assert!(
            (k.w2_dot - f2).amax() < 1e-11 * scale,
            "w2_dot = {}, FD {f2}",
            k.w2_dot
        );
        assert!(
            (k.w3_dot - f3).amax() < 1e-11 * scale,
            "w3_dot = {}, FD {f3}",
            k.w3_dot
        );
    }
}

/// depth_regressor_dot is the time derivative of Y_z(q(t)) along qd.
#[test]
fn depth_regressor_dot_matches_finite_difference() {
    let mut rng = Rng::new(7);
    for _ in 0..1000 {
        let q = rng.vec3(-3.2, 3.2);
        let qd = rng.vec3(-3.0, 3.0);
        let k = Arm3Kinematics::new(&q, &qd);
        let yd = paper::depth_regressor_dot(&k, &qd);
        let fd = d8(
            |t| paper::depth_regressor(&Arm3Kinematics::new(&(q + qd * t), &qd)),
            H,
        );
        assert!(
            (yd - fd).amax() < 1e-11 * qd.amax(),
            "Y_z dot = {yd}, FD {fd}"
        );
    }
}

/// The range of Y_z's entries over q that the bound check relies on.
#[test]
fn depth_regressor_range_holds() {
    let mut rng = Rng::new(8);
    for _ in 0..5000 {
        let q = rng.vec3(-3.2, 3.2);
        let y = paper::depth_regressor(&Arm3Kinematics::new(&q, &Vector3::zeros()));
        for (i, (lo, hi)) in paper::DEPTH_REGRESSOR_RANGE.iter().enumerate() {
            assert!(
                y[i] >= *lo && y[i] <= *hi,
                "Y_z[{i}] = {} outside [{lo}, {hi}]",
                y[i]
            );
        }
    }
}

/// Camera::validate names the offending field.
#[test]
fn camera_validate_names_field() {
    let good = Camera {
        distance: 2.0,
        height: 0.5,
        alpha_x: 1000.0,
        alpha_y: 1000.0,
    };
    assert!(good.validate("camera").is_ok());
    let cases: [(&str, Camera); 5] = [
        (
            "camera.distance",
            Camera {
                distance: 0.0,
                ..good.clone()
            },
        ),
        (
            "camera.distance",
            Camera {
                distance: -1.0,
                ..good.clone()
            },
        ),
        (
            "camera.height",
            Camera {
                height: f64::NAN,
                ..good.clone()
            },
        ),
        (
            "camera.alpha_x",
            Camera {
                alpha_x: 0.0,
                ..good.clone()
            },
        ),
        (
            "camera.alpha_y",
            Camera {
                alpha_y: f64::INFINITY,
                ..good.clone()
            },
        ),
    ];
    for (field, cam) in cases {
        match cam.validate("camera") {
            Err(avservo::Error::Config { field: f, .. }) => assert_eq!(f, field),
            other => panic!("{field}: expected a config error, got {other:?}"),
        }
    }
}
