//! Helpers shared by the integration tests: the counting allocator of the zero-allocation tests,
//! the deterministic generator and finite differences, and the two-way Lyapunov derivative.
#![allow(dead_code)]

pub mod alloc;
pub mod lyapunov;
pub mod numeric;
pub mod sampled;
