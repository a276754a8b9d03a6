//! Bindings of [`crate::runs::learning`]: a recorded run re-evaluated with its controller's tracker
//! and its plant's model (the paper's arm or a chain). Conversion and errors only.

use std::sync::Arc;

use numpy::ndarray::{ArrayD, IxDyn};
use numpy::{IntoPyArray, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use super::chain_dict::PyNullSpace;
use super::convert::to_pyerr;
use super::paper::ScenarioCfg;
use crate::algebra::error::Error;
use crate::control::multi::MultiTracker;
use crate::control::paper::AdaptiveTracker;
use crate::plants::chain::ChainPlant;
use crate::plants::plant::Plant;
use crate::runs::learning::{self, EstimateSet, Report, Rows};

enum Inner {
    Paper {
        tracker: Box<AdaptiveTracker>,
        plant: Plant,
    },
    Chain {
        tracker: Box<MultiTracker>,
        plant: ChainPlant,
        callback: Option<Arc<PyNullSpace>>,
    },
}

/// A scenario's controller (its tracker, nominal model, gains and paths) and its plant, to
/// re-evaluate the rows of a run of that scenario (see `crate::runs::learning`).
#[pyclass(name = "Learning", module = "avservo._core")]
pub(super) struct PyLearning {
    inner: Inner,
}

fn array<'py>(d: &Bound<'py, PyDict>, key: &str) -> PyResult<Bound<'py, PyAny>> {
    d.get_item(key)?
        .ok_or_else(|| PyValueError::new_err(format!("rows: missing {key:?}")))
}

fn out_array(py: Python<'_>, v: Vec<f64>, shape: &[usize]) -> PyResult<Py<PyAny>> {
    let a = ArrayD::from_shape_vec(IxDyn(shape), v)
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok(a.into_pyarray(py).into_any().unbind())
}

fn report_dict(py: Python<'_>, r: Report, regressors: bool) -> PyResult<Py<PyAny>> {
    let crate::control::tracker::DynSizes { n, m, p, nk, nz } = r.sizes;
    let t = r.rows;
    let s = r.compensated.len().checked_div(t * n).unwrap_or(1);
    let d = PyDict::new(py);
    d.set_item("qd_r", out_array(py, r.qd_r, &[t, n])?)?;
    d.set_item("qdd_r", out_array(py, r.qdd_r, &[t, n])?)?;
    d.set_item("required", out_array(py, r.required, &[t, n])?)?;
    d.set_item("z", out_array(py, r.z, &[t, m])?)?;
    d.set_item("jacobian", out_array(py, r.jacobian, &[t, 2 * m, n])?)?;
    d.set_item("compensated", out_array(py, r.compensated, &[s, t, n])?)?;
    d.set_item("z_hat", out_array(py, r.z_hat, &[s, t, m])?)?;
    d.set_item("jhat", out_array(py, r.jhat, &[s, t, 2 * m, n])?)?;
    if regressors {
        d.set_item("y_d", out_array(py, r.y_d, &[t, n, p])?)?;
        d.set_item("y_k", out_array(py, r.y_k, &[t, 2 * m, nk])?)?;
        d.set_item("y_z", out_array(py, r.y_z, &[t, m, nz])?)?;
    }
    Ok(d.into_any().unbind())
}

#[pymethods]
impl PyLearning {
    /// The paper's arm: a scenario dict of `avservo.Scenario._to_core` (its controller and
    /// its plant).
    #[staticmethod]
    fn paper(py: Python<'_>, cfg: ScenarioCfg) -> PyResult<Self> {
        let sc = cfg.build().map_err(|e| to_pyerr(py, e, None))?;
        let tracker = sc.tracker().map_err(|e| to_pyerr(py, e, None))?;
        let plant = Plant {
            robot: sc.robot.clone(),
            camera: sc.camera.clone(),
        };
        Ok(PyLearning {
            inner: Inner::Paper {
                tracker: Box::new(tracker),
                plant,
            },
        })
    }

    /// A chain scenario dict (with its null-space callback, if any).
    #[staticmethod]
    fn chain(py: Python<'_>, scenario: &Bound<'_, PyAny>) -> PyResult<Self> {
        let (sim, _, callback) = super::chain_scenario::build(py, scenario)?;
        Ok(PyLearning {
            inner: Inner::Chain {
                tracker: Box::new(sim.tracker),
                plant: sim.plant,
                callback,
            },
        })
    }

    /// Re-evaluates the rows (a dict of C-contiguous float arrays: t (T,); q, qd, x, xdot, the
    /// controller's measurement; q_true, qd_true; theta_d, theta_k, theta_z (T, .)) with the
    /// recorded estimates and each fixed set `(theta_d, theta_k, theta_z)` of `sets`. Returns
    /// qd_r, qdd_r, required (T, n), z (T, m), jacobian (T, 2m, n), compensated (S, T, n),
    /// z_hat (S, T, m), jhat (S, T, 2m, n) and, with `regressors`, y_d (T, n, p), y_k
    /// (T, 2m, n_k), y_z (T, m, n_z).
    #[pyo3(signature = (rows, sets, regressors = false))]
    fn evaluate(
        &self,
        py: Python<'_>,
        rows: &Bound<'_, PyDict>,
        sets: Vec<(Vec<f64>, Vec<f64>, Vec<f64>)>,
        regressors: bool,
    ) -> PyResult<Py<PyAny>> {
        let t: PyReadonlyArray1<'_, f64> = array(rows, "t")?.extract()?;
        let mut two = Vec::new();
        for key in [
            "q", "qd", "x", "xdot", "q_true", "qd_true", "theta_d", "theta_k", "theta_z",
        ] {
            let a: PyReadonlyArray2<'_, f64> = array(rows, key)?.extract()?;
            two.push(a);
        }
        let slices = two
            .iter()
            .map(|a| a.as_slice())
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| PyValueError::new_err(format!("rows: {e}")))?;
        let rows = Rows {
            t: t.as_slice()
                .map_err(|e| PyValueError::new_err(format!("rows: {e}")))?,
            q: slices[0],
            qd: slices[1],
            x: slices[2],
            xdot: slices[3],
            q_true: slices[4],
            qd_true: slices[5],
            theta_d: slices[6],
            theta_k: slices[7],
            theta_z: slices[8],
        };
        let sets: Vec<EstimateSet> = sets
            .into_iter()
            .map(|(theta_d, theta_k, theta_z)| EstimateSet {
                theta_d,
                theta_k,
                theta_z,
            })
            .collect();
        let report: Result<Report, Error> = match &self.inner {
            Inner::Paper { tracker, plant } => {
                learning::evaluate(&**tracker, plant, &rows, &sets, regressors)
            }
            Inner::Chain {
                tracker,
                plant,
                callback,
            } => {
                let r = learning::evaluate(&**tracker, plant, &rows, &sets, regressors);
                if let Some(e) = callback.as_ref().and_then(|c| c.take_error()) {
                    return Err(e);
                }
                r
            }
        };
        report_dict(py, report.map_err(|e| to_pyerr(py, e, None))?, regressors)
    }
}

pub(super) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyLearning>()
}
