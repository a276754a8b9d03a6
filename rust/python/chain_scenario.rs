//! Bindings of the Section IV runs on generic chains: scenario dicts to [`ChainScenario`] and
//! back, the presets, and the recorded arrays. Conversion and errors only.

use std::sync::{Arc, Mutex};

use nalgebra::{DMatrix, Matrix3, Vector2, Vector3};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use super::chain::{chain_from_dict, chain_to_dict};
use super::convert::to_pyerr;
use crate::algebra::error::{Cause, Error};
use crate::algebra::trajectory::Circle;
use crate::control::multi::{NullSpaceFn, Redundancy};
use crate::loops::multisim::MultiSim;
use crate::models::camera::vision::{FeaturePoint, PinholeCamera};
use crate::runs::chain_scenario::{
    self as cs, BoundsSpec, ChainEstimate, ChainGains, ChainScenario, GainSpec, ThetaDInit,
};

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

fn mat3_of(o: &Bound<'_, PyAny>, field: &str) -> R<Matrix3<f64>> {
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

/// A user's psi(q) (and optional d psi/dq) called from the run; the first Python exception is
/// kept and re-raised when the run stops.
pub(super) struct PyNullSpace {
    psi: Py<PyAny>,
    jacobian: Option<Py<PyAny>>,
    error: Mutex<Option<PyErr>>,
}

impl PyNullSpace {
    /// The first exception the callback raised, if any (taken).
    pub(super) fn take_error(&self) -> Option<PyErr> {
        self.error.lock().unwrap_or_else(|p| p.into_inner()).take()
    }
}

impl NullSpaceFn for Arc<PyNullSpace> {
    fn eval(&self, q: &[f64], psi: &mut [f64], jac: &mut DMatrix<f64>) -> Result<bool, Cause> {
        let n = q.len();
        let res: PyResult<bool> = Python::attach(|py| {
            let qa = PyArray1::from_slice(py, q);
            let v: Vec<f64> = self.psi.bind(py).call1((qa.clone(),))?.extract()?;
            if v.len() != n {
                return Err(pyo3::exceptions::PyValueError::new_err(format!(
                    "redundancy.psi must return {n} numbers, got {}",
                    v.len()
                )));
            }
            psi.copy_from_slice(&v);
            if let Some(j) = &self.jacobian {
                let rows: Vec<Vec<f64>> = j.bind(py).call1((qa,))?.extract()?;
                if rows.len() != n || rows.iter().any(|r| r.len() != n) {
                    return Err(pyo3::exceptions::PyValueError::new_err(format!(
                        "redundancy.jacobian must return a {n}x{n} matrix"
                    )));
                }
                for (i, r) in rows.iter().enumerate() {
                    for (k, v) in r.iter().enumerate() {
                        jac[(i, k)] = *v;
                    }
                }
                return Ok(true);
            }
            Ok(false)
        });
        res.map_err(|e| {
            let mut slot = self.error.lock().unwrap_or_else(|p| p.into_inner());
            if slot.is_none() {
                *slot = Some(e);
            }
            Cause::NullSpaceCallback
        })
    }
}

fn redundancy_of(o: Option<Bound<'_, PyAny>>, n: usize) -> R<(Redundancy, Option<PyNullSpace>)> {
    let Some(o) = o else {
        return Ok((Redundancy::None, None));
    };
    let f = "redundancy";
    let kind: String = item(&o, "kind", f)?
        .extract()
        .map_err(|_| bad("redundancy.kind", "a string", describe(&o)))?;
    let gain = || -> R<f64> { f64_of(&item(&o, "gain", f)?, "redundancy.gain") };
    Ok(match kind.as_str() {
        "none" => (Redundancy::None, None),
        "rest_posture" => (
            Redundancy::RestPosture {
                gain: gain()?,
                q_rest: vec_of(&item(&o, "q_rest", f)?, "redundancy.q_rest", Some(n))?,
            },
            None,
        ),
        "joint_limits" => (Redundancy::JointLimits { gain: gain()? }, None),
        "manipulability" => {
            let link: usize = item(&o, "link", f)?
                .extract()
                .map_err(|_| bad("redundancy.link", "a link index", describe(&o)))?;
            let offset = vec_of(&item(&o, "offset", f)?, "redundancy.offset", Some(3))?;
            (
                Redundancy::Manipulability {
                    gain: gain()?,
                    link,
                    offset: Vector3::from_column_slice(&offset),
                },
                None,
            )
        }
        "callback" => {
            let psi = item(&o, "psi", f)?;
            if !psi.is_callable() {
                return Err(bad(
                    "redundancy.psi",
                    "a callable psi(q) -> n numbers",
                    describe(&psi),
                ));
            }
            let jacobian = match opt_item(&o, "jacobian") {
                Some(j) if j.is_callable() => Some(j.unbind()),
                Some(j) => {
                    return Err(bad(
                        "redundancy.jacobian",
                        "a callable or None",
                        describe(&j),
                    ))
                }
                None => None,
            };
            (
                Redundancy::None,
                Some(PyNullSpace {
                    psi: psi.unbind(),
                    jacobian,
                    error: Mutex::new(None),
                }),
            )
        }
        other => {
            return Err(bad(
                "redundancy.kind",
                "one of none, rest_posture, joint_limits, manipulability, callback",
                format!("'{other}'"),
            ))
        }
    })
}

/// A scenario dict to the Rust scenario (and the user callback, if any).
pub(super) fn scenario_of(d: &Bound<'_, PyAny>) -> R<(ChainScenario, Option<PyNullSpace>)> {
    let f = "scenario";
    let robot = chain_from_dict(&item(d, "robot", f)?, "robot")?;
    let n = robot.dof();
    let camera = camera_of(&item(d, "camera", f)?, "camera")?;
    let points = points_of(&item(d, "points", f)?, "points")?;
    let e = item(d, "estimate", f)?;
    let initial = match opt_item(&e, "initial") {
        None => Vec::new(),
        Some(o) => {
            let dict = o.cast::<PyDict>().map_err(|_| {
                bad(
                    "estimate.initial",
                    "a dict {quantity name: value}",
                    describe(&o),
                )
            })?;
            let mut v = Vec::new();
            for (k, val) in dict.iter() {
                let name: String = k
                    .extract()
                    .map_err(|_| bad("estimate.initial", "string keys", describe(&k)))?;
                let x = f64_of(&val, &format!("estimate.initial['{name}']"))?;
                v.push((name, x));
            }
            v
        }
    };
    let theta_d = match opt_item(&e, "theta_d") {
        None => ThetaDInit::Zero,
        Some(o) => match o.extract::<String>() {
            Ok(s) if s == "zero" => ThetaDInit::Zero,
            Ok(s) if s == "nominal" => ThetaDInit::Nominal,
            Ok(s) => {
                return Err(bad(
                    "estimate.theta_d",
                    "'zero', 'nominal' or a list of numbers",
                    format!("'{s}'"),
                ))
            }
            Err(_) => ThetaDInit::Values(vec_of(&o, "estimate.theta_d", None)?),
        },
    };
    let estimate = ChainEstimate {
        robot: chain_from_dict(&item(&e, "robot", "estimate")?, "estimate.robot")?,
        camera: camera_of(&item(&e, "camera", "estimate")?, "estimate.camera")?,
        points: points_of(&item(&e, "points", "estimate")?, "estimate.points")?,
        initial,
        theta_d,
    };
    let uncertain: Vec<String> = item(d, "uncertain", f)?
        .extract()
        .map_err(|_| bad("uncertain", "a list of names", "something else"))?;
    let base_parameters: bool = item(d, "base_parameters", f)?
        .extract()
        .map_err(|_| bad("base_parameters", "True or False", "something else"))?;
    let g = item(d, "gains", f)?;
    let gains = ChainGains {
        kp: gain_of(&item(&g, "kp", "gains")?, "gains.kp")?,
        kv: gain_of(&item(&g, "kv", "gains")?, "gains.kv")?,
        alpha: f64_of(&item(&g, "alpha", "gains")?, "gains.alpha")?,
        l_d: gain_of(&item(&g, "l_d", "gains")?, "gains.l_d")?,
        l_k: gain_of(&item(&g, "l_k", "gains")?, "gains.l_k")?,
        l_z: gain_of(&item(&g, "l_z", "gains")?, "gains.l_z")?,
        k_s: match opt_item(&g, "k_s") {
            Some(o) => gain_of(&o, "gains.k_s")?,
            None => GainSpec::Scalar(0.0),
        },
        scale_by_estimate: match opt_item(&g, "scale_by_estimate") {
            Some(o) => o
                .extract()
                .map_err(|_| bad("gains.scale_by_estimate", "True or False", describe(&o)))?,
            None => false,
        },
        ramp: match opt_item(&g, "ramp") {
            Some(o) => {
                let (start, end, from): (f64, f64, f64) = o.extract().map_err(|_| {
                    bad(
                        "gains.ramp",
                        "(start, end, share): three numbers",
                        describe(&o),
                    )
                })?;
                crate::control::tracker::Ramp { start, end, from }
            }
            None => crate::control::tracker::Ramp::NONE,
        },
        depth_desired: match opt_item(&g, "depth_desired") {
            Some(o) => o.extract().map_err(|_| {
                bad(
                    "gains.depth_velocity",
                    "'measured' or 'desired'",
                    describe(&o),
                )
            })?,
            None => false,
        },
    };
    let b = item(d, "bounds", f)?;
    let bounds = if let Some(r) = opt_item(&b, "relative") {
        BoundsSpec::Relative {
            relative: f64_of(&r, "bounds.relative")?,
            absolute: match opt_item(&b, "absolute") {
                Some(a) => f64_of(&a, "bounds.absolute")?,
                None => 0.0,
            },
        }
    } else {
        BoundsSpec::Explicit {
            min: vec_of(&item(&b, "min", "bounds")?, "bounds.min", None)?,
            max: vec_of(&item(&b, "max", "bounds")?, "bounds.max", None)?,
        }
    };
    let traj: Vec<Bound<'_, PyAny>> = item(d, "trajectory", f)?.extract().map_err(|_| {
        bad(
            "trajectory",
            "a list of circles, one per point",
            "something else",
        )
    })?;
    let mut trajectory = Vec::with_capacity(traj.len());
    for (i, c) in traj.iter().enumerate() {
        let tf = format!("trajectory[{i}]");
        let centre = vec_of(&item(c, "center", &tf)?, &format!("{tf}.center"), Some(2))?;
        trajectory.push(Circle {
            center: Vector2::new(centre[0], centre[1]),
            radius: f64_of(&item(c, "radius", &tf)?, &format!("{tf}.radius"))?,
            omega: f64_of(&item(c, "omega", &tf)?, &format!("{tf}.omega"))?,
            phase: f64_of(&item(c, "phase", &tf)?, &format!("{tf}.phase"))?,
            harmonics: match opt_item(c, "harmonics") {
                Some(o) => {
                    let terms: Vec<[f64; 3]> = o.extract().map_err(|_| {
                        bad(
                            &format!("{tf}.harmonics"),
                            "a list of (radius, omega, phase)",
                            describe(&o),
                        )
                    })?;
                    crate::algebra::trajectory::Harmonics::from_terms(&terms)?
                }
                None => crate::algebra::trajectory::Harmonics::NONE,
            },
        });
    }
    let (redundancy, callback) = redundancy_of(opt_item(d, "redundancy"), n)?;
    let max_null_speed = match opt_item(d, "redundancy").and_then(|r| opt_item(&r, "max_speed")) {
        Some(v) => Some(f64_of(&v, "redundancy.max_speed")?),
        None => None,
    };
    let name: String = match opt_item(d, "name") {
        Some(o) => o.extract().unwrap_or_default(),
        None => String::new(),
    };
    let sc = ChainScenario {
        name,
        robot,
        camera,
        points,
        estimate,
        uncertain,
        base_parameters,
        gains,
        bounds,
        trajectory,
        redundancy,
        max_null_speed,
        q0: vec_of(&item(d, "q0", f)?, "q0", Some(n))?,
        qd0: vec_of(&item(d, "qd0", f)?, "qd0", Some(n))?,
        dt: f64_of(&item(d, "dt", f)?, "dt")?,
        duration: f64_of(&item(d, "duration", f)?, "duration")?,
    };
    Ok((sc, callback))
}

