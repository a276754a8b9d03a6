//! Bindings of the sampled-data loop: sensors, actuators and the controller to run.

use pyo3::prelude::*;
use pyo3::types::PyDict;

use super::{matrix, record_dict_sampled, to_pyerr, CameraCfg, RobotCfg, ScenarioCfg};
use crate::baselines::{
    ComputedTorque, ComputedTorqueConfig, Ibvs, IbvsConfig, IbvsDepth, InnerLoop,
};
use crate::error::Error;
use crate::plant::Plant;
use crate::plant::PlantModel;
use crate::sampled::{
    Adaptation, AdaptiveSampled, Controller, SampledOutcome, SampledSim, Sampling,
};
use crate::sensors::{
    Actuators, CameraModel, DifferenceFilter, EncoderModel, Encoders, RealCamera,
};

#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub(super) struct CameraSensorCfg {
    rate_hz: f64,
    latency: f64,
    noise_px: f64,
    quantization_px: f64,
    velocity_cutoff_hz: f64,
}

#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub(super) struct EncoderCfg {
    resolution: f64,
    velocity_cutoff_hz: f64,
}

#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub(crate) struct SamplingCfg {
    control_rate_hz: f64,
    substeps: usize,
    camera: Option<CameraSensorCfg>,
    encoders: Option<EncoderCfg>,
    max_torque: Vec<f64>,
    max_torque_rate: Vec<f64>,
    seed: u64,
}

impl SamplingCfg {
    /// The settings for a plant of `n` joints (validated by the loop that takes them).
    pub(super) fn build(&self) -> Result<Sampling, Error> {
        if !(self.control_rate_hz.is_finite() && self.control_rate_hz > 0.0) {
            return Err(Error::config(
                "sampling.control_rate_hz",
                "a finite rate > 0 (Hz)",
                self.control_rate_hz,
            ));
        }
        let camera = match &self.camera {
            None => CameraModel::Ideal,
            Some(c) => CameraModel::Real(RealCamera {
                rate_hz: c.rate_hz,
                latency: c.latency,
                noise_px: c.noise_px,
                quantization_px: c.quantization_px,
                velocity: DifferenceFilter {
                    cutoff_hz: c.velocity_cutoff_hz,
                },
            }),
        };
        let encoders = match &self.encoders {
            None => EncoderModel::Ideal,
            Some(e) => EncoderModel::Real(Encoders {
                resolution: e.resolution,
                velocity: DifferenceFilter {
                    cutoff_hz: e.velocity_cutoff_hz,
                },
            }),
        };
        let s = Sampling {
            period: 1.0 / self.control_rate_hz,
            substeps: self.substeps,
            camera,
            encoders,
            actuators: Actuators {
                max_torque: self.max_torque.clone(),
                max_rate: self.max_torque_rate.clone(),
            },
            seed: self.seed,
        };
        Ok(s)
    }
}

/// Which controller to run, as a dict: {"kind": "adaptive", "dynamics": bool, "kinematics":
/// bool, "depth": bool}.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub(crate) struct AdaptiveCfg {
    dynamics: bool,
    kinematics: bool,
    depth: bool,
}

impl AdaptiveCfg {
    pub(super) fn adaptation(&self) -> Adaptation {
        Adaptation {
            dynamics: self.dynamics,
            kinematics: self.kinematics,
            depth: self.depth,
        }
    }
}

/// The record of m points as a dict, or the divergence with the partial record.
pub(super) fn finish(py: Python<'_>, o: SampledOutcome, m: usize) -> PyResult<Py<PyAny>> {
    match o.divergence {
        None => record_dict_sampled(py, o.record, m),
        Some(e) => {
            let partial = record_dict_sampled(py, o.record, m)?;
            Err(to_pyerr(py, e, Some(partial)))
        }
    }
}

/// A Python frame source (`frames(t, q, qd, x) -> 2m pixels`, called at each camera exposure
/// with the GIL taken back; `q`, `qd` the plant's joint angles and velocities, `x` the exact
/// projection, all 1-D arrays): the seam of a rendered camera (`avservo.RenderedCamera`). Its first exception is
/// kept and re-raised after the run; a `DivergenceError` gets the partial record.
pub(super) struct PyFrames {
    f: Py<PyAny>,
    error: FirstError,
}

/// The first exception a Python callback raised during a run (what follows it is its
/// consequence), kept to be re-raised after the run; the loop sees the callback's `Cause`.
#[derive(Default)]
struct FirstError(Option<PyErr>);

