//! Preset chains: the paper's arm, the PUMA 560 and the UR5. Each returns the chain and its
//! flange transform (the tool frame in the last link's frame).

use std::f64::consts::{FRAC_PI_2, PI};

use nalgebra::{Isometry3, Matrix3, Vector3};

use super::{Inertial, Joint, SerialChain};
use crate::models::robot::Arm3;

/// The paper's 3-DOF arm ([`Arm3::paper`]) with the feature point (tip of link 3) as the
/// flange origin.
pub fn paper_arm() -> (SerialChain, Isometry3<f64>) {
    paper_arm_from(&Arm3::paper())
}

/// Any [`Arm3`] as a chain, with the same kinematics and dynamics:
/// - joint 1 at the base origin about the vertical z axis; link 1 is a lone inertia `I1`
///   about that axis (no mass: a mass on the axis has no dynamic effect);
/// - joint 2 at height `l1` on link 1, about `-y` (so that `q2` is the elevation: the upper
///   arm points along `c2 x + s2 z`); link 2 lies along its frame's x axis with its centre of
///   mass at `com[0]`, axial inertia `I_a` about x and transverse `I_t` about y and z;
/// - joint 3 at `(l2, 0, 0)` on link 2, about `-y`; link 3 likewise;
/// - flange at `(l3, 0, 0)` on link 3 (the feature point).
pub fn paper_arm_from(arm: &Arm3) -> (SerialChain, Isometry3<f64>) {
    let [l1, l2, l3] = arm.link_lengths;
    let down_y = -Vector3::y();
    let joint = |i: usize, origin: Isometry3<f64>, axis: Vector3<f64>| Joint {
        name: format!("joint{}", i + 1),
        origin,
        axis,
        lower: f64::NEG_INFINITY,
        upper: f64::INFINITY,
        armature: arm.armature[i],
        friction: 0.0,
    };
    let at = |x: f64, z: f64| Isometry3::translation(x, 0.0, z);
    let link = |k: usize| {
        Inertial::from_com(
            arm.masses[k],
            Vector3::new(arm.com[k], 0.0, 0.0),
            Matrix3::from_diagonal(&Vector3::new(
                arm.inertia_axial[k],
                arm.inertia_transverse[k],
                arm.inertia_transverse[k],
            )),
        )
    };
    let mut link1 = [0.0; 10];
    link1[9] = arm.link1_inertia;
    let chain = SerialChain {
        joints: vec![
            joint(0, Isometry3::identity(), Vector3::z()),
            joint(1, at(0.0, l1), down_y),
            joint(2, at(l2, 0.0), down_y),
        ],
        links: vec![Inertial(link1), link(0), link(1)],
        gravity: Vector3::new(0.0, 0.0, -arm.gravity),
    };
    (chain, at(l3, 0.0))
}

/// The Unimation PUMA 560 as in Corke's Robotics Toolbox `mdl_puma560` (standard DH,
/// Armstrong, Khatib and Burdick 1986 inertials with the 1995 corrections): DH `a2 = 0.4318`,
/// `d3 = 0.15005`, `a3 = 0.0203`, `d4 = 0.4318`, twists `[pi/2, 0, -pi/2, pi/2, -pi/2, 0]`;
/// masses, centres of mass and inertias about the centre of mass in the DH link frames;
/// armature `Jm G^2` and viscous friction `B G^2` (motor inertia, motor viscous friction and
/// gear ratio reflected to the link side; Coulomb friction is not modelled); the toolbox's
/// joint limits; gravity `[0, 0, -9.81]`. Joints `joint1` .. `joint6`; the flange is DH frame 6.
/// (As for every DH chain, [`SerialChain::from_dh`] moves the inertials from the DH frames to
/// the chain's link frames, so `parameters()` are about the joint frames, axis `z`.)
pub fn puma560() -> (SerialChain, Isometry3<f64>) {
    let deg = PI / 180.0;
    let rows = [
        [0.0, 0.0, 0.0, FRAC_PI_2],
        [0.0, 0.0, 0.4318, 0.0],
        [0.0, 0.15005, 0.0203, -FRAC_PI_2],
        [0.0, 0.4318, 0.0, FRAC_PI_2],
        [0.0, 0.0, 0.0, -FRAC_PI_2],
        [0.0, 0.0, 0.0, 0.0],
    ];
    let mass = [0.0, 17.4, 4.8, 0.82, 0.34, 0.09];
    let com = [
        [0.0, 0.0, 0.0],
        [-0.3638, 0.006, 0.2275],
        [-0.0203, -0.0141, 0.070],
        [0.0, 0.019, 0.0],
        [0.0, 0.0, 0.0],
        [0.0, 0.0, 0.032],
    ];
    // principal inertias about the centre of mass [Ixx, Iyy, Izz] (products are zero)
    let inertia = [
        [0.0, 0.35, 0.0],
        [0.13, 0.524, 0.539],
        [0.066, 0.086, 0.0125],
        [1.8e-3, 1.3e-3, 1.8e-3],
        [0.3e-3, 0.4e-3, 0.3e-3],
        [0.15e-3, 0.15e-3, 0.04e-3],
    ];
    let jm = [200e-6, 200e-6, 200e-6, 33e-6, 33e-6, 33e-6];
    let gear = [-62.6111, 107.815, -53.7063, 76.0364, 71.923, 76.686];
    let b = [1.48e-3, 0.817e-3, 1.38e-3, 71.2e-6, 82.6e-6, 36.7e-6];
    let qlim = [
        [-160.0, 160.0],
        [-45.0, 225.0],
        [-225.0, 45.0],
        [-110.0, 170.0],
        [-100.0, 100.0],
        [-266.0, 266.0],
    ];
    let inertials: Vec<Inertial> = (0..6)
        .map(|i| {
            Inertial::from_com(
                mass[i],
                Vector3::from(com[i]),
                Matrix3::from_diagonal(&Vector3::from(inertia[i])),
            )
        })
        .collect();
    let armature: Vec<f64> = (0..6).map(|i| jm[i] * gear[i] * gear[i]).collect();
    let friction: Vec<f64> = (0..6).map(|i| b[i] * gear[i] * gear[i]).collect();
    let (mut chain, flange) = SerialChain::from_dh(
        &rows,
        false,
        &inertials,
        &armature,
        &friction,
        Vector3::new(0.0, 0.0, -9.81),
    )
    .expect("the PUMA 560 table is well formed");
    for (j, lim) in chain.joints.iter_mut().zip(qlim) {
        j.lower = lim[0] * deg;
        j.upper = lim[1] * deg;
    }
    (chain, flange)
}

