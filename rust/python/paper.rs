//! The paper's scenario from its dict (`avservo.Scenario._to_core`): one run, many runs in
//! parallel, their summaries, and the paper's arm and camera models evaluated alone.

use nalgebra::Vector3;
use numpy::PyArray1;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use super::convert::{
    array, interrupted_batch, mat_py, matrix, record_dict, run_detached, to_pyerr, v3, vec_py,
    vector,
};
use crate::algebra::error::Error;
use crate::algebra::trajectory::{Circle, Trajectory};
use crate::control::paper::{DepthBounds, Estimates, Gains};
use crate::models::camera::paper::{self, Camera};
use crate::models::robot::arm3::{self, Arm3, Arm3Kinematics};
use crate::runs::scenario::Scenario;

#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub(crate) struct RobotCfg {
    link_lengths: Vec<f64>,
    link1_inertia: f64,
    masses: Vec<f64>,
    com: Vec<f64>,
    inertia_transverse: Vec<f64>,
    inertia_axial: Vec<f64>,
    armature: Vec<f64>,
    gravity_acceleration: f64,
}

impl RobotCfg {
    pub(crate) fn build(&self) -> Result<Arm3, Error> {
        let r = Arm3 {
            link_lengths: array::<3>("robot.link_lengths", &self.link_lengths)?,
            link1_inertia: self.link1_inertia,
            masses: array::<2>("robot.masses", &self.masses)?,
            com: array::<2>("robot.com", &self.com)?,
            inertia_transverse: array::<2>("robot.inertia_transverse", &self.inertia_transverse)?,
            inertia_axial: array::<2>("robot.inertia_axial", &self.inertia_axial)?,
            armature: array::<3>("robot.armature", &self.armature)?,
            gravity: self.gravity_acceleration,
        };
        r.validate("robot")?;
        Ok(r)
    }
}

#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub(crate) struct CameraCfg {
    distance: f64,
    height: f64,
    alpha_x: f64,
    alpha_y: f64,
}

impl CameraCfg {
    pub(crate) fn build(&self) -> Result<Camera, Error> {
        let c = Camera {
            distance: self.distance,
            height: self.height,
            alpha_x: self.alpha_x,
            alpha_y: self.alpha_y,
        };
        c.validate("camera")?;
        Ok(c)
    }
}

#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub(crate) struct GainsCfg {
    kp: Vec<Vec<f64>>,
    kv: Vec<Vec<f64>>,
    alpha: f64,
    l_d: Vec<Vec<f64>>,
    l_k: Vec<Vec<f64>>,
    l_z: Vec<Vec<f64>>,
    k_s: Vec<Vec<f64>>,
    /// (start, end, share) of the L_k, L_z schedule (tracker::Ramp).
    ramp: (f64, f64, f64),
    /// The depth law's regressor velocity: "measured" or "desired".
    depth_desired: bool,
    /// The image measurement predicted from the encoders (tracker::Gains::predict_image).
    predict_image: bool,
    /// The composite adaptation's frame weight (tracker::Gains::composite).
    composite: f64,
}

#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub(crate) struct CircleCfg {
    center: Vec<f64>,
    radius: f64,
    omega: f64,
    phase: f64,
    harmonics: Vec<[f64; 3]>,
}

/// The controller's part of a scenario.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub(crate) struct ControllerCfg {
    gains: GainsCfg,
    theta_z_min: Vec<f64>,
    theta_z_max: Vec<f64>,
    trajectory: CircleCfg,
    pub(crate) gravity_acceleration: f64,
    theta_d: Vec<f64>,
    theta_k: Vec<f64>,
    theta_z: Vec<f64>,
}

#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub(crate) struct ScenarioCfg {
    robot: RobotCfg,
    camera: CameraCfg,
    controller: ControllerCfg,
    q0: Vec<f64>,
    qd0: Vec<f64>,
    dt: f64,
    duration: f64,
}

