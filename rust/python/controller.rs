//! The standalone controller (`avservo.AdaptiveController`, here [`PyController`]): the
//! paper's tracker or the Section IV tracker of a chain scenario
//! ([`crate::control::standalone::Standalone`]: the sampled loop's controller, driven from
//! outside), called once per control period from Python, its arguments and outputs crossing
//! as they are ([`super::controller_call`]).

use std::sync::Arc;

use nalgebra::Vector2;
use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::PyTuple;

use super::chain_dict::PyNullSpace;
use super::chain_scenario::build;
use super::controller_call::{period, read, read_n, real, Layout, OutArrays, Unconverted, FIELDS};
use super::convert::to_pyerr;
use super::paper::ControllerCfg;
use crate::algebra::error::{Cause, Error};
use crate::control::multi::{ChainModel, MultiEstimates, MultiMeasurement};
use crate::control::paper::{Estimates, Measurement};
use crate::control::standalone::Standalone;
use crate::control::tracker::{DynSizes, PaperSizes};
use crate::models::camera::paper::PaperCamera;
use crate::models::camera::vision::VisionModel;
use crate::models::robot::arm3::Arm3Model;

const PAPER: Layout = Layout {
    n: 3,
    p: 10,
    nk: 6,
    nz: 3,
    m: 1,
    paper: true,
};

fn paper_measurement(
    t: &Bound<'_, PyAny>,
    q: &Bound<'_, PyAny>,
    qd: &Bound<'_, PyAny>,
    x: &Bound<'_, PyAny>,
    xdot: &Bound<'_, PyAny>,
) -> PyResult<Measurement> {
    Ok(Measurement {
        t: real(t, "t")?,
        q: read_n::<3>(q, "q")?,
        qd: read_n::<3>(qd, "qd")?,
        x: read_point(x, "x")?,
        xdot: read_point(xdot, "xdot")?,
    })
}

/// The paper's one image point (or its velocity): 2 numbers or (1, 2).
fn read_point(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vector2<f64>> {
    let mut v = Vector2::zeros();
    read(obj, v.as_mut_slice(), Some(1), what)?;
    Ok(v)
}

/// The paper's adaptive tracker on its own (Section III: the paper's arm and camera, fixed
/// sizes) or the Section IV tracker of a chain scenario, with its own estimates, for driving
/// any plant (a physics engine, a real arm) at a fixed rate: `evaluate` is a pure function of
/// the measurement and given estimates, `step` is one update of the sampled-data loop's
/// controller (the estimates advanced by one explicit Euler step of the adaptation laws
/// (21)-(23)/(41)-(43), theta_z clipped into its bounds (24); behind a camera the image
/// prediction and the composite adaptation as the scenario's gains set them), `step_into` is
/// `step` writing into an output's arrays.
#[pyclass(module = "avservo._core", name = "Controller")]
pub(super) struct PyController {
    kind: Kind,
}

enum Kind {
    Paper(Box<Standalone<Arm3Model, PaperCamera, PaperSizes>>),
    Chain(Box<Chain>),
}

/// The outputs into `dst` (then None), or as a new tuple.
fn emit<'py>(
    py: Python<'py>,
    layout: &Layout,
    dst: Option<OutArrays<'py>>,
    f: &[&[f64]; 11],
) -> PyResult<Bound<'py, PyAny>> {
    match dst {
        Some(d) => d.write(f).map(|_| py.None().into_bound(py)),
        None => layout.tuple(py, f).map(|t| t.into_any()),
    }
}

/// A frame's exposure time is at most the step's time `t` (a frame from the future, e.g. the
/// camera's clock ahead of the controller's, is not read directly: the package refuses it
/// naming `frame_time`).
#[allow(clippy::neg_cmp_op_on_partial_ord)] // `!(f <= t)` is also true for NaN, on purpose
fn exposed_by(frame_time: Option<f64>, t: f64) -> PyResult<()> {
    match frame_time {
        Some(f) if !(f <= t) => Err(super::controller_call::unconverted("frame_time")),
        _ => Ok(()),
    }
}

