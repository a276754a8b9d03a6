//! Bindings of the Section IV runs on generic chains: the presets, a scenario's summary, its
//! continuous-time and sampled-data runs with their recorded arrays (the scenario dicts are
//! read and written by `chain_dict.rs`). Conversion and errors only.

use std::sync::Arc;

use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use super::chain_dict::{scenario_of, scenario_py, PyNullSpace};
use super::convert::to_pyerr;
use super::dict::bad;
use crate::algebra::error::Error;
use crate::control::multi::NullSpaceFn;
use crate::loops::multisim::MultiSim;
use crate::runs::chain_scenario::{self as cs};

/// Names of the chain presets.
#[pyfunction]
fn chain_scenario_names() -> Vec<String> {
    cs::PRESETS.iter().map(|s| s.to_string()).collect()
}

/// A chain preset as a scenario dict.
#[pyfunction]
fn chain_scenario_preset(py: Python<'_>, name: &str) -> PyResult<Py<PyAny>> {
    let s = cs::preset(name).map_err(|e| to_pyerr(py, e, None))?;
    scenario_py(py, &s)
}

fn info_into(
    py: Python<'_>,
    d: &Bound<'_, PyDict>,
    sim: &crate::loops::multisim::MultiSim,
    init: &cs::Initial,
) -> PyResult<()> {
    let v = &sim.tracker.camera;
    let names_d: Vec<String> = match &sim.tracker.robot.dyn_params {
        crate::control::multi::DynParams::Standard => sim.tracker.chain().parameter_names(),
        crate::control::multi::DynParams::Base(b) => b.names.clone(),
    };
    d.set_item("theta_d_names", names_d)?;
    d.set_item("theta_k_names", v.theta_k_names().to_vec())?;
    d.set_item("theta_z_names", v.theta_z_names().to_vec())?;
    d.set_item("quantity_names", v.quantity_names().to_vec())?;
    d.set_item(
        "theta_d0",
        PyArray1::from_slice(py, init.theta_d.as_slice()),
    )?;
    d.set_item(
        "theta_k0",
        PyArray1::from_slice(py, init.theta_k.as_slice()),
    )?;
    d.set_item(
        "theta_z0",
        PyArray1::from_slice(py, init.theta_z.as_slice()),
    )?;
    d.set_item(
        "theta_z_min",
        PyArray1::from_slice(py, sim.tracker.bounds.min.as_slice()),
    )?;
    d.set_item(
        "theta_z_max",
        PyArray1::from_slice(py, sim.tracker.bounds.max.as_slice()),
    )?;
    let g = &sim.tracker.gains;
    let gd = PyDict::new(py);
    for (name, mat) in [
        ("kp", &g.kp),
        ("kv", &g.kv),
        ("l_d", &g.l_d),
        ("l_k", &g.l_k),
        ("l_z", &g.l_z),
        ("k_s", &g.k_s),
    ] {
        let a = Array2::from_shape_fn((mat.nrows(), mat.ncols()), |(i, j)| mat[(i, j)]);
        gd.set_item(name, a.into_pyarray(py))?;
    }
    // the gain matrices as the controller uses them (L_k, L_z after scale_by_estimate)
    d.set_item("gains", gd)?;
    d.set_item("alpha", g.alpha)?;
    let (td, tk, tz) = sim.truth();
    d.set_item("theta_d_true", PyArray1::from_slice(py, td.as_slice()))?;
    d.set_item("theta_k_true", PyArray1::from_slice(py, tk.as_slice()))?;
    d.set_item("theta_z_true", PyArray1::from_slice(py, tz.as_slice()))?;
    Ok(())
}

/// Builds a scenario (validating it) and returns its parameterisation: names, initial
/// estimates, bounds and (simulation only) the truth.
#[pyfunction]
fn chain_scenario_info(py: Python<'_>, scenario: &Bound<'_, PyAny>) -> PyResult<Py<PyAny>> {
    let (sim, init, _) = build(py, scenario)?;
    let d = PyDict::new(py);
    info_into(py, &d, &sim, &init)?;
    Ok(d.into_any().unbind())
}

