//! The automatic parameterisations of Property 4 for generic chains, cameras and points
//! (rust/models/camera/vision/): the identities `z_i = y_z0 + Y_z theta_z`, `z_i xdot_i = y_k0 +
//! Y_k theta_k`, `Jhat qd = y_k0 + Y_k theta_k`, the exact derivatives of z_hat and Jhat against
//! finite differences, and the paper's arm as a chain against the hand-derived paper regressors.

use avservo::models::camera::paper::{self, Camera};
use avservo::models::camera::vision::{
    FeaturePoint, PinholeCamera, Quantity, VisionEval, VisionModel,
};
use avservo::models::robot::chain::{presets, Kinematics, SerialChain};
use avservo::models::robot::Arm3Kinematics;
use nalgebra::{DMatrix, DVector, Matrix3, Vector2, Vector3};

use crate::common::numeric::{d8, Rng};

fn names(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| s.to_string()).collect()
}

/// What the true camera sees of every point at (q, qd): (z, x, xdot).
fn observe(
    chain: &SerialChain,
    cam: &PinholeCamera,
    pts: &[FeaturePoint],
    q: &[f64],
    qd: &[f64],
) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let mut kin = Kinematics::new(chain);
    kin.update(q);
    let (mut z, mut x, mut xd) = (vec![], vec![], vec![]);
    for p in pts {
        let r = kin.point(p.link, &p.offset);
        let mut jac = vec![0.0; 3 * chain.dof()];
        kin.point_jacobian(p.link, &p.offset, &mut jac);
        let mut rdot = Vector3::zeros();
        for j in 0..chain.dof() {
            rdot += Vector3::new(jac[3 * j], jac[3 * j + 1], jac[3 * j + 2]) * qd[j];
        }
        let (zi, xi, xdi) = cam.observe(&r, &rdot);
        z.push(zi);
        x.extend_from_slice(xi.as_slice());
        xd.extend_from_slice(xdi.as_slice());
    }
    (z, x, xd)
}

/// A camera about 1.6 m from point `p` (at q0), looking at it.
fn camera_watching(chain: &SerialChain, q0: &[f64], p: &FeaturePoint) -> PinholeCamera {
    let mut kin = Kinematics::new(chain);
    kin.update(q0);
    let target = kin.point(p.link, &p.offset);
    PinholeCamera::look_at(
        target + Vector3::new(1.3, 0.6, 0.7),
        target,
        Vector3::z(),
        [800.0, 760.0],
        [320.0, 240.0],
    )
    .unwrap()
}

/// Evaluates `vm` at `kin` (updated at q), qd and the image (x, xdot), with the depth
/// parameters `tz`, the kinematic estimate `th_k` and zero estimate rates.
#[allow(clippy::too_many_arguments)]
fn evaluate_at(
    vm: &VisionModel,
    kin: &Kinematics,
    qd: &[f64],
    x: &[f64],
    xd: &[f64],
    tz: &[f64],
    th_k: &[f64],
    ev: &mut VisionEval,
) {
    let (zero_k, zero_z) = (vec![0.0; th_k.len()], vec![0.0; tz.len()]);
    vm.evaluate(kin, qd, x, xd, tz, th_k, &zero_z, &zero_k, ev);
}

/// Row by row: `z xdot = y_k0 + Y_k theta_k` at the true `tk`, and `Jhat qd = y_k0 + Y_k
/// th_k` at the estimate the evaluation used.
fn assert_velocity_identities(
    label: &str,
    ev: &VisionEval,
    qd: &[f64],
    z: &[f64],
    xd: &[f64],
    tk: &DVector<f64>,
    th_k: &[f64],
) {
    let zxd = &ev.y_k0 + &ev.y_k * tk;
    let jq_hat = &ev.jhat * DVector::from_column_slice(qd);
    let yk_hat = &ev.y_k0 + &ev.y_k * DVector::from_column_slice(th_k);
    for r in 0..2 * z.len() {
        let truth = z[r / 2] * xd[r];
        assert!(
            (zxd[r] - truth).abs() < 1e-10 * (1.0 + truth.abs()),
            "{label}: z xdot row {r}: {} vs {truth}",
            zxd[r]
        );
        assert!(
            (jq_hat[r] - yk_hat[r]).abs() < 1e-10 * (1.0 + yk_hat[r].abs()),
            "{label}: Jhat qd row {r}"
        );
    }
}

