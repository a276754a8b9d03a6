//! Camera models.
//!
//! - [`paper`]: the paper's fixed pinhole camera and the parameterisations of Property 4.
//! - [`vision`]: a general pinhole camera and the automatic Y_z, Y_k, Jhat for m points.

pub mod paper;
pub mod vision;
