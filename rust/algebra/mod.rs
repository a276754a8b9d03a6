//! The bottom layer: what every other layer may use and which imports nothing of the crate
//! above it.
//!
//! - [`error`]: the crate's [`Error`](error::Error) and the divergence [`Cause`](error::Cause).
//! - [`pinv`]: the small dense algebra of (36)/(40) (Jhat's pseudoinverse, qd_r, qdd_r, u), run
//!   with compile-time sizes for the common shapes, and [`RANK_TOLERANCE`](pinv::RANK_TOLERANCE).
//! - [`trajectory`]: desired image paths.
//! - [`filter`]: the difference filter that estimates a velocity from samples.
//! - [`spd`]: small symmetric positive definite systems in place (Cholesky, solve, inverse).
//! - [`trig`]: the sine and cosine of one angle, one reduction for both.
//! - [`isa`]: the run-time choice of the instruction set for the hot loop (x86-64-v3 or the
//!   portable baseline; bit-identical results).

pub mod error;
pub mod filter;
pub mod isa;
pub mod pinv;
pub mod spd;
pub mod trajectory;
pub mod trig;