impl FirstError {
    /// `res`, its error kept (if it is the first) and replaced by `cause`.
    fn keep<T>(
        &mut self,
        res: PyResult<T>,
        cause: crate::error::Cause,
    ) -> Result<T, crate::error::Cause> {
        res.map_err(|e| {
            self.0.get_or_insert(e);
            cause
        })
    }

    /// The kept exception, if any, and the class `DivergenceError` it may be an instance of.
    fn take<'py>(&mut self, py: Python<'py>) -> PyResult<Option<(PyErr, Bound<'py, PyAny>)>> {
        match self.0.take() {
            None => Ok(None),
            Some(err) => Ok(Some((
                err,
                py.import("avservo._errors")?.getattr("DivergenceError")?,
            ))),
        }
    }
}

impl PyFrames {
    pub(super) fn new(f: Py<PyAny>) -> Self {
        PyFrames {
            f,
            error: FirstError::default(),
        }
    }

    /// The callback's exception, if it raised one; a DivergenceError carries `partial` (built
    /// only then).
    pub(super) fn take_error(
        &mut self,
        py: Python<'_>,
        partial: impl FnOnce() -> PyResult<Py<PyAny>>,
    ) -> PyResult<Option<PyErr>> {
        let Some((err, divergence)) = self.error.take(py)? else {
            return Ok(None);
        };
        if err.is_instance(py, &divergence) {
            err.value(py).setattr("partial", partial()?)?;
        }
        Ok(Some(err))
    }
}

impl crate::sensors::FrameSource for PyFrames {
    fn frame(
        &mut self,
        t: f64,
        q: &[f64],
        qd: &[f64],
        x: &[f64],
        out: &mut [f64],
    ) -> Result<(), crate::error::Cause> {
        let res: PyResult<()> = Python::attach(|py| {
            let qa = numpy::PyArray1::from_slice(py, q);
            let qda = numpy::PyArray1::from_slice(py, qd);
            let xa = numpy::PyArray1::from_slice(py, x);
            let r = self.f.bind(py).call1((t, qa, qda, xa))?;
            numbers_into(
                &r,
                out,
                format_args!("the camera's frame source must return"),
            )?;
            if let Some(p) = out.iter().find(|p| !p.is_finite()) {
                return Err(pyo3::exceptions::PyValueError::new_err(format!(
                    "the camera's frame source must return finite numbers, got {p}"
                )));
            }
            Ok(())
        });
        self.error.keep(res, crate::error::Cause::FrameSource)
    }
}

/// The camera's frames: the exact projection, or a Python frame source.
enum Frames {
    Exact,
    Py(PyFrames),
}

impl crate::sensors::FrameSource for Frames {
    #[inline]
    fn frame(
        &mut self,
        t: f64,
        q: &[f64],
        qd: &[f64],
        x: &[f64],
        out: &mut [f64],
    ) -> Result<(), crate::error::Cause> {
        match self {
            Frames::Exact => crate::sensors::ExactFrames.frame(t, q, qd, x, out),
            Frames::Py(f) => f.frame(t, q, qd, x, out),
        }
    }
}

/// A Python plant driven by the sampled loop (see [`crate::sampled::SteppedPlant`]): an
/// object with `state() -> (q, qd)`, `observe() -> (z, x, xdot)` (m, 2m, 2m numbers, the
/// camera's exact view now), `mass_matrix() -> n*n numbers` (M(q) now, column-major) and
/// `step(u, h) -> (q, qd)` (advance by h under u). Its first exception is kept and re-raised
/// after the run (a `DivergenceError` becomes the run's divergence at the loop's time, with
/// the partial record).
pub(super) struct PyPlant {
    obj: Py<PyAny>,
    q: Vec<f64>,
    qd: Vec<f64>,
    error: FirstError,
}

/// `out.len()` numbers from a Python object into `out` (a contiguous float64 NumPy array is
/// read in place; anything else as a sequence); a wrong count is a `ValueError`:
/// "`{must}` N numbers, got K" (`must` formatted only then). Their finiteness is the caller's
/// to judge (a plant's non-finite state or view is a divergence, named by the loop).
fn numbers_into(
    o: &Bound<'_, PyAny>,
    out: &mut [f64],
    must: std::fmt::Arguments<'_>,
) -> PyResult<()> {
    let bad = |got: usize| {
        pyo3::exceptions::PyValueError::new_err(format!("{must} {} numbers, got {got}", out.len()))
    };
    if let Ok(a) = o.cast::<numpy::PyArray1<f64>>() {
        let ro = numpy::PyArrayMethods::readonly(a);
        if let Ok(v) = ro.as_slice() {
            if v.len() != out.len() {
                return Err(bad(v.len()));
            }
            out.copy_from_slice(v);
            return Ok(());
        }
    }
    let v: Vec<f64> = o.extract()?;
    if v.len() != out.len() {
        return Err(bad(v.len()));
    }
    out.copy_from_slice(&v);
    Ok(())
}

