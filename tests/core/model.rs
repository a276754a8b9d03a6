//! The arm's true model (rust/models/robot/arm3/) against independent computations built in this
//! file from the geometry of the spec: link frames composed from elementary rotations, link
//! Jacobians by finite differences, the kinetic and potential energies, and the Lagrangian.

use avservo::models::robot::arm3::{dynamics_regressor, ThetaD};
use avservo::models::robot::Arm3;
use nalgebra::{Matrix3, Vector3};

use crate::common::numeric::{d8, Rng};

/// An arm with different, unequal random parameters.
fn random_arm(rng: &mut Rng) -> Arm3 {
    let l = [
        rng.range(0.1, 1.0),
        rng.range(0.2, 1.2),
        rng.range(0.2, 1.2),
    ];
    let arm = Arm3 {
        link_lengths: l,
        link1_inertia: rng.range(0.05, 2.0),
        masses: [rng.range(1.0, 20.0), rng.range(1.0, 20.0)],
        com: [rng.range(0.1, 0.9) * l[1], rng.range(0.1, 0.9) * l[2]],
        inertia_transverse: [rng.range(0.01, 2.0), rng.range(0.01, 2.0)],
        inertia_axial: [rng.range(0.001, 0.3), rng.range(0.001, 0.3)],
        armature: [
            rng.range(0.0, 8.0),
            rng.range(0.0, 8.0),
            rng.range(0.0, 8.0),
        ],
        gravity: rng.range(5.0, 15.0),
    };
    arm.validate("robot").expect("a physical random arm");
    arm
}

/// The paper's arm and three random ones.
fn arms() -> Vec<(String, Arm3)> {
    let mut rng = Rng::new(0xA11CE);
    let mut v = vec![("paper".to_string(), Arm3::paper())];
    for i in 0..3 {
        v.push((format!("random #{i}"), random_arm(&mut rng)));
    }
    v
}

fn rel_close(a: &Vector3<f64>, b: &Vector3<f64>, scale: f64, tol: f64) -> bool {
    (a - b).norm() <= tol * scale.max(1e-300)
}

// ---------------------------------------------------------------------------------------------
// The independent model, from the geometry of the spec.

