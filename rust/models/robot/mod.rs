//! Robot models. Each model holds the true physical model (used by the plant and by tests) and
//! the parameter-free structure (regressors) that the controller uses.
//!
//! - [`arm3`]: the paper's 3-DOF arm (true model, parameter-free regressor).
//! - [`chain`]: generic serial chains of revolute joints: kinematics, recursive dynamics, the
//!   Slotine–Li regressor, identifiable base parameters, presets (PUMA 560, UR5).

pub mod arm3;
pub mod chain;

pub use arm3::{Arm3, Arm3Kinematics, N_THETA_D};
