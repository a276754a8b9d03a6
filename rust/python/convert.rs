//! Conversions between Python values and the core's types, and the core's errors as the
//! Python exception classes; the loops run without the GIL ([`run_detached`]).

use nalgebra::{SMatrix, SVector, Vector3};
use numpy::ndarray::{Array2, Array3};
use numpy::{IntoPyArray, PyArray1};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::algebra::error::Error;
use crate::loops::sim::Record;

pub(crate) fn err_class<'py>(py: Python<'py>, name: &str) -> PyResult<Bound<'py, PyAny>> {
    py.import("avservo._errors")?.getattr(name)
}

/// Runs a loop without the GIL, on a worker thread, while this thread checks Python's signal
/// flag every 10 ms: Ctrl-C stops the loop ([`crate::loops::interrupt`]) and it raises
/// `KeyboardInterrupt`. The NumPy API is loaded before the GIL is released (loading it later,
/// with a KeyboardInterrupt pending, failed with a panic).
pub(crate) fn run_detached<T: Send>(py: Python<'_>, body: impl FnOnce() -> T + Send) -> T {
    let _ = PyArray1::<f64>::zeros(py, 0, false);
    py.detach(|| {
        crate::loops::interrupt::run_polled(
            || Python::attach(|py| py.check_signals().is_err()),
            body,
        )
    })
}

pub(crate) fn interrupted() -> PyErr {
    pyo3::exceptions::PyKeyboardInterrupt::new_err("the batch was interrupted")
}

/// The `KeyboardInterrupt` of a batch that a stop cut short: its `partial` is what the call
/// returns, for the runs that finished (in input order), and `finished` their indices.
pub(crate) fn interrupted_batch(py: Python<'_>, partial: Py<PyAny>, finished: Vec<usize>) -> PyErr {
    let err = interrupted();
    let v = err.value(py);
    if let Err(e) = v
        .setattr("partial", partial)
        .and_then(|_| v.setattr("finished", finished))
    {
        return e;
    }
    err
}

pub(crate) fn to_pyerr(py: Python<'_>, e: Error, partial: Option<Py<PyAny>>) -> PyErr {
    let made = match &e {
        Error::Config {
            field, expected, ..
        } => err_class(py, "ConfigError")
            .and_then(|c| c.call1((e.to_string(), field.clone(), expected.clone()))),
        Error::Divergence { t, cause } => err_class(py, "DivergenceError")
            .and_then(|c| c.call1((e.to_string(), *t, cause.clone(), partial))),
        Error::Interrupted { t } => {
            // as a divergence: the rows recorded before the stop, and its time
            let err = pyo3::exceptions::PyKeyboardInterrupt::new_err(e.to_string());
            let v = err.value(py);
            let set = v
                .setattr("t", *t)
                .and_then(|_| v.setattr("partial", partial));
            return match set {
                Ok(()) => err,
                Err(e) => e,
            };
        }
        Error::Memory { .. } => {
            return pyo3::exceptions::PyMemoryError::new_err(e.to_string());
        }
    };
    match made {
        Ok(obj) => PyErr::from_value(obj),
        Err(err) => err,
    }
}

pub(crate) fn cfg_err(field: &str, expected: String, got: impl std::fmt::Display) -> Error {
    Error::config(field, expected, got)
}

pub(crate) fn vector<const N: usize>(field: &str, v: &[f64]) -> Result<SVector<f64, N>, Error> {
    if v.len() != N {
        return Err(cfg_err(
            field,
            format!("a vector of {N} numbers"),
            format!("{} numbers", v.len()),
        ));
    }
    Ok(SVector::<f64, N>::from_column_slice(v))
}

pub(crate) fn array<const N: usize>(field: &str, v: &[f64]) -> Result<[f64; N], Error> {
    vector::<N>(field, v).map(|x| {
        let mut a = [0.0; N];
        a.copy_from_slice(x.as_slice());
        a
    })
}

pub(crate) fn matrix<const N: usize>(
    field: &str,
    rows: &[Vec<f64>],
) -> Result<SMatrix<f64, N, N>, Error> {
    if rows.len() != N || rows.iter().any(|r| r.len() != N) {
        return Err(cfg_err(
            field,
            format!("a {N}x{N} matrix"),
            format!("{} rows", rows.len()),
        ));
    }
    Ok(SMatrix::<f64, N, N>::from_fn(|i, j| rows[i][j]))
}

pub(crate) fn rows2(py: Python<'_>, v: Vec<f64>, rows: usize) -> PyResult<Py<PyAny>> {
    let cols = v.len().checked_div(rows).unwrap_or(0);
    let a = Array2::from_shape_vec((rows, cols), v)
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok(a.into_pyarray(py).into_any().unbind())
}

/// Image arrays as (rows, m, 2): one layout for every scenario (m = 1 for the paper's arm).
pub(crate) fn rows3(py: Python<'_>, v: Vec<f64>, rows: usize, m: usize) -> PyResult<Py<PyAny>> {
    let a = Array3::from_shape_vec((rows, m, 2), v)
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok(a.into_pyarray(py).into_any().unbind())
}

