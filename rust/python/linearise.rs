//! Bindings of [`crate::loops::linearise`]: a scenario's closed loop built once, linearised at the
//! states the stiffness check and the loop-aware verdict ask for. Conversion and errors only.

use std::sync::Arc;

use nalgebra::DMatrix;
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use super::chain_dict::PyNullSpace;
use super::convert::to_pyerr;
use super::paper::ScenarioCfg;
use crate::algebra::error::Error;
use crate::loops::linearise::Linearisation;
use crate::loops::monodromy::{self, CameraTiming, Pieces, Schedule};
use crate::loops::multisim::MultiSim;
use crate::loops::sim::Simulation;

enum Inner {
    Paper(Box<Simulation>),
    Chain {
        sim: Box<MultiSim>,
        callback: Option<Arc<PyNullSpace>>,
    },
}

/// A scenario's continuous-time closed loop (its true plant and camera, its controller), to
/// linearise at given states (`crate::loops::linearise`).
#[pyclass(name = "LinearLoop", module = "avservo._core")]
pub(super) struct PyLinearLoop {
    inner: Inner,
}

fn matrix(py: Python<'_>, m: &DMatrix<f64>) -> Py<PyAny> {
    Array2::from_shape_fn((m.nrows(), m.ncols()), |(i, j)| m[(i, j)])
        .into_pyarray(py)
        .into_any()
        .unbind()
}

fn vector(py: Python<'_>, v: Vec<f64>) -> Py<PyAny> {
    PyArray1::from_vec(py, v).into_any().unbind()
}

fn to_dict(py: Python<'_>, l: Linearisation) -> PyResult<Py<PyAny>> {
    let d = PyDict::new(py);
    d.set_item("a", matrix(py, &l.a))?;
    d.set_item("jc", matrix(py, &l.jc))?;
    d.set_item("jp", matrix(py, &l.jp))?;
    d.set_item("jm", matrix(py, &l.jm))?;
    d.set_item("g", matrix(py, &l.g))?;
    d.set_item("p_hat", matrix(py, &l.p_hat))?;
    d.set_item("f0", vector(py, l.f0))?;
    d.set_item("u0", vector(py, l.u0))?;
    d.set_item("rates0", vector(py, l.rates0))?;
    d.set_item("x0", vector(py, l.x0))?;
    d.set_item("xdot0", vector(py, l.xdot0))?;
    Ok(d.into_any().unbind())
}

impl PyLinearLoop {
    /// `paper(loop)` or `chain(loop)`, whichever this is.
    fn with<T>(
        &self,
        paper: impl FnOnce(&Simulation) -> T,
        chain: impl FnOnce(&MultiSim) -> T,
    ) -> T {
        match &self.inner {
            Inner::Paper(sim) => paper(sim),
            Inner::Chain { sim, .. } => chain(sim),
        }
    }
}

#[pymethods]
impl PyLinearLoop {
    /// `kind` "paper" (a dict of `Scenario._to_core`) or "chain" (a dict of
    /// `chain_run._run_dict`); the scenario's sampling is not part of this loop.
    #[new]
    fn new(py: Python<'_>, kind: &str, scenario: &Bound<'_, PyAny>) -> PyResult<Self> {
        let inner = match kind {
            "paper" => {
                let cfg: ScenarioCfg = scenario.extract()?;
                let sim = cfg
                    .build()
                    .and_then(|s| s.simulation())
                    .map_err(|e| to_pyerr(py, e, None))?;
                Inner::Paper(Box::new(sim))
            }
            "chain" => {
                let (sim, _, callback) = super::chain_scenario::build(py, scenario)?;
                Inner::Chain {
                    sim: Box::new(sim),
                    callback,
                }
            }
            other => {
                return Err(to_pyerr(
                    py,
                    Error::config("kind", "\"paper\" or \"chain\"", format!("{other:?}")),
                    None,
                ))
            }
        };
        Ok(PyLinearLoop { inner })
    }

    /// The closed-loop state at t = 0, `[q0, qd0, theta_d, theta_k, theta_z]`.
    fn x0(&self, py: Python<'_>) -> Py<PyAny> {
        vector(
            py,
            self.with(|l| l.x0.as_slice().to_vec(), |l| l.x0.as_slice().to_vec()),
        )
    }

    /// `(n, len(theta_d), len(theta_k), len(theta_z))`.
    fn layout(&self) -> (usize, usize, usize, usize) {
        let l = self.with(|l| l.layout, |l| l.layout);
        (l.n, l.nd, l.nk, l.nz)
    }

    /// The projection's box of theta_z (24): `(min, max)`.
    fn theta_z_bounds(&self, py: Python<'_>) -> (Py<PyAny>, Py<PyAny>) {
        let (lo, hi) = self.with(
            |l| {
                (
                    l.tracker.bounds.min.as_slice().to_vec(),
                    l.tracker.bounds.max.as_slice().to_vec(),
                )
            },
            |l| {
                (
                    l.tracker.bounds.min.as_slice().to_vec(),
                    l.tracker.bounds.max.as_slice().to_vec(),
                )
            },
        );
        (vector(py, lo), vector(py, hi))
    }

