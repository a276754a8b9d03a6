//! The paper's 3-DOF anthropomorphic arm (Fig. 1; dynamics from the scenario spec).
//!
//! Joint 1 turns about the vertical base z axis; joints 2 and 3 about horizontal axes normal to
//! the arm's vertical plane; q2 is the upper arm's elevation, q3 the elbow angle relative to it.
//! The feature point is the tip of link 3:
//! `r = [c1 (l2 c2 + l3 c23), s1 (l2 c2 + l3 c23), l1 + l2 s2 + l3 s23]`.
//!
//! [`Arm3`] is the true physical model (the plant's side). [`Arm3Kinematics`] and
//! [`dynamics_regressor`] are parameter-free: they are what the controller may know.

mod arm;
mod inertia;
mod kinematics;
mod regressor;
#[cfg(test)]
mod tests;

pub use arm::Arm3;
pub use inertia::{christoffel_coriolis, Arm3Inertia};
pub use kinematics::{Arm3Kinematics, JointTrig};
pub(crate) use regressor::vec3;
pub use regressor::{
    dynamics_regressor, dynamics_regressor_mul, dynamics_regressor_tr_mul, dynamics_regressor_trig,
    Arm3Model, Arm3Ws, RegressorD, ThetaD, N_THETA_D,
};