/// The arrays of a continuous-time run of m points, in the one result layout of
/// `avservo.SimResult`: images (rows, m, 2), depths (rows, m), V (rows,).
pub(crate) fn record_dict(py: Python<'_>, r: Record, m: usize) -> PyResult<Py<PyAny>> {
    let d = PyDict::new(py);
    record_into(py, &d, r, m)?;
    Ok(d.into_any().unbind())
}

/// [`record_dict`] into an existing dict.
pub(crate) fn record_into(
    py: Python<'_>,
    d: &Bound<'_, PyDict>,
    r: Record,
    m: usize,
) -> PyResult<()> {
    let n = r.rows;
    // a controller without estimates, sliding vector (15)/(37) or V (a baseline) recorded NaN
    // there: zero columns (or zero length) instead
    let has = |v: &[f64]| v.iter().all(|x| !x.is_nan());
    let (has_est, has_s, has_v) = (has(&r.theta_d), has(&r.s), has(&r.lyapunov));
    let none = || -> Py<PyAny> {
        Array2::<f64>::zeros((n, 0))
            .into_pyarray(py)
            .into_any()
            .unbind()
    };
    let opt = |v: Vec<f64>, on: bool| -> PyResult<Py<PyAny>> {
        if on {
            rows2(py, v, n)
        } else {
            Ok(none())
        }
    };
    d.set_item("t", PyArray1::from_vec(py, r.t))?;
    d.set_item("q", rows2(py, r.q, n)?)?;
    d.set_item("qd", rows2(py, r.qd, n)?)?;
    d.set_item("x", rows3(py, r.x, n, m)?)?;
    d.set_item("xdot", rows3(py, r.xdot, n, m)?)?;
    d.set_item("x_d", rows3(py, r.x_d, n, m)?)?;
    d.set_item("xd_d", rows3(py, r.xd_d, n, m)?)?;
    d.set_item("u", rows2(py, r.u, n)?)?;
    d.set_item("z", rows2(py, r.z, n)?)?;
    d.set_item("z_hat", rows2(py, r.z_hat, n)?)?;
    d.set_item("s", opt(r.s, has_s)?)?;
    d.set_item("theta_d", opt(r.theta_d, has_est)?)?;
    d.set_item("theta_k", opt(r.theta_k, has_est)?)?;
    d.set_item("theta_z", opt(r.theta_z, has_est)?)?;
    d.set_item(
        "lyapunov",
        PyArray1::from_vec(py, if has_v { r.lyapunov } else { Vec::new() }),
    )?;
    Ok(())
}

pub(crate) fn v3(field: &str, v: &[f64]) -> Result<Vector3<f64>, Error> {
    vector::<3>(field, v)
}

pub(crate) fn mat_py<const R: usize, const C: usize>(
    py: Python<'_>,
    m: &SMatrix<f64, R, C>,
) -> PyResult<Py<PyAny>> {
    let a = Array2::from_shape_fn((R, C), |(i, j)| m[(i, j)]);
    Ok(a.into_pyarray(py).into_any().unbind())
}

pub(crate) fn vec_py<const N: usize>(py: Python<'_>, v: &SVector<f64, N>) -> Py<PyAny> {
    PyArray1::from_slice(py, v.as_slice()).into_any().unbind()
}

/// Saturation fractions per joint.
pub(crate) fn saturation(
    py: Python<'_>,
    d: &Bound<'_, PyDict>,
    counts: &[usize],
    rows: usize,
) -> PyResult<()> {
    let f: Vec<f64> = counts
        .iter()
        .map(|&c| {
            if rows > 0 {
                c as f64 / rows as f64
            } else {
                0.0
            }
        })
        .collect();
    d.set_item("saturation", numpy::PyArray1::from_vec(py, f))
}

/// The arrays of a sampled run of m points: those of [`record_into`] and what the sensors and
/// actuators did (x_meas, xdot_meas, q_meas, qd_meas, u_cmd, the saturation fractions).
pub(crate) fn record_dict_sampled(
    py: Python<'_>,
    r: crate::loops::sampled::SampledRecord,
    m: usize,
) -> PyResult<Py<PyAny>> {
    let d = PyDict::new(py);
    let n = r.run.rows;
    saturation(py, &d, &r.saturated, n)?;
    record_into(py, &d, r.run, m)?;
    d.set_item("x_meas", rows3(py, r.x_meas, n, m)?)?;
    d.set_item("xdot_meas", rows3(py, r.xdot_meas, n, m)?)?;
    d.set_item("q_meas", rows2(py, r.q_meas, n)?)?;
    d.set_item("qd_meas", rows2(py, r.qd_meas, n)?)?;
    d.set_item("u_cmd", rows2(py, r.u_cmd, n)?)?;
    if !r.x_pred.is_empty() {
        d.set_item("x_pred", rows3(py, r.x_pred, n, m)?)?;
        d.set_item("xdot_pred", rows3(py, r.xdot_pred, n, m)?)?;
    }
    Ok(d.into_any().unbind())
}