    /// The box theta_d is kept in (`Scenario.theta_d_bounds`), `(min, max)` (infinite where
    /// unbounded), or None.
    fn theta_d_bounds(&self, py: Python<'_>) -> Option<(Py<PyAny>, Py<PyAny>)> {
        let b = self.with(
            |l| l.tracker.bounds_d.clone(),
            |l| l.tracker.bounds_d.clone(),
        )?;
        Some((
            vector(py, b.min.as_slice().to_vec()),
            vector(py, b.max.as_slice().to_vec()),
        ))
    }

    /// The loop linearised at `state` and time `t` (`crate::loops::linearise::Loop::linearise`): a
    /// dict of `a`, `jc` (and with `sampled` `jp`, `jm`, `g`) and the values `f0`, `u0`, `rates0`,
    /// `x0`, `xdot0` at the state.
    #[pyo3(signature = (t, state, side, adapt, sampled))]
    fn at(
        &self,
        py: Python<'_>,
        t: f64,
        state: PyReadonlyArray1<'_, f64>,
        side: PyReadonlyArray1<'_, f64>,
        adapt: (bool, bool, bool),
        sampled: bool,
    ) -> PyResult<Py<PyAny>> {
        let s = state.as_slice()?;
        let sd = side.as_slice()?;
        let adapt = [adapt.0, adapt.1, adapt.2];
        let out = match &self.inner {
            Inner::Paper(sim) => sim.linearise(t, s, sd, adapt, sampled),
            Inner::Chain { sim, callback } => {
                let r = sim.linearise(t, s, sd, adapt, sampled);
                if let Some(e) = callback.as_ref().and_then(|c| c.take_error()) {
                    return Err(e);
                }
                r
            }
        };
        to_dict(py, out.map_err(|e| to_pyerr(py, e, None))?)
    }
}

/// What [`loop_monodromy`] returns: `(phi, window, blocks, theta_d_reader)`.
type MapTuple = (
    Py<PyAny>,
    usize,
    Vec<(String, usize, usize)>,
    Option<Py<PyAny>>,
);

fn dmatrix(d: &Bound<'_, PyDict>, key: &str) -> PyResult<DMatrix<f64>> {
    let a: PyReadonlyArray2<'_, f64> = d
        .get_item(key)?
        .ok_or_else(|| PyValueError::new_err(format!("pieces: missing {key:?}")))?
        .extract()?;
    let a = a.as_array();
    Ok(DMatrix::from_fn(a.nrows(), a.ncols(), |i, j| a[[i, j]]))
}

/// The sampled-data loop's map over one window (`crate::loops::monodromy`): `pieces` a dict of
/// the float arrays `ap`, `bp`, `g`, `hx`, `hxd_q`, `hxd_qd`, `p_hat`; `sizes` (n, nd, nk, nz);
/// `camera` (rate_hz, latency, velocity_cutoff_hz) or None. Returns `(phi, window, blocks,
/// theta_d_reader)`, blocks as `(name, start, end)`.
#[pyfunction]
#[pyo3(signature = (pieces, sizes, period, substeps, camera, encoder_cutoff_hz, predict, image_gain))]
#[allow(clippy::too_many_arguments)]
fn loop_monodromy(
    py: Python<'_>,
    pieces: &Bound<'_, PyDict>,
    sizes: (usize, usize, usize, usize),
    period: f64,
    substeps: usize,
    camera: Option<(f64, f64, f64)>,
    encoder_cutoff_hz: Option<f64>,
    predict: bool,
    image_gain: f64,
) -> PyResult<MapTuple> {
    let [ap, bp, g, hx, hxd_q, hxd_qd, p_hat] =
        ["ap", "bp", "g", "hx", "hxd_q", "hxd_qd", "p_hat"].map(|k| dmatrix(pieces, k));
    let (ap, bp, g, hx, hxd_q, hxd_qd, p_hat) = (ap?, bp?, g?, hx?, hxd_q?, hxd_qd?, p_hat?);
    let p = Pieces {
        sizes,
        ap: &ap,
        bp: &bp,
        g: &g,
        hx: &hx,
        hxd_q: &hxd_q,
        hxd_qd: &hxd_qd,
        p_hat: &p_hat,
    };
    let s = Schedule {
        period,
        substeps,
        camera: camera.map(|(rate_hz, latency, velocity_cutoff_hz)| CameraTiming {
            rate_hz,
            latency,
            velocity_cutoff_hz,
        }),
        encoder_cutoff_hz,
        predict,
        image_gain,
    };
    let map = py
        .detach(|| monodromy::monodromy(&p, &s))
        .map_err(|e| to_pyerr(py, e, None))?;
    let reader = map.theta_d_reader.as_ref().map(|w| matrix(py, w));
    Ok((matrix(py, &map.phi), map.window, map.blocks, reader))
}

pub(super) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyLinearLoop>()?;
    m.add_function(wrap_pyfunction!(loop_monodromy, m)?)
}