/// Runs a chain scenario (RK4, controller at every stage), releasing the GIL (a Python
/// null-space callback re-acquires it). Returns the recorded arrays and the parameterisation;
/// raises DivergenceError with the partial record, or the callback's own exception.
#[pyfunction]
#[pyo3(signature = (scenario, record_every = 1))]
fn chain_simulate(
    py: Python<'_>,
    scenario: &Bound<'_, PyAny>,
    record_every: i64,
) -> PyResult<Py<PyAny>> {
    if record_every < 1 {
        return Err(to_pyerr(
            py,
            bad("record_every", "an integer >= 1", record_every),
            None,
        ));
    }
    let (sim, init, cb) = build(py, scenario)?;
    let m = sim.plant.points.len();
    let every = record_every as usize;
    let (rec, err) = super::convert::run_detached(py, || sim.run(every));
    if let Some(e) = cb.as_ref().and_then(|c| c.take_error()) {
        return Err(e);
    }
    let d = PyDict::new(py);
    super::convert::record_into(py, &d, rec, m)?;
    info_into(py, &d, &sim, &init)?;
    match err {
        None => Ok(d.into_any().unbind()),
        Some(e) => Err(to_pyerr(py, e, Some(d.into_any().unbind()))),
    }
}

/// Runs chain scenarios in continuous time on `workers` threads (every core when None) with
/// the GIL released, keeping only per-run figures: the columns of
/// [`super::summaries::summarize`]. Every scenario is built before any run starts (a bad one
/// raises ConfigError naming `scenarios[i]`). A null-space callback runs Python code at every
/// stage, so a scenario with one is refused: `avservo.simulate_many` runs those one by one.
#[pyfunction]
#[pyo3(signature = (scenarios, workers = None, tail_from = 0.5))]
fn chain_summarize_many(
    py: Python<'_>,
    scenarios: Vec<Bound<'_, PyAny>>,
    workers: Option<usize>,
    tail_from: f64,
) -> PyResult<Py<PyAny>> {
    let tail_from = super::summaries::tail_time(py, tail_from)?;
    let e = |err, i| to_pyerr(py, crate::runs::batch::prefix(err, i), None);
    let mut sims = Vec::with_capacity(scenarios.len());
    for (i, d) in scenarios.iter().enumerate() {
        sims.push(batch_run(d).map_err(|err| e(err, i))?.0);
    }
    super::summaries::summarize(py, &sims, workers, tail_from)
}

/// (bytes, n, m, (p, n_k, n_z)) of [`chain_record_bytes`].
type RecordSizes = (f64, usize, usize, (usize, usize, usize));

/// The bytes a chain scenario's continuous-time run records with `record_every`, and the
/// sizes (n, m, (p, n_k, n_z)) of its sampled-data record (validates the scenario first).
#[pyfunction]
#[pyo3(signature = (scenario, record_every = 1))]
fn chain_record_bytes(
    py: Python<'_>,
    scenario: &Bound<'_, PyAny>,
    record_every: usize,
) -> PyResult<RecordSizes> {
    let (sim, _, _) = build(py, scenario)?;
    let every = record_every.max(1);
    sim.check_rows(every).map_err(|e| to_pyerr(py, e, None))?;
    let l = sim.layout;
    Ok((
        sim.record_bytes(every),
        l.n,
        sim.plant.points.len(),
        (l.nd, l.nk, l.nz),
    ))
}

/// Runs a chain scenario in the sampled-data loop (`sampling`: the same dict as for the paper's
/// scenario) with the paper's controller, the given adaptation laws switched on. Returns the
/// arrays at every control instant (image arrays with 2m columns, depths with m) and the
/// parameterisation; raises DivergenceError with the partial record. `frames`: a Python frame
/// source for the camera (see `sampled::PyFrames`), or None for the exact projection.
#[pyfunction]
#[pyo3(signature = (scenario, sampling, adaptive, frames = None, plant = None))]
fn chain_simulate_sampled(
    py: Python<'_>,
    scenario: &Bound<'_, PyAny>,
    sampling: super::sampled::SamplingCfg,
    adaptive: super::sampled::AdaptiveCfg,
    frames: Option<Py<PyAny>>,
    plant: Option<Py<PyAny>>,
) -> PyResult<Py<PyAny>> {
    let (sim, init, cb) = build(py, scenario)?;
    let e = |err| to_pyerr(py, err, None);
    let sampling = sampling.build().map_err(e)?;
    let m = sim.plant.points.len();
    let info = PyDict::new(py);
    info_into(py, &info, &sim, &init)?;
    let (ss, mut ctl) = sampled_run(sim, &init, sampling, &adaptive).map_err(e)?;
    let res = super::sampled::run_with(py, &ss, &mut ctl, m, frames, plant);
    if let Some(err) = cb.as_ref().and_then(|c| c.take_error()) {
        return Err(err);
    }
    let add_info = |d: &Py<PyAny>| -> PyResult<()> {
        let d = d.bind(py).cast::<PyDict>()?;
        d.update(info.as_mapping())
    };
    match res {
        Ok(d) => {
            add_info(&d)?;
            Ok(d)
        }
        Err(err) => {
            if let Ok(partial) = err.value(py).getattr("partial") {
                if let Ok(pd) = partial.cast::<PyDict>() {
                    pd.update(info.as_mapping())?;
                }
            }
            Err(err)
        }
    }
}

