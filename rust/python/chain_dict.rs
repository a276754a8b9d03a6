//! A chain scenario from its dict (`avservo.ChainScenario._to_core`) and back, with the
//! Python null-space callback.

use std::sync::{Arc, Mutex};

use nalgebra::{DMatrix, Vector2, Vector3};
use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use super::chain::{chain_from_dict, chain_to_dict};
use super::dict::{
    bad, camera_of, camera_py, describe, f64_of, gain_of, gain_py, item, opt_item, points_of,
    points_py, vec_of, R,
};
use crate::algebra::error::Cause;
use crate::algebra::trajectory::Circle;
use crate::control::multi::{NullSpaceFn, Redundancy};
use crate::runs::chain_scenario::{
    BoundsSpec, ChainEstimate, ChainGains, ChainScenario, GainSpec, ThetaDInit,
};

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

pub(super) fn redundancy_of(
    o: Option<Bound<'_, PyAny>>,
    n: usize,
) -> R<(Redundancy, Option<PyNullSpace>)> {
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
        predict_image: match opt_item(&g, "predict_image") {
            Some(o) => o.extract().map_err(|_| {
                bad(
                    "gains.image_prediction",
                    "'none' or 'encoders'",
                    describe(&o),
                )
            })?,
            None => false,
        },
        composite: match opt_item(&g, "composite") {
            Some(o) => o.extract().map_err(|_| {
                bad(
                    "gains.composite",
                    "a number >= 0 (the composite adaptation's frame weight, 1/px^2)",
                    describe(&o),
                )
            })?,
            None => 0.0,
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
    let theta_d_bounds = match opt_item(d, "theta_d_bounds") {
        Some(v) if !v.is_none() => Some(f64_of(&v, "theta_d_bounds")?),
        _ => None,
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
        theta_d_bounds,
        q0: vec_of(&item(d, "q0", f)?, "q0", Some(n))?,
        qd0: vec_of(&item(d, "qd0", f)?, "qd0", Some(n))?,
        dt: f64_of(&item(d, "dt", f)?, "dt")?,
        duration: f64_of(&item(d, "duration", f)?, "duration")?,
    };
    Ok((sc, callback))
}

pub(super) fn scenario_py(py: Python<'_>, s: &ChainScenario) -> PyResult<Py<PyAny>> {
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
    g.set_item("predict_image", s.gains.predict_image)?;
    g.set_item("composite", s.gains.composite)?;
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
    d.set_item("theta_d_bounds", s.theta_d_bounds)?;
    d.set_item("q0", PyArray1::from_slice(py, &s.q0))?;
    d.set_item("qd0", PyArray1::from_slice(py, &s.qd0))?;
    d.set_item("dt", s.dt)?;
    d.set_item("duration", s.duration)?;
    Ok(d.into_any().unbind())
}