/// (label, chain, camera, points, uncertain names, reference configuration).
type Setup = (
    String,
    SerialChain,
    PinholeCamera,
    Vec<FeaturePoint>,
    Vec<String>,
    Vec<f64>,
);

/// Setups: UR5 and PUMA 560 with three points, cameras looking at them, and the uncertain sets
/// to test (including the camera rotation, which makes the products trilinear).
fn setups() -> Vec<Setup> {
    let mut out = vec![];
    // the UR5 also mounted on a tilted base: the planes in which its links stay are then not
    // the coordinate planes, and the terms that vanish do so to rounding, not exactly
    let tilted = {
        let (mut chain, flange) = presets::ur5();
        let tilt = nalgebra::UnitQuaternion::from_euler_angles(0.3, -0.2, 0.1);
        chain.joints[0].origin.rotation = tilt * chain.joints[0].origin.rotation;
        (chain, flange)
    };
    for (label, (chain, flange)) in [
        ("ur5", presets::ur5()),
        ("puma560", presets::puma560()),
        ("ur5 tilted", tilted),
    ] {
        let q0 = vec![0.3, -0.9, 1.2, -0.8, 0.7, 0.2];
        let tip = flange.translation.vector;
        let pts = vec![
            FeaturePoint {
                link: 5,
                offset: tip + Vector3::new(0.0, 0.0, 0.03),
            },
            FeaturePoint {
                link: 5,
                offset: tip + Vector3::new(0.06, 0.0, 0.03),
            },
            FeaturePoint {
                link: 3,
                offset: Vector3::new(0.02, 0.05, -0.01),
            },
        ];
        let cam = camera_watching(&chain, &q0, &pts[0]);
        for set in [
            names(&[
                "link_translations",
                "point_offsets",
                "camera_position",
                "intrinsics",
            ]),
            names(&[
                "link_translations",
                "camera_rotation",
                "camera_position",
                "scale_factors",
            ]),
            names(&["point_offsets", "principal_point"]),
            names(&["camera_rotation"]),
            names(&[]),
        ] {
            out.push((
                format!("{label} {set:?}"),
                chain.clone(),
                cam.clone(),
                pts.clone(),
                set,
                q0.clone(),
            ));
        }
        // Cameras whose rotation has exact zeros and repeated entries, some entries uncertain
        // (the others known): a factor of a known zero entry is dropped, and where two known
        // entries of a row are equal (R_00 = R_02, 45 degrees about y) the u0 factor of the
        // row merges with its alpha_x factor.
        let (c, s) = (
            std::f64::consts::FRAC_1_SQRT_2,
            std::f64::consts::FRAC_1_SQRT_2,
        );
        for (rotation, set) in [
            (
                Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.8, -0.6, 0.0, 0.6, 0.8),
                names(&["camera.R00", "alpha_x", "link_translations"]),
            ),
            (
                Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c),
                names(&["camera.R11", "camera.R21", "point_offsets"]),
            ),
        ] {
            let mut kin = Kinematics::new(&chain);
            kin.update(&q0);
            let target = kin.point(pts[0].link, &pts[0].offset);
            let cam = PinholeCamera {
                position: target - rotation.column(2) * 1.6,
                rotation,
                ..cam.clone()
            };
            cam.validate("camera").unwrap();
            out.push((
                format!("{label} {set:?} rotation {rotation:?}"),
                chain.clone(),
                cam,
                pts.clone(),
                set,
                q0.clone(),
            ));
        }
    }
    out
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / (1.0 + b.abs())
}

/// The parameterisation of a setup and its true `(theta_z, theta_k)`.
fn model_of(
    chain: &SerialChain,
    cam: &PinholeCamera,
    pts: &[FeaturePoint],
    unc: &[String],
) -> (VisionModel, DVector<f64>, DVector<f64>) {
    let qs = Quantity::parse(unc, chain, pts, "uncertain").unwrap();
    let vm = VisionModel::build(chain, cam, pts, &qs).unwrap();
    let (tz, tk) = vm.values(chain, cam, pts);
    (vm, tz, tk)
}

/// A random state: q within 0.3 rad of q0, qd within 1 rad/s.
fn random_state(rng: &mut Rng, q0: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let q: Vec<f64> = q0.iter().map(|v| v + rng.range(-0.3, 0.3)).collect();
    let qd: Vec<f64> = (0..q0.len()).map(|_| rng.range(-1.0, 1.0)).collect();
    (q, qd)
}

