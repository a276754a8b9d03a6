//! Bindings of the baselines on chain scenarios (any arm, m points) in the sampled-data loop:
//! conversion and errors only.

use pyo3::prelude::*;

use super::chain::chain_from_dict;
use super::chain_dict::scenario_of;
use super::convert::to_pyerr;
use super::dict::{
    bad, camera_of, describe, f64_of, gain_of, item, opt_item, points_of, vec_of, R,
};
use super::sampled::{run_with, SamplingCfg};
use crate::algebra::filter::DifferenceFilter;
use crate::control::baselines::chain::{
    ChainComputedTorque, ChainComputedTorqueConfig, ChainDepth, ChainIbvs, ChainIbvsConfig,
    ChainInnerLoop,
};
use crate::loops::sampled::SampledSim;
use crate::plants::chain::ChainPlant;
use crate::runs::chain_scenario::{ChainScenario, GainSpec};

/// The scenario and its plant in the sampled loop (no Lyapunov function: a baseline has no
/// estimates).
fn sampled_sim(
    scenario: &Bound<'_, PyAny>,
    sampling: &SamplingCfg,
) -> R<(ChainScenario, SampledSim<ChainPlant>)> {
    let (sc, _callback) = scenario_of(scenario)?;
    let sampling = sampling.build()?;
    let sim = SampledSim::build(sc.plant(), sampling, &sc.q0, &sc.qd0, sc.duration, None)?;
    Ok((sc, sim))
}

/// A gain given per image coordinate: a number or 2m numbers (the diagonal).
fn per_coordinate(o: &Bound<'_, PyAny>, field: &str, len: usize) -> R<Vec<f64>> {
    match gain_of(o, field)? {
        GainSpec::Scalar(s) => Ok(vec![s; len]),
        GainSpec::Diagonal(d) if d.len() == len => Ok(d),
        _ => Err(bad(
            field,
            format!("a number or {len} numbers (one per image coordinate)"),
            describe(o),
        )),
    }
}

fn ibvs_of(sc: &ChainScenario, d: &Bound<'_, PyAny>) -> R<ChainIbvsConfig> {
    let f = "baseline";
    let (n, m) = (sc.robot.dof(), sc.points.len());
    let (mut chain, mut camera, mut points) = sc.nominal_model()?;
    if let Some(o) = opt_item(d, "nominal_robot") {
        chain = chain_from_dict(&o, "baseline.nominal_robot")?;
    }
    if let Some(o) = opt_item(d, "nominal_camera") {
        camera = camera_of(&o, "baseline.nominal_camera")?;
    }
    if let Some(o) = opt_item(d, "nominal_points") {
        points = points_of(&o, "baseline.nominal_points")?;
    }
    if chain.dof() != n {
        return Err(bad(
            "baseline.nominal_robot",
            format!("a {n}-joint chain like the plant"),
            chain.dof(),
        ));
    }
    if points.len() != m {
        return Err(bad(
            "baseline.nominal_points",
            format!("{m} points like the plant"),
            points.len(),
        ));
    }
    let depth_name: String = item(d, "depth", f)?
        .extract()
        .map_err(|_| bad("baseline.depth", "a string", "something else"))?;
    let depth = match depth_name.as_str() {
        "true" => ChainDepth::true_of(&sc.plant()),
        "nominal" => ChainDepth::Nominal,
        "fixed_initial" => ChainDepth::FixedInitial,
        "fixed" => {
            let o = item(d, "fixed_depth", f)?;
            ChainDepth::Fixed(match f64_of(&o, "baseline.fixed_depth") {
                Ok(z) => vec![z; m],
                Err(_) => vec_of(&o, "baseline.fixed_depth", Some(m))?,
            })
        }
        other => {
            return Err(bad(
                "baseline.depth",
                "one of 'true', 'nominal', 'fixed_initial', 'fixed'",
                other,
            ))
        }
    };
    let inner_name: String = item(d, "inner", f)?
        .extract()
        .map_err(|_| bad("baseline.inner", "a string", "something else"))?;
    let kd = match opt_item(d, "kd") {
        Some(o) => Some(gain_of(&o, "baseline.kd")?.matrix(n, "baseline.kd")?),
        None => None,
    };
    let inner = match inner_name.as_str() {
        "computed_torque" => {
            let feedforward = match opt_item(d, "feedforward_cutoff_hz") {
                Some(o) => Some(DifferenceFilter {
                    cutoff_hz: o.extract::<f64>().map_err(|_| {
                        bad("baseline.feedforward_cutoff_hz", "a number", describe(&o))
                    })?,
                }),
                None => None,
            };
            let mut inner = ChainInnerLoop::computed_torque_default(n);
            if let ChainInnerLoop::ComputedTorque {
                kd: k,
                feedforward: ff,
            } = &mut inner
            {
                if let Some(kd) = kd {
                    *k = kd;
                }
                *ff = feedforward;
            }
            inner
        }
        "pd_gravity" => match kd {
            Some(kd) => ChainInnerLoop::PdGravity { kd },
            None => ChainInnerLoop::pd_gravity_default(&chain, &sc.q0)?,
        },
        other => {
            return Err(bad(
                "baseline.inner",
                "'computed_torque' or 'pd_gravity'",
                other,
            ))
        }
    };
    let mut c = ChainIbvsConfig::new(chain, camera, points, depth, sc.trajectories());
    c.lambda = per_coordinate(&item(d, "lambda", f)?, "baseline.lam", 2 * m)?;
    c.inner = inner;
    Ok(c)
}

