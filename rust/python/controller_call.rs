//! The standalone controller's call path ([`super::controller`]): its arguments read as they
//! are and its outputs made or written, with no conversion in Python.
//!
//! A finite `float` (or `numpy.float64`, or an exact `int`) for t and dt, and a float64 NumPy
//! array of the expected shape with finite entries (any strides) for each vector; x and xdot
//! as 2m numbers or (m, 2). An argument in any other form (a list, an integer array, a NaN, a
//! wrong shape) raises [`Unconverted`] before anything runs: the package then converts it with
//! its one rule for numbers (`avservo._convert`), which either refuses it with the
//! `avservo.ConfigError` naming it or hands over the float64 array, and calls again. So every
//! error message about an argument has one source, and a call with arrays does no Python work.
//!
//! The outputs cross as a tuple in the order of `avservo.ControlOutput`'s fields ([`FIELDS`]),
//! or are written into the arrays of an existing output ([`OutArrays`], checked before the
//! controller runs, so that a refused output leaves the estimates as they were); neither path
//! allocates in Rust.

use nalgebra::SVector;
use numpy::npyffi::NPY_ARRAY_WRITEABLE;
use numpy::{PyArray1, PyArray2, PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyFloat, PyInt, PyString, PyTuple};

use super::convert::to_pyerr;
use crate::algebra::error::Error;

pyo3::create_exception!(
    _core,
    Unconverted,
    pyo3::exceptions::PyException,
    "An argument of a controller call that the core does not read as it is (not a finite \
     float, or not a float64 array of the expected shape with finite entries): \
     avservo.AdaptiveController converts and checks it (avservo._convert) and calls again."
);

pub(super) fn unconverted(what: &str) -> PyErr {
    Unconverted::new_err(format!("{what}: not in the form the core reads directly"))
}

/// The outputs in the order of `avservo.ControlOutput`'s fields.
pub(super) const FIELDS: [&str; 11] = [
    "u",
    "theta_d_rate",
    "theta_k_rate",
    "theta_z_rate",
    "qd_r",
    "qdd_r",
    "s",
    "z_hat",
    "x_d",
    "dx",
    "dxd",
];
const Z_HAT: usize = 7;

/// A finite number given as a `float` (or a subclass: `numpy.float64`) or an exact `int`
/// (not a `bool`); `Err(Unconverted)` otherwise.
pub(super) fn real(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<f64> {
    let v = if let Ok(f) = obj.cast::<PyFloat>() {
        f.value()
    } else if obj.is_exact_instance_of::<PyInt>() {
        // Python's float(int) and `as f64` both round to nearest, ties to even
        obj.extract::<i64>().map_err(|_| unconverted(what))? as f64
    } else {
        return Err(unconverted(what));
    };
    if v.is_finite() {
        Ok(v)
    } else {
        Err(unconverted(what))
    }
}

/// Copies a float64 array of `dst.len()` finite entries into `dst` (in C order, any strides):
/// a 1-D array of that length or, with `points = Some(m)`, also an (m, 2) array.
pub(super) fn read(
    obj: &Bound<'_, PyAny>,
    dst: &mut [f64],
    points: Option<usize>,
    what: &str,
) -> PyResult<()> {
    let a = obj
        .cast::<PyArrayDyn<f64>>()
        .map_err(|_| unconverted(what))?;
    let shape_ok = match a.shape() {
        [n] => *n == dst.len(),
        [r, 2] => points == Some(*r) && 2 * r == dst.len(),
        _ => false,
    };
    if !shape_ok {
        return Err(unconverted(what));
    }
    if !a.is_aligned() {
        return Err(unconverted(what));
    }
    // SAFETY: the entries are copied out at once, with the GIL held (no Python code runs);
    // nothing in this module keeps a reference to them. The view reads only the checked
    // shape, through the array's own strides. (rust-numpy's tracked borrow, skipped here, took
    // about 0.05 us per array, a sixth of the paper's whole call; a controller call holds no
    // array across a GIL release.)
    let view = unsafe { a.as_array() };
    for (d, s) in dst.iter_mut().zip(view.iter()) {
        *d = *s;
    }
    if dst.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(unconverted(what))
    }
}

pub(super) fn read_n<const N: usize>(
    obj: &Bound<'_, PyAny>,
    what: &str,
) -> PyResult<SVector<f64, N>> {
    let mut v = SVector::<f64, N>::zeros();
    read(obj, v.as_mut_slice(), None, what)?;
    Ok(v)
}

/// dt: a finite period > 0.
pub(super) fn period(obj: &Bound<'_, PyAny>) -> PyResult<f64> {
    let dt = real(obj, "dt")?;
    if dt > 0.0 {
        Ok(dt)
    } else {
        Err(unconverted("dt"))
    }
}

/// The sizes of a controller's outputs: n joints, estimates (p, n_k, n_z), m points; the
/// paper's controller gives z_hat as a number and the image arrays as 2 entries, a chain's
/// z_hat as (m,) and the image arrays as (m, 2).
#[derive(Debug, Clone, Copy)]
pub(super) struct Layout {
    pub(super) n: usize,
    pub(super) p: usize,
    pub(super) nk: usize,
    pub(super) nz: usize,
    pub(super) m: usize,
    pub(super) paper: bool,
}

