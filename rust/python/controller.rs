//! The standalone controller (`avservo.AdaptiveController`, here [`PyController`]): the
//! paper's tracker or the Section IV tracker of a chain scenario, called once per control
//! period from Python, its arguments and outputs crossing as they are
//! ([`super::controller_call`]).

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
use crate::control::multi::{MultiEstimates, MultiMeasurement, MultiTracker, MultiWorkspace};
use crate::control::paper::{ControlOutput, Estimates, Measurement, TrackerState};
use crate::control::predict::ImagePredictor;

const PAPER: Layout = Layout {
    n: 3,
    p: 10,
    nk: 6,
    nz: 3,
    m: 1,
    paper: true,
};

fn paper_fields(o: &ControlOutput) -> [&[f64]; 11] {
    [
        o.u.as_slice(),
        o.rates.theta_d.as_slice(),
        o.rates.theta_k.as_slice(),
        o.rates.theta_z.as_slice(),
        o.qd_r.as_slice(),
        o.qdd_r.as_slice(),
        o.s.as_slice(),
        std::slice::from_ref(&o.z_hat),
        o.x_d.as_slice(),
        o.dx.as_slice(),
        o.dxd.as_slice(),
    ]
}

fn paper_measurement(
    t: &Bound<'_, PyAny>,
    q: &Bound<'_, PyAny>,
    qd: &Bound<'_, PyAny>,
    x: &Bound<'_, PyAny>,
    xdot: &Bound<'_, PyAny>,
) -> PyResult<Measurement> {
    let mut xs = Vector2::zeros();
    let mut xds = Vector2::zeros();
    read(x, xs.as_mut_slice(), Some(1), "x")?;
    read(xdot, xds.as_mut_slice(), Some(1), "xdot")?;
    Ok(Measurement {
        t: real(t, "t")?,
        q: read_n::<3>(q, "q")?,
        qd: read_n::<3>(qd, "qd")?,
        x: xs,
        xdot: xds,
    })
}

/// The paper's adaptive tracker on its own (Section III: the paper's arm and camera, fixed
/// sizes) or the Section IV tracker of a chain scenario, with its own estimates, for driving
/// any plant (a physics engine, a real arm) at a fixed rate: `evaluate` is a pure function of
/// the measurement and given estimates, `step` evaluates at its own estimates and advances them
/// by one explicit Euler step of the adaptation laws (21)-(23)/(41)-(43) (then clips theta_z
/// into its bounds (24)), `step_into` is `step` writing into an output's arrays.
#[pyclass(module = "avservo._core", name = "Controller")]
pub(super) struct PyController {
    kind: Kind,
    /// The latency compensation (`gains.image_prediction`), once `predict_behind` has sized it.
    predict: Option<Box<Predict>>,
}

/// The image predicted from the encoders between frames (`crate::control::predict`), and the
/// kinematic and depth rates of the adaptation's measurement (the predicted image, the
/// camera's velocity): the same split as the sampled loop's
/// (`crate::control::sampled::AdaptiveSampled`).
struct Predict {
    p: ImagePredictor,
    rate_k: Vec<f64>,
    rate_z: Vec<f64>,
}

