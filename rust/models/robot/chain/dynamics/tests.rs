//! What [`Dynamics::share_joints`] takes over (its private state): the results are the same
//! bits either way (tests/core/chain.rs and `shared_joints_never_change_the_dynamics`), so
//! only the workspace shows whether a fitting rotation was taken and a foreign one refused.
use super::*;
use crate::models::robot::chain::presets;
use nalgebra::UnitQuaternion;

fn taken(d: &Dynamics, kin: &Kinematics) -> Vec<bool> {
    (0..d.n)
        .map(|i| {
            let (r, at, _) = kin.local(i);
            d.work.rot_at[i] == at && d.work.rot[i] == *r
        })
        .collect()
}

#[test]
fn share_joints_takes_the_rotations_of_the_same_geometry_only() {
    let (chain, _) = presets::ur5();
    let n = chain.dof();
    let q = [0.1, -1.0, 1.2, -0.5, 0.7, 0.3];
    let fresh = || {
        let mut d = Dynamics::new(&chain);
        d.gravity(&chain, &[0.0; 6]); // fills its geometry cache
        d
    };
    // the same geometry: every rotation and its angle taken, the geometry remembered
    let mut kin = Kinematics::new(&chain);
    kin.update(&q);
    let mut d = fresh();
    assert!(d.work.matched.is_none());
    d.share_joints(&kin);
    assert_eq!(taken(&d, &kin), vec![true; n]);
    assert!(d
        .work
        .matched
        .as_ref()
        .is_some_and(|g| Arc::ptr_eq(g, kin.geometry())));
    // another geometry: nothing taken, nothing remembered
    let refuses = |geometry: &SerialChain| {
        let mut kin = Kinematics::new(geometry);
        kin.update(&q);
        let mut d = fresh();
        d.share_joints(&kin);
        assert_eq!(taken(&d, &kin), vec![false; n]);
        assert!(d.work.matched.is_none());
    };
    let turned = |j: &mut crate::models::robot::chain::Joint| {
        j.origin.rotation = UnitQuaternion::from_euler_angles(0.1, 0.0, 0.0) * j.origin.rotation;
    };
    // every joint's origin rotated
    let mut other = chain.clone();
    other.joints.iter_mut().for_each(turned);
    refuses(&other);
    // one joint of another geometry is enough to take nothing
    let mut one = chain.clone();
    turned(&mut one.joints[3]);
    refuses(&one);
    // a chain of other joints: nothing taken, no panic
    let (puma, _) = presets::puma560();
    let short = SerialChain {
        joints: puma.joints[..4].to_vec(),
        links: puma.links[..4].to_vec(),
        gravity: puma.gravity,
    };
    let mut kin_short = Kinematics::new(&short);
    kin_short.update(&[0.1, 0.2, 0.3, 0.4]);
    let mut d = fresh();
    let before = d.work.rot.clone();
    d.share_joints(&kin_short);
    assert_eq!(d.work.rot, before);
    assert!(d.work.matched.is_none());
}