impl PyController {
    /// Reads the measurement and dt, checks `out` if given, steps, and emits the outputs.
    #[allow(clippy::too_many_arguments)]
    fn advance<'py>(
        &mut self,
        py: Python<'py>,
        out: Option<&Bound<'py, PyAny>>,
        t: &Bound<'py, PyAny>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        x: &Bound<'py, PyAny>,
        xdot: &Bound<'py, PyAny>,
        dt: &Bound<'py, PyAny>,
        frame_time: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let frame_time = match (self.reads_frame_time(), frame_time) {
            (true, Some(f)) => Some(real(f, "frame_time")?),
            (true, None) => return Err(super::controller_call::unconverted("frame_time")),
            (false, _) => None,
        };
        match &mut self.kind {
            Kind::Paper(s) => {
                let m = paper_measurement(t, q, qd, x, xdot)?;
                exposed_by(frame_time, m.t)?;
                let dt = period(dt)?;
                let dst = out.map(|o| OutArrays::borrow(py, o, &PAPER)).transpose()?;
                s.step(&m.view(), dt, frame_time)
                    .map_err(|c| to_pyerr(py, c.at(m.t), None))?;
                emit(py, &PAPER, dst, &s.stepped())
            }
            Kind::Chain(c) => {
                let t = c.read_measurement(t, q, qd, x, xdot)?;
                exposed_by(frame_time, t)?;
                let dt = period(dt)?;
                let dst = out
                    .map(|o| OutArrays::borrow(py, o, &c.layout))
                    .transpose()?;
                let Chain { sa, buf, .. } = &mut **c;
                let r = sa.step(&buf.measurement(t), dt, frame_time);
                c.finish(py, t, r)?;
                emit(py, &c.layout, dst, &c.sa.stepped())
            }
        }
    }

    fn reads_frame_time(&self) -> bool {
        match &self.kind {
            Kind::Paper(s) => s.reads_frame_time(),
            Kind::Chain(c) => c.sa.reads_frame_time(),
        }
    }
}

#[pymethods]
impl PyController {
    /// The paper's tracker of a controller dict (`Scenario._controller_core()`), readied for a
    /// control `period` (s) behind a camera of `(latency (s), frame rate (Hz))` or none.
    #[staticmethod]
    #[pyo3(signature = (cfg, camera = None, period = f64::NAN))]
    fn paper(
        py: Python<'_>,
        cfg: ControllerCfg,
        camera: Option<(f64, f64)>,
        period: f64,
    ) -> PyResult<Self> {
        let build = || -> Result<Standalone<Arm3Model, PaperCamera, PaperSizes>, Error> {
            let (gains, bounds, traj, est) = cfg.scenario_parts()?;
            let tracker = crate::control::paper::AdaptiveTracker::new(
                gains,
                bounds,
                traj,
                cfg.gravity_acceleration,
            )?;
            Standalone::paper(tracker, &est, camera, period)
        };
        build()
            .map(|s| PyController {
                kind: Kind::Paper(Box::new(s)),
            })
            .map_err(|e| to_pyerr(py, e, None))
    }

    /// The Section IV tracker of a chain scenario dict (`Scenario.to_core()`), readied as
    /// `paper`'s.
    #[staticmethod]
    #[pyo3(signature = (scenario, camera = None, period = f64::NAN))]
    fn chain(
        py: Python<'_>,
        scenario: &Bound<'_, PyAny>,
        camera: Option<(f64, f64)>,
        period: f64,
    ) -> PyResult<Self> {
        Ok(PyController {
            kind: Kind::Chain(Box::new(Chain::new(py, scenario, camera, period)?)),
        })
    }

