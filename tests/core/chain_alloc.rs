//! The chain's hot path allocates nothing: Dynamics::regressor, regressor_mul,
//! regressor_tr_mul, slotine_li and forward_dynamics (ABA and CRBA, also when they fail),
//! counted by the global allocator of tests/core/common/alloc.rs.

use std::hint::black_box;

use crate::common::alloc::allocations_in;

use avservo::models::robot::chain::dynamics::Dynamics;
use avservo::models::robot::chain::presets::{paper_arm, puma560, ur5};
use avservo::models::robot::chain::Inertial;

#[test]
fn counter_detects_allocations() {
    let (n, v) = allocations_in(|| black_box(vec![0.0f64; 16]));
    assert!(n >= 1);
    drop(v);
    // building a workspace allocates
    let (chain, _) = ur5();
    let (n, w) = allocations_in(|| Dynamics::new(&chain));
    assert!(n > 0);
    drop(w);
}

#[test]
fn regressor_slotine_li_and_forward_dynamics_allocate_nothing() {
    for (chain, _) in [puma560(), ur5(), paper_arm()] {
        let n = chain.dof();
        let mut dynws = Dynamics::new(&chain);
        let q: Vec<f64> = (0..n).map(|i| 0.3 * i as f64 - 0.5).collect();
        let qd: Vec<f64> = (0..n).map(|i| 0.2 - 0.1 * i as f64).collect();
        let v: Vec<f64> = (0..n).map(|i| 0.1 * i as f64).collect();
        let a: Vec<f64> = (0..n).map(|i| 1.0 - 0.3 * i as f64).collect();
        let u: Vec<f64> = (0..n).map(|i| 5.0 - i as f64).collect();
        let theta: Vec<f64> = (0..12 * n).map(|i| (0.7 * i as f64).sin()).collect();
        let (count, sum) = allocations_in(|| {
            let mut sum = 0.0;
            for _ in 0..200 {
                sum += black_box(&mut dynws)
                    .regressor(&chain, black_box(&q), &qd, &v, &a)
                    .sum();
                sum += dynws.slotine_li(&chain, &q, &qd, &v, &a).sum();
                sum += dynws.forward_dynamics(&chain, &q, &qd, &u).unwrap().sum();
                sum += dynws
                    .forward_dynamics_crba(&chain, &q, &qd, &u)
                    .unwrap()
                    .sum();
                sum += dynws
                    .regressor_mul(&chain, &q, &qd, &v, &a, black_box(&theta))
                    .sum();
                sum += dynws.regressor_tr_mul(&chain, &q, &qd, &v, &a, &u).sum();
                sum += dynws.mass_matrix(&chain, &q).sum();
                sum += dynws.coriolis_matrix(&chain, &q, &qd).sum();
                sum += dynws.gravity(&chain, &q).sum();
            }
            sum
        });
        assert!(sum.is_finite());
        assert_eq!(count, 0, "the chain dynamics allocated {count} times");
    }
    // the failing path too
    let (mut chain, _) = paper_arm();
    for l in &mut chain.links {
        *l = Inertial([0.0; 10]);
    }
    for j in &mut chain.joints {
        j.armature = 0.0;
    }
    let mut dynws = Dynamics::new(&chain);
    let (count, failed) = allocations_in(|| {
        (0..100)
            .filter(|_| {
                black_box(&mut dynws)
                    .forward_dynamics(&chain, &[0.1; 3], &[0.0; 3], &[1.0; 3])
                    .is_err()
                    && dynws
                        .forward_dynamics_crba(&chain, &[0.1; 3], &[0.0; 3], &[1.0; 3])
                        .is_err()
            })
            .count()
    });
    assert_eq!(failed, 100);
    assert_eq!(count, 0);
}
