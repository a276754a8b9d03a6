//! Reading the values of a scenario dict (numbers, vectors, gains, the camera, the points)
//! with errors that name the field, and writing them back.

use nalgebra::{DMatrix, Matrix3, Vector3};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::algebra::error::Error;
use crate::models::camera::vision::{FeaturePoint, PinholeCamera};
use crate::runs::chain_scenario::GainSpec;

pub(super) type R<T> = Result<T, Error>;

pub(super) fn bad(field: &str, expected: impl Into<String>, got: impl std::fmt::Display) -> Error {
    Error::config(field, expected, got)
}

pub(super) fn item<'py>(d: &Bound<'py, PyAny>, key: &str, field: &str) -> R<Bound<'py, PyAny>> {
    d.get_item(key).map_err(|_| {
        bad(
            &format!("{field}.{key}"),
            "a value (the key is missing)",
            "nothing",
        )
    })
}

pub(super) fn opt_item<'py>(d: &Bound<'py, PyAny>, key: &str) -> Option<Bound<'py, PyAny>> {
    d.get_item(key).ok().filter(|v| !v.is_none())
}

pub(super) fn f64_of(o: &Bound<'_, PyAny>, field: &str) -> R<f64> {
    o.extract::<f64>()
        .map_err(|_| bad(field, "a number", describe(o)))
}

pub(super) fn describe(o: &Bound<'_, PyAny>) -> String {
    o.repr()
        .map(|r| r.to_string())
        .unwrap_or_else(|_| "an unprintable value".into())
}

pub(super) fn vec_of(o: &Bound<'_, PyAny>, field: &str, len: Option<usize>) -> R<Vec<f64>> {
    let v: Vec<f64> = o.extract().map_err(|_| {
        let e = match len {
            Some(n) => format!("{n} numbers"),
            None => "a list of numbers".into(),
        };
        bad(field, e, describe(o))
    })?;
    if let Some(n) = len {
        if v.len() != n {
            return Err(bad(
                field,
                format!("{n} numbers"),
                format!("{} numbers", v.len()),
            ));
        }
    }
    if v.iter().any(|x| !x.is_finite()) {
        return Err(bad(field, "finite numbers", "a non-finite entry"));
    }
    Ok(v)
}

pub(super) fn mat3_of(o: &Bound<'_, PyAny>, field: &str) -> R<Matrix3<f64>> {
    let rows: Vec<Vec<f64>> = o
        .extract()
        .map_err(|_| bad(field, "a 3x3 matrix", describe(o)))?;
    if rows.len() != 3 || rows.iter().any(|r| r.len() != 3) {
        return Err(bad(field, "a 3x3 matrix", format!("{} rows", rows.len())));
    }
    Ok(Matrix3::from_fn(|i, j| rows[i][j]))
}

pub(super) fn gain_of(o: &Bound<'_, PyAny>, field: &str) -> R<GainSpec> {
    if let Ok(s) = o.extract::<f64>() {
        return Ok(GainSpec::Scalar(s));
    }
    if let Ok(d) = o.extract::<Vec<f64>>() {
        return Ok(GainSpec::Diagonal(d));
    }
    if let Ok(rows) = o.extract::<Vec<Vec<f64>>>() {
        let n = rows.len();
        if rows.iter().any(|r| r.len() != n) {
            return Err(bad(field, "a square matrix", "rows of different lengths"));
        }
        return Ok(GainSpec::Full(DMatrix::from_fn(n, n, |i, j| rows[i][j])));
    }
    Err(bad(
        field,
        "a number (times I), a list (diagonal) or a square matrix",
        describe(o),
    ))
}

pub(super) fn camera_of(o: &Bound<'_, PyAny>, field: &str) -> R<PinholeCamera> {
    let c = PinholeCamera {
        rotation: mat3_of(&item(o, "rotation", field)?, &format!("{field}.rotation"))?,
        position: Vector3::from_column_slice(&vec_of(
            &item(o, "position", field)?,
            &format!("{field}.position"),
            Some(3),
        )?),
        alpha_x: f64_of(&item(o, "alpha_x", field)?, &format!("{field}.alpha_x"))?,
        alpha_y: f64_of(&item(o, "alpha_y", field)?, &format!("{field}.alpha_y"))?,
        u0: f64_of(&item(o, "u0", field)?, &format!("{field}.u0"))?,
        v0: f64_of(&item(o, "v0", field)?, &format!("{field}.v0"))?,
    };
    c.validate(field)?;
    Ok(c)
}

pub(super) fn points_of(o: &Bound<'_, PyAny>, field: &str) -> R<Vec<FeaturePoint>> {
    let list: Vec<Bound<'_, PyAny>> = o
        .extract()
        .map_err(|_| bad(field, "a list of {link, offset} dicts", describe(o)))?;
    let mut out = Vec::with_capacity(list.len());
    for (i, p) in list.iter().enumerate() {
        let f = format!("{field}[{i}]");
        let link: i64 = item(p, "link", &f)?
            .extract()
            .map_err(|_| bad(&format!("{f}.link"), "a link index (int)", describe(p)))?;
        if link < 0 {
            return Err(bad(&format!("{f}.link"), "a link index >= 0", link));
        }
        let offset = vec_of(&item(p, "offset", &f)?, &format!("{f}.offset"), Some(3))?;
        out.push(FeaturePoint {
            link: link as usize,
            offset: Vector3::from_column_slice(&offset),
        });
    }
    Ok(out)
}

pub(super) fn gain_py(py: Python<'_>, g: &GainSpec) -> PyResult<Py<PyAny>> {
    Ok(match g {
        GainSpec::Scalar(s) => s.into_pyobject(py)?.into_any().unbind(),
        GainSpec::Diagonal(d) => PyArray1::from_slice(py, d).into_any().unbind(),
        GainSpec::Full(m) => {
            let a = Array2::from_shape_fn((m.nrows(), m.ncols()), |(i, j)| m[(i, j)]);
            a.into_pyarray(py).into_any().unbind()
        }
    })
}

pub(super) fn camera_py(py: Python<'_>, c: &PinholeCamera) -> PyResult<Py<PyAny>> {
    let d = PyDict::new(py);
    let r = Array2::from_shape_fn((3, 3), |(i, j)| c.rotation[(i, j)]);
    d.set_item("rotation", r.into_pyarray(py))?;
    d.set_item("position", PyArray1::from_slice(py, c.position.as_slice()))?;
    d.set_item("alpha_x", c.alpha_x)?;
    d.set_item("alpha_y", c.alpha_y)?;
    d.set_item("u0", c.u0)?;
    d.set_item("v0", c.v0)?;
    Ok(d.into_any().unbind())
}

pub(super) fn points_py(py: Python<'_>, pts: &[FeaturePoint]) -> PyResult<Py<PyAny>> {
    let l = PyList::empty(py);
    for p in pts {
        let d = PyDict::new(py);
        d.set_item("link", p.link)?;
        d.set_item("offset", PyArray1::from_slice(py, p.offset.as_slice()))?;
        l.append(d)?;
    }
    Ok(l.into_any().unbind())
}