impl ControllerCfg {
    fn gains(&self) -> Result<Gains, Error> {
        let g = &self.gains;
        Ok(Gains {
            kp: matrix::<2>("gains.kp", &g.kp)?,
            kv: matrix::<2>("gains.kv", &g.kv)?,
            alpha: g.alpha,
            l_d: matrix::<10>("gains.l_d", &g.l_d)?,
            l_k: matrix::<6>("gains.l_k", &g.l_k)?,
            l_z: matrix::<3>("gains.l_z", &g.l_z)?,
            k_s: matrix::<3>("gains.k_s", &g.k_s)?,
            ramp: crate::control::tracker::Ramp {
                start: g.ramp.0,
                end: g.ramp.1,
                from: g.ramp.2,
            },
            depth_desired: g.depth_desired,
            predict_image: g.predict_image,
            composite: g.composite,
        })
    }

    fn estimates(&self) -> Result<Estimates, Error> {
        Ok(Estimates {
            theta_d: vector::<10>("estimate.theta_d", &self.theta_d)?,
            theta_k: vector::<6>("estimate (theta_k)", &self.theta_k)?,
            theta_z: vector::<3>("estimate (theta_z)", &self.theta_z)?,
        })
    }

    pub(crate) fn scenario_parts(
        &self,
    ) -> Result<(Gains, DepthBounds, Trajectory, Estimates), Error> {
        let bounds = DepthBounds {
            min: vector::<3>("theta_z_bounds", &self.theta_z_min)?,
            max: vector::<3>("theta_z_bounds", &self.theta_z_max)?,
        };
        let c = &self.trajectory;
        let traj = Trajectory::Circle(Circle {
            center: vector::<2>("trajectory.center", &c.center)?,
            radius: c.radius,
            omega: c.omega,
            phase: c.phase,
            harmonics: crate::algebra::trajectory::Harmonics::from_terms(&c.harmonics)?,
        });
        Ok((self.gains()?, bounds, traj, self.estimates()?))
    }
}

impl ScenarioCfg {
    pub(crate) fn build(&self) -> Result<Scenario, Error> {
        let (gains, theta_z_bounds, trajectory, estimate) = self.controller.scenario_parts()?;
        Ok(Scenario {
            robot: self.robot.build()?,
            camera: self.camera.build()?,
            estimate,
            estimate_gravity: self.controller.gravity_acceleration,
            gains,
            theta_z_bounds,
            trajectory,
            q0: vector::<3>("q0", &self.q0)?,
            qd0: vector::<3>("qd0", &self.qd0)?,
            dt: self.dt,
            duration: self.duration,
        })
    }
}

/// Runs a scenario (a dict made by `avservo.Scenario._to_core`), recording every
/// `record_every`-th step. Returns a dict of arrays; raises ConfigError or DivergenceError (with
/// the partial arrays as its `partial`).
#[pyfunction]
#[pyo3(signature = (cfg, record_every=1))]
fn simulate(py: Python<'_>, cfg: ScenarioCfg, record_every: usize) -> PyResult<Py<PyAny>> {
    let sim = cfg
        .build()
        .and_then(|s| s.simulation())
        .and_then(|s| s.check_recording(record_every).map(|_| s))
        .map_err(|e| to_pyerr(py, e, None))?;
    let outcome = run_detached(py, || sim.run_recorded(record_every));
    match outcome.divergence {
        None => record_dict(py, outcome.record, 1),
        Some(e) => {
            let partial = record_dict(py, outcome.record, 1)?;
            Err(to_pyerr(py, e, Some(partial)))
        }
    }
}

fn build_all(cfgs: &[ScenarioCfg]) -> Result<Vec<crate::loops::sim::Simulation>, Error> {
    cfgs.iter()
        .enumerate()
        .map(|(i, c)| {
            c.build()
                .and_then(|s| s.simulation())
                .map_err(|e| crate::runs::batch::prefix(e, i))
        })
        .collect()
}