fn rot_z(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

fn rot_y(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
}

/// Orientations of links 1, 2, 3. Link frames have their x axis along the link: link 2 is
/// rotated about z by q1 and then elevated by q2 above the horizontal (a rotation by -q2 about
/// the local y axis); link 3 likewise by q2 + q3.
fn link_rotations(q: &Vector3<f64>) -> [Matrix3<f64>; 3] {
    let r1 = rot_z(q[0]);
    [r1, r1 * rot_y(-q[1]), r1 * rot_y(-(q[1] + q[2]))]
}

/// Centres of mass of links 2 and 3 (link 1's lies on the z axis and never moves).
fn link_coms(arm: &Arm3, q: &Vector3<f64>) -> [Vector3<f64>; 2] {
    let [_, r2, r3] = link_rotations(q);
    let [l1, l2, _] = arm.link_lengths;
    let shoulder = Vector3::new(0.0, 0.0, l1);
    let ex = Vector3::x();
    let elbow = shoulder + r2 * ex * l2;
    [
        shoulder + r2 * ex * arm.com[0],
        elbow + r3 * ex * arm.com[1],
    ]
}

/// Tip of link 3 from the frames.
fn tip(arm: &Arm3, q: &Vector3<f64>) -> Vector3<f64> {
    let [_, r2, r3] = link_rotations(q);
    let [l1, l2, l3] = arm.link_lengths;
    Vector3::new(0.0, 0.0, l1) + r2 * Vector3::x() * l2 + r3 * Vector3::x() * l3
}

/// Step of the finite differences (the functions are trigonometric with frequencies <= 3 along
/// unit directions, so the truncation error of d8 is ~ (3h)^8 / 630 < 1e-14).
const H: f64 = 0.02;

/// Directional derivative of f at q along dir, with the step taken along the unit direction.
fn dd<T, F>(f: F, q: &Vector3<f64>, dir: &Vector3<f64>) -> T
where
    F: Fn(&Vector3<f64>) -> T,
    T: std::ops::Sub<Output = T> + std::ops::Mul<f64, Output = T> + std::ops::Add<Output = T>,
{
    let n = dir.norm();
    let u = if n > 0.0 { dir / n } else { *dir };
    d8(|t| f(&(q + u * t)), H) * n
}

/// M(q) = sum_i m_i Jv_i' Jv_i + Jw_i' R_i I_i R_i' Jw_i + diag(armature), with Jv, Jw by finite
/// differences of the COM positions and of the link rotations (omega^ = Rdot R').
fn inertia_independent(arm: &Arm3, q: &Vector3<f64>) -> Matrix3<f64> {
    let rot = link_rotations(q);
    let inertias = [
        Matrix3::from_diagonal(&Vector3::new(0.0, 0.0, arm.link1_inertia)),
        Matrix3::from_diagonal(&Vector3::new(
            arm.inertia_axial[0],
            arm.inertia_transverse[0],
            arm.inertia_transverse[0],
        )),
        Matrix3::from_diagonal(&Vector3::new(
            arm.inertia_axial[1],
            arm.inertia_transverse[1],
            arm.inertia_transverse[1],
        )),
    ];
    let mut jw = [Matrix3::<f64>::zeros(); 3];
    let mut jv = [Matrix3::<f64>::zeros(); 2];
    for j in 0..3 {
        let ej = Vector3::ith(j, 1.0);
        for (link, jwl) in jw.iter_mut().enumerate() {
            let rdot = dd(|p| link_rotations(p)[link], q, &ej);
            let w = rdot * rot[link].transpose();
            // w is skew: [[0, -wz, wy], [wz, 0, -wx], [-wy, wx, 0]]
            jwl.set_column(j, &Vector3::new(w[(2, 1)], w[(0, 2)], w[(1, 0)]));
        }
        for (link, jvl) in jv.iter_mut().enumerate() {
            let pdot = dd(|p| link_coms(arm, p)[link], q, &ej);
            jvl.set_column(j, &pdot);
        }
    }
    let mut m = Matrix3::from_diagonal(&Vector3::from(arm.armature));
    for link in 0..3 {
        let i_base = rot[link] * inertias[link] * rot[link].transpose();
        m += jw[link].transpose() * i_base * jw[link];
    }
    for (jvl, mass) in jv.iter().zip(arm.masses) {
        m += jvl.transpose() * jvl * mass;
    }
    m
}

/// Potential energy, gravity along -z.
fn potential(arm: &Arm3, q: &Vector3<f64>) -> f64 {
    let [p2, p3] = link_coms(arm, q);
    arm.gravity * (arm.masses[0] * p2[2] + arm.masses[1] * p3[2])
}

/// g(q) = dU/dq by finite differences.
fn gravity_independent(arm: &Arm3, q: &Vector3<f64>) -> Vector3<f64> {
    Vector3::from_fn(|j, _| dd(|p| potential(arm, p), q, &Vector3::ith(j, 1.0)))
}

/// The Christoffel Coriolis term C(q, qd) v from the kinetic energy alone, by polarising the
/// Lagrangian's velocity term: `C(q, qd) v = 1/2 [Mdot_qd v + Mdot_v qd - grad_q (qd' M v)]`,
/// where `Mdot_w = d/dt M(q + w t)`. For v = qd it is `Mdot qd - dT/dq` of the Lagrangian.
fn coriolis_independent(
    arm: &Arm3,
    q: &Vector3<f64>,
    qd: &Vector3<f64>,
    v: &Vector3<f64>,
) -> Vector3<f64> {
    let mdot_qd = dd(|p| inertia_independent(arm, p), q, qd);
    let mdot_v = dd(|p| inertia_independent(arm, p), q, v);
    let grad = Vector3::from_fn(|j, _| {
        dd(
            |p| qd.dot(&(inertia_independent(arm, p) * v)),
            q,
            &Vector3::ith(j, 1.0),
        )
    });
    (mdot_qd * v + mdot_v * qd - grad) * 0.5
}

/// A random state (q, qd, v, a) with moderate velocities and accelerations.
fn random_state(rng: &mut Rng) -> [Vector3<f64>; 4] {
    [
        rng.vec3(-3.2, 3.2),
        rng.vec3(-3.0, 3.0),
        rng.vec3(-3.0, 3.0),
        rng.vec3(-10.0, 10.0),
    ]
}

// ---------------------------------------------------------------------------------------------
// Tests.

/// Property 3: Y_d(q, qd, v, a) theta_d = M(q) a + C(q, qd) v + g(q) with the true base
/// parameters, for the paper's arm and for random arms with unequal parameters.
#[test]
fn regressor_times_base_parameters_is_the_dynamics() {
    let mut rng = Rng::new(1);
    for (name, arm) in arms() {
        let th: ThetaD = arm.base_parameters();
        let mut worst = 0.0f64;
        for _ in 0..2000 {
            let [q, qd, v, a] = random_state(&mut rng);
            let ma = arm.inertia(&q) * a;
            let cv = arm.coriolis(&q, &qd) * v;
            let g = arm.gravity_torque(&q);
            let lhs = dynamics_regressor(&q, &qd, &v, &a, arm.gravity) * th;
            let rhs = ma + cv + g;
            let scale = ma.norm() + cv.norm() + g.norm();
            worst = worst.max((lhs - rhs).norm() / scale);
            assert!(
                rel_close(&lhs, &rhs, scale, 1e-12),
                "{name}: Y_d theta_d = {lhs:?}, M a + C v + g = {rhs:?} at q = {q:?}, qd = {qd:?}"
            );
        }
        eprintln!("{name}: worst relative error of Y_d theta_d {worst:e}");
    }
}

/// At rest only the gravity columns (7 and 8) of Y_d are non-zero, and Y_d theta_d is linear in
/// (v, a) jointly (it carries no term independent of v, a other than gravity).
#[test]
fn regressor_structure_at_rest_and_linearity() {
    let mut rng = Rng::new(2);
    let arm = arms().pop().unwrap().1;
    let th = arm.base_parameters();
    for _ in 0..200 {
        let [q, qd, v, a] = random_state(&mut rng);
        let z = Vector3::zeros();
        let y0 = dynamics_regressor(&q, &qd, &z, &z, arm.gravity);
        for col in (0..10).filter(|c| *c != 6 && *c != 7) {
            assert_eq!(
                y0.column(col).amax(),
                0.0,
                "column {col} is not zero for v = a = 0"
            );
        }
        let y2 = dynamics_regressor(&q, &qd, &(v * 2.0), &(a * 2.0), 0.0) * th;
        let y1 = dynamics_regressor(&q, &qd, &v, &a, 0.0) * th;
        assert!(rel_close(&y2, &(y1 * 2.0), y1.norm(), 1e-13));
    }
}

/// M(q) is symmetric and positive definite at random configurations.
#[test]
fn inertia_symmetric_positive_definite() {
    let mut rng = Rng::new(3);
    for (name, arm) in arms() {
        for _ in 0..1000 {
            let q = rng.vec3(-std::f64::consts::PI, std::f64::consts::PI);
            let m = arm.inertia(&q);
            assert!(
                (m - m.transpose()).amax() <= 1e-14 * m.amax(),
                "{name}: M not symmetric at {q:?}"
            );
            let eig = m.symmetric_eigen().eigenvalues;
            assert!(
                eig.min() > 0.0,
                "{name}: M not positive definite at {q:?}: eigenvalues {eig:?}"
            );
            assert!(m.cholesky().is_some());
        }
    }
}

/// M(q) against the independent sum over links of m Jv'Jv + Jw' R I R' Jw plus armature.
#[test]
fn inertia_matches_independent_link_sum() {
    let mut rng = Rng::new(4);
    for (name, arm) in arms() {
        let mut worst = 0.0f64;
        for _ in 0..300 {
            let q = rng.vec3(-3.2, 3.2);
            let m = arm.inertia(&q);
            let mi = inertia_independent(&arm, &q);
            let err = (m - mi).amax() / mi.amax();
            worst = worst.max(err);
            assert!(
                err < 1e-12,
                "{name}: M = {m} but the link sum gives {mi} at q = {q:?}"
            );
        }
        eprintln!("{name}: worst relative error of M against the link sum {worst:e}");
    }
}

/// dM/dq_i against finite differences of M.
#[test]
fn inertia_partials_match_finite_differences() {
    let mut rng = Rng::new(5);
    for (name, arm) in arms() {
        for _ in 0..300 {
            let q = rng.vec3(-3.2, 3.2);
            let dm = arm.inertia_partials(&q);
            for (i, dmi) in dm.iter().enumerate() {
                let fd = dd(|p| arm.inertia(p), &q, &Vector3::ith(i, 1.0));
                let scale = arm.inertia(&q).amax();
                assert!(
                    (dmi - fd).amax() < 1e-12 * scale,
                    "{name}: dM/dq{} = {dmi} but FD {fd}",
                    i + 1
                );
            }
        }
    }
}

/// Property 2: Mdot - 2C is skew-symmetric, Mdot by a central difference of M along qd.
#[test]
fn mdot_minus_2c_is_skew_symmetric() {
    let mut rng = Rng::new(6);
    for (name, arm) in arms() {
        for _ in 0..500 {
            let q = rng.vec3(-3.2, 3.2);
            let qd = rng.vec3(-3.0, 3.0);
            let mdot = dd(|p| arm.inertia(p), &q, &qd);
            let c = arm.coriolis(&q, &qd);
            let n = mdot - c * 2.0;
            // Round-off of the difference quotient is ~ eps |M| |qd| / H.
            let scale = arm.inertia(&q).amax() * qd.norm();
            assert!(
                (n + n.transpose()).amax() < 1e-12 * scale,
                "{name}: Mdot - 2C = {n} is not skew at q = {q:?}, qd = {qd:?}"
            );
            // Also: Mdot = C + C' (equivalent, with the Christoffel choice)
            assert!((mdot - c - c.transpose()).amax() < 1e-12 * scale);
            // And a quadratic form v'(Mdot - 2C)v vanishes.
            let v = rng.vec3(-1.0, 1.0);
            assert!(v.dot(&(n * v)).abs() < 1e-12 * scale);
        }
    }
}

/// C(q, qd) qd is the Lagrangian's Coriolis vector Mdot qd - dT/dq, with T = 1/2 qd' M qd and
/// M the independent link sum; and the Christoffel C(q, qd) v for v != qd is the polarised form.
#[test]
fn coriolis_matches_lagrangian() {
    let mut rng = Rng::new(7);
    for (name, arm) in arms() {
        let mut worst = 0.0f64;
        for _ in 0..60 {
            let q = rng.vec3(-3.2, 3.2);
            let qd = rng.vec3(-3.0, 3.0);
            let v = rng.vec3(-3.0, 3.0);
            let c = arm.coriolis(&q, &qd);
            let scale = c.amax() * qd.amax().max(v.amax()) + 1e-3;
            let lag = coriolis_independent(&arm, &q, &qd, &qd);
            let err = (c * qd - lag).norm() / scale;
            worst = worst.max(err);
            assert!(
                err < 1e-9,
                "{name}: C qd = {:?}, Lagrangian {lag:?} at q = {q:?}, qd = {qd:?}",
                c * qd
            );
            let pol = coriolis_independent(&arm, &q, &qd, &v);
            let err = (c * v - pol).norm() / scale;
            worst = worst.max(err);
            assert!(
                err < 1e-9,
                "{name}: C v = {:?}, polarised Lagrangian {pol:?}",
                c * v
            );
        }
        eprintln!("{name}: worst relative error of C against the Lagrangian {worst:e}");
    }
}

/// g(q) is the gradient of the potential energy of the link COMs.
#[test]
fn gravity_is_potential_gradient() {
    let mut rng = Rng::new(8);
    for (name, arm) in arms() {
        for _ in 0..500 {
            let q = rng.vec3(-3.2, 3.2);
            let g = arm.gravity_torque(&q);
            let gi = gravity_independent(&arm, &q);
            let scale = arm.gravity
                * (arm.masses[0] + arm.masses[1])
                * (arm.link_lengths[1] + arm.link_lengths[2]);
            assert!(
                rel_close(&g, &gi, scale, 1e-12),
                "{name}: g = {g:?}, dU/dq = {gi:?} at q = {q:?}"
            );
        }
    }
}

/// The whole of Property 3 against the independent model: Y_d theta_d = M a + C v + g with
/// M, C, g from the link sum, the polarised Lagrangian and the potential.
#[test]
fn regressor_matches_independent_model() {
    let mut rng = Rng::new(9);
    for (name, arm) in arms() {
        let th = arm.base_parameters();
        for _ in 0..40 {
            let [q, qd, v, a] = random_state(&mut rng);
            let lhs = dynamics_regressor(&q, &qd, &v, &a, arm.gravity) * th;
            let ma = inertia_independent(&arm, &q) * a;
            let cv = coriolis_independent(&arm, &q, &qd, &v);
            let g = gravity_independent(&arm, &q);
            let rhs = ma + cv + g;
            let scale = ma.norm() + cv.norm() + g.norm();
            assert!(
                rel_close(&lhs, &rhs, scale, 1e-10),
                "{name}: Y_d theta_d = {lhs:?}, independent model {rhs:?}"
            );
        }
    }
}

/// Forward kinematics (2) against the formula of the spec and against the link frames.
#[test]
fn forward_kinematics_matches_spec_and_frames() {
    let mut rng = Rng::new(10);
    for (name, arm) in arms() {
        let [l1, l2, l3] = arm.link_lengths;
        for _ in 0..500 {
            let q = rng.vec3(-3.2, 3.2);
            let r = arm.forward_kinematics(&q);
            let (s1, c1) = q[0].sin_cos();
            let (s2, c2) = q[1].sin_cos();
            let (s23, c23) = (q[1] + q[2]).sin_cos();
            let reach = l2 * c2 + l3 * c23;
            let spec = Vector3::new(c1 * reach, s1 * reach, l1 + l2 * s2 + l3 * s23);
            assert!((r - spec).amax() < 1e-14, "{name}: {r:?} vs spec {spec:?}");
            assert!(
                (r - tip(&arm, &q)).amax() < 1e-14,
                "{name}: {r:?} vs frames {:?}",
                tip(&arm, &q)
            );
        }
    }
    // The paper's arm at q = 0 is stretched out horizontally at height l1.
    let r = Arm3::paper().forward_kinematics(&Vector3::zeros());
    assert!((r - Vector3::new(1.0, 0.0, 0.5)).amax() < 1e-15);
}

/// jacobian() (3) against a central difference of forward_kinematics.
#[test]
fn jacobian_matches_finite_differences() {
    let mut rng = Rng::new(11);
    for (name, arm) in arms() {
        for _ in 0..500 {
            let q = rng.vec3(-3.2, 3.2);
            let j = arm.jacobian(&q);
            for col in 0..3 {
                let fd = dd(|p| arm.forward_kinematics(p), &q, &Vector3::ith(col, 1.0));
                assert!(
                    (j.column(col) - fd).amax() < 1e-12,
                    "{name}: column {col} of J = {:?}, FD {fd:?}",
                    j.column(col)
                );
            }
        }
    }
}

/// The base parameters of the paper's arm, by hand from the spec's list.
#[test]
fn paper_base_parameters_by_hand() {
    let th = Arm3::paper().base_parameters();
    let it = 10.0 * 0.25 / 12.0;
    let expected = [
        0.5 + 5.0,
        0.01,
        0.01,
        it + 10.0 * 0.0625 + 10.0 * 0.25,
        it + 10.0 * 0.0625,
        10.0 * 0.5 * 0.25,
        10.0 * 0.25 + 10.0 * 0.5,
        10.0 * 0.25,
        5.0,
        5.0,
    ];
    for (i, e) in expected.iter().enumerate() {
        assert!(
            (th[i] - e).abs() < 1e-14,
            "theta_d[{i}] = {}, expected {e}",
            th[i]
        );
    }
}

/// validate() accepts physical arms and rejects a singular M.
#[test]
fn validate_rejects_singular_inertia() {
    let mut arm = Arm3::paper();
    arm.link1_inertia = 0.0;
    arm.armature = [0.0; 3];
    // theta_1 = 0: M11 vanishes when the arm points straight up (only I_a terms remain, zero too).
    arm.inertia_axial = [0.0, 0.0];
    match arm.validate("robot") {
        Err(avservo::Error::Config { field, .. }) => {
            assert!(field.starts_with("robot."), "{field}")
        }
        other => panic!("expected a config error, got {other:?}"),
    }
}