fn gain_py(py: Python<'_>, g: &GainSpec) -> PyResult<Py<PyAny>> {
    Ok(match g {
        GainSpec::Scalar(s) => s.into_pyobject(py)?.into_any().unbind(),
        GainSpec::Diagonal(d) => PyArray1::from_slice(py, d).into_any().unbind(),
        GainSpec::Full(m) => {
            let a = Array2::from_shape_fn((m.nrows(), m.ncols()), |(i, j)| m[(i, j)]);
            a.into_pyarray(py).into_any().unbind()
        }
    })
}

fn camera_py(py: Python<'_>, c: &PinholeCamera) -> PyResult<Py<PyAny>> {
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

fn points_py(py: Python<'_>, pts: &[FeaturePoint]) -> PyResult<Py<PyAny>> {
    let l = PyList::empty(py);
    for p in pts {
        let d = PyDict::new(py);
        d.set_item("link", p.link)?;
        d.set_item("offset", PyArray1::from_slice(py, p.offset.as_slice()))?;
        l.append(d)?;
    }
    Ok(l.into_any().unbind())
}

fn scenario_py(py: Python<'_>, s: &ChainScenario) -> PyResult<Py<PyAny>> {
    let d = PyDict::new(py);
    d.set_item("name", &s.name)?;
    d.set_item("robot", chain_to_dict(py, &s.robot)?)?;
    d.set_item("camera", camera_py(py, &s.camera)?)?;
    d.set_item("points", points_py(py, &s.points)?)?;
    let e = PyDict::new(py);
    e.set_item("robot", chain_to_dict(py, &s.estimate.robot)?)?;
    e.set_item("camera", camera_py(py, &s.estimate.camera)?)?;
    e.set_item("points", points_py(py, &s.estimate.points)?)?;
    let ini = PyDict::new(py);
    for (k, v) in &s.estimate.initial {
        ini.set_item(k, v)?;
    }
    e.set_item("initial", ini)?;
    match &s.estimate.theta_d {
        ThetaDInit::Zero => e.set_item("theta_d", "zero")?,
        ThetaDInit::Nominal => e.set_item("theta_d", "nominal")?,
        ThetaDInit::Values(v) => e.set_item("theta_d", PyArray1::from_slice(py, v))?,
    }
    d.set_item("estimate", e)?;
    d.set_item("uncertain", s.uncertain.clone())?;
    d.set_item("base_parameters", s.base_parameters)?;
    let g = PyDict::new(py);
    g.set_item("kp", gain_py(py, &s.gains.kp)?)?;
    g.set_item("kv", gain_py(py, &s.gains.kv)?)?;
    g.set_item("alpha", s.gains.alpha)?;
    g.set_item("l_d", gain_py(py, &s.gains.l_d)?)?;
    g.set_item("l_k", gain_py(py, &s.gains.l_k)?)?;
    g.set_item("l_z", gain_py(py, &s.gains.l_z)?)?;
    g.set_item("k_s", gain_py(py, &s.gains.k_s)?)?;
    g.set_item("scale_by_estimate", s.gains.scale_by_estimate)?;
    let r = s.gains.ramp;
    g.set_item("ramp", (r.start, r.end, r.from))?;
    g.set_item("depth_desired", s.gains.depth_desired)?;
    d.set_item("gains", g)?;
    let b = PyDict::new(py);
    match &s.bounds {
        BoundsSpec::Relative { relative, absolute } => {
            b.set_item("relative", relative)?;
            b.set_item("absolute", absolute)?;
        }
        BoundsSpec::Explicit { min, max } => {
            b.set_item("min", PyArray1::from_slice(py, min))?;
            b.set_item("max", PyArray1::from_slice(py, max))?;
        }
    }
    d.set_item("bounds", b)?;
    let tr = PyList::empty(py);
    for c in &s.trajectory {
        let cd = PyDict::new(py);
        cd.set_item("center", PyArray1::from_slice(py, c.center.as_slice()))?;
        cd.set_item("radius", c.radius)?;
        cd.set_item("omega", c.omega)?;
        cd.set_item("phase", c.phase)?;
        let h: Vec<[f64; 3]> = c.harmonics.terms().to_vec();
        cd.set_item("harmonics", h)?;
        tr.append(cd)?;
    }
    d.set_item("trajectory", tr)?;
    let r = PyDict::new(py);
    match &s.redundancy {
        Redundancy::None => r.set_item("kind", "none")?,
        Redundancy::RestPosture { gain, q_rest } => {
            r.set_item("kind", "rest_posture")?;
            r.set_item("gain", gain)?;
            r.set_item("q_rest", PyArray1::from_slice(py, q_rest))?;
        }
        Redundancy::JointLimits { gain } => {
            r.set_item("kind", "joint_limits")?;
            r.set_item("gain", gain)?;
        }
        Redundancy::Manipulability { gain, link, offset } => {
            r.set_item("kind", "manipulability")?;
            r.set_item("gain", gain)?;
            r.set_item("link", link)?;
            r.set_item("offset", PyArray1::from_slice(py, offset.as_slice()))?;
        }
    }
    if let Some(v) = s.max_null_speed {
        r.set_item("max_speed", v)?;
    }
    d.set_item("redundancy", r)?;
    d.set_item("q0", PyArray1::from_slice(py, &s.q0))?;
    d.set_item("qd0", PyArray1::from_slice(py, &s.qd0))?;
    d.set_item("dt", s.dt)?;
    d.set_item("duration", s.duration)?;
    Ok(d.into_any().unbind())
}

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
    let n = sim.layout.n;
    let info = PyDict::new(py);
    info_into(py, &info, &sim, &init)?;
    let (q0, qd0) = (
        sim.x0.rows(0, n).into_owned(),
        sim.x0.rows(n, n).into_owned(),
    );
    let lyap = sim.lyapunov_function().clone();
    let duration = sim.n_steps as f64 * sim.dt;
    let crate::loops::multisim::MultiSim {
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
    )
    .map_err(e)?;
    let ss = crate::loops::sampled::SampledSim::build(
        own,
        sampling,
        q0.as_slice(),
        qd0.as_slice(),
        duration,
        Some(lyap),
    )
    .map_err(e)?;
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
    m.add_function(wrap_pyfunction!(chain_record_bytes, m)?)?;
    m.add_function(wrap_pyfunction!(chain_simulate_sampled, m)?)?;
    Ok(())
}