#[test]
fn regressors_reproduce_depth_and_image_velocity() {
    let mut rng = Rng::new(0x51DE);
    for (label, chain, cam, pts, unc, q0) in setups() {
        let (vm, tz, tk) = model_of(&chain, &cam, &pts, &unc);
        let mut ev = vm.workspace();
        let mut kin = Kinematics::new(&chain);
        for _ in 0..10 {
            let (q, qd) = random_state(&mut rng, &q0);
            let (z, x, xd) = observe(&chain, &cam, &pts, &q, &qd);
            kin.update(&q);
            // any estimate: Jhat qd must equal y_k0 + Y_k theta_k_hat
            let th_k: Vec<f64> = tk.iter().map(|v| v * rng.range(0.5, 1.5)).collect();
            evaluate_at(&vm, &kin, &qd, &x, &xd, tz.as_slice(), &th_k, &mut ev);
            for (i, zi) in z.iter().enumerate() {
                let zz = ev.y_z0[i] + (ev.y_z.row(i) * &tz)[0];
                assert!(
                    rel(zz, *zi) < 1e-13,
                    "{label}: depth of point {i}: {zz} vs {zi}"
                );
                assert!(rel(ev.z_hat[i], *zi) < 1e-13, "{label}: z_hat at the truth");
            }
            assert_velocity_identities(&label, &ev, &qd, &z, &xd, &tk, &th_k);
        }
    }
}

#[test]
fn derivatives_of_z_hat_and_jhat_match_finite_differences() {
    let mut rng = Rng::new(0xD1FF);
    for (label, chain, cam, pts, unc, q0) in setups() {
        let (vm, tz, tk) = model_of(&chain, &cam, &pts, &unc);
        let qd: Vec<f64> = (0..6).map(|_| rng.range(-1.0, 1.0)).collect();
        let qdd: Vec<f64> = (0..6).map(|_| rng.range(-1.0, 1.0)).collect();
        let rk: Vec<f64> = tk.iter().map(|v| v * rng.range(-0.3, 0.3)).collect();
        let rz: Vec<f64> = tz.iter().map(|v| v * rng.range(-0.3, 0.3)).collect();
        let th_k0: Vec<f64> = tk.iter().map(|v| v * rng.range(0.7, 1.3)).collect();
        let th_z0: Vec<f64> = tz.iter().map(|v| v * rng.range(0.9, 1.1)).collect();
        // along q(t) = q0 + t qd + t^2/2 qdd, theta(t) = theta0 + t rate; x(t) seen by the camera
        let at = |t: f64| -> (DMatrix<f64>, DVector<f64>) {
            let q: Vec<f64> = (0..6)
                .map(|j| q0[j] + t * qd[j] + 0.5 * t * t * qdd[j])
                .collect();
            let v: Vec<f64> = (0..6).map(|j| qd[j] + t * qdd[j]).collect();
            let (_, x, xd) = observe(&chain, &cam, &pts, &q, &v);
            let mut kin = Kinematics::new(&chain);
            kin.update(&q);
            let thk: Vec<f64> = (0..tk.len()).map(|i| th_k0[i] + t * rk[i]).collect();
            let thz: Vec<f64> = (0..tz.len()).map(|i| th_z0[i] + t * rz[i]).collect();
            let mut ev = vm.workspace();
            vm.evaluate(&kin, &v, &x, &xd, &thz, &thk, &rz, &rk, &mut ev);
            (ev.jhat.clone(), ev.z_hat.clone())
        };
        let mut kin = Kinematics::new(&chain);
        kin.update(&q0);
        let (_, x, xd) = observe(&chain, &cam, &pts, &q0, &qd);
        let mut ev = vm.workspace();
        vm.evaluate(&kin, &qd, &x, &xd, &th_z0, &th_k0, &rz, &rk, &mut ev);
        let h = 1e-3;
        let jd_fd = d8(|t| at(t).0, h);
        let zd_fd = d8(|t| at(t).1, h);
        let scale = 1.0 + ev.jhat_dot.amax();
        let err = (&ev.jhat_dot - &jd_fd).amax() / scale;
        assert!(
            err < 1e-9,
            "{label}: Jhat_dot vs finite difference: relative error {err:.2e}"
        );
        let zerr = (&ev.z_hat_dot - &zd_fd).amax();
        assert!(
            zerr < 1e-10,
            "{label}: z_hat_dot vs finite difference: {zerr:.2e}"
        );
    }
}

