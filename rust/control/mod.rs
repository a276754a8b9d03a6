//! The controllers: functions of what is measured and of their own estimates, never of the
//! plant.
//!
//! - [`tracker`]: the one adaptive tracker, eqs. (9)–(24) and (32)–(46) written once, generic
//!   over the robot side ([`tracker::RobotModel`]) and the camera side
//!   ([`tracker::CameraModel`]).
//! - [`paper_model`]: the seams implemented on the paper's arm and camera.
//! - [`paper`]: the paper's Section III tracker on them, in the paper's fixed sizes; usable on
//!   its own against any plant.
//! - [`multi`]: the Section IV tracker (a serial chain and m points, with a null-space
//!   objective).
//! - [`sampled`]: the controller interface of a fixed-rate loop and the adaptive tracker on it.
//! - [`standalone`]: that tracker driven from outside at a fixed rate (a physics engine, a real
//!   arm), with a pure evaluation at given estimates.
//! - [`predict`]: the image predicted to the control instant from the encoders (the latency
//!   compensation); [`history`]: the encoders' recent readings it and [`composite`] read.
//! - [`composite`]: the composite adaptation, theta_k and theta_z learnt from the prediction
//!   error of successive frames as well.
//! - [`baselines`]: IBVS and computed torque, for comparison.

pub mod baselines;
pub mod composite;
pub mod history;
pub mod multi;
pub mod paper;
pub mod paper_model;
pub mod predict;
pub mod sampled;
pub mod standalone;
pub mod tracker;
