//! Bindings of the generic serial chains (rust/chain): kinematics, dynamics, the Slotine–Li
//! regressor, base parameters, DH tables and presets. A chain crosses the boundary as a dict
//! (see [`chain_from_dict`]); every result is a numpy array.

use nalgebra::{DMatrix, Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use numpy::ndarray::{Array2, Array3};
use numpy::{IntoPyArray, PyArray1};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use super::convert::to_pyerr;
use crate::algebra::error::Error;
use crate::models::robot::chain::base::BaseParameters;
use crate::models::robot::chain::dynamics::Dynamics;
use crate::models::robot::chain::{
    presets, Inertial, Joint, Kinematics, SerialChain, N_LINK_PARAMS,
};

type R<T> = Result<T, Error>;

/// A short description of a Python object for error messages.
fn describe(o: &Bound<'_, PyAny>) -> String {
    let s = o
        .repr()
        .map(|r| r.to_string())
        .unwrap_or_else(|_| "?".into());
    if s.len() > 80 {
        format!(
            "{}...",
            &s[..s.char_indices().nth(77).map_or(s.len(), |(i, _)| i)]
        )
    } else {
        s
    }
}

fn item<'py>(d: &Bound<'py, PyAny>, key: &str, field: &str) -> R<Bound<'py, PyAny>> {
    d.get_item(key).map_err(|_| {
        Error::config(
            format!("{field}.{key}"),
            "a key of the chain dict",
            "missing",
        )
    })
}

/// A vector of numbers (list, tuple or numpy array), of length `len` when given.
fn vec1(o: &Bound<'_, PyAny>, field: &str, len: Option<usize>) -> R<Vec<f64>> {
    let expected = || match len {
        Some(n) => format!("a vector of {n} numbers"),
        None => "a vector of numbers".to_string(),
    };
    let v: Vec<f64> = o
        .extract()
        .map_err(|_| Error::config(field, expected(), describe(o)))?;
    if let Some(n) = len {
        if v.len() != n {
            return Err(Error::config(
                field,
                expected(),
                format!("{} numbers", v.len()),
            ));
        }
    }
    Ok(v)
}

/// An `(n, cols)` array; `n` fixed when given.
fn vec2(o: &Bound<'_, PyAny>, field: &str, n: Option<usize>, cols: usize) -> R<Vec<Vec<f64>>> {
    let expected = || match n {
        Some(n) => format!("an ({n}, {cols}) array"),
        None => format!("an (n, {cols}) array"),
    };
    let v: Vec<Vec<f64>> = o
        .extract()
        .map_err(|_| Error::config(field, expected(), describe(o)))?;
    if n.is_some_and(|n| v.len() != n) || v.iter().any(|r| r.len() != cols) {
        let shape = format!(
            "{} rows of lengths {:?}",
            v.len(),
            v.iter().map(Vec::len).collect::<Vec<_>>()
        );
        return Err(Error::config(field, expected(), shape));
    }
    Ok(v)
}

/// An `(n, 3, 3)` array.
fn vec3x3(o: &Bound<'_, PyAny>, field: &str, n: usize) -> R<Vec<Matrix3<f64>>> {
    let expected = || format!("an ({n}, 3, 3) array");
    let v: Vec<Vec<Vec<f64>>> = o
        .extract()
        .map_err(|_| Error::config(field, expected(), describe(o)))?;
    if v.len() != n
        || v.iter()
            .any(|m| m.len() != 3 || m.iter().any(|r| r.len() != 3))
    {
        return Err(Error::config(field, expected(), "another shape"));
    }
    Ok(v.iter().map(|m| Matrix3::from_fn(|i, j| m[i][j])).collect())
}

