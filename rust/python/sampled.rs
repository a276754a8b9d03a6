//! Bindings of the sampled-data loop: sensors, actuators and the controller to run.

use pyo3::prelude::*;

use super::convert::{matrix, record_dict_sampled, to_pyerr};
use super::paper::{CameraCfg, RobotCfg, ScenarioCfg};
use crate::algebra::error::Error;
use crate::algebra::filter::DifferenceFilter;
use crate::control::baselines::{
    ComputedTorque, ComputedTorqueConfig, Ibvs, IbvsConfig, IbvsDepth, InnerLoop,
};
use crate::control::sampled::{Adaptation, AdaptiveSampled, Controller};
use crate::loops::sampled::{SampledOutcome, SampledSim, Sampling};
use crate::loops::sensors::{Actuators, CameraModel, EncoderModel, Encoders, RealCamera};
use crate::plants::plant::Plant;
use crate::plants::plant::PlantModel;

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
        cause: crate::algebra::error::Cause,
    ) -> Result<T, crate::algebra::error::Cause> {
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

impl crate::loops::sensors::FrameSource for PyFrames {
    fn frame(
        &mut self,
        t: f64,
        q: &[f64],
        qd: &[f64],
        x: &[f64],
        out: &mut [f64],
    ) -> Result<(), crate::algebra::error::Cause> {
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
        self.error
            .keep(res, crate::algebra::error::Cause::FrameSource)
    }
}

/// The camera's frames: the exact projection, or a Python frame source.
enum Frames {
    Exact,
    Py(PyFrames),
}

impl crate::loops::sensors::FrameSource for Frames {
    #[inline]
    fn frame(
        &mut self,
        t: f64,
        q: &[f64],
        qd: &[f64],
        x: &[f64],
        out: &mut [f64],
    ) -> Result<(), crate::algebra::error::Cause> {
        match self {
            Frames::Exact => crate::loops::sensors::ExactFrames.frame(t, q, qd, x, out),
            Frames::Py(f) => f.frame(t, q, qd, x, out),
        }
    }
}

/// `out.len()` numbers from a Python object into `out` (a contiguous float64 NumPy array is
/// read in place; anything else as a sequence); a wrong count is a `ValueError`:
/// "`{must}` N numbers, got K" (`must` formatted only then). Their finiteness is the caller's
/// to judge.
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

/// The MuJoCo plant's binding (built by `avservo.plants.mujoco`): the shared library's path and
/// where the live model's and data's quantities are (see [`crate::plants::mujoco::MjLayout`]);
/// `keep` holds the Python model and data alive for the run.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub(super) struct MujocoCfg {
    library: String,
    model: usize,
    data: usize,
    qpos: usize,
    qvel: usize,
    qfrc_applied: usize,
    xpos: usize,
    xmat: usize,
    warning_number: usize,
    warning_stride: usize,
    unstable: [usize; 4],
    nq: usize,
    nv: usize,
    nbody: usize,
    qpos_adr: Vec<usize>,
    dof_adr: Vec<usize>,
    points: Vec<(usize, [f64; 3])>,
    /// The camera's rotation (rows of the matrix whose columns are the u, v and optical axes),
    /// position, focal lengths and principal point.
    camera_rotation: [[f64; 3]; 3],
    camera_position: [f64; 3],
    camera_alpha: [f64; 2],
    camera_principal: [f64; 2],
    rk4: bool,
    #[allow(dead_code)]
    keep: Py<PyAny>,
}

