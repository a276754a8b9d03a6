//! PyO3 bindings (module `avservo._core`): conversion and errors only, no logic.
//!
//! The Python package converts user input (scalars, vectors, matrices) into plain dicts and
//! lists before calling in; this module checks lengths again (so bad input can never panic),
//! builds the Rust types and maps [`Error`] to the Python classes `avservo.ConfigError`
//! (a `ValueError`) and `avservo.DivergenceError` (a `RuntimeError`). The standalone
//! controller's calls, once per control period, read their NumPy arrays as they are instead
//! (`controller_call.rs`).

use pyo3::prelude::*;

mod chain;
mod chain_baselines;
mod chain_dict;
mod chain_scenario;
mod controller;
mod controller_call;
mod convert;
mod dict;
mod learning;
mod linearise;
mod paper;
mod runtime;
mod sampled;
mod sampled_batch;
mod summaries;

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    paper::register(m)?;
    runtime::register(m)?;
    controller::register(m)?;
    sampled::register(m)?;
    chain::register(m)?;
    chain_scenario::register(m)?;
    chain_baselines::register(m)?;
    learning::register(m)?;
    linearise::register(m)?;
    sampled_batch::register(m)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