/// A scenario dict built into its run for a batch of summaries, whose runs hold no GIL: a
/// null-space callback (Python at every stage) is refused.
pub(super) fn batch_run(d: &Bound<'_, PyAny>) -> Result<(MultiSim, cs::Initial), Error> {
    let (sc, cb) = scenario_of(d)?;
    if cb.is_some() {
        return Err(Error::config(
            "redundancy.kind",
            "an objective of the core (a callback runs outside the batch of summaries)",
            "callback",
        ));
    }
    sc.build(None)
}

/// A chain's sampled-data loop and the paper's controller for it.
pub(super) type ChainSampled = (
    crate::loops::sampled::SampledSim<crate::plants::chain::ChainPlant>,
    crate::control::sampled::AdaptiveSampled<
        crate::control::multi::ChainModel,
        crate::models::camera::vision::VisionModel,
        crate::control::tracker::DynSizes,
    >,
);

/// A chain's continuous-time run turned into its sampled-data loop behind `sampling`, with the
/// paper's controller at the run's initial estimates (the given adaptation laws on).
pub(super) fn sampled_run(
    sim: MultiSim,
    init: &cs::Initial,
    sampling: crate::loops::sampled::Sampling,
    adaptive: &super::sampled::AdaptiveCfg,
) -> Result<ChainSampled, Error> {
    let n = sim.layout.n;
    let (q0, qd0) = (
        sim.x0.rows(0, n).into_owned(),
        sim.x0.rows(n, n).into_owned(),
    );
    let lyap = sim.lyapunov_function().clone();
    let duration = sim.n_steps as f64 * sim.dt;
    let MultiSim {
        plant: own,
        tracker,
        ..
    } = sim;
    let mut ctl = crate::control::sampled::AdaptiveSampled::build(
        tracker,
        init.theta_d.as_slice(),
        init.theta_k.as_slice(),
        init.theta_z.as_slice(),
        adaptive.adaptation(),
    )?;
    ctl.behind(sampling.camera_timing(), sampling.period)?;
    let ss = crate::loops::sampled::SampledSim::build(
        own,
        sampling,
        q0.as_slice(),
        qd0.as_slice(),
        duration,
        Some(lyap),
    )?;
    Ok((ss, ctl))
}

/// A scenario dict built into its run, with the user's null-space callback (shared with the
/// tracker, so that its first exception can be re-raised). A callback that failed during
/// set-up raises its own exception.
pub(super) fn build(
    py: Python<'_>,
    scenario: &Bound<'_, PyAny>,
) -> PyResult<(MultiSim, cs::Initial, Option<Arc<PyNullSpace>>)> {
    let (sc, cb) = scenario_of(scenario).map_err(|e| to_pyerr(py, e, None))?;
    let cb = cb.map(Arc::new);
    let custom = cb.clone().map(|c| Box::new(c) as Box<dyn NullSpaceFn>);
    let built = sc.build(custom);
    if built.is_err() {
        if let Some(e) = cb.as_ref().and_then(|c| c.take_error()) {
            return Err(e);
        }
    }
    let (sim, init) = built.map_err(|e| to_pyerr(py, e, None))?;
    Ok((sim, init, cb))
}

pub(super) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(chain_scenario_names, m)?)?;
    m.add_function(wrap_pyfunction!(chain_scenario_preset, m)?)?;
    m.add_function(wrap_pyfunction!(chain_scenario_info, m)?)?;
    m.add_function(wrap_pyfunction!(chain_simulate, m)?)?;
    m.add_function(wrap_pyfunction!(chain_summarize_many, m)?)?;
    m.add_function(wrap_pyfunction!(chain_record_bytes, m)?)?;
    m.add_function(wrap_pyfunction!(chain_simulate_sampled, m)?)?;
    Ok(())
}