enum Kind {
    Paper(Box<TrackerState>),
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
        let frame_time = match (&self.predict, frame_time) {
            (Some(_), Some(f)) => Some(real(f, "frame_time")?),
            (Some(_), None) => return Err(super::controller_call::unconverted("frame_time")),
            (None, _) => None,
        };
        // with the image prediction: the held frame carried to t, the kinematic and depth laws
        // on it and the camera's velocity, the control law on it and P qd (as AdaptiveSampled)
        let pred = match (self.predict.as_deref_mut(), frame_time) {
            (Some(pr), Some(ft)) => {
                pr.p.set_frame_time(ft);
                Some(pr)
            }
            _ => None,
        };
        match &mut self.kind {
            Kind::Paper(s) => {
                let m = paper_measurement(t, q, qd, x, xdot)?;
                let dt = period(dt)?;
                let dst = out.map(|o| OutArrays::borrow(py, o, &PAPER)).transpose()?;
                let err = |c: Cause| to_pyerr(py, c.at(m.t), None);
                let o = match pred {
                    Some(pr) => {
                        let (q, qd) = (m.q.as_slice(), m.qd.as_slice());
                        pr.p.predict(m.t, q, qd, m.x.as_slice(), m.xdot.as_slice());
                        let (xp, xdp) = pr.p.measurement();
                        let am = Measurement {
                            x: Vector2::from_column_slice(xp),
                            ..m
                        };
                        let pm = Measurement {
                            xdot: Vector2::from_column_slice(xdp),
                            ..am
                        };
                        let rates = s.adaptation_rates(&am).map_err(err)?;
                        let o = s.step_with(&pm, dt, Some(rates)).map_err(err)?;
                        let (jh, zh) = s.image_jacobian();
                        pr.p.learn(jh, &[zh]);
                        o
                    }
                    None => s.step(&m, dt).map_err(err)?,
                };
                emit(py, &PAPER, dst, &paper_fields(&o))
            }
            Kind::Chain(c) => {
                let t = c.read_measurement(t, q, qd, x, xdot)?;
                let dt = period(dt)?;
                let dst = out
                    .map(|o| OutArrays::borrow(py, o, &c.layout))
                    .transpose()?;
                let rates = match pred {
                    Some(pr) => {
                        let b = &mut c.buf;
                        pr.p.predict(t, &b.q, &b.qd, &b.x, &b.xdot);
                        let (xp, xdp) = pr.p.measurement();
                        b.x.copy_from_slice(xp);
                        c.adaptation_rates(py, t)?;
                        pr.rate_k.copy_from_slice(c.ws.rate_k());
                        pr.rate_z.copy_from_slice(c.ws.rate_z());
                        c.buf.xdot.copy_from_slice(xdp);
                        c.stepped_with(py, t, dt, Some((&pr.rate_k, &pr.rate_z)))?;
                        use crate::control::tracker::CameraModel as _;
                        let cam = &c.ws.camera;
                        pr.p.learn(c.tracker.camera.jhat(cam), c.tracker.camera.z_hat(cam));
                        Some((&pr.rate_k[..], &pr.rate_z[..]))
                    }
                    None => {
                        c.stepped(py, t, dt)?;
                        None
                    }
                };
                emit(py, &c.layout, dst, &c.fields_with(rates))
            }
        }
    }
}

#[pymethods]
impl PyController {
    /// The paper's tracker of a controller dict (`Scenario._controller_core()`).
    #[staticmethod]
    fn paper(py: Python<'_>, cfg: ControllerCfg) -> PyResult<Self> {
        let build = || -> Result<TrackerState, Error> {
            let (gains, bounds, traj, est) = cfg.scenario_parts()?;
            let tracker = crate::control::paper::AdaptiveTracker::new(
                gains,
                bounds,
                traj,
                cfg.gravity_acceleration,
            )?;
            TrackerState::new(tracker, est)
        };
        build()
            .map(|s| PyController {
                kind: Kind::Paper(Box::new(s)),
                predict: None,
            })
            .map_err(|e| to_pyerr(py, e, None))
    }

