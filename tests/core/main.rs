//! The Rust integration tests, one test binary (`cargo test --release --test core`): one link
//! and one monomorphisation of the library's generic code for all of them, instead of one per
//! file (a mutant of cargo-mutants in generic code then rebuilds one binary, not eighteen).
//!
//! The counting global allocator of `common::alloc` is installed for the whole binary; it only
//! counts the allocations of a thread while that thread's flag is set, and the counted regions
//! are serialised, so the zero-allocation tests share the binary with the others. Run one module
//! with a filter: `cargo test --release --test core -- multi::`.

mod common;

mod alloc;
mod baseline_laws;
mod baselines;
mod camera;
mod chain;
mod chain_alloc;
mod chain_baselines;
mod closed_loop;
mod composite;
mod config;
mod control;
mod core_identities;
mod finite;
mod interrupt;
mod isa;
mod linearise;
mod model;
mod monodromy;
mod multi;
mod multi_alloc;
mod orders;
mod projection;
mod ramp;
mod sampled;
mod sensors;
mod vision;
