//! The chain presets: the paper's arm as a chain, PUMA 560 and UR5 with one or more points.

use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

use nalgebra::{Matrix3, Vector2, Vector3};

use super::spec::{BoundsSpec, ChainEstimate, ChainGains, ChainScenario, GainSpec, ThetaDInit};
use crate::algebra::error::{Error, Result};
use crate::algebra::trajectory::Circle;
use crate::control::multi::Redundancy;
use crate::models::camera::vision::{FeaturePoint, PinholeCamera, Quantity};
use crate::models::robot::chain::{presets, Kinematics, SerialChain};

impl PinholeCamera {
    /// A camera at `eye` looking at `target`, image v axis pointing away from `up` (image u to
    /// the right), with the given intrinsics.
    pub fn look_at(
        eye: Vector3<f64>,
        target: Vector3<f64>,
        up: Vector3<f64>,
        alpha: [f64; 2],
        principal: [f64; 2],
    ) -> Result<Self> {
        let z = target - eye;
        if z.norm() < 1e-9 {
            return Err(Error::config(
                "camera.target",
                "a point distinct from the eye",
                "the eye itself",
            ));
        }
        let z = z.normalize();
        let x = z.cross(&up);
        if x.norm() < 1e-9 {
            return Err(Error::config(
                "camera.up",
                "a direction not parallel to the optical axis",
                "a parallel one",
            ));
        }
        let x = x.normalize();
        let y = z.cross(&x);
        Ok(PinholeCamera {
            rotation: Matrix3::from_columns(&[x, y, z]),
            position: eye,
            alpha_x: alpha[0],
            alpha_y: alpha[1],
            u0: principal[0],
            v0: principal[1],
        })
    }
}

/// Names of the chain presets.
pub const PRESETS: [&str; 5] = [
    "paper-chain",
    "puma560",
    "ur5",
    "ur5-triangle",
    "puma560-two-points",
];

fn point_at(chain: &SerialChain, q: &[f64], p: &FeaturePoint) -> Vector3<f64> {
    let mut k = Kinematics::new(chain);
    k.update(q);
    k.point(p.link, &p.offset)
}

/// One of [`PRESETS`].
pub fn preset(name: &str) -> Result<ChainScenario> {
    match name {
        "paper-chain" => Ok(paper_chain()),
        "puma560" => Ok(six_joint(Six::Puma, 1)),
        "ur5" => Ok(six_joint(Six::Ur5, 1)),
        "ur5-triangle" => Ok(six_joint(Six::Ur5, 3)),
        "puma560-two-points" => Ok(six_joint(Six::Puma, 2)),
        other => Err(Error::config(
            "name",
            format!("one of {}", PRESETS.join(", ")),
            format!("'{other}'"),
        )),
    }
}