/// A chain from its dict form:
/// `{"joint_names": [str], "origin_rotation": (n, 3, 3), "origin_xyz": (n, 3), "axis": (n, 3),
///   "lower": (n,), "upper": (n,), "armature": (n,), "friction": (n,), "inertia": (n, 10),
///   "gravity": (3,)}` (numpy arrays or nested lists). Shapes are checked here (errors name
/// `{field}.{key}`), then [`SerialChain::validate`] with prefix `field`.
pub(crate) fn chain_from_dict(obj: &Bound<'_, PyAny>, field: &str) -> Result<SerialChain, Error> {
    if obj.cast::<PyDict>().is_err() {
        return Err(Error::config(
            field,
            "a chain dict (joint_names, origin_rotation, ...)",
            describe(obj),
        ));
    }
    let f = |k: &str| format!("{field}.{k}");
    let names_obj = item(obj, "joint_names", field)?;
    let names: Vec<String> = names_obj
        .extract()
        .map_err(|_| Error::config(f("joint_names"), "a list of strings", describe(&names_obj)))?;
    let n = names.len();
    if n == 0 {
        return Err(Error::config(
            f("joint_names"),
            "at least one joint",
            "none",
        ));
    }
    let rot = vec3x3(
        &item(obj, "origin_rotation", field)?,
        &f("origin_rotation"),
        n,
    )?;
    let xyz = vec2(
        &item(obj, "origin_xyz", field)?,
        &f("origin_xyz"),
        Some(n),
        3,
    )?;
    let axis = vec2(&item(obj, "axis", field)?, &f("axis"), Some(n), 3)?;
    let lower = vec1(&item(obj, "lower", field)?, &f("lower"), Some(n))?;
    let upper = vec1(&item(obj, "upper", field)?, &f("upper"), Some(n))?;
    let armature = vec1(&item(obj, "armature", field)?, &f("armature"), Some(n))?;
    let friction = vec1(&item(obj, "friction", field)?, &f("friction"), Some(n))?;
    let inertia = vec2(
        &item(obj, "inertia", field)?,
        &f("inertia"),
        Some(n),
        N_LINK_PARAMS,
    )?;
    let gravity = vec1(&item(obj, "gravity", field)?, &f("gravity"), Some(3))?;
    let mut joints = Vec::with_capacity(n);
    for i in 0..n {
        let r = rot[i];
        let ortho = (r.transpose() * r - Matrix3::identity()).amax();
        if !(ortho < 1e-9 && r.determinant() > 0.0) {
            return Err(Error::config(
                format!("{}[{i}]", f("origin_rotation")),
                "a rotation matrix (orthonormal, det +1)",
                format!("{r:?}"),
            ));
        }
        let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
        joints.push(Joint {
            name: names[i].clone(),
            origin: Isometry3::from_parts(Translation3::new(xyz[i][0], xyz[i][1], xyz[i][2]), q),
            axis: Vector3::new(axis[i][0], axis[i][1], axis[i][2]),
            lower: lower[i],
            upper: upper[i],
            armature: armature[i],
            friction: friction[i],
        });
    }
    let links = inertia
        .iter()
        .map(|p| {
            let mut a = [0.0; N_LINK_PARAMS];
            a.copy_from_slice(p);
            Inertial(a)
        })
        .collect();
    let chain = SerialChain {
        joints,
        links,
        gravity: Vector3::new(gravity[0], gravity[1], gravity[2]),
    };
    chain.validate(field)?;
    Ok(chain)
}

fn arr2(py: Python<'_>, rows: usize, cols: usize, f: impl Fn(usize, usize) -> f64) -> Py<PyAny> {
    Array2::from_shape_fn((rows, cols), |(i, j)| f(i, j))
        .into_pyarray(py)
        .into_any()
        .unbind()
}

fn mat_py(py: Python<'_>, m: &DMatrix<f64>) -> Py<PyAny> {
    arr2(py, m.nrows(), m.ncols(), |i, j| m[(i, j)])
}

fn vec_py(py: Python<'_>, v: &[f64]) -> Py<PyAny> {
    PyArray1::from_slice(py, v).into_any().unbind()
}

fn iso_py(py: Python<'_>, t: &Isometry3<f64>) -> Py<PyAny> {
    let h = t.to_homogeneous();
    arr2(py, 4, 4, |i, j| h[(i, j)])
}

/// The dict form of a chain (see [`chain_from_dict`]).
pub(crate) fn chain_to_dict(py: Python<'_>, chain: &SerialChain) -> PyResult<Py<PyAny>> {
    let n = chain.dof();
    let d = PyDict::new(py);
    let names: Vec<&str> = chain.joints.iter().map(|j| j.name.as_str()).collect();
    d.set_item("joint_names", PyList::new(py, names)?)?;
    let rots: Vec<Matrix3<f64>> = chain
        .joints
        .iter()
        .map(|j| j.origin.rotation.to_rotation_matrix().into_inner())
        .collect();
    let rot = Array3::from_shape_fn((n, 3, 3), |(i, r, c)| rots[i][(r, c)]);
    d.set_item("origin_rotation", rot.into_pyarray(py))?;
    let j = &chain.joints;
    d.set_item(
        "origin_xyz",
        arr2(py, n, 3, |i, k| j[i].origin.translation.vector[k]),
    )?;
    d.set_item("axis", arr2(py, n, 3, |i, k| j[i].axis[k]))?;
    let col = |f: fn(&Joint) -> f64| j.iter().map(f).collect::<Vec<f64>>();
    d.set_item("lower", vec_py(py, &col(|j| j.lower)))?;
    d.set_item("upper", vec_py(py, &col(|j| j.upper)))?;
    d.set_item("armature", vec_py(py, &col(|j| j.armature)))?;
    d.set_item("friction", vec_py(py, &col(|j| j.friction)))?;
    d.set_item(
        "inertia",
        arr2(py, n, N_LINK_PARAMS, |i, k| chain.links[i].0[k]),
    )?;
    d.set_item("gravity", vec_py(py, chain.gravity.as_slice()))?;
    Ok(d.into_any().unbind())
}