#[test]
fn paper_arm_as_a_chain_has_the_papers_regressors() {
    // The paper's parameterisation (rust/models/camera/paper.rs): theta_z = [d, l2, l3],
    // theta_k = [ax l2, ax l3, ay l2, ay l3, l2, l3]. The generic builder must find the same
    // products, and the same regressor columns for them.
    let (chain, flange) = presets::paper_arm();
    let pts = [FeaturePoint {
        link: 2,
        offset: flange.translation.vector,
    }];
    let cam = PinholeCamera {
        rotation: nalgebra::Matrix3::from_columns(&[Vector3::y(), -Vector3::z(), -Vector3::x()]),
        position: Vector3::new(2.0, 0.0, 0.5),
        alpha_x: 1000.0,
        alpha_y: 900.0,
        u0: 0.0,
        v0: 0.0,
    };
    let paper_cam = Camera {
        distance: 2.0,
        height: 0.5,
        alpha_x: 1000.0,
        alpha_y: 900.0,
    };
    let qs = Quantity::parse(
        &names(&["joint3.x", "point0.x", "camera.x", "alpha_x", "alpha_y"]),
        &chain,
        &pts,
        "u",
    )
    .unwrap();
    let vm = VisionModel::build(&chain, &cam, &pts, &qs).unwrap();
    let zmap = ["camera.x", "joint3.x", "point0.x"];
    let kmap = [
        "alpha_x*joint3.x",
        "alpha_x*point0.x",
        "alpha_y*joint3.x",
        "alpha_y*point0.x",
        "joint3.x",
        "point0.x",
    ];
    let col = |names: &[String], want: &str| {
        names
            .iter()
            .position(|n| {
                let mut a: Vec<&str> = n.split('*').collect();
                let mut b: Vec<&str> = want.split('*').collect();
                a.sort();
                b.sort();
                a == b
            })
            .unwrap_or_else(|| panic!("{want} missing from {names:?}"))
    };
    assert_eq!(vm.n_theta_z(), 3, "{:?}", vm.theta_z_names());
    assert_eq!(vm.n_theta_k(), 6, "{:?}", vm.theta_k_names());
    let mut rng = Rng::new(0xA23);
    let mut ev = vm.workspace();
    let mut kin = Kinematics::new(&chain);
    for _ in 0..20 {
        let q = [
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
        ];
        let qd = [
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
        ];
        kin.update(&q);
        let k = Arm3Kinematics::new(&Vector3::from(q), &Vector3::from(qd));
        let x = Vector2::new(rng.range(-300.0, 300.0), rng.range(-300.0, 300.0));
        let (tz, tk) = vm.values(&chain, &cam, &pts);
        vm.evaluate(
            &kin,
            &qd,
            x.as_slice(),
            &[0.0, 0.0],
            tz.as_slice(),
            tk.as_slice(),
            &[0.0; 3],
            &[0.0; 6],
            &mut ev,
        );
        let yz = paper::depth_regressor(&k);
        let yk = paper::kinematic_regressor(&k, &Vector3::from(qd), &x);
        for (i, n) in zmap.iter().enumerate() {
            let c = col(vm.theta_z_names(), n);
            assert!((ev.y_z[(0, c)] - yz[i]).abs() < 1e-14, "Y_z column {n}");
        }
        for (i, n) in kmap.iter().enumerate() {
            let c = col(vm.theta_k_names(), n);
            for r in 0..2 {
                assert!(
                    (ev.y_k[(r, c)] - yk[(r, i)]).abs() < 1e-12,
                    "Y_k row {r} column {n}: {} vs {}",
                    ev.y_k[(r, c)],
                    yk[(r, i)]
                );
            }
        }
        assert_eq!(ev.y_z0[0], 0.0);
        assert!(
            ev.y_k0.amax() < 1e-15,
            "nothing is known in the paper's rows"
        );
        let _ = paper_cam.depth(&Vector3::zeros());
    }
}

#[test]
fn bad_names_and_points_are_config_errors() {
    let (chain, _) = presets::ur5();
    let pts = [FeaturePoint {
        link: 5,
        offset: Vector3::new(0.0, 0.0, 0.1),
    }];
    let e = Quantity::parse(&names(&["elbow.w"]), &chain, &pts, "uncertain").unwrap_err();
    assert!(
        e.to_string().contains("uncertain") && e.to_string().contains("elbow.w"),
        "{e}"
    );
    let cam = PinholeCamera::look_at(
        Vector3::new(2.0, 0.0, 1.0),
        Vector3::zeros(),
        Vector3::z(),
        [800.0, 800.0],
        [0.0, 0.0],
    )
    .unwrap();
    let far = [FeaturePoint {
        link: 6,
        offset: Vector3::zeros(),
    }];
    let e = VisionModel::build(&chain, &cam, &far, &[]).unwrap_err();
    assert!(e.to_string().contains("points[0].link"), "{e}");
    let mut skew = cam.clone();
    skew.rotation[(0, 0)] += 0.1;
    assert!(skew
        .validate("camera")
        .unwrap_err()
        .to_string()
        .contains("camera.rotation"));
}

