//! The uncertain scalars a user names ([`Quantity`]), and their nominal values.

use std::collections::BTreeMap;

use super::pinhole::{FeaturePoint, PinholeCamera};
use crate::algebra::error::{Error, Result};
use crate::models::robot::chain::SerialChain;

/// An uncertain scalar of the kinematics or the camera.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Quantity {
    /// Component `axis` (0 = x, 1 = y, 2 = z) of joint `joint`'s origin translation.
    Translation {
        joint: usize,
        axis: usize,
    },
    /// Component `axis` of feature point `point`'s offset.
    Offset {
        point: usize,
        axis: usize,
    },
    /// Component of the camera centre.
    CameraPosition(usize),
    /// Entry `(row, col)` of the camera rotation.
    CameraRotation(usize, usize),
    AlphaX,
    AlphaY,
    U0,
    V0,
}

const AXES: [&str; 3] = ["x", "y", "z"];

impl Quantity {
    /// Its name: `{joint}.x`, `point{i}.x`, `camera.x`, `camera.R02`, `alpha_x`, `u0`, ...
    pub fn name(&self, chain: &SerialChain) -> String {
        match *self {
            Quantity::Translation { joint, axis } => {
                format!("{}.{}", chain.joints[joint].name, AXES[axis])
            }
            Quantity::Offset { point, axis } => format!("point{point}.{}", AXES[axis]),
            Quantity::CameraPosition(a) => format!("camera.{}", AXES[a]),
            Quantity::CameraRotation(r, c) => format!("camera.R{r}{c}"),
            Quantity::AlphaX => "alpha_x".into(),
            Quantity::AlphaY => "alpha_y".into(),
            Quantity::U0 => "u0".into(),
            Quantity::V0 => "v0".into(),
        }
    }

    /// Its value in a given model.
    pub fn value(&self, chain: &SerialChain, cam: &PinholeCamera, points: &[FeaturePoint]) -> f64 {
        match *self {
            Quantity::Translation { joint, axis } => {
                chain.joints[joint].origin.translation.vector[axis]
            }
            Quantity::Offset { point, axis } => points[point].offset[axis],
            Quantity::CameraPosition(a) => cam.position[a],
            Quantity::CameraRotation(r, c) => cam.rotation[(r, c)],
            Quantity::AlphaX => cam.alpha_x,
            Quantity::AlphaY => cam.alpha_y,
            Quantity::U0 => cam.u0,
            Quantity::V0 => cam.v0,
        }
    }

    /// Parses names and groups into quantities (sorted, deduplicated). Groups:
    /// `link_translations` (every non-zero component of the nominal joint origins),
    /// `point_offsets` (every non-zero component of the nominal offsets), `camera_position`,
    /// `camera_rotation` (9 entries), `scale_factors` (alpha_x, alpha_y), `principal_point`
    /// (u0, v0), `intrinsics` (all four). Single names as [`Quantity::name`] gives them; a
    /// nominally zero component that is uncertain must be named singly.
    pub fn parse(
        names: &[String],
        chain: &SerialChain,
        points: &[FeaturePoint],
        field: &str,
    ) -> Result<Vec<Quantity>> {
        let mut all = Vec::new();
        let mut singles: BTreeMap<String, Quantity> = BTreeMap::new();
        for (j, jt) in chain.joints.iter().enumerate() {
            for (a, ax) in AXES.iter().enumerate() {
                let q = Quantity::Translation { joint: j, axis: a };
                singles.insert(format!("{}.{ax}", jt.name), q);
            }
        }
        for p in 0..points.len() {
            for (a, ax) in AXES.iter().enumerate() {
                singles.insert(
                    format!("point{p}.{ax}"),
                    Quantity::Offset { point: p, axis: a },
                );
            }
        }
        for (a, ax) in AXES.iter().enumerate() {
            singles.insert(format!("camera.{ax}"), Quantity::CameraPosition(a));
            for c in 0..3 {
                singles.insert(format!("camera.R{a}{c}"), Quantity::CameraRotation(a, c));
            }
        }
        for q in [
            Quantity::AlphaX,
            Quantity::AlphaY,
            Quantity::U0,
            Quantity::V0,
        ] {
            singles.insert(q.name(chain), q);
        }
        for name in names {
            match name.as_str() {
                "link_translations" => {
                    for (j, jt) in chain.joints.iter().enumerate() {
                        for a in 0..3 {
                            if jt.origin.translation.vector[a].abs() > 1e-12 {
                                all.push(Quantity::Translation { joint: j, axis: a });
                            }
                        }
                    }
                }
                "point_offsets" => {
                    for (p, pt) in points.iter().enumerate() {
                        for a in 0..3 {
                            if pt.offset[a].abs() > 1e-12 {
                                all.push(Quantity::Offset { point: p, axis: a });
                            }
                        }
                    }
                }
                "camera_position" => all.extend((0..3).map(Quantity::CameraPosition)),
                "camera_rotation" => {
                    for r in 0..3 {
                        for c in 0..3 {
                            all.push(Quantity::CameraRotation(r, c));
                        }
                    }
                }
                "scale_factors" => all.extend([Quantity::AlphaX, Quantity::AlphaY]),
                "principal_point" => all.extend([Quantity::U0, Quantity::V0]),
                "intrinsics" => all.extend([Quantity::AlphaX, Quantity::AlphaY, Quantity::U0, Quantity::V0]),
                other => match singles.get(other) {
                    Some(q) => all.push(*q),
                    None => {
                        return Err(Error::config(
                            field,
                            "groups link_translations, point_offsets, camera_position, camera_rotation, \
                             scale_factors, principal_point, intrinsics, or single names like \
                             '<joint>.x', 'point0.z', 'camera.y', 'camera.R02', 'alpha_x', 'u0'",
                            format!("'{other}'"),
                        ))
                    }
                },
            }
        }
        all.sort();
        all.dedup();
        Ok(all)
    }
}
