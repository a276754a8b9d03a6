//! The baselines for any serial chain and m feature points (Section IV's plants), as
//! [`Controller`](crate::control::sampled::Controller)s of the sampled-data loop
//! ([`crate::loops::sampled::SampledSim`] of a [`crate::plants::chain::ChainPlant`]):
//!
//! - [`ChainIbvs`]: classical IBVS with the stacked interaction matrix of the m points,
//!   `qd_cmd = J_img^# (xd_d - Lambda (x - x_d))`, where `J_img` (2m x n) stacks
//!   `L_i(x_i)/z_i J_p,i(q)` of the nominal camera, chain and points and `^#` is a damped
//!   least-squares inverse ([`RelativeDls`]); a joint-space inner loop (computed torque or PD
//!   plus gravity on the nominal chain, [`ChainInnerLoop`]) tracks `qd_cmd`. The depths are the
//!   true ones (an oracle), the nominal model's, or held fixed ([`ChainDepth`]).
//! - [`ChainComputedTorque`]: image-space computed torque with the exact model (the upper
//!   bound): `xdd_cmd = xdd_d - K_v (xdot - xd_d) - K_p (x - x_d)`,
//!   `qdd = J^+ (xdd_cmd - Jdot qd) - k_null (I - J^+ J) qd`, `u = M qdd + C qd + g + F qd`.
//!
//! The paper's law without adaptation and with the depth held fixed are
//! [`crate::control::sampled::AdaptiveSampled`] with [`crate::control::sampled::Adaptation::NONE`]
//! and [`crate::control::sampled::Adaptation::FIXED_DEPTH`] on either seam, as on the paper's arm.
//!
//! On the paper's arm (3 joints, 1 point) the fixed-size baselines of [`crate::control::baselines`]
//! stay in use: their IBVS resolves the minimum-norm point velocity `(L/z)^+ xdot_cmd` through the
//! square manipulator Jacobian, where this one takes the minimum-norm joint velocity of the
//! stacked `J_img`; the computed torque here is the same law (tested to agree on the paper's
//! arm built as a chain).
//!
//! # Geometry (the camera of [`crate::models::camera::vision`])
//! The camera's rotation `R` has the image u axis, the image v axis and the optical axis as
//! columns; a base-frame point `r` has depth `z = R_z'(r - c)` and image point
//! `x = [alpha_x R_u'(r - c)/z + u0, alpha_y R_v'(r - c)/z + v0]`. Its image velocity is
//! `xdot = (1/z) L(x) rdot` with the point-velocity interaction matrix
//! `L(x) = [[alpha_x, 0, -(u - u0)], [0, alpha_y, -(v - v0)]] R'` ([`interaction_matrix`]): the
//! derivative of the projection, `z udot = alpha_x R_u' rdot - (u - u0) zdot` with
//! `zdot = R_z' rdot`. Its rate along the motion is `Ldot rdot = -xdot zdot`, so
//! `xdd = (L rddot - 2 zdot xdot)/z` and, with `rddot = J_p qdd + Jdot_p qd`,
//! `Jdot_img qd = (L Jdot_p qd - 2 zdot xdot)/z`.
//!
//! `update` allocates nothing (every buffer is made at construction) and never panics; it fails
//! with a [`Cause`](crate::algebra::error::Cause) for a measurement that is not finite or of
//! the wrong size, a depth that is not positive, or (computed torque) an image Jacobian that
//! lost rank.

mod checks;
mod computed_torque;
mod dls;
mod ibvs;
mod jacobian;

pub use computed_torque::{ChainComputedTorque, ChainComputedTorqueConfig};
pub use dls::{symmetric_eigen_extremes, RelativeDls};
pub use ibvs::{ChainDepth, ChainIbvs, ChainIbvsConfig, ChainIbvsTerms, ChainInnerLoop};
pub use jacobian::{interaction_matrix, ImageJacobian};

// ---------------------------------------------------------------------------------------------
// Kinematics of the image
// ---------------------------------------------------------------------------------------------

// ---------------------------------------------------------------------------------------------
// Small dense algebra (allocation-free)
// ---------------------------------------------------------------------------------------------

// ---------------------------------------------------------------------------------------------
// IBVS
// ---------------------------------------------------------------------------------------------

// ---------------------------------------------------------------------------------------------
// Computed torque in the image (exact model: the upper bound)
// ---------------------------------------------------------------------------------------------
