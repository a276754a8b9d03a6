//! The process-wide knobs: stopping every running loop, its progress, the memory limit of
//! recorded runs.

use pyo3::prelude::*;

use super::convert::to_pyerr;

/// How many runs have started, and the simulated time (s) the latest has reached
/// ([`crate::loops::interrupt::progress`]): a progress bar reads it from another thread while a run
/// holds no GIL.
#[pyfunction]
fn progress() -> (u64, f64) {
    crate::loops::interrupt::progress()
}

/// Asks every running loop to stop (what Ctrl-C does): for a caller whose own threads run
/// `simulate` (a thread pool), whose signals the core cannot see.
#[pyfunction]
fn request_interrupt() {
    crate::loops::interrupt::request();
}

/// Sets the memory limit of recorded runs and batches in bytes (`inf`: no limit), or restores
/// the default (half the available memory) with None.
#[pyfunction]
#[pyo3(signature = (nbytes=None))]
fn set_memory_limit(py: Python<'_>, nbytes: Option<f64>) -> PyResult<()> {
    crate::loops::memory::set_limit(nbytes).map_err(|e| to_pyerr(py, e, None))
}

/// The memory limit in force (bytes) and where it comes from.
#[pyfunction]
fn memory_limit() -> (f64, &'static str) {
    crate::loops::memory::limit()
}

/// The memory available now (bytes): MemAvailable of /proc/meminfo, or 4 GiB where it cannot
/// be read.
#[pyfunction]
fn memory_available() -> f64 {
    crate::loops::memory::available()
}

/// The bytes a sampled-data run records: `rows` rows for n joints, m points and estimates of
/// lengths (p, n_k, n_z).
#[pyfunction]
fn sampled_record_bytes(rows: f64, n: usize, m: usize, dims: (usize, usize, usize)) -> f64 {
    crate::loops::memory::record_bytes(
        rows,
        crate::loops::sampled::SampledRecord::columns(n, m, dims),
    )
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(request_interrupt, m)?)?;
    m.add_function(wrap_pyfunction!(progress, m)?)?;
    m.add_function(wrap_pyfunction!(set_memory_limit, m)?)?;
    m.add_function(wrap_pyfunction!(memory_limit, m)?)?;
    m.add_function(wrap_pyfunction!(memory_available, m)?)?;
    m.add_function(wrap_pyfunction!(sampled_record_bytes, m)?)?;
    Ok(())
}