/// The paper's scenario on the paper's arm built as a chain: same camera, path, initial state,
/// gains and estimates of l3 (the feature point's offset), d, alpha_x and alpha_y. One
/// difference: l2 is known. It is a joint translation, which the chain's dynamic regressor Y_d
/// needs exactly (the paper's hand-derived 10 parameters lump it into theta_d instead); so
/// theta_z = [l3, d] with a known part, and theta_k = [alpha_x, alpha_x l3, l3, alpha_y,
/// alpha_y l3]. The dynamics use the chain's base parameters.
pub fn paper_chain() -> ChainScenario {
    let (chain, flange) = presets::paper_arm();
    let point = FeaturePoint {
        link: 2,
        offset: flange.translation.vector,
    };
    let camera = PinholeCamera {
        rotation: Matrix3::from_columns(&[Vector3::y(), -Vector3::z(), -Vector3::x()]),
        position: Vector3::new(2.0, 0.0, 0.5),
        alpha_x: 1000.0,
        alpha_y: 1000.0,
        u0: 0.0,
        v0: 0.0,
    };
    let initial = vec![
        ("point0.x".to_string(), 0.4),
        ("camera.x".to_string(), 1.5),
        ("alpha_x".to_string(), 800.0),
        ("alpha_y".to_string(), 800.0),
    ];
    ChainScenario {
        name: "paper-chain".into(),
        robot: chain.clone(),
        camera: camera.clone(),
        points: vec![point],
        estimate: ChainEstimate {
            robot: chain,
            camera,
            points: vec![point],
            initial,
            theta_d: ThetaDInit::Zero,
        },
        uncertain: ["point0.x", "camera.x", "alpha_x", "alpha_y"]
            .iter()
            .map(|s| s.to_string())
            .collect(),
        base_parameters: true,
        gains: ChainGains {
            kp: GainSpec::Scalar(0.3),
            kv: GainSpec::Scalar(0.03),
            alpha: 0.1,
            l_d: GainSpec::Scalar(10.0),
            l_k: GainSpec::Scalar(1e-4),
            // 10x faster depth adaptation drives z_hat through zero inside an RK4 stage
            l_z: GainSpec::Scalar(1e-3),
            k_s: GainSpec::Scalar(0.0),
            scale_by_estimate: true,
            ramp: crate::control::tracker::Ramp::NONE,
            depth_desired: false,
            predict_image: false,
            composite: 0.0,
        },
        // the spec's box for [l3, d] (theta_z is ordered [point0.x, camera.x])
        bounds: BoundsSpec::Explicit {
            min: vec![0.25, 1.3],
            max: vec![0.6, 3.0],
        },
        trajectory: vec![Circle {
            center: Vector2::new(250.0, 250.0),
            radius: 30.0,
            omega: 1.0,
            phase: FRAC_PI_2,
            harmonics: crate::algebra::trajectory::Harmonics::NONE,
        }],
        redundancy: Redundancy::None,
        max_null_speed: None,
        theta_d_bounds: None,
        q0: vec![0.3, -0.6, 0.6],
        qd0: vec![0.0; 3],
        dt: 1e-3,
        duration: 20.0,
    }
}

#[derive(Clone, Copy)]
pub(super) enum Six {
    Puma,
    Ur5,
}

