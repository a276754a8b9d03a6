//! The summaries of a batch of sampled-data runs of the paper's controller, the paper's arm
//! and chains alike: each run built with its controller, then all of them on a pool of
//! threads with the GIL released ([`crate::runs::batch::summarize_jobs`]).

use pyo3::prelude::*;

use super::chain_scenario::{batch_run, sampled_run};
use super::convert::to_pyerr;
use super::paper::ScenarioCfg;
use super::sampled::{paper_sampled_run, AdaptiveCfg, SamplingCfg};
use super::summaries::{run_batch, tail_time};
use crate::runs::batch::SummaryJob;

/// Runs the sampled-data scenarios of `items`, each `(chain, scenario dict, sampling dict,
/// adaptation flags)`, with the paper's controller and the camera's exact frames on `workers`
/// threads, keeping only their summaries: the columns of
/// [`super::summaries::summarize`]. Every run is built
/// before any starts (a bad one raises ConfigError naming `scenarios[i]`); a chain's
/// null-space callback is refused (it runs Python at every period).
#[pyfunction]
#[pyo3(signature = (items, workers = None, tail_from = 0.5))]
fn summarize_sampled_many(
    py: Python<'_>,
    items: Vec<(bool, Bound<'_, PyAny>, SamplingCfg, AdaptiveCfg)>,
    workers: Option<usize>,
    tail_from: f64,
) -> PyResult<Py<PyAny>> {
    let tail_from = tail_time(py, tail_from)?;
    let e = |err, i| to_pyerr(py, crate::runs::batch::prefix(err, i), None);
    let mut jobs: Vec<SummaryJob> = Vec::with_capacity(items.len());
    for (i, (chain, d, sampling, adaptive)) in items.iter().enumerate() {
        if *chain {
            let (sim, init) = batch_run(d).map_err(|err| e(err, i))?;
            let smp = sampling.build().map_err(|err| e(err, i))?;
            let (ss, mut ctl) = sampled_run(sim, &init, smp, adaptive).map_err(|err| e(err, i))?;
            jobs.push(Box::new(move || ss.run_summary(&mut ctl, tail_from)));
        } else {
            let cfg: ScenarioCfg = d.extract()?;
            let (ss, mut ctl) =
                paper_sampled_run(&cfg, sampling, adaptive).map_err(|err| e(err, i))?;
            jobs.push(Box::new(move || ss.run_summary(&mut ctl, tail_from)));
        }
    }
    run_batch(py, workers, |w| crate::runs::batch::summarize_jobs(jobs, w))
}

pub(super) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(summarize_sampled_many, m)?)?;
    Ok(())
}
