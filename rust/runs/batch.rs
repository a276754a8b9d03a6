//! Many runs at once: a rayon pool runs independent simulations in parallel and returns their
//! results in input order. Every run is exactly what [`Simulation::run_recorded`] or
//! [`Loop::run_summary`] gives on its own (the runs share nothing), so results do not
//! depend on the number of workers. Summaries take any continuous-time loop: the paper's arm
//! ([`Simulation`]) and the chains ([`crate::loops::multisim::MultiSim`]).
//!
//! A requested stop ([`crate::loops::interrupt`]) ends the batch as quickly as one run: a worker
//! looks at the flag before it starts each run (a batch of many short runs, each shorter than a
//! run's own check, would otherwise run to the end), and every run looks at it as it goes. The runs
//! that finished are kept, in input order; the others are `None`.

use rayon::prelude::*;

use crate::algebra::error::{Error, Result};
use crate::control::tracker::{CameraModel, RobotModel, Sizes};
use crate::loops::continuous::Loop;
use crate::loops::sim::{Outcome, Simulation, Summary};
use crate::plants::plant::Coupled;

/// The number of workers to use: `workers`, or every available core when `None`.
pub fn worker_count(workers: Option<usize>) -> Result<usize> {
    match workers {
        Some(0) => Err(Error::config(
            "workers",
            "an integer >= 1 (or None for every core)",
            0,
        )),
        Some(w) => Ok(w),
        None => Ok(std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)),
    }
}

fn pool(workers: usize) -> Result<rayon::ThreadPool> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(workers)
        .build()
        .map_err(|e| Error::config("workers", "a number of threads the system can start", e))
}

/// Runs every simulation, recording every `every`-th step; results in input order. A run that
/// diverges has its error in its own [`Outcome`] and does not affect the others; a run that a
/// requested stop skipped or cut short is `None`. The records of all runs together must fit
/// the memory limit ([`crate::loops::memory::check`]), checked before any run starts.
pub fn run_many(sims: &[Simulation], workers: usize, every: usize) -> Result<Vec<Option<Outcome>>> {
    let mut total = 0.0;
    for (i, s) in sims.iter().enumerate() {
        s.check_recording(every).map_err(|e| prefix(e, i))?;
        total += s.record_bytes(every);
    }
    // every record is held until the batch returns
    crate::loops::memory::check(
        total,
        if every == 1 {
            "scenarios"
        } else {
            "record_every"
        },
        &format!(
            "the records of {} runs (record_every = {every})",
            sims.len()
        ),
        "raise record_every, run fewer scenarios at once, or keep summaries (summary=True)",
    )?;
    let p = pool(workers)?;
    Ok(p.install(|| {
        sims.par_iter()
            .with_max_len(1)
            .map(|s| {
                if crate::loops::interrupt::requested() {
                    return None;
                }
                let o = s.run_recorded(every);
                (!matches!(o.divergence, Some(Error::Interrupted { .. }))).then_some(o)
            })
            .collect()
    }))
}

/// Runs every simulation keeping only its [`Summary`]; results in input order, `None` for a
/// run that a requested stop skipped or cut short.
pub fn summarize_many<P, R, C, S>(
    sims: &[Loop<P, R, C, S>],
    workers: usize,
    tail_from: f64,
) -> Result<Vec<Option<Summary>>>
where
    P: Coupled<R>,
    R: RobotModel,
    C: CameraModel<R>,
    S: Sizes,
    Loop<P, R, C, S>: Sync,
{
    Ok(summaries(&pool(workers)?, sims.par_iter(), |s| {
        s.run_summary(tail_from)
    }))
}

/// One run of a batch of summaries, ready to go: its loop and controller moved in.
pub type SummaryJob = Box<dyn FnOnce() -> Summary + Send>;

/// Runs every job (the sampled-data loops: each owns its controller) keeping its [`Summary`];
/// results in input order, `None` for a run that a requested stop skipped or cut short.
pub fn summarize_jobs(jobs: Vec<SummaryJob>, workers: usize) -> Result<Vec<Option<Summary>>> {
    Ok(summaries(&pool(workers)?, jobs.into_par_iter(), |job| {
        job()
    }))
}

/// `run` of every item on the pool, one item per task, in input order: `None` for a run that a
/// requested stop skipped (looked at before each run starts) or cut short.
fn summaries<I, F>(pool: &rayon::ThreadPool, items: I, run: F) -> Vec<Option<Summary>>
where
    I: IndexedParallelIterator,
    F: Fn(I::Item) -> Summary + Sync + Send,
{
    pool.install(|| {
        items
            .with_max_len(1)
            .map(|item| {
                if crate::loops::interrupt::requested() {
                    return None;
                }
                let r = run(item);
                (!r.interrupted).then_some(r)
            })
            .collect()
    })
}

/// Prefixes a configuration error's field with the index of the scenario it belongs to.
pub fn prefix(e: Error, i: usize) -> Error {
    match e {
        Error::Config {
            field,
            expected,
            got,
        } => Error::Config {
            field: format!("scenarios[{i}].{field}"),
            expected,
            got,
        },
        other => other,
    }
}
