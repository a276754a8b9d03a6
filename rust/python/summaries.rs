//! The summaries of a batch, whatever its loop: the runs on a pool of threads with the GIL
//! released, their figures as a dict of columns, and a Ctrl-C that keeps the runs that
//! finished. The continuous-time loops come here whole ([`summarize`]); the sampled-data
//! ones as jobs (`sampled_batch.rs`, through [`run_batch`]).

use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use super::convert::{interrupted_batch, run_detached, to_pyerr};
use crate::algebra::error::Error;
use crate::control::tracker::{CameraModel, RobotModel, Sizes};
use crate::loops::continuous::{Loop, Summary};
use crate::plants::plant::Coupled;

/// Runs `sims` on `workers` threads (every core when None) keeping only their summaries:
/// a dict of columns (numpy arrays, input order): final_error_px, peak_error_px, rms_error_px,
/// tail_peak_error_px (from t = tail_from on), peak_torque_Nm, steps, diverged, t_diverged,
/// and `cause` (a list of str or None). Ctrl-C raises `KeyboardInterrupt` with the columns of
/// the finished runs ([`interrupted_batch`]).
pub(super) fn summarize<P, R, C, S>(
    py: Python<'_>,
    sims: &[Loop<P, R, C, S>],
    workers: Option<usize>,
    tail_from: f64,
) -> PyResult<Py<PyAny>>
where
    P: Coupled<R>,
    R: RobotModel,
    C: CameraModel<R>,
    S: Sizes,
    Loop<P, R, C, S>: Sync,
{
    run_batch(py, workers, |w| {
        crate::runs::batch::summarize_many(sims, w, tail_from)
    })
}

/// `batch(worker count)` with the GIL released: the columns of its summaries, or the
/// `KeyboardInterrupt` of a stopped batch with the columns of the runs that finished.
pub(super) fn run_batch(
    py: Python<'_>,
    workers: Option<usize>,
    batch: impl FnOnce(usize) -> Result<Vec<Option<Summary>>, Error> + Send,
) -> PyResult<Py<PyAny>> {
    let e = |err| to_pyerr(py, err, None);
    let w = crate::runs::batch::worker_count(workers).map_err(e)?;
    let sums = run_detached(py, || batch(w)).map_err(e)?;
    if crate::loops::interrupt::requested() || sums.iter().any(Option::is_none) {
        let finished: Vec<usize> = (0..sums.len()).filter(|&i| sums[i].is_some()).collect();
        let done: Vec<_> = sums.into_iter().flatten().collect();
        return Err(interrupted_batch(py, columns(py, &done)?, finished));
    }
    let sums: Vec<_> = sums.into_iter().flatten().collect();
    columns(py, &sums)
}

/// `tail_from` as a batch of summaries reads it: a finite time (s).
pub(super) fn tail_time(py: Python<'_>, tail_from: f64) -> PyResult<f64> {
    if tail_from.is_finite() {
        return Ok(tail_from);
    }
    Err(to_pyerr(
        py,
        Error::config("tail_from", "a finite time (s)", tail_from),
        None,
    ))
}

/// The columns of [`summarize`] for these runs.
fn columns(py: Python<'_>, sums: &[Summary]) -> PyResult<Py<PyAny>> {
    let col = |f: &dyn Fn(&Summary) -> f64| PyArray1::from_vec(py, sums.iter().map(f).collect());
    let d = PyDict::new(py);
    d.set_item("final_error_px", col(&|s| s.final_error))?;
    d.set_item("peak_error_px", col(&|s| s.peak_error))?;
    d.set_item("rms_error_px", col(&|s| s.rms_error))?;
    d.set_item("tail_peak_error_px", col(&|s| s.tail_peak_error))?;
    d.set_item("peak_torque_Nm", col(&|s| s.peak_torque))?;
    d.set_item("t_diverged", col(&|s| s.t_diverged))?;
    d.set_item(
        "steps",
        PyArray1::from_vec(py, sums.iter().map(|s| s.steps as i64).collect()),
    )?;
    d.set_item(
        "diverged",
        PyArray1::from_vec(py, sums.iter().map(|s| s.diverged()).collect()),
    )?;
    d.set_item(
        "cause",
        sums.iter()
            .map(|s| s.cause.clone())
            .collect::<Vec<Option<String>>>(),
    )?;
    Ok(d.into_any().unbind())
}
