//! A complete description of a Section IV run on a generic chain ([`ChainScenario`]): the true
//! plant, the controller's nominal model and what it treats as uncertain, gains, projection
//! bounds, desired paths, null-space objective, initial state and integration; and the presets
//! (the paper's arm as a chain, PUMA 560, UR5, and the multi-point scenarios).

mod build;
mod presets;
mod spec;

pub use presets::{paper_chain, preset, PRESETS};
pub use spec::{
    BoundsSpec, ChainEstimate, ChainGains, ChainScenario, GainSpec, Initial, ThetaDInit,
};