impl MujocoCfg {
    /// The plant, for a loop of `n` joints and `m` points.
    fn plant(self, n: usize, m: usize) -> Result<crate::plants::mujoco::MjPlant, Error> {
        if self.qpos_adr.len() != n || self.points.len() != m {
            return Err(Error::config(
                "plant",
                format!("a MuJoCo plant of {n} joints and {m} points"),
                format!(
                    "{} joints, {} points",
                    self.qpos_adr.len(),
                    self.points.len()
                ),
            ));
        }
        let api = crate::plants::mujoco::MjApi::open(&self.library)?;
        let lay = crate::plants::mujoco::MjLayout {
            model: self.model,
            data: self.data,
            qpos: self.qpos,
            qvel: self.qvel,
            qfrc_applied: self.qfrc_applied,
            xpos: self.xpos,
            xmat: self.xmat,
            warning_number: self.warning_number,
            warning_stride: self.warning_stride,
            unstable: self.unstable,
            nq: self.nq,
            nv: self.nv,
            nbody: self.nbody,
            qpos_adr: self.qpos_adr,
            dof_adr: self.dof_adr,
            points: self.points,
            camera: crate::models::camera::vision::PinholeCamera {
                rotation: nalgebra::Matrix3::from_row_slice(self.camera_rotation.as_flattened()),
                position: self.camera_position.into(),
                alpha_x: self.camera_alpha[0],
                alpha_y: self.camera_alpha[1],
                u0: self.camera_principal[0],
                v0: self.camera_principal[1],
            },
            rk4: self.rk4,
        };
        // SAFETY: the addresses are those of the live MjModel and MjData in `keep` (and of
        // their NumPy views), which `avservo.plants.mujoco` made for this run alone and which
        // this call's argument keeps alive until the run returns.
        unsafe { crate::plants::mujoco::MjPlant::new(api, lay) }
    }
}

/// Runs the loop with controller `ctl` on the simulation's own plant, or on the MuJoCo
/// `plant` if given (see [`MujocoCfg`]), the camera's frames from the Python frame source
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
        None => super::convert::run_detached(py, || sim.run_with_frames(ctl, &mut frames)),
        Some(obj) => {
            let cfg: MujocoCfg = obj.bind(py).extract()?;
            let (n, m) = (sim.plant.dof(), sim.plant.n_points());
            let mut p = cfg.plant(n, m).map_err(|e| to_pyerr(py, e, None))?;
            super::convert::run_detached(py, || sim.run_on(&mut p, ctl, &mut frames))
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
    let (sim, mut ctl) =
        paper_sampled_run(&cfg, &sampling, &adaptive).map_err(|err| to_pyerr(py, err, None))?;
    run_with(py, &sim, &mut ctl, 1, frames, plant)
}

/// The paper's sampled-data loop and its controller.
pub(super) type PaperSampled = (
    SampledSim<Plant>,
    AdaptiveSampled<
        crate::models::robot::arm3::Arm3Model,
        crate::models::camera::paper::PaperCamera,
        crate::control::tracker::PaperSizes,
    >,
);

/// The paper's scenario in the sampled-data loop behind `sampling`, with the paper's
/// controller at the scenario's initial estimates (the given adaptation laws on).
pub(super) fn paper_sampled_run(
    cfg: &ScenarioCfg,
    sampling: &SamplingCfg,
    adaptive: &AdaptiveCfg,
) -> Result<PaperSampled, Error> {
    let sc = cfg.build()?;
    let sampling = sampling.build()?;
    let tracker = sc.tracker()?;
    let own = Plant {
        robot: sc.robot.clone(),
        camera: sc.camera.clone(),
    };
    crate::loops::sim::check_vector("q0", &sc.q0)?;
    crate::loops::sim::check_vector("qd0", &sc.qd0)?;
    crate::loops::sim::check_lyapunov_premises(&own, &tracker)?;
    let lyap = crate::loops::sim::paper_lyapunov(&tracker, own.truth());
    let est = sc.estimate;
    // names the estimate's own field (estimate.camera_distance, estimate.link_lengths[i])
    crate::control::paper::check_estimates(&tracker.bounds, &est)?;
    let mut ctl = AdaptiveSampled::build(
        tracker,
        est.theta_d.as_slice(),
        est.theta_k.as_slice(),
        est.theta_z.as_slice(),
        adaptive.adaptation(),
    )?;
    ctl.behind(sampling.camera_timing(), sampling.period)?;
    let sim = SampledSim::build(
        own,
        sampling,
        sc.q0.as_slice(),
        sc.qd0.as_slice(),
        sc.duration,
        Some(lyap),
    )?;
    Ok((sim, ctl))
}

/// The plant and the sampled loop of a scenario, for a baseline (no Lyapunov function).
fn sampled_sim(
    cfg: &ScenarioCfg,
    sampling: &SamplingCfg,
) -> Result<(crate::runs::scenario::Scenario, SampledSim<Plant>), Error> {
    let sc = cfg.build()?;
    let sampling = sampling.build()?;
    crate::loops::sim::check_vector("q0", &sc.q0)?;
    crate::loops::sim::check_vector("qd0", &sc.qd0)?;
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
                    .map(|c| crate::algebra::filter::DifferenceFilter { cutoff_hz: c }),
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