    /// Whether `step` needs the held frame's exposure time (`frame_time`): the image
    /// prediction or the composite adaptation is on.
    #[getter(reads_frame_time)]
    fn py_reads_frame_time(&self) -> bool {
        self.reads_frame_time()
    }

    /// Pure evaluation at the given estimates (the controller's own are not touched); the
    /// outputs as a tuple in the order of `avservo.ControlOutput`'s fields.
    #[allow(clippy::too_many_arguments)]
    fn evaluate<'py>(
        &mut self,
        py: Python<'py>,
        t: &Bound<'py, PyAny>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        x: &Bound<'py, PyAny>,
        xdot: &Bound<'py, PyAny>,
        theta_d: &Bound<'py, PyAny>,
        theta_k: &Bound<'py, PyAny>,
        theta_z: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyTuple>> {
        match &mut self.kind {
            Kind::Paper(s) => {
                let m = paper_measurement(t, q, qd, x, xdot)?;
                let est = Estimates {
                    theta_d: read_n::<10>(theta_d, "theta_d")?,
                    theta_k: read_n::<6>(theta_k, "theta_k")?,
                    theta_z: read_n::<3>(theta_z, "theta_z")?,
                };
                s.evaluate(&m.view(), &est.view())
                    .map_err(|c| to_pyerr(py, c.at(m.t), None))?;
                PAPER.tuple(py, &s.evaluated())
            }
            Kind::Chain(c) => {
                let t = c.read_measurement(t, q, qd, x, xdot)?;
                let b = &mut c.buf;
                read(theta_d, &mut b.theta_d, None, "theta_d")?;
                read(theta_k, &mut b.theta_k, None, "theta_k")?;
                read(theta_z, &mut b.theta_z, None, "theta_z")?;
                let Chain { sa, buf, .. } = &mut **c;
                let est = MultiEstimates {
                    theta_d: &buf.theta_d,
                    theta_k: &buf.theta_k,
                    theta_z: &buf.theta_z,
                };
                let r = sa.evaluate(&buf.measurement(t), &est);
                c.finish(py, t, r)?;
                c.layout.tuple(py, &c.sa.evaluated())
            }
        }
    }

    /// One update of the sampled loop's controller at the own estimates, advancing them by dt;
    /// the outputs as `evaluate`'s (the rates those the step applied). With the image
    /// prediction or the composite adaptation (`reads_frame_time`), `x` is the held frame,
    /// exposed at `frame_time`, and `xdot` the camera's velocity estimate.
    #[allow(clippy::too_many_arguments)]
    #[pyo3(signature = (t, q, qd, x, xdot, dt, frame_time = None))]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        t: &Bound<'py, PyAny>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        x: &Bound<'py, PyAny>,
        xdot: &Bound<'py, PyAny>,
        dt: &Bound<'py, PyAny>,
        frame_time: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        self.advance(py, None, t, q, qd, x, xdot, dt, frame_time)
    }

    /// `step`, writing the outputs into the arrays of `out` (and, for the paper's arm, its
    /// z_hat attribute); returns None.
    #[allow(clippy::too_many_arguments)]
    #[pyo3(signature = (out, t, q, qd, x, xdot, dt, frame_time = None))]
    fn step_into<'py>(
        &mut self,
        py: Python<'py>,
        out: &Bound<'py, PyAny>,
        t: &Bound<'py, PyAny>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        x: &Bound<'py, PyAny>,
        xdot: &Bound<'py, PyAny>,
        dt: &Bound<'py, PyAny>,
        frame_time: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        self.advance(py, Some(out), t, q, qd, x, xdot, dt, frame_time)
    }

    /// The current estimates as a dict of arrays (theta_d, theta_k, theta_z).
    fn estimates<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
        let (d, k, z) = match &self.kind {
            Kind::Paper(s) => s.estimates(),
            Kind::Chain(c) => c.sa.estimates(),
        };
        let dict = pyo3::types::PyDict::new(py);
        dict.set_item("theta_d", PyArray1::from_slice(py, d))?;
        dict.set_item("theta_k", PyArray1::from_slice(py, k))?;
        dict.set_item("theta_z", PyArray1::from_slice(py, z))?;
        Ok(dict)
    }
}