/// Runs many scenarios in parallel on `workers` threads (all cores when None), the GIL
/// released. Returns a list in input order whose items are record dicts or, for a run that
/// diverged, the DivergenceError (with its partial record); a bad scenario raises ConfigError
/// naming `scenarios[i]` before anything runs. Ctrl-C raises `KeyboardInterrupt` with the
/// finished runs ([`interrupted_batch`]).
#[pyfunction]
#[pyo3(signature = (cfgs, workers=None, record_every=1))]
fn simulate_many(
    py: Python<'_>,
    cfgs: Vec<ScenarioCfg>,
    workers: Option<usize>,
    record_every: usize,
) -> PyResult<Vec<Py<PyAny>>> {
    let e = |err| to_pyerr(py, err, None);
    let sims = build_all(&cfgs).map_err(e)?;
    let w = crate::runs::batch::worker_count(workers).map_err(e)?;
    let outcomes =
        run_detached(py, || crate::runs::batch::run_many(&sims, w, record_every)).map_err(e)?;
    // a run that could not allocate its record (or was refused) fails the batch: only a
    // divergence belongs in a run's slot
    let failed = |o: &crate::loops::sim::Outcome| {
        matches!(
            o.divergence,
            Some(Error::Memory { .. } | Error::Config { .. })
        )
    };
    let item = |o: crate::loops::sim::Outcome| -> PyResult<Py<PyAny>> {
        let rec = record_dict(py, o.record, 1)?;
        match o.divergence {
            None => Ok(rec),
            Some(err) => Ok(to_pyerr(py, err, Some(rec)).into_value(py).into_any()),
        }
    };
    if crate::loops::interrupt::requested() || outcomes.iter().any(Option::is_none) {
        let (mut items, mut finished) = (Vec::new(), Vec::new());
        for (i, o) in outcomes.into_iter().enumerate() {
            if let Some(o) = o.filter(|o| !failed(o)) {
                items.push(item(o)?);
                finished.push(i);
            }
        }
        let partial = pyo3::types::PyList::new(py, items)?.into_any().unbind();
        return Err(interrupted_batch(py, partial, finished));
    }
    let outcomes: Vec<_> = outcomes.into_iter().flatten().collect();
    if let Some(err) = outcomes
        .iter()
        .find(|o| failed(o))
        .and_then(|o| o.divergence.clone())
    {
        return Err(e(err));
    }
    outcomes.into_iter().map(item).collect()
}

/// Runs many scenarios in parallel keeping only per-run figures: the columns of
/// [`super::summaries::summarize`].
#[pyfunction]
#[pyo3(signature = (cfgs, workers=None, tail_from=0.5))]
fn summarize_many(
    py: Python<'_>,
    cfgs: Vec<ScenarioCfg>,
    workers: Option<usize>,
    tail_from: f64,
) -> PyResult<Py<PyAny>> {
    let tail_from = super::summaries::tail_time(py, tail_from)?;
    let sims = build_all(&cfgs).map_err(|err| to_pyerr(py, err, None))?;
    super::summaries::summarize(py, &sims, workers, tail_from)
}

/// The bytes the paper's continuous-time run of `cfg` records with `record_every` (validates
/// the scenario first).
#[pyfunction]
#[pyo3(signature = (cfg, record_every=1))]
fn record_bytes(py: Python<'_>, cfg: ScenarioCfg, record_every: usize) -> PyResult<f64> {
    let sim = cfg
        .build()
        .and_then(|s| s.simulation())
        .and_then(|s| s.check_rows(record_every).map(|_| s))
        .map_err(|e| to_pyerr(py, e, None))?;
    Ok(sim.record_bytes(record_every))
}

/// The Rust preset `Scenario::paper()` run directly (used to check that the Python preset is
/// identical to it).
#[pyfunction]
fn simulate_paper_preset(py: Python<'_>) -> PyResult<Py<PyAny>> {
    let sim = Scenario::paper()
        .simulation()
        .map_err(|e| to_pyerr(py, e, None))?;
    let outcome = run_detached(py, || sim.run());
    match outcome.divergence {
        None => record_dict(py, outcome.record, 1),
        Some(e) => Err(to_pyerr(py, e, None)),
    }
}

/// Evaluates one quantity of the paper's arm: "forward_kinematics", "jacobian", "inertia",
/// "coriolis", "gravity", "base_parameters".
#[pyfunction]
#[pyo3(signature = (robot, what, q=None, qd=None))]
fn arm3_model(
    py: Python<'_>,
    robot: RobotCfg,
    what: &str,
    q: Option<Vec<f64>>,
    qd: Option<Vec<f64>>,
) -> PyResult<Py<PyAny>> {
    let r = robot.build().map_err(|e| to_pyerr(py, e, None))?;
    let q = || -> PyResult<Vector3<f64>> {
        v3("q", q.as_deref().unwrap_or(&[])).map_err(|e| to_pyerr(py, e, None))
    };
    let qd = || -> PyResult<Vector3<f64>> {
        v3("qd", qd.as_deref().unwrap_or(&[])).map_err(|e| to_pyerr(py, e, None))
    };
    match what {
        "forward_kinematics" => Ok(vec_py(py, &r.forward_kinematics(&q()?))),
        "jacobian" => mat_py(py, &r.jacobian(&q()?)),
        "inertia" => mat_py(py, &r.inertia(&q()?)),
        "coriolis" => mat_py(py, &r.coriolis(&q()?, &qd()?)),
        "gravity" => Ok(vec_py(py, &r.gravity_torque(&q()?))),
        "base_parameters" => Ok(vec_py(py, &r.base_parameters())),
        other => Err(PyValueError::new_err(format!("unknown quantity {other:?}"))),
    }
}

