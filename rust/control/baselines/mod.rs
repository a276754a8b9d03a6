//! Baseline controllers to compare the paper's adaptive tracker against, as
//! [`Controller`](crate::control::sampled::Controller)s of the sampled-data loop
//! ([`crate::loops::sampled::SampledSim`]).
//!
//! - [`Ibvs`]: classical image-based visual servoing as ViSP and Corke's toolbox do it, in the
//!   eye-to-hand form of `v = -lambda L^+ e` with the feed-forward of the desired image
//!   velocity: an outer loop commands the feature point's base-frame velocity, resolved into
//!   joint velocities through the nominal manipulator Jacobian, and a joint-space inner loop
//!   (computed torque with the nominal model, or PD plus gravity) tracks them. The interaction
//!   matrix uses the true depth, a fixed depth or the nominal model's current depth
//!   ([`IbvsDepth`]).
//! - [`ComputedTorque`]: task-space computed torque in the image with the exact model, the
//!   upper bound of what any controller can do on a known plant.
//!
//! The paper's controller with its adaptation switched off, and the adaptive Jacobian tracker with
//! the depth held at its initial estimate, are [`crate::control::sampled::AdaptiveSampled`] with
//! [`crate::control::sampled::Adaptation::NONE`] and
//! [`crate::control::sampled::Adaptation::FIXED_DEPTH`].
//!
//! This module's types are written for the paper's arm and camera (3 joints, 1 point) in fixed
//! sizes; the same baselines for any serial chain and m feature points are in [`chain`].
//!
//! # Geometry (the camera of [`crate::models::camera::paper`])
//! The camera is fixed and looks along -x of the base, image u along +y and v along -z:
//! `x = [alpha_x r_y / z, alpha_y (h - r_z) / z]`, `z = d - r_x`. The image velocity of the
//! point is `xdot = (1/z) L(x) rdot` with the interaction matrix
//! `L(x) = [[u, alpha_x, 0], [v, 0, -alpha_y]]` ([`interaction_matrix`]); its null space is the
//! camera ray through the point.
//!
//! # What the baselines know
//! Each is given its *model* explicitly at construction: an
//! [`Arm3`](crate::models::robot::Arm3) (lengths, masses, inertias, gravity) and a
//! [`Camera`](crate::models::camera::paper::Camera) (distance, scale factors). Pass the plant's
//! own values for the exact-model variants and wrong ones (e.g. [`paper_estimates_model`]) to
//! see what model errors cost. Nothing reads the plant.
//!
//! `update` allocates nothing and never panics; it fails with a
//! [`Cause`](crate::algebra::error::Cause) when a measurement is not finite, when the depth it uses
//! is not positive, or when a matrix it must invert is singular.

pub mod chain;
mod checks;
mod computed_torque;
mod dls;
mod ibvs;
mod jacobian;

pub use checks::paper_estimates_model;
pub use computed_torque::{ComputedTorque, ComputedTorqueConfig};
pub use dls::{interaction_matrix, min_singular_value, point_velocity_pinv, Dls};
pub use ibvs::{Ibvs, IbvsConfig, IbvsDepth, IbvsTerms, InnerLoop};
pub use jacobian::ImageJacobian;
