//! Whole runs: descriptions, presets, many runs at once, and the analysis of a recorded run.
//!
//! - [`scenario`]: a full run description and the paper's preset.
//! - [`chain_scenario`]: a Section IV run description and the chain presets.
//! - [`batch`]: many runs in parallel, with their summaries.
//! - [`learning`]: what a run's estimates learnt, re-evaluated from its recorded rows.

pub mod batch;
pub mod chain_scenario;
pub mod learning;
pub mod scenario;