    /// The Section IV tracker of a chain scenario dict (`Scenario.to_core()`).
    #[staticmethod]
    fn chain(py: Python<'_>, scenario: &Bound<'_, PyAny>) -> PyResult<Self> {
        Ok(PyController {
            kind: Kind::Chain(Box::new(Chain::new(py, scenario)?)),
            predict: None,
        })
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
                let o = s
                    .tracker
                    .evaluate(&m, &est)
                    .and_then(|o| o.check_finite().map(|_| o))
                    .map_err(|c| to_pyerr(py, c.at(m.t), None))?;
                PAPER.tuple(py, &paper_fields(&o))
            }
            Kind::Chain(c) => {
                let t = c.read_measurement(t, q, qd, x, xdot)?;
                let b = &mut c.buf;
                read(theta_d, &mut b.theta_d, None, "theta_d")?;
                read(theta_k, &mut b.theta_k, None, "theta_k")?;
                read(theta_z, &mut b.theta_z, None, "theta_z")?;
                c.run(py, t, true)?;
                c.layout.tuple(py, &c.fields())
            }
        }
    }

    /// Evaluates at the controller's own estimates and advances them by dt; the outputs as
    /// `evaluate`'s (the rates before the step). With the image prediction (`predict_behind`),
    /// `x` is the held frame, exposed at `frame_time`, and `xdot` the camera's velocity estimate.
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

    /// Turns on the image prediction from the encoders (`gains.image_prediction`) for a camera of
    /// `latency` (s) and `rate_hz` at a control `period` (s): the readings it keeps reach that
    /// far back.
    fn predict_behind(
        &mut self,
        py: Python<'_>,
        latency: f64,
        rate_hz: f64,
        period: f64,
    ) -> PyResult<()> {
        let (n, m, nk, nz) = match &self.kind {
            Kind::Paper(_) => (3, 1, 6, 3),
            Kind::Chain(c) => (c.layout.n, c.layout.m, c.layout.nk, c.layout.nz),
        };
        let p = ImagePredictor::new(n, m, latency + 2.0 / rate_hz, period)
            .map_err(|e| to_pyerr(py, e, None))?;
        self.predict = Some(Box::new(Predict {
            p,
            rate_k: vec![0.0; nk],
            rate_z: vec![0.0; nz],
        }));
        Ok(())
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
            Kind::Paper(s) => {
                let e = &s.estimates;
                (
                    e.theta_d.as_slice(),
                    e.theta_k.as_slice(),
                    e.theta_z.as_slice(),
                )
            }
            Kind::Chain(c) => (&c.theta_d[..], &c.theta_k[..], &c.theta_z[..]),
        };
        let dict = pyo3::types::PyDict::new(py);
        dict.set_item("theta_d", PyArray1::from_slice(py, d))?;
        dict.set_item("theta_k", PyArray1::from_slice(py, k))?;
        dict.set_item("theta_z", PyArray1::from_slice(py, z))?;
        Ok(dict)
    }
}

/// A chain's measurement and estimate buffers (allocated once, at construction).
struct Buffers {
    q: Vec<f64>,
    qd: Vec<f64>,
    x: Vec<f64>,
    xdot: Vec<f64>,
    /// The estimates given to `evaluate`, then the advanced ones of `step`.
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
    tracker: MultiTracker,
    ws: MultiWorkspace,
    theta_d: Vec<f64>,
    theta_k: Vec<f64>,
    theta_z: Vec<f64>,
    buf: Buffers,
    layout: Layout,
    callback: Option<Arc<PyNullSpace>>,
}