/// The identities with a plant that differs from the nominal model in every uncertain
/// quantity (theta from the plant), for fully random estimates theta_k_hat, and points on
/// links 0, 1, 3 and 5 (constant robot vectors on the first link): every grouped term of the
/// regressors and every effective camera vector of Jhat is exercised.
#[test]
fn regressors_hold_for_a_perturbed_plant_and_any_estimate() {
    use nalgebra::Rotation3;
    let mut rng = Rng::new(17);
    for (label, (chain, flange)) in [("ur5", presets::ur5()), ("puma560", presets::puma560())] {
        let q0 = vec![0.3, -0.9, 1.2, -0.8, 0.7, 0.2];
        let tip = flange.translation.vector;
        let pts = vec![
            FeaturePoint {
                link: 5,
                offset: tip + Vector3::new(0.01, 0.02, 0.03),
            },
            FeaturePoint {
                link: 0,
                offset: Vector3::new(0.03, 0.04, 0.2),
            },
            FeaturePoint {
                link: 1,
                offset: Vector3::new(0.1, 0.05, 0.07),
            },
            FeaturePoint {
                link: 3,
                offset: Vector3::new(0.02, 0.05, -0.01),
            },
        ];
        let cam = camera_watching(&chain, &q0, &pts[0]);
        let mut kin = Kinematics::new(&chain);
        for set in [
            names(&[
                "link_translations",
                "point_offsets",
                "camera_position",
                "camera_rotation",
                "intrinsics",
            ]),
            names(&[
                "link_translations",
                "point_offsets",
                "camera_position",
                "intrinsics",
            ]),
            names(&["point_offsets", "principal_point"]),
        ] {
            let qs = Quantity::parse(&set, &chain, &pts, "uncertain").unwrap();
            let vm = VisionModel::build(&chain, &cam, &pts, &qs).unwrap();
            // the plant: every uncertain quantity moved
            let (mut pc, mut ppts, mut pcam) = (chain.clone(), pts.clone(), cam.clone());
            let mut rotate = false;
            for q in &qs {
                match *q {
                    Quantity::Translation { joint, axis } => {
                        pc.joints[joint].origin.translation.vector[axis] += rng.range(-0.05, 0.05)
                    }
                    Quantity::Offset { point, axis } => {
                        ppts[point].offset[axis] += rng.range(-0.05, 0.05)
                    }
                    Quantity::CameraPosition(a) => pcam.position[a] += rng.range(-0.1, 0.1),
                    Quantity::AlphaX => pcam.alpha_x *= 1.1,
                    Quantity::AlphaY => pcam.alpha_y *= 0.9,
                    Quantity::U0 => pcam.u0 += 13.0,
                    Quantity::V0 => pcam.v0 -= 7.0,
                    Quantity::CameraRotation(..) => rotate = true,
                }
            }
            if rotate {
                pcam.rotation =
                    Rotation3::new(Vector3::new(0.05, -0.03, 0.04)).into_inner() * pcam.rotation;
            }
            let (tz, tk) = vm.values(&pc, &pcam, &ppts);
            let mut ev = vm.workspace();
            for _ in 0..5 {
                let q: Vec<f64> = q0.iter().map(|v| v + rng.range(-0.3, 0.3)).collect();
                let qd: Vec<f64> = (0..6).map(|_| rng.range(-1.0, 1.0)).collect();
                let (z, x, xd) = observe(&pc, &pcam, &ppts, &q, &qd);
                kin.update(&q);
                let th_k: Vec<f64> = (0..tk.len()).map(|_| rng.range(-2.0, 2.0)).collect();
                evaluate_at(&vm, &kin, &qd, &x, &xd, tz.as_slice(), &th_k, &mut ev);
                for (i, zi) in z.iter().enumerate() {
                    assert!(
                        rel(ev.z_hat[i], *zi) < 1e-12,
                        "{label} {set:?}: depth of point {i}: {} vs {zi}",
                        ev.z_hat[i]
                    );
                }
                let label = format!("{label} {set:?}");
                assert_velocity_identities(&label, &ev, &qd, &z, &xd, &tk, &th_k);
            }
        }
    }
}

