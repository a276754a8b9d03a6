//! The chain's kinematics and inertial algebra against direct forms.

use nalgebra::{Isometry3, Matrix3, UnitQuaternion, Vector3};

use super::*;

#[test]
fn rodrigues_matches_nalgebra() {
    let a = Vector3::new(0.3, -0.5, 0.8).normalize();
    let r = axis_rotation(&a, 0.7);
    let n = UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(a), 0.7)
        .to_rotation_matrix()
        .into_inner();
    assert!((r - n).amax() < 1e-15);
}

#[test]
fn joint_trig_recomputes_every_changed_angle() {
    let mut t = JointTrig::new(3);
    for q in [[0.3, -1.2, 2.0], [0.3, 0.5, 2.0], [-0.0, 0.5, 7.0]] {
        for (i, qi) in q.iter().enumerate() {
            assert_eq!(t.get(i, *qi), qi.sin_cos(), "joint {i} at {qi}");
        }
    }
    // +0.0 and -0.0 are told apart by their bits (the sines differ in sign)
    assert_eq!(t.get(0, 0.0).0.to_bits(), 0.0f64.to_bits());
    let mut u = JointTrig::new(3);
    u.copy_from(&t);
    assert_eq!(u, t);
    let mut other = JointTrig::new(2);
    other.copy_from(&t);
    assert_eq!(
        other.bits,
        JointTrig::new(2).bits,
        "a size mismatch copies nothing"
    );
}

#[test]
fn kinematics_match_the_composed_joint_transforms() {
    // the poses from the cached origin products equal the plain product of the joints'
    // isometries R0 Rot(a, q) at several configurations (the cache is exercised)
    let (chain, _) = presets::ur5();
    let mut k = Kinematics::new(&chain);
    for s in 0..3 {
        let q: Vec<f64> = (0..6)
            .map(|j| 0.9 * s as f64 - 0.4 * j as f64 + 0.2)
            .collect();
        k.update(&q);
        let mut r = Matrix3::identity();
        let mut p = Vector3::zeros();
        for (j, jt) in chain.joints.iter().enumerate() {
            let r0 = jt.origin.rotation.to_rotation_matrix().into_inner();
            p += r * jt.origin.translation.vector;
            assert!((k.axis[j] - r * r0 * jt.axis).amax() < 1e-14);
            r = r * r0 * axis_rotation(&jt.axis, q[j]);
            assert!((k.rot[j] - r).amax() < 1e-14, "rotation {j}");
            assert!((k.pos[j] - p).amax() < 1e-14, "position {j}");
        }
    }
}

#[test]
fn shared_joints_never_change_the_dynamics() {
    // a Dynamics handed the sines and joint rotations of another configuration, or of
    // another geometry, still computes the right qdd (bit for bit); the shared rotations
    // are taken when they fit (same geometry, same angle)
    let (chain, _) = presets::ur5();
    let mut other = chain.clone();
    other.joints[3].origin.rotation =
        UnitQuaternion::from_euler_angles(0.1, 0.0, 0.0) * other.joints[3].origin.rotation;
    let q = [0.1, -1.0, 1.2, -0.5, 0.7, 0.3];
    let qd = [0.2, -0.1, 0.3, 0.0, -0.4, 0.5];
    let u = [1.0, -2.0, 0.5, 0.1, 0.0, -0.2];
    let mut fresh = dynamics::Dynamics::new(&chain);
    let want = fresh.forward_dynamics(&chain, &q, &qd, &u).unwrap().clone();
    let want_tau = fresh.slotine_li(&chain, &q, &qd, &u, &qd).clone();
    for geometry in [&chain, &other] {
        let mut kin = Kinematics::new(geometry);
        let mut shared = dynamics::Dynamics::new(&chain);
        shared.forward_dynamics(&chain, &[0.0; 6], &qd, &u).unwrap(); // fills its cache
        for q_kin in [q, [0.0; 6], [0.1, -1.0, 9.0, -0.5, 0.7, 0.3], q] {
            kin.update(&q_kin);
            shared.share_joints(&kin);
            let got = shared.forward_dynamics(&chain, &q, &qd, &u).unwrap();
            assert_eq!(got, &want, "joints shared from q = {q_kin:?}");
            kin.update(&q_kin);
            shared.share_joints(&kin);
            let got = shared.slotine_li(&chain, &q, &qd, &u, &qd);
            assert_eq!(got, &want_tau, "joints shared from q = {q_kin:?}");
        }
    }
}

#[test]
fn partial_updates_and_shared_poses_equal_a_fresh_update() {
    let (chain, _) = presets::ur5();
    let mut other = chain.clone();
    other.joints[2].origin.translation.vector.x += 0.01;
    let poses = |k: &Kinematics| (k.rot.clone(), k.pos.clone(), k.axis.clone());
    let qs = [
        [0.1, -1.0, 1.2, -0.5, 0.7, 0.3],
        [0.1, -1.0, 1.2, -0.5, 0.9, 0.3], // only joint 4 moves
        [0.1, -1.0, 1.2, -0.5, 0.9, 0.3], // nothing moves
        [0.4, -1.0, 1.2, -0.5, 0.9, 0.3], // the first joint moves
    ];
    let mut k = Kinematics::new(&chain);
    let mut same = Kinematics::new(&chain);
    let mut diff = Kinematics::new(&other);
    assert!(k.same_geometry(&same) && !k.same_geometry(&diff));
    assert!(same.adopt_geometry(&k) && !diff.adopt_geometry(&k));
    for q in qs {
        let mut fresh = Kinematics::new(&chain);
        fresh.update(&q);
        k.update(&q);
        assert_eq!(poses(&k), poses(&fresh), "partial update at {q:?}");
        // the same geometry takes the poses; another keeps its own (only the sines)
        assert!(same.share_poses(&k));
        same.update(&q);
        assert_eq!(poses(&same), poses(&fresh), "shared poses at {q:?}");
        assert!(!diff.share_poses(&k));
        diff.update(&q);
        let mut fresh_other = Kinematics::new(&other);
        fresh_other.update(&q);
        assert_eq!(poses(&diff), poses(&fresh_other), "other geometry at {q:?}");
    }
}

#[test]
fn inertial_transform_round_trip() {
    let body = Inertial::from_com(
        2.0,
        Vector3::new(0.1, -0.2, 0.3),
        Matrix3::new(0.3, 0.01, 0.02, 0.01, 0.2, 0.03, 0.02, 0.03, 0.25),
    );
    let t = Isometry3::new(Vector3::new(0.4, 0.1, -0.3), Vector3::new(0.2, -0.4, 0.9));
    let back = body.transformed(&t).transformed(&t.inverse());
    for k in 0..N_LINK_PARAMS {
        assert!((back.0[k] - body.0[k]).abs() < 1e-14, "{k}");
    }
}
