//! Generic serial chains of revolute joints: the model (joints, link inertials, armature,
//! viscous friction, limits), the forward kinematics workspace, and the DH builders.
//!
//! Conventions (those of URDF and Pinocchio):
//! - Joint `i` sits at a fixed `origin` (rotation and translation) in the frame of link `i-1`
//!   (link `-1` is the base). Link `i`'s frame is the joint frame rotated by `q_i` about the
//!   unit `axis` (given in the joint frame): `T_i = T_{i-1} * origin_i * Rot(axis_i, q_i)`.
//! - Link `i`'s inertial parameters are the 10 standard ones about link `i`'s frame origin, in
//!   link `i`'s frame, in Pinocchio's order
//!   `[m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]`.
//! - Gravity is a vector in the base frame (e.g. `[0, 0, -9.81]`).
//!
//! Dynamics live in [`dynamics`]; the identifiable base parameters in [`base`].

pub mod base;
pub mod dynamics;
mod kinematics;
pub mod presets;
mod serial;
#[cfg(test)]
mod tests;
mod validate;

pub(crate) use kinematics::{joint_key, joint_key_is, joint_rotation, Geometry};
pub use kinematics::{JointTrig, Kinematics};
pub use serial::{axis_rotation, Inertial, Joint, SerialChain, N_LINK_PARAMS};