impl Chain {
    /// The controller of a scenario dict (its estimate side only: gains, bounds, paths,
    /// null-space objective, nominal model and initial estimates).
    fn new(py: Python<'_>, scenario: &Bound<'_, PyAny>) -> PyResult<Self> {
        let (sim, init, cb) = build(py, scenario)?;
        let tracker = sim.tracker;
        let ws = tracker.workspace();
        let n = tracker.chain().dof();
        let m = tracker.camera.n_points();
        let (td, tk, tz) = (
            init.theta_d.as_slice().to_vec(),
            init.theta_k.as_slice().to_vec(),
            init.theta_z.as_slice().to_vec(),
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
            theta_d: td.clone(),
            theta_k: tk.clone(),
            theta_z: tz.clone(),
        };
        Ok(Chain {
            tracker,
            ws,
            theta_d: td,
            theta_k: tk,
            theta_z: tz,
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

    /// Evaluates at the measurement in the buffers and the given estimates (the buffers' with
    /// `given`, the own ones otherwise).
    fn run(&mut self, py: Python<'_>, t: f64, given: bool) -> PyResult<()> {
        let b = &self.buf;
        let meas = b.measurement(t);
        let est = if given {
            MultiEstimates {
                theta_d: &b.theta_d,
                theta_k: &b.theta_k,
                theta_z: &b.theta_z,
            }
        } else {
            MultiEstimates {
                theta_d: &self.theta_d,
                theta_k: &self.theta_k,
                theta_z: &self.theta_z,
            }
        };
        let r = self.tracker.evaluate(&meas, &est, &mut self.ws);
        if let Some(err) = self.callback.as_ref().and_then(|c| c.take_error()) {
            return Err(err);
        }
        r.and_then(|_| self.output_finite())
            .map_err(|c| to_pyerr(py, c.at(t), None))
    }

    /// The kinematic and depth laws (42)-(43) alone at the measurement in the buffers and the
    /// own estimates, into the workspace's rates.
    fn adaptation_rates(&mut self, py: Python<'_>, t: f64) -> PyResult<()> {
        let meas = self.buf.measurement(t);
        let est = MultiEstimates {
            theta_d: &self.theta_d,
            theta_k: &self.theta_k,
            theta_z: &self.theta_z,
        };
        self.tracker
            .adaptation_rates(&meas, &est, &mut self.ws)
            .map_err(|c| to_pyerr(py, c.at(t), None))
    }

    /// Evaluates at the own estimates and advances them by dt: the Euler step of (41)-(43)
    /// and the clip of (24), committed only if finite.
    fn stepped(&mut self, py: Python<'_>, t: f64, dt: f64) -> PyResult<()> {
        self.stepped_with(py, t, dt, None)
    }

    /// [`Self::stepped`] with the kinematic and depth rates given (`adapt`), in place of the
    /// evaluation's (the latency compensation's split, see [`Predict`]).
    fn stepped_with(
        &mut self,
        py: Python<'_>,
        t: f64,
        dt: f64,
        adapt: Option<(&[f64], &[f64])>,
    ) -> PyResult<()> {
        self.run(py, t, false)?;
        let (b, w) = (&mut self.buf, &self.ws);
        let advance = |dst: &mut [f64], th: &[f64], r: &[f64]| {
            for ((d, a), b) in dst.iter_mut().zip(th).zip(r) {
                *d = a + dt * b;
            }
        };
        let (rk, rz) = adapt.unwrap_or((w.rate_k(), w.rate_z()));
        advance(&mut b.theta_d, &self.theta_d, w.rate_d());
        advance(&mut b.theta_k, &self.theta_k, rk);
        advance(&mut b.theta_z, &self.theta_z, rz);
        self.tracker.bounds.clip(&mut b.theta_z);
        let all = b.theta_d.iter().chain(&b.theta_k).chain(&b.theta_z);
        if !all.into_iter().all(|v| v.is_finite()) {
            let c = Cause::NotFinite("the estimates after the step (theta + dt rate overflows)");
            return Err(to_pyerr(py, c.at(t), None));
        }
        std::mem::swap(&mut self.theta_d, &mut b.theta_d);
        std::mem::swap(&mut self.theta_k, &mut b.theta_k);
        std::mem::swap(&mut self.theta_z, &mut b.theta_z);
        Ok(())
    }

    /// `Err` naming the first output of the last evaluation that is not finite.
    fn output_finite(&self) -> Result<(), Cause> {
        const WHAT: [&str; 11] = [
            "the controller's torque u",
            "the controller's rate of theta_d",
            "the controller's rate of theta_k",
            "the controller's rate of theta_z",
            "the controller's qd_r",
            "the controller's qdd_r",
            "the controller's s",
            "the controller's z_hat",
            "the controller's x_d",
            "the controller's dx",
            "the controller's dxd",
        ];
        let fields = self.fields();
        match (0..11).find(|&i| !fields[i].iter().all(|x| x.is_finite())) {
            Some(i) => Err(Cause::NotFinite(WHAT[i])),
            None => Ok(()),
        }
    }

    /// The last evaluation's outputs in the order of [`FIELDS`].
    fn fields(&self) -> [&[f64]; 11] {
        self.fields_with(None)
    }

    /// [`Self::fields`] with the kinematic and depth rates given (those the step applied).
    fn fields_with<'a>(&'a self, adapt: Option<(&'a [f64], &'a [f64])>) -> [&'a [f64]; 11] {
        let w = &self.ws;
        let (rk, rz) = adapt.unwrap_or((w.rate_k(), w.rate_z()));
        [
            w.u(),
            w.rate_d(),
            rk,
            rz,
            w.qd_r(),
            w.qdd_r(),
            w.s(),
            w.camera.z_hat.as_slice(),
            w.x_d(),
            w.dx(),
            w.dxd(),
        ]
    }
}

pub(super) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyController>()?;
    m.add("Unconverted", m.py().get_type::<Unconverted>())?;
    m.add("CONTROL_OUTPUT_FIELDS", PyTuple::new(m.py(), FIELDS)?)?;
    Ok(())
}
