//! The models of the two sides of the problem, true and nominal alike: the robot (the paper's
//! arm, serial chains) and the camera (the paper's camera, a general pinhole camera with m
//! points). They know nothing of the controller; the controller's seams are implemented on
//! them in [`crate::control`].

pub mod camera;
pub mod robot;