impl Layout {
    /// The shape of output `i` (of [`FIELDS`]); `None` for the paper's z_hat (a number).
    pub(super) fn shape(&self, i: usize) -> Option<([usize; 2], usize)> {
        let one = |k| Some(([k, 0], 1));
        match i {
            0 | 4 | 5 | 6 => one(self.n),
            1 => one(self.p),
            2 => one(self.nk),
            3 => one(self.nz),
            Z_HAT if self.paper => None,
            Z_HAT => one(self.m),
            _ if self.paper => one(2),
            _ => Some(([self.m, 2], 2)),
        }
    }

    fn shape_text(&self, i: usize) -> String {
        match self.shape(i) {
            Some(([a, _], 1)) => format!("({a},)"),
            Some(([a, b], _)) => format!("({a}, {b})"),
            None => "a float".into(),
        }
    }

    /// The outputs as a tuple in the order of [`FIELDS`] (new arrays).
    pub(super) fn tuple<'py>(
        &self,
        py: Python<'py>,
        f: &[&[f64]; 11],
    ) -> PyResult<Bound<'py, PyTuple>> {
        let items: [Bound<'py, PyAny>; 11] = std::array::from_fn(|i| {
            let data = f[i];
            match self.shape(i) {
                None => PyFloat::new(py, data[0]).into_any(),
                Some((_, 1)) => PyArray1::from_slice(py, data).into_any(),
                Some(([r, c], _)) => {
                    let a = PyArray2::<f64>::zeros(py, [r, c], false);
                    // SAFETY: a new (C-contiguous) array that nothing else references yet
                    if let Ok(s) = unsafe { a.as_slice_mut() } {
                        s.copy_from_slice(data);
                    }
                    a.into_any()
                }
            }
        });
        PyTuple::new(py, items)
    }
}

/// The arrays of an output object, checked for writing before the controller runs: float64,
/// the field's shape, C-contiguous, aligned, writeable, and no two sharing memory.
pub(super) struct OutArrays<'py> {
    out: Bound<'py, PyAny>,
    arrays: [Option<Bound<'py, PyArrayDyn<f64>>>; 11],
}

impl<'py> OutArrays<'py> {
    pub(super) fn borrow(
        py: Python<'py>,
        out: &Bound<'py, PyAny>,
        layout: &Layout,
    ) -> PyResult<Self> {
        let mut arrays: [Option<Bound<'py, PyArrayDyn<f64>>>; 11] = Default::default();
        let mut spans = [(0usize, 0usize); 11];
        for (i, slot) in arrays.iter_mut().enumerate() {
            let refuse = |got: String| {
                let expected = match layout.shape(i) {
                    None => "a float (the paper's z_hat, replaced by the call)".to_string(),
                    Some(_) => format!(
                        "a writeable C-contiguous float64 array of shape {}, not sharing memory \
                         with another field (AdaptiveController.new_output() makes them)",
                        layout.shape_text(i)
                    ),
                };
                to_pyerr(
                    py,
                    Error::config(format!("out.{}", FIELDS[i]), expected, got),
                    None,
                )
            };
            let v = out
                .getattr(PyString::intern(py, FIELDS[i]))
                .map_err(|_| refuse("an object without it".into()))?;
            let Some((dims, ndim)) = layout.shape(i) else {
                if v.cast::<PyFloat>().is_err() {
                    return Err(refuse(describe(&v)));
                }
                continue;
            };
            let a = v
                .cast_into::<PyArrayDyn<f64>>()
                .map_err(|e| refuse(describe(e.into_inner().as_any())))?;
            // SAFETY: reads the flags of a live array object
            let writeable = unsafe { (*a.as_array_ptr()).flags } & NPY_ARRAY_WRITEABLE != 0;
            if a.shape() != &dims[..ndim] || !a.is_c_contiguous() || !a.is_aligned() {
                return Err(refuse(describe(a.as_any())));
            }
            if !writeable {
                return Err(refuse("a read-only array".into()));
            }
            let start = a.data() as usize;
            let span = (start, start + 8 * a.len());
            if spans[..i]
                .iter()
                .any(|&(lo, hi)| lo < span.1 && span.0 < hi)
            {
                return Err(refuse("an array sharing memory with another field".into()));
            }
            spans[i] = span;
            *slot = Some(a);
        }
        Ok(OutArrays {
            out: out.clone(),
            arrays,
        })
    }

    pub(super) fn write(self, f: &[&[f64]; 11]) -> PyResult<()> {
        for (i, (slot, data)) in self.arrays.iter().zip(f).enumerate() {
            match slot {
                // SAFETY: checked in `borrow`: a writeable, aligned, C-contiguous float64 array
                // of data.len() entries that shares no memory with the other fields; written
                // with the GIL held, no reference to its data alive in this module
                Some(a) => match unsafe { a.as_slice_mut() } {
                    Ok(s) => s.copy_from_slice(data),
                    Err(e) => return Err(pyo3::exceptions::PyValueError::new_err(e.to_string())),
                },
                None => self
                    .out
                    .setattr(PyString::intern(self.out.py(), FIELDS[i]), data[0])?,
            }
        }
        Ok(())
    }
}

pub(super) fn describe(v: &Bound<'_, PyAny>) -> String {
    match v.cast::<numpy::PyUntypedArray>() {
        Ok(a) => {
            let dtype = a
                .dtype()
                .str()
                .map(|s| s.to_string())
                .unwrap_or_else(|_| "?".into());
            let layout = if a.is_c_contiguous() {
                ""
            } else {
                ", not C-contiguous"
            };
            format!(
                "an array of dtype {dtype} and shape {:?}{layout}",
                a.shape()
            )
        }
        Err(_) => format!(
            "a {}",
            v.get_type()
                .name()
                .map(|s| s.to_string())
                .unwrap_or_default()
        ),
    }
}