/// [`numbers_into`] for the plant's answers: "the plant's `what` must be N numbers".
fn plant(o: &Bound<'_, PyAny>, out: &mut [f64], what: &str) -> PyResult<()> {
    numbers_into(o, out, format_args!("the plant's {what} must be"))
}

fn numbers(o: &Bound<'_, PyAny>, len: usize, what: &str) -> PyResult<Vec<f64>> {
    let mut v = vec![0.0; len];
    plant(o, &mut v, what)?;
    if v.iter().any(|x| !x.is_finite()) {
        return Err(pyo3::exceptions::PyValueError::new_err(format!(
            "the plant's {what} must be finite, got {v:?}"
        )));
    }
    Ok(v)
}

impl PyPlant {
    /// The plant `obj` of n joints, its state read now.
    pub(super) fn new(py: Python<'_>, obj: Py<PyAny>, n: usize) -> PyResult<Self> {
        let st = obj.bind(py).call_method0("state")?;
        let (q, qd): (Bound<'_, PyAny>, Bound<'_, PyAny>) = st.extract()?;
        Ok(PyPlant {
            q: numbers(&q, n, "state q")?,
            qd: numbers(&qd, n, "state qd")?,
            obj,
            error: FirstError::default(),
        })
    }

    fn call(
        &mut self,
        f: impl FnOnce(Python<'_>, &Bound<'_, PyAny>, &mut Self) -> PyResult<()>,
    ) -> Result<(), crate::error::Cause> {
        let res = Python::attach(|py| {
            let obj = self.obj.clone_ref(py);
            f(py, obj.bind(py), self)
        });
        self.error.keep(res, crate::error::Cause::ExternalPlant)
    }

    /// The run's outcome with the plant's own error, if it raised one: a `DivergenceError`
    /// replaces the loop's divergence (same time, the plant's cause); any other exception is
    /// returned as is.
    fn settle(&mut self, py: Python<'_>, out: &mut SampledOutcome) -> PyResult<Option<PyErr>> {
        let Some((err, divergence)) = self.error.take(py)? else {
            return Ok(None);
        };
        if err.is_instance(py, &divergence) {
            let cause: String = err.value(py).getattr("cause")?.extract()?;
            let t = match &out.divergence {
                Some(Error::Divergence { t, .. }) => *t,
                _ => f64::NAN,
            };
            out.divergence = Some(Error::Divergence { t, cause });
            return Ok(None);
        }
        Ok(Some(err))
    }
}

