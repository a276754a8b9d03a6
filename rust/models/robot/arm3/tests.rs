//! The closed forms of this file against the generic constructions they replace (the
//! Christoffel sum, a Cholesky solve, dense regressor products).

use nalgebra::Vector3;

use super::*;

/// A few deterministic states (q, qd, v, a) spread over the joint space.
fn states() -> Vec<[Vector3<f64>; 4]> {
    (0..200)
        .map(|k| {
            let f = |i: usize, s: f64| (((k * 7 + i * 13) % 97) as f64 / 97.0 - 0.5) * s;
            [
                Vector3::new(f(0, 7.0), f(1, 7.0), f(2, 7.0)),
                Vector3::new(f(3, 6.0), f(4, 6.0), f(5, 6.0)),
                Vector3::new(f(6, 6.0), f(7, 6.0), f(8, 6.0)),
                Vector3::new(f(9, 20.0), f(10, 20.0), f(11, 20.0)),
            ]
        })
        .collect()
}

fn arm() -> Arm3 {
    Arm3 {
        link_lengths: [0.4, 0.7, 0.3],
        link1_inertia: 0.3,
        masses: [7.0, 3.0],
        com: [0.3, 0.1],
        inertia_transverse: [0.2, 0.05],
        inertia_axial: [0.02, 0.005],
        armature: [1.0, 2.0, 0.5],
        gravity: 9.81,
    }
}

#[test]
fn joint_trig_matches_direct_sin_cos() {
    for [q, ..] in states() {
        let t = JointTrig::new(&q);
        let (s23, c23) = (q[1] + q[2]).sin_cos();
        assert!((t.s23 - s23).abs() < 1e-15 && (t.c23 - c23).abs() < 1e-15);
        assert!((t.sin_2q2() - (2.0 * q[1]).sin()).abs() < 1e-15);
        assert!((t.sin_2q23() - (2.0 * (q[1] + q[2])).sin()).abs() < 1e-15);
        assert!((t.sin_2q2_q3() - (2.0 * q[1] + q[2]).sin()).abs() < 1e-15);
    }
}

#[test]
fn closed_form_coriolis_is_the_christoffel_sum() {
    let arm = arm();
    for [q, qd, ..] in states() {
        let c = arm.coriolis(&q, &qd);
        let reference = christoffel_coriolis(&arm.inertia_partials(&q), &qd);
        assert!((c - reference).amax() <= 1e-14 * (1.0 + reference.amax()));
        let t = JointTrig::new(&q);
        let bias = arm.bias_torque(&arm.base_parameters(), &t, &qd);
        let expected = reference * qd + arm.gravity_torque(&q);
        assert!((bias - expected).amax() <= 1e-13 * (1.0 + expected.amax()));
    }
}

#[test]
fn block_solve_matches_cholesky() {
    let arm = arm();
    for [q, qd, u, _] in states() {
        let t = JointTrig::new(&q);
        let m = arm.inertia(&q);
        let rhs = u - arm.coriolis(&q, &qd) * qd - arm.gravity_torque(&q);
        let reference = m.cholesky().unwrap().solve(&rhs);
        let qdd = arm.forward_dynamics(&t, &qd, &u).unwrap();
        assert!((qdd - reference).amax() <= 1e-13 * (1.0 + reference.amax()));
    }
    let singular = Arm3Inertia {
        m11: 1.0,
        m22: 1.0,
        m23: 1.0,
        m33: 1.0,
    };
    assert!(singular.solve(&Vector3::x()).is_none());
    let nan = Arm3Inertia {
        m11: f64::NAN,
        ..singular
    };
    assert!(nan.solve(&Vector3::x()).is_none());
}

#[test]
fn sparse_regressor_products_equal_the_dense_ones() {
    let th = arm().base_parameters();
    for [q, qd, v, a] in states() {
        let y = dynamics_regressor(&q, &qd, &v, &a, 9.81);
        // the entries outside the pattern are zero...
        for (i, j) in [(0, 6), (0, 7), (0, 8), (0, 9), (1, 0), (1, 9)]
            .into_iter()
            .chain([(2, 0), (2, 1), (2, 3), (2, 6), (2, 8)])
        {
            assert_eq!(y[(i, j)], 0.0);
        }
        // ...so the sparse products are the dense ones, summed in the same order
        assert_eq!(dynamics_regressor_mul(&y, &th), y * th);
        assert_eq!(dynamics_regressor_tr_mul(&y, &v), y.transpose() * v);
    }
}

#[test]
fn direction_rates_are_w_times_qd() {
    for [q, qd, ..] in states() {
        let k = Arm3Kinematics::new(&q, &qd);
        let scale = 1.0 + qd.amax();
        assert!((k.e2_dot - k.w2 * qd).amax() <= 1e-15 * scale);
        assert!((k.e3_dot - k.w3 * qd).amax() <= 1e-15 * scale);
    }
}
