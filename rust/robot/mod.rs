//! Robot models. Each model file holds the true physical model (used by the plant and by
//! tests) and the parameter-free structure (regressors) that the controller uses.
//!
//! Only the paper's arm exists so far ([`arm3`]).

pub mod arm3;

pub use arm3::{Arm3, Arm3Kinematics, N_THETA_D};