impl crate::sampled::SteppedPlant for PyPlant {
    fn q(&self) -> &[f64] {
        &self.q
    }
    fn qd(&self) -> &[f64] {
        &self.qd
    }
    fn observe(
        &mut self,
        z: &mut [f64],
        x: &mut [f64],
        xdot: &mut [f64],
    ) -> Result<(), crate::error::Cause> {
        self.call(|_, o, _| {
            let r = o.call_method0("observe")?;
            let (zo, xo, xdo): (Bound<'_, PyAny>, Bound<'_, PyAny>, Bound<'_, PyAny>) =
                r.extract()?;
            plant(&zo, z, "depths z")?;
            plant(&xo, x, "image points x")?;
            plant(&xdo, xdot, "image velocities xdot")?;
            Ok(())
        })
    }
    fn mass_matrix(&mut self, out: &mut [f64]) -> Result<(), crate::error::Cause> {
        self.call(|_, o, _| {
            let r = o.call_method0("mass_matrix")?;
            plant(&r, out, "mass matrix M(q)")?;
            Ok(())
        })
    }
    fn step(&mut self, u: &[f64], h: f64) -> Result<(), crate::error::Cause> {
        self.call(|py, o, me| {
            let r = o.call_method1("step", (numpy::PyArray1::from_slice(py, u), h))?;
            let (q, qd): (Bound<'_, PyAny>, Bound<'_, PyAny>) = r.extract()?;
            plant(&q, &mut me.q, "state q")?;
            plant(&qd, &mut me.qd, "state qd")
        })?;
        if self.q.iter().chain(&self.qd).all(|x| x.is_finite()) {
            Ok(())
        } else {
            Err(crate::error::Cause::NonFiniteState("q, qd"))
        }
    }
}

/// Runs the loop with controller `ctl` on the simulation's own plant, or on the Python
/// `plant` if given (see [`PyPlant`]), the camera's frames from the Python frame source
/// `frames` if given (see [`PyFrames`]); returns the record of m points as a dict, or raises
/// the divergence (with the partial record) or the callbacks' own exception.
pub(super) fn run_with<P: PlantModel + Sync, C: Controller + Send>(
    py: Python<'_>,
    sim: &SampledSim<P>,
    ctl: &mut C,
    m: usize,
    frames: Option<Py<PyAny>>,
    plant: Option<Py<PyAny>>,
) -> PyResult<Py<PyAny>> {
    let mut frames = match frames {
        None => Frames::Exact,
        Some(f) => Frames::Py(PyFrames::new(f)),
    };
    let mut out = match plant {
        None => super::run_detached(py, || sim.run_with_frames(ctl, &mut frames)),
        Some(obj) => {
            let n = sim.plant.dof();
            let mut p = PyPlant::new(py, obj, n)?;
            let mut out = super::run_detached(py, || sim.run_on(&mut p, ctl, &mut frames));
            if let Some(err) = p.settle(py, &mut out)? {
                return Err(err);
            }
            out
        }
    };
    if let Frames::Py(f) = &mut frames {
        if let Some(err) = f.take_error(py, || record_dict_sampled(py, out.record.clone(), m))? {
            return Err(err);
        }
    }
    if out.divergence.is_none() {
        return record_dict_sampled(py, std::mem::take(&mut out.record), m);
    }
    finish(py, out, m)
}

/// Runs a scenario in the sampled-data loop with the paper's controller (the given adaptation
/// laws switched on), the camera's frames from `frames` if given (see [`PyFrames`]). Returns a
/// dict of arrays at every control instant.
#[pyfunction]
#[pyo3(signature = (cfg, sampling, adaptive, frames = None, plant = None))]
pub(super) fn simulate_sampled(
    py: Python<'_>,
    cfg: ScenarioCfg,
    sampling: SamplingCfg,
    adaptive: AdaptiveCfg,
    frames: Option<Py<PyAny>>,
    plant: Option<Py<PyAny>>,
) -> PyResult<Py<PyAny>> {
    let e = |err| to_pyerr(py, err, None);
    let sc = cfg.build().map_err(e)?;
    let sampling = sampling.build().map_err(e)?;
    let tracker = sc.tracker().map_err(e)?;
    let own = Plant {
        robot: sc.robot.clone(),
        camera: sc.camera.clone(),
    };
    crate::sim::check_vector("q0", &sc.q0).map_err(e)?;
    crate::sim::check_vector("qd0", &sc.qd0).map_err(e)?;
    crate::sim::check_lyapunov_premises(&own, &tracker).map_err(e)?;
    let lyap = crate::sim::paper_lyapunov(&tracker, own.truth());
    let est = sc.estimate;
    // names the estimate's own field (estimate.camera_distance, estimate.link_lengths[i])
    crate::control::check_estimates(&tracker.bounds, &est).map_err(e)?;
    let mut ctl = AdaptiveSampled::build(
        tracker,
        est.theta_d.as_slice(),
        est.theta_k.as_slice(),
        est.theta_z.as_slice(),
        adaptive.adaptation(),
    )
    .map_err(e)?;
    let sim = SampledSim::build(
        own,
        sampling,
        sc.q0.as_slice(),
        sc.qd0.as_slice(),
        sc.duration,
        Some(lyap),
    )
    .map_err(e)?;
    run_with(py, &sim, &mut ctl, 1, frames, plant)
}

/// The plant and the sampled loop of a scenario, for a baseline (no Lyapunov function).
fn sampled_sim(
    cfg: &ScenarioCfg,
    sampling: &SamplingCfg,
) -> Result<(crate::scenario::Scenario, SampledSim<Plant>), Error> {
    let sc = cfg.build()?;
    let sampling = sampling.build()?;
    crate::sim::check_vector("q0", &sc.q0)?;
    crate::sim::check_vector("qd0", &sc.qd0)?;
    let plant = Plant {
        robot: sc.robot.clone(),
        camera: sc.camera.clone(),
    };
    let sim = SampledSim::build(
        plant,
        sampling,
        sc.q0.as_slice(),
        sc.qd0.as_slice(),
        sc.duration,
        None,
    )?;
    Ok((sc, sim))
}

#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub(super) struct IbvsCfg {
    /// "true", "nominal", "fixed_initial" or "fixed"
    depth: String,
    fixed_depth: f64,
    lambda: f64,
    /// "computed_torque" or "pd_gravity"
    inner: String,
    kd: Vec<Vec<f64>>,
    /// None: no acceleration feed-forward.
    feedforward_cutoff_hz: Option<f64>,
    nominal_robot: RobotCfg,
    nominal_camera: CameraCfg,
}