/// PUMA 560 or UR5 with `m` points near the flange, a camera looking at them, a circle (one
/// point), a translating triangle (three) or a pair (two, with joint-limit avoidance in the null
/// space). Uncertain: every point offset (markers at unknown places on the tool), the camera
/// position and the intrinsics (initial estimates 20 % short, camera 5 cm off, alpha 12 % low,
/// principal point 20 px off), and the dynamics (theta_d(0) = 0, base parameters). The joint
/// transforms are the CAD model's, exact: Y_d is built on them.
pub(super) fn six_joint(which: Six, m: usize) -> ChainScenario {
    let (mut chain, flange) = match which {
        Six::Puma => presets::puma560(),
        Six::Ur5 => presets::ur5(),
    };
    let (name, q0): (&str, Vec<f64>) = match (which, m) {
        (Six::Puma, 1) => ("puma560", vec![0.0, FRAC_PI_4, PI, 0.0, FRAC_PI_4, 0.0]),
        (Six::Puma, _) => (
            "puma560-two-points",
            vec![0.0, FRAC_PI_4, PI, 0.0, FRAC_PI_4, 0.0],
        ),
        (Six::Ur5, 1) => ("ur5", vec![0.0, -1.2, 1.4, -1.8, -FRAC_PI_2, 0.0]),
        (Six::Ur5, _) => ("ur5-triangle", vec![0.0, -1.2, 1.4, -1.8, -FRAC_PI_2, 0.0]),
    };
    if let Six::Ur5 = which {
        // reflected rotor inertia of a 100:1 harmonic drive (the published model has none)
        let arm = [0.4, 0.4, 0.4, 0.1, 0.1, 0.1];
        for (j, a) in chain.joints.iter_mut().zip(arm) {
            j.armature = a;
        }
    }
    let tip = flange.translation.vector;
    let rot = flange.rotation.to_rotation_matrix().into_inner();
    // points on the last link: the flange centre, then 6 cm along the flange's x and y axes
    let offsets = [
        Vector3::zeros(),
        Vector3::new(0.06, 0.0, 0.0),
        Vector3::new(0.0, 0.06, 0.0),
    ];
    let points: Vec<FeaturePoint> = offsets[..m]
        .iter()
        .map(|o| FeaturePoint {
            link: 5,
            offset: tip + rot * (o + Vector3::new(0.0, 0.0, 0.03)),
        })
        .collect();
    let centre = points
        .iter()
        .map(|p| point_at(&chain, &q0, p))
        .sum::<Vector3<f64>>()
        / m as f64;
    let eye = centre + Vector3::new(1.4, 0.5, 0.6);
    let camera = PinholeCamera::look_at(eye, centre, Vector3::z(), [800.0, 800.0], [320.0, 240.0])
        .expect("preset camera");
    // desired: the initial image pattern shifted by (25, -20) px, moving on a 20 px circle
    let mut x0 = Vec::with_capacity(m);
    for p in &points {
        let r = point_at(&chain, &q0, p);
        let (_, x, _) = camera.observe(&r, &Vector3::zeros());
        x0.push(x);
    }
    let trajectory = x0
        .iter()
        .map(|x| Circle {
            center: x + Vector2::new(25.0, -20.0),
            radius: 20.0,
            omega: 0.5,
            phase: 0.0,
            harmonics: crate::algebra::trajectory::Harmonics::NONE,
        })
        .collect();
    let uncertain: Vec<String> = ["point_offsets", "camera_position", "intrinsics"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    let mut initial = Vec::new();
    let qs = Quantity::parse(&uncertain, &chain, &points, "uncertain").expect("preset names");
    for q in &qs {
        let v = q.value(&chain, &camera, &points);
        let guess = match q {
            Quantity::Translation { .. } | Quantity::Offset { .. } => 0.8 * v,
            Quantity::CameraPosition(_) => v + 0.05,
            Quantity::AlphaX | Quantity::AlphaY => 0.88 * v,
            Quantity::U0 => v - 20.0,
            Quantity::V0 => v + 20.0,
            Quantity::CameraRotation(..) => v,
        };
        initial.push((q.name(&chain), guess));
    }
    let redundancy = match m {
        2 => Redundancy::JointLimits { gain: 5.0 },
        _ => Redundancy::RestPosture {
            gain: 2.0,
            q_rest: q0.clone(),
        },
    };
    ChainScenario {
        name: name.into(),
        robot: chain.clone(),
        camera: camera.clone(),
        points: points.clone(),
        estimate: ChainEstimate {
            robot: chain,
            camera,
            points,
            initial,
            theta_d: ThetaDInit::Zero,
        },
        uncertain,
        base_parameters: true,
        gains: ChainGains {
            kp: GainSpec::Scalar(0.1),
            kv: GainSpec::Scalar(0.002),
            alpha: 10.0,
            l_d: GainSpec::Scalar(1.0),
            // relative rates (scale_by_estimate); ten times faster L_k drives a depth estimate
            // through zero inside an RK4 stage of ur5-triangle
            l_k: GainSpec::Scalar(0.01),
            l_z: GainSpec::Scalar(0.01),
            k_s: GainSpec::Scalar(5.0),
            scale_by_estimate: true,
            ramp: crate::control::tracker::Ramp::NONE,
            depth_desired: false,
            predict_image: false,
            composite: 0.0,
        },
        bounds: BoundsSpec::Relative {
            relative: 0.3,
            absolute: 0.1,
        },
        trajectory,
        redundancy,
        max_null_speed: None,
        theta_d_bounds: None,
        q0,
        qd0: vec![0.0; 6],
        dt: 1e-3,
        duration: 20.0,
    }
}