/// The Universal Robots UR5 (CB-series), from UR's published "DH parameters for calculations
/// of kinematics and dynamics": standard DH `d1 = 0.089159`, `a2 = -0.425`, `a3 = -0.39225`,
/// `d4 = 0.10915`, `d5 = 0.09465`, `d6 = 0.0823`, twists `[pi/2, 0, 0, pi/2, -pi/2, 0]`;
/// masses `[3.7, 8.393, 2.33, 1.219, 1.219, 0.1879]` kg and centres of mass in the DH link
/// frames `[0, -0.02561, 0.00193]`, `[0.2125, 0, 0.11336]`, `[0.15, 0, 0.0265]`,
/// `[0, -0.0018, 0.01634]`, `[0, 0.0018, 0.01634]`, `[0, 0, -0.001159]`.
///
/// UR publishes no inertia tensors. Here each link is a uniform solid cylinder about its
/// centre of mass (`I_axial = m r^2 / 2`, `I_transverse = m (3 r^2 + l^2) / 12`), with the radii
/// and lengths of the `ur_description` collision cylinders where sensible: shoulder
/// `r = 0.06, l = 0.15` along joint 1's axis (DH y1); upper arm `r = 0.06, l = 0.425` and
/// forearm `r = 0.06, l = 0.39225` along the arm (DH x); wrists 1 and 2 `r = 0.045, l = 0.12`
/// along their own joint axes (DH y4, y5); wrist 3 `r = 0.0375, l = 0.0345` along joint 6's
/// axis (DH z6). Limits `+-2 pi`, no armature, no friction, gravity `[0, 0, -9.81]`.
/// Joints `shoulder_pan`, `shoulder_lift`, `elbow`, `wrist_1`, `wrist_2`, `wrist_3`; the flange
/// is DH frame 6.
pub fn ur5() -> (SerialChain, Isometry3<f64>) {
    let rows = [
        [0.0, 0.089159, 0.0, FRAC_PI_2],
        [0.0, 0.0, -0.425, 0.0],
        [0.0, 0.0, -0.39225, 0.0],
        [0.0, 0.10915, 0.0, FRAC_PI_2],
        [0.0, 0.09465, 0.0, -FRAC_PI_2],
        [0.0, 0.0823, 0.0, 0.0],
    ];
    let mass = [3.7, 8.393, 2.33, 1.219, 1.219, 0.1879];
    let com = [
        [0.0, -0.02561, 0.00193],
        [0.2125, 0.0, 0.11336],
        [0.15, 0.0, 0.0265],
        [0.0, -0.0018, 0.01634],
        [0.0, 0.0018, 0.01634],
        [0.0, 0.0, -0.001159],
    ];
    // (radius, length, cylinder axis index in the DH frame)
    let cyl = [
        (0.06, 0.15, 1),
        (0.06, 0.425, 0),
        (0.06, 0.39225, 0),
        (0.045, 0.12, 1),
        (0.045, 0.12, 1),
        (0.0375, 0.0345, 2),
    ];
    let inertials: Vec<Inertial> = (0..6)
        .map(|i| {
            let (r, l, ax) = cyl[i];
            let m = mass[i];
            let mut d = Vector3::repeat(m * (3.0 * r * r + l * l) / 12.0);
            d[ax] = 0.5 * m * r * r;
            Inertial::from_com(m, Vector3::from(com[i]), Matrix3::from_diagonal(&d))
        })
        .collect();
    let (mut chain, flange) = SerialChain::from_dh(
        &rows,
        false,
        &inertials,
        &[0.0; 6],
        &[0.0; 6],
        Vector3::new(0.0, 0.0, -9.81),
    )
    .expect("the UR5 table is well formed");
    let names = [
        "shoulder_pan",
        "shoulder_lift",
        "elbow",
        "wrist_1",
        "wrist_2",
        "wrist_3",
    ];
    for (j, name) in chain.joints.iter_mut().zip(names) {
        j.name = name.to_string();
        j.lower = -2.0 * PI;
        j.upper = 2.0 * PI;
    }
    (chain, flange)
}