/// The Slotine–Li regressor Y_d(q, qd, v, a) of the paper's arm (3x10), gravity `g`.
#[pyfunction]
fn arm3_dynamics_regressor(
    py: Python<'_>,
    q: Vec<f64>,
    qd: Vec<f64>,
    v: Vec<f64>,
    a: Vec<f64>,
    g: f64,
) -> PyResult<Py<PyAny>> {
    let p = |f: &str, x: &[f64]| v3(f, x).map_err(|e| to_pyerr(py, e, None));
    let y = arm3::dynamics_regressor(
        &p("q", &q)?,
        &p("qd", &qd)?,
        &p("qd_r", &v)?,
        &p("qdd_r", &a)?,
        g,
    );
    mat_py(py, &y)
}

/// Camera quantities for a base-frame point: "project", "depth", "image_velocity".
#[pyfunction]
#[pyo3(signature = (cam, what, r, rdot=None))]
fn camera_model(
    py: Python<'_>,
    cam: CameraCfg,
    what: &str,
    r: Vec<f64>,
    rdot: Option<Vec<f64>>,
) -> PyResult<Py<PyAny>> {
    let c = cam.build().map_err(|e| to_pyerr(py, e, None))?;
    let r = v3("r", &r).map_err(|e| to_pyerr(py, e, None))?;
    match what {
        "project" => Ok(PyArray1::from_slice(py, c.project(&r).as_slice())
            .into_any()
            .unbind()),
        "depth" => Ok(c.depth(&r).into_pyobject(py)?.into_any().unbind()),
        "image_velocity" => {
            let rd =
                v3("rdot", rdot.as_deref().unwrap_or(&[])).map_err(|e| to_pyerr(py, e, None))?;
            Ok(
                PyArray1::from_slice(py, c.image_velocity(&r, &rd).as_slice())
                    .into_any()
                    .unbind(),
            )
        }
        other => Err(PyValueError::new_err(format!("unknown quantity {other:?}"))),
    }
}

/// Parameterisations of Property 4 at (q, qd, x): returns (Y_z (3,), Y_k (2,6), Jhat (2,3)) for
/// the given theta_k (Jhat qd = Y_k theta_k).
#[pyfunction]
fn arm3_camera_regressors(
    py: Python<'_>,
    q: Vec<f64>,
    qd: Vec<f64>,
    x: Vec<f64>,
    theta_k: Vec<f64>,
) -> PyResult<(Py<PyAny>, Py<PyAny>, Py<PyAny>)> {
    let e = |err| to_pyerr(py, err, None);
    let q = v3("q", &q).map_err(e)?;
    let qd = v3("qd", &qd).map_err(e)?;
    let x = vector::<2>("x", &x).map_err(e)?;
    let th = vector::<6>("theta_k", &theta_k).map_err(e)?;
    let k = Arm3Kinematics::new(&q, &qd);
    let yz = paper::depth_regressor(&k).transpose();
    Ok((
        vec_py(py, &yz),
        mat_py(py, &paper::kinematic_regressor(&k, &qd, &x))?,
        mat_py(py, &paper::jhat(&k, &x, &th))?,
    ))
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(simulate_paper_preset, m)?)?;
    m.add_function(wrap_pyfunction!(simulate_many, m)?)?;
    m.add_function(wrap_pyfunction!(summarize_many, m)?)?;
    m.add_function(wrap_pyfunction!(record_bytes, m)?)?;
    m.add_function(wrap_pyfunction!(arm3_model, m)?)?;
    m.add_function(wrap_pyfunction!(arm3_dynamics_regressor, m)?)?;
    m.add_function(wrap_pyfunction!(camera_model, m)?)?;
    m.add_function(wrap_pyfunction!(arm3_camera_regressors, m)?)?;
    Ok(())
}
