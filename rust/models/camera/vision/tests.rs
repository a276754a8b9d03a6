//! The parameterisation's unit tests.

use super::terms::{is_constant, Probes};
use super::*;

#[test]
fn quantity_names_parse_back() {
    let (chain, _) = crate::models::robot::chain::presets::ur5();
    let pts = [FeaturePoint {
        link: 5,
        offset: Vector3::new(0.0, 0.1, 0.0),
    }];
    let names: Vec<String> = [
        "link_translations",
        "point_offsets",
        "camera_position",
        "alpha_x",
        "u0",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let qs = Quantity::parse(&names, &chain, &pts, "uncertain").unwrap();
    let back: Vec<String> = qs.iter().map(|q| q.name(&chain)).collect();
    assert_eq!(
        Quantity::parse(&back, &chain, &pts, "uncertain").unwrap(),
        qs
    );
    assert!(Quantity::parse(&["nope".to_string()], &chain, &pts, "uncertain").is_err());
}

/// `R_f(q) v` is constant exactly when v lies along the axes of joints 0..=f (here: along
/// a tilted first axis, so that `R_0 v` carries rounding), whatever the length of v: a
/// point 1 mm or 1 km out along the axis is constant, one off it is not.
#[test]
fn constancy_is_along_the_axes_whatever_the_length() {
    let (mut chain, _) = crate::models::robot::chain::presets::ur5();
    let axis = Vector3::new(1.0, 2.0, 3.0).normalize();
    chain.joints[0].axis = axis;
    let off = axis.cross(&Vector3::x()).normalize();
    let probes = Probes::of(&chain);
    for len in [1e-3, 1.0, 1e3] {
        assert!(
            is_constant(&probes, 0, &(axis * len)),
            "{len} along the axis"
        );
        assert!(!is_constant(&probes, 0, &(off * len)), "{len} off the axis");
        assert!(
            !is_constant(&probes, 1, &(axis * len)),
            "{len} moved by joint 1"
        );
    }
    assert!(is_constant(&probes, 0, &Vector3::zeros()));
}