/// A chain's measurement and given-estimate buffers (allocated once, at construction).
struct Buffers {
    q: Vec<f64>,
    qd: Vec<f64>,
    x: Vec<f64>,
    xdot: Vec<f64>,
    /// The estimates given to `evaluate`.
    theta_d: Vec<f64>,
    theta_k: Vec<f64>,
    theta_z: Vec<f64>,
}

impl Buffers {
    /// The measurement in the buffers, at time `t`.
    fn measurement(&self, t: f64) -> MultiMeasurement<'_> {
        MultiMeasurement {
            t,
            q: &self.q,
            qd: &self.qd,
            x: &self.x,
            xdot: &self.xdot,
        }
    }
}

/// The Section IV tracker of a chain scenario with its own estimates.
struct Chain {
    sa: Standalone<ChainModel, VisionModel, DynSizes>,
    buf: Buffers,
    layout: Layout,
    callback: Option<Arc<PyNullSpace>>,
}

impl Chain {
    /// The controller of a scenario dict (its estimate side only: gains, bounds, paths,
    /// null-space objective, nominal model and initial estimates).
    fn new(
        py: Python<'_>,
        scenario: &Bound<'_, PyAny>,
        camera: Option<(f64, f64)>,
        period: f64,
    ) -> PyResult<Self> {
        let (sim, init, cb) = build(py, scenario)?;
        let tracker = sim.tracker;
        let n = tracker.chain().dof();
        let m = tracker.camera.n_points();
        let (td, tk, tz) = (
            init.theta_d.as_slice(),
            init.theta_k.as_slice(),
            init.theta_z.as_slice(),
        );
        let layout = Layout {
            n,
            p: td.len(),
            nk: tk.len(),
            nz: tz.len(),
            m,
            paper: false,
        };
        let buf = Buffers {
            q: vec![0.0; n],
            qd: vec![0.0; n],
            x: vec![0.0; 2 * m],
            xdot: vec![0.0; 2 * m],
            theta_d: td.to_vec(),
            theta_k: tk.to_vec(),
            theta_z: tz.to_vec(),
        };
        let sa = Standalone::new(tracker, (td, tk, tz), camera, period)
            .map_err(|e| to_pyerr(py, e, None))?;
        Ok(Chain {
            sa,
            buf,
            layout,
            callback: cb,
        })
    }

    fn read_measurement(
        &mut self,
        t: &Bound<'_, PyAny>,
        q: &Bound<'_, PyAny>,
        qd: &Bound<'_, PyAny>,
        x: &Bound<'_, PyAny>,
        xdot: &Bound<'_, PyAny>,
    ) -> PyResult<f64> {
        let m = Some(self.layout.m);
        let b = &mut self.buf;
        read(q, &mut b.q, None, "q")?;
        read(qd, &mut b.qd, None, "qd")?;
        read(x, &mut b.x, m, "x")?;
        read(xdot, &mut b.xdot, m, "xdot")?;
        real(t, "t")
    }

    /// The result of an evaluation or a step at `t`: a null-space callback's own error first.
    fn finish(&self, py: Python<'_>, t: f64, r: Result<(), Cause>) -> PyResult<()> {
        if let Some(err) = self.callback.as_ref().and_then(|c| c.take_error()) {
            return Err(err);
        }
        r.map_err(|c| to_pyerr(py, c.at(t), None))
    }
}

pub(super) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyController>()?;
    m.add("Unconverted", m.py().get_type::<Unconverted>())?;
    m.add("CONTROL_OUTPUT_FIELDS", PyTuple::new(m.py(), FIELDS)?)?;
    Ok(())
}