/// Runs `f` and maps a [`Error`] to the Python exception.
fn run<T>(py: Python<'_>, f: impl FnOnce() -> R<T>) -> PyResult<T> {
    f().map_err(|e| to_pyerr(py, e, None))
}

/// The chain and the named joint-space vectors (each of length n).
fn chain_and(
    chain: &Bound<'_, PyAny>,
    vs: &[(&Bound<'_, PyAny>, &str)],
) -> R<(SerialChain, Vec<Vec<f64>>)> {
    let c = chain_from_dict(chain, "chain")?;
    let n = c.dof();
    let out = vs
        .iter()
        .map(|(o, name)| vec1(o, name, Some(n)))
        .collect::<R<Vec<_>>>()?;
    Ok((c, out))
}

/// Validates a chain dict (shapes, physical inertials, M(q) positive definite at q = 0).
#[pyfunction]
fn chain_check(py: Python<'_>, chain: &Bound<'_, PyAny>) -> PyResult<()> {
    run(py, || chain_from_dict(chain, "chain").map(|_| ()))
}

/// Poses of the link frames in the base frame at q: (n, 4, 4).
#[pyfunction]
fn chain_fk(py: Python<'_>, chain: &Bound<'_, PyAny>, q: &Bound<'_, PyAny>) -> PyResult<Py<PyAny>> {
    let (c, v) = run(py, || chain_and(chain, &[(q, "q")]))?;
    let n = c.dof();
    let mut kin = Kinematics::new(&c);
    kin.update(&v[0]);
    let a = Array3::from_shape_fn((n, 4, 4), |(i, r, col)| match (r, col) {
        (3, 3) => 1.0,
        (3, _) => 0.0,
        (_, 3) => kin.pos[i][r],
        _ => kin.rot[i][(r, col)],
    });
    Ok(a.into_pyarray(py).into_any().unbind())
}

/// Translational Jacobian (3, n) of the point with `offset` in link `link`'s frame.
#[pyfunction]
fn chain_point_jacobian(
    py: Python<'_>,
    chain: &Bound<'_, PyAny>,
    q: &Bound<'_, PyAny>,
    link: i64,
    offset: &Bound<'_, PyAny>,
) -> PyResult<Py<PyAny>> {
    let (c, v, off) = run(py, || {
        let (c, v) = chain_and(chain, &[(q, "q")])?;
        let off = vec1(offset, "offset", Some(3))?;
        if link < 0 || link as usize >= c.dof() {
            return Err(Error::config(
                "link",
                format!("a link index in 0..{}", c.dof()),
                link,
            ));
        }
        Ok((c, v, off))
    })?;
    let n = c.dof();
    let mut kin = Kinematics::new(&c);
    kin.update(&v[0]);
    let mut jac = vec![0.0; 3 * n];
    kin.point_jacobian(
        link as usize,
        &Vector3::new(off[0], off[1], off[2]),
        &mut jac,
    );
    Ok(arr2(py, 3, n, |i, j| jac[3 * j + i]))
}

/// Inertia matrix M(q) (n, n), armature included.
#[pyfunction]
fn chain_inertia(
    py: Python<'_>,
    chain: &Bound<'_, PyAny>,
    q: &Bound<'_, PyAny>,
) -> PyResult<Py<PyAny>> {
    let (c, v) = run(py, || chain_and(chain, &[(q, "q")]))?;
    let mut d = Dynamics::new(&c);
    Ok(mat_py(py, d.mass_matrix(&c, &v[0])))
}

/// Christoffel-consistent Coriolis matrix C(q, qd) (n, n).
#[pyfunction]
fn chain_coriolis(
    py: Python<'_>,
    chain: &Bound<'_, PyAny>,
    q: &Bound<'_, PyAny>,
    qd: &Bound<'_, PyAny>,
) -> PyResult<Py<PyAny>> {
    let (c, v) = run(py, || chain_and(chain, &[(q, "q"), (qd, "qd")]))?;
    let mut d = Dynamics::new(&c);
    Ok(mat_py(py, d.coriolis_matrix(&c, &v[0], &v[1])))
}

/// Gravity torques g(q) (n,).
#[pyfunction]
fn chain_gravity(
    py: Python<'_>,
    chain: &Bound<'_, PyAny>,
    q: &Bound<'_, PyAny>,
) -> PyResult<Py<PyAny>> {
    let (c, v) = run(py, || chain_and(chain, &[(q, "q")]))?;
    let mut d = Dynamics::new(&c);
    Ok(vec_py(py, d.gravity(&c, &v[0]).as_slice()))
}

/// `M(q) a + C(q, qd) v + g(q) + F v` (n,).
#[pyfunction]
fn chain_slotine_li(
    py: Python<'_>,
    chain: &Bound<'_, PyAny>,
    q: &Bound<'_, PyAny>,
    qd: &Bound<'_, PyAny>,
    v: &Bound<'_, PyAny>,
    a: &Bound<'_, PyAny>,
) -> PyResult<Py<PyAny>> {
    let (c, x) = run(py, || {
        chain_and(chain, &[(q, "q"), (qd, "qd"), (v, "v"), (a, "a")])
    })?;
    let mut d = Dynamics::new(&c);
    Ok(vec_py(
        py,
        d.slotine_li(&c, &x[0], &x[1], &x[2], &x[3]).as_slice(),
    ))
}

/// The Slotine–Li regressor Y (n, 12 n): `Y @ chain_parameters(chain) == chain_slotine_li(...)`.
#[pyfunction]
fn chain_regressor(
    py: Python<'_>,
    chain: &Bound<'_, PyAny>,
    q: &Bound<'_, PyAny>,
    qd: &Bound<'_, PyAny>,
    v: &Bound<'_, PyAny>,
    a: &Bound<'_, PyAny>,
) -> PyResult<Py<PyAny>> {
    let (c, x) = run(py, || {
        chain_and(chain, &[(q, "q"), (qd, "qd"), (v, "v"), (a, "a")])
    })?;
    let mut d = Dynamics::new(&c);
    Ok(mat_py(py, d.regressor(&c, &x[0], &x[1], &x[2], &x[3])))
}

/// The standard parameters (12 n,) in the regressor's column order.
#[pyfunction]
fn chain_parameters(py: Python<'_>, chain: &Bound<'_, PyAny>) -> PyResult<Py<PyAny>> {
    let c = run(py, || chain_from_dict(chain, "chain"))?;
    Ok(vec_py(py, &c.parameters()))
}

/// Names of the standard parameters.
#[pyfunction]
fn chain_parameter_names(py: Python<'_>, chain: &Bound<'_, PyAny>) -> PyResult<Vec<String>> {
    let c = run(py, || chain_from_dict(chain, "chain"))?;
    Ok(c.parameter_names())
}

/// The identifiable base parameters: dict with `independent` (p_b,) column indices, `k`
/// (p_b, 12 n) with theta_b = K theta, `names` and `theta_b` (the chain's own K theta).
#[pyfunction]
#[pyo3(signature = (chain, samples = 200, seed = 0, tol = 1e-10))]
fn chain_base_parameters(
    py: Python<'_>,
    chain: &Bound<'_, PyAny>,
    samples: i64,
    seed: u64,
    tol: f64,
) -> PyResult<Py<PyAny>> {
    let (c, b) = run(py, || {
        let c = chain_from_dict(chain, "chain")?;
        if samples <= 0 || samples > 1_000_000 {
            return Err(Error::config(
                "samples",
                "a number of states in 1..=1000000",
                samples,
            ));
        }
        let b = BaseParameters::new(&c, samples as usize, seed, tol)?;
        Ok((c, b))
    })?;
    let d = PyDict::new(py);
    let idx: Vec<i64> = b.independent.iter().map(|&i| i as i64).collect();
    d.set_item("independent", PyArray1::from_vec(py, idx))?;
    d.set_item("k", mat_py(py, &b.k))?;
    d.set_item("names", b.names.clone())?;
    d.set_item("theta_b", vec_py(py, b.project(&c.parameters()).as_slice()))?;
    Ok(d.into_any().unbind())
}

/// Forward dynamics `qdd = M^-1 (u - C qd - g - F qd)` (n,).
#[pyfunction]
fn chain_forward_dynamics(
    py: Python<'_>,
    chain: &Bound<'_, PyAny>,
    q: &Bound<'_, PyAny>,
    qd: &Bound<'_, PyAny>,
    u: &Bound<'_, PyAny>,
) -> PyResult<Py<PyAny>> {
    let (c, x) = run(py, || chain_and(chain, &[(q, "q"), (qd, "qd"), (u, "u")]))?;
    let mut d = Dynamics::new(&c);
    match d.forward_dynamics(&c, &x[0], &x[1], &x[2]) {
        Ok(qdd) => Ok(vec_py(py, qdd.as_slice())),
        Err(cause) => Err(to_pyerr(
            py,
            Error::config("chain", "a positive definite M(q)", cause.describe()),
            None,
        )),
    }
}

/// A chain from a DH table: rows (n, 4) of (theta_offset, d, a, alpha), `modified` for
/// Craig's convention, `inertia` (n, 10) in the DH frames. Returns (chain dict, flange 4x4).
#[pyfunction]
fn chain_from_dh(
    py: Python<'_>,
    rows: &Bound<'_, PyAny>,
    modified: bool,
    inertia: &Bound<'_, PyAny>,
    armature: &Bound<'_, PyAny>,
    friction: &Bound<'_, PyAny>,
    gravity: &Bound<'_, PyAny>,
) -> PyResult<(Py<PyAny>, Py<PyAny>)> {
    let (c, flange) = run(py, || {
        let r = vec2(rows, "rows", None, 4)?;
        let n = r.len();
        let rows: Vec<[f64; 4]> = r.iter().map(|x| [x[0], x[1], x[2], x[3]]).collect();
        let inertials: Vec<Inertial> = vec2(inertia, "inertia", Some(n), N_LINK_PARAMS)?
            .iter()
            .map(|p| {
                let mut a = [0.0; N_LINK_PARAMS];
                a.copy_from_slice(p);
                Inertial(a)
            })
            .collect();
        let arm = vec1(armature, "armature", Some(n))?;
        let fr = vec1(friction, "friction", Some(n))?;
        let g = vec1(gravity, "gravity", Some(3))?;
        let (c, flange) = SerialChain::from_dh(
            &rows,
            modified,
            &inertials,
            &arm,
            &fr,
            Vector3::new(g[0], g[1], g[2]),
        )?;
        c.validate("chain")?;
        Ok((c, flange))
    })?;
    Ok((chain_to_dict(py, &c)?, iso_py(py, &flange)))
}

/// A preset chain: `"paper_arm"`, `"puma560"` or `"ur5"`. Returns (chain dict, flange 4x4).
#[pyfunction]
fn chain_preset(py: Python<'_>, name: &str) -> PyResult<(Py<PyAny>, Py<PyAny>)> {
    let (c, flange) = run(py, || match name {
        "paper_arm" => Ok(presets::paper_arm()),
        "puma560" => Ok(presets::puma560()),
        "ur5" => Ok(presets::ur5()),
        other => Err(Error::config(
            "name",
            "one of 'paper_arm', 'puma560', 'ur5'",
            format!("'{other}'"),
        )),
    })?;
    Ok((chain_to_dict(py, &c)?, iso_py(py, &flange)))
}

pub(super) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(chain_check, m)?)?;
    m.add_function(wrap_pyfunction!(chain_fk, m)?)?;
    m.add_function(wrap_pyfunction!(chain_point_jacobian, m)?)?;
    m.add_function(wrap_pyfunction!(chain_inertia, m)?)?;
    m.add_function(wrap_pyfunction!(chain_coriolis, m)?)?;
    m.add_function(wrap_pyfunction!(chain_gravity, m)?)?;
    m.add_function(wrap_pyfunction!(chain_slotine_li, m)?)?;
    m.add_function(wrap_pyfunction!(chain_regressor, m)?)?;
    m.add_function(wrap_pyfunction!(chain_parameters, m)?)?;
    m.add_function(wrap_pyfunction!(chain_parameter_names, m)?)?;
    m.add_function(wrap_pyfunction!(chain_base_parameters, m)?)?;
    m.add_function(wrap_pyfunction!(chain_forward_dynamics, m)?)?;
    m.add_function(wrap_pyfunction!(chain_from_dh, m)?)?;
    m.add_function(wrap_pyfunction!(chain_preset, m)?)?;
    Ok(())
}