/// Runs a chain scenario's plant in its sampled loop with classical IBVS for m points (see
/// `avservo.IBVS`): `ibvs` is a dict with `depth` ("true", "nominal", "fixed_initial",
/// "fixed"), `fixed_depth` (a number or m), `lambda` (a number or 2m), `inner`
/// ("computed_torque", "pd_gravity"), `kd` (None for the default: 50 I, or 50 diag(M_n(q0))
/// for PD + gravity), `feedforward_cutoff_hz` (None: no feed-forward), and optional
/// `nominal_robot`, `nominal_camera`, `nominal_points` replacing those parts of the nominal
/// model (default: the controller's initial estimates of the scenario).
#[pyfunction]
#[pyo3(signature = (scenario, sampling, ibvs, frames = None, plant = None))]
fn chain_simulate_ibvs(
    py: Python<'_>,
    scenario: &Bound<'_, PyAny>,
    sampling: SamplingCfg,
    ibvs: &Bound<'_, PyAny>,
    frames: Option<Py<PyAny>>,
    plant: Option<Py<PyAny>>,
) -> PyResult<Py<PyAny>> {
    let build = || -> R<(SampledSim<ChainPlant>, ChainIbvs, usize)> {
        let (sc, sim) = sampled_sim(scenario, &sampling)?;
        let ctl = ChainIbvs::new(ibvs_of(&sc, ibvs)?)?;
        Ok((sim, ctl, sc.points.len()))
    };
    let (sim, mut ctl, m) = build().map_err(|e| to_pyerr(py, e, None))?;
    run_with(py, &sim, &mut ctl, m, frames, plant)
}

/// Runs a chain scenario's plant in its sampled loop with image-space computed torque on the
/// exact model (the plant's chain, camera and points: the upper bound); `ct` is a dict with
/// `kp`, `kv` (a number, 2m numbers or a 2m x 2m matrix) and `k_null`.
#[pyfunction]
#[pyo3(signature = (scenario, sampling, ct, frames = None, plant = None))]
fn chain_simulate_computed_torque(
    py: Python<'_>,
    scenario: &Bound<'_, PyAny>,
    sampling: SamplingCfg,
    ct: &Bound<'_, PyAny>,
    frames: Option<Py<PyAny>>,
    plant: Option<Py<PyAny>>,
) -> PyResult<Py<PyAny>> {
    let build = || -> R<(SampledSim<ChainPlant>, ChainComputedTorque, usize)> {
        let (sc, sim) = sampled_sim(scenario, &sampling)?;
        let r = 2 * sc.points.len();
        let mut c = ChainComputedTorqueConfig::exact(&sim.plant, sc.trajectories());
        c.kp = gain_of(&item(ct, "kp", "baseline")?, "baseline.kp")?.matrix(r, "baseline.kp")?;
        c.kv = gain_of(&item(ct, "kv", "baseline")?, "baseline.kv")?.matrix(r, "baseline.kv")?;
        c.k_null = f64_of(&item(ct, "k_null", "baseline")?, "baseline.k_null")?;
        Ok((sim, ChainComputedTorque::new(c)?, sc.points.len()))
    };
    let (sim, mut ctl, m) = build().map_err(|e| to_pyerr(py, e, None))?;
    run_with(py, &sim, &mut ctl, m, frames, plant)
}

pub(super) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(chain_simulate_ibvs, m)?)?;
    m.add_function(wrap_pyfunction!(chain_simulate_computed_torque, m)?)?;
    Ok(())
}