/// The groups `link_translations` and `point_offsets` are exactly the nominally non-zero
/// components (a component within 1e-12 of zero counts as zero and must be named singly).
#[test]
fn translation_and_offset_groups_are_the_non_zero_components() {
    let (mut chain, _) = presets::ur5();
    // exact zeros, a component at the threshold and one just above it
    chain.joints[1].origin.translation.vector = Vector3::new(0.0, 1e-12, -2e-12);
    let pts = [
        FeaturePoint {
            link: 5,
            offset: Vector3::new(0.0, -1e-12, 0.1),
        },
        FeaturePoint {
            link: 2,
            offset: Vector3::new(0.05, 0.0, 3e-12),
        },
    ];
    let want_links: Vec<Quantity> = chain
        .joints
        .iter()
        .enumerate()
        .flat_map(|(j, jt)| {
            (0..3)
                .filter(move |&a| jt.origin.translation.vector[a].abs() > 1e-12)
                .map(move |axis| Quantity::Translation { joint: j, axis })
        })
        .collect();
    // the preset's own non-zero origins are there, joint 1's only beyond the threshold
    assert!(want_links.contains(&Quantity::Translation { joint: 1, axis: 2 }));
    assert!(!want_links.contains(&Quantity::Translation { joint: 1, axis: 1 }));
    assert!(!want_links.contains(&Quantity::Translation { joint: 1, axis: 0 }));
    let got = Quantity::parse(&names(&["link_translations"]), &chain, &pts, "uncertain").unwrap();
    assert_eq!(got, want_links);
    let got = Quantity::parse(&names(&["point_offsets"]), &chain, &pts, "uncertain").unwrap();
    assert_eq!(
        got,
        vec![
            Quantity::Offset { point: 0, axis: 2 },
            Quantity::Offset { point: 1, axis: 0 },
            Quantity::Offset { point: 1, axis: 2 },
        ]
    );
}

/// No parameter of theta_z or theta_k multiplies an identically zero column of Y_z or Y_k: a
/// product of nominal zeros (a known zero rotation entry, a known zero translation component)
/// is dropped from the parameterisation, not kept as an estimate that nothing can move.
#[test]
fn every_parameter_multiplies_a_non_zero_regressor_column() {
    let mut rng = Rng::new(0xC01);
    // the same setups at a thousandth and a thousand times the size (the same image): which
    // terms vanish does not depend on the units
    let scaled = |(label, mut chain, mut cam, mut pts, unc, q0): Setup, s: f64| -> Setup {
        for j in &mut chain.joints {
            j.origin.translation.vector *= s;
        }
        for p in &mut pts {
            p.offset *= s;
        }
        cam.position *= s;
        (format!("{label} x{s}"), chain, cam, pts, unc, q0)
    };
    let all = setups()
        .into_iter()
        .flat_map(|st| [1e-3, 1.0, 1e3].map(|s| scaled(st.clone(), s)));
    for (label, chain, cam, pts, unc, q0) in all {
        let (vm, tz, tk) = model_of(&chain, &cam, &pts, &unc);
        let (mut col_z, mut col_k) = (vec![0.0f64; tz.len()], vec![0.0f64; tk.len()]);
        let mut ev = vm.workspace();
        let mut kin = Kinematics::new(&chain);
        for _ in 0..10 {
            let (q, qd) = random_state(&mut rng, &q0);
            let (_, x, xd) = observe(&chain, &cam, &pts, &q, &qd);
            kin.update(&q);
            evaluate_at(
                &vm,
                &kin,
                &qd,
                &x,
                &xd,
                tz.as_slice(),
                tk.as_slice(),
                &mut ev,
            );
            for (j, c) in col_z.iter_mut().enumerate() {
                *c = c.max(ev.y_z.column(j).amax());
            }
            for (j, c) in col_k.iter_mut().enumerate() {
                *c = c.max(ev.y_k.column(j).amax());
            }
        }
        for (what, cols, names) in [
            ("theta_z", &col_z, vm.theta_z_names()),
            ("theta_k", &col_k, vm.theta_k_names()),
        ] {
            let scale = cols.iter().fold(0.0f64, |a, b| a.max(*b));
            for (c, name) in cols.iter().zip(names) {
                assert!(
                    *c > 1e-9 * scale,
                    "{label}: {what} entry {name} multiplies a zero column ({c:.2e})"
                );
            }
        }
    }
}