/// Runs a scenario's plant in its sampled loop with classical IBVS (see `avservo.IBVS`).
#[pyfunction]
#[pyo3(signature = (cfg, sampling, ibvs, frames = None, plant = None))]
pub(super) fn simulate_ibvs(
    py: Python<'_>,
    cfg: ScenarioCfg,
    sampling: SamplingCfg,
    ibvs: IbvsCfg,
    frames: Option<Py<PyAny>>,
    plant: Option<Py<PyAny>>,
) -> PyResult<Py<PyAny>> {
    let build = || -> Result<(SampledSim<Plant>, Ibvs), Error> {
        let (sc, sim) = sampled_sim(&cfg, &sampling)?;
        let robot = ibvs.nominal_robot.build()?;
        let camera = ibvs.nominal_camera.build()?;
        let depth = match ibvs.depth.as_str() {
            "true" => IbvsDepth::true_of(&sc.robot, &sc.camera),
            "nominal" => IbvsDepth::Nominal,
            "fixed_initial" => IbvsDepth::FixedInitial,
            "fixed" => IbvsDepth::Fixed(ibvs.fixed_depth),
            other => {
                return Err(Error::config(
                    "baseline.depth",
                    "one of 'true', 'nominal', 'fixed_initial', 'fixed'",
                    other,
                ))
            }
        };
        let kd = matrix::<3>("baseline.kd", &ibvs.kd)?;
        let inner = match ibvs.inner.as_str() {
            "computed_torque" => InnerLoop::ComputedTorque {
                kd,
                feedforward: ibvs
                    .feedforward_cutoff_hz
                    .map(|c| crate::sensors::DifferenceFilter { cutoff_hz: c }),
            },
            "pd_gravity" => InnerLoop::PdGravity { kd },
            other => {
                return Err(Error::config(
                    "baseline.inner",
                    "'computed_torque' or 'pd_gravity'",
                    other,
                ))
            }
        };
        let mut c = IbvsConfig::new(robot, camera, depth, sc.trajectory);
        c.lambda = ibvs.lambda;
        c.inner = inner;
        Ok((sim, Ibvs::new(c)?))
    };
    let (sim, mut ctl) = build().map_err(|e| to_pyerr(py, e, None))?;
    run_with(py, &sim, &mut ctl, 1, frames, plant)
}

#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub(super) struct ComputedTorqueCfg {
    kp: Vec<Vec<f64>>,
    kv: Vec<Vec<f64>>,
    k_null: f64,
}

/// Runs a scenario's plant in its sampled loop with image-space computed torque on the exact
/// model (the plant's own robot and camera: the upper bound).
#[pyfunction]
#[pyo3(signature = (cfg, sampling, ct, frames = None, plant = None))]
pub(super) fn simulate_computed_torque(
    py: Python<'_>,
    cfg: ScenarioCfg,
    sampling: SamplingCfg,
    ct: ComputedTorqueCfg,
    frames: Option<Py<PyAny>>,
    plant: Option<Py<PyAny>>,
) -> PyResult<Py<PyAny>> {
    let build = || -> Result<(SampledSim<Plant>, ComputedTorque), Error> {
        let (sc, sim) = sampled_sim(&cfg, &sampling)?;
        let mut c = ComputedTorqueConfig::new(sc.robot.clone(), sc.camera.clone(), sc.trajectory);
        c.kp = matrix::<2>("baseline.kp", &ct.kp)?;
        c.kv = matrix::<2>("baseline.kv", &ct.kv)?;
        c.k_null = ct.k_null;
        Ok((sim, ComputedTorque::new(c)?))
    };
    let (sim, mut ctl) = build().map_err(|e| to_pyerr(py, e, None))?;
    run_with(py, &sim, &mut ctl, 1, frames, plant)
}

pub(super) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(simulate_sampled, m)?)?;
    m.add_function(wrap_pyfunction!(simulate_ibvs, m)?)?;
    m.add_function(wrap_pyfunction!(simulate_computed_torque, m)?)?;
    Ok(())
}

/// Saturation fractions per joint.
pub(super) fn saturation(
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
