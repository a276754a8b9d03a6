//! The controller of a fixed-rate loop: the interface every controller of the sampled-data
//! loop implements ([`Controller`], or [`FixedController`] in the paper's fixed sizes), and the
//! paper's adaptive tracker on it ([`AdaptiveSampled`], with or without its adaptation laws).
//! The loop itself is [`crate::loops::sampled`].

use nalgebra::{Vector2, Vector3};

use crate::algebra::error::{Cause, Error, Result};
use crate::control::composite::Composite;
use crate::control::history::EncoderHistory;
use crate::control::paper::{Estimates, Measurement};
use crate::control::predict::ImagePredictor;
use crate::control::tracker::{
    CameraModel as CameraSide, DynSizes, MultiEstimates, MultiMeasurement, RobotModel, Sizes,
    Tracker, Workspace,
};

/// What a controller returns at a control instant, in buffers the loop allocates once.
#[derive(Debug, Clone, PartialEq)]
pub struct Command {
    /// Torque command (N m, n), held until the next update.
    pub u: Vec<f64>,
    /// Desired image points and velocities at this instant (px, px/s; 2m each).
    pub x_d: Vec<f64>,
    pub xd_d: Vec<f64>,
    /// The controller's depth estimates (m, one per point), NaN if it has none.
    pub z_hat: Vec<f64>,
    /// Whether the controller has parameter estimates; then `theta_*` hold the ones it used at
    /// this instant (before advancing them over the period), so that they, `s` and the
    /// measurement describe one state (the Lyapunov function is taken there).
    pub has_estimates: bool,
    pub theta_d: Vec<f64>,
    pub theta_k: Vec<f64>,
    pub theta_z: Vec<f64>,
    /// Joint-space sliding vector s (15)/(37), if the controller has one.
    pub has_s: bool,
    pub s: Vec<f64>,
    /// Whether the controller predicted the image ([`Controller::predicts`]); then `x_pred`,
    /// `xdot_pred` (2m each) hold the image and velocity its control law used at this instant.
    pub has_prediction: bool,
    pub x_pred: Vec<f64>,
    pub xdot_pred: Vec<f64>,
}

impl Command {
    /// Buffers for n joints, m points and estimates of lengths (p, n_k, n_z).
    pub fn new(n: usize, m: usize, estimates: (usize, usize, usize)) -> Self {
        Command {
            u: vec![0.0; n],
            x_d: vec![0.0; 2 * m],
            xd_d: vec![0.0; 2 * m],
            z_hat: vec![f64::NAN; m],
            has_estimates: false,
            theta_d: vec![f64::NAN; estimates.0],
            theta_k: vec![f64::NAN; estimates.1],
            theta_z: vec![f64::NAN; estimates.2],
            has_s: false,
            s: vec![0.0; n],
            has_prediction: false,
            x_pred: vec![0.0; 2 * m],
            xdot_pred: vec![0.0; 2 * m],
        }
    }
}

/// A controller for a fixed-rate loop: measurements in, torque out; it advances its own state
/// (estimates, filters) over the period.
pub trait Controller {
    /// The lengths (p, n_k, n_z) of its parameter estimates, (0, 0, 0) if it has none.
    fn n_estimates(&self) -> (usize, usize, usize);
    /// The command at a control instant into `cmd`; `period` is the time to the next update.
    fn update(
        &mut self,
        m: &MultiMeasurement,
        period: f64,
        cmd: &mut Command,
    ) -> std::result::Result<(), Cause>;
    /// The exposure time (s) of the frame the next measurements hold, told by a loop with a
    /// camera before each update (a controller that predicts the image to the control instant
    /// reads it; the others ignore it).
    #[inline]
    fn frame_exposed(&mut self, _t_exposure: f64) {}
    /// Whether it predicts the image to the control instant (then every [`Command`] it returns
    /// has `has_prediction` set, and the loop records the prediction).
    fn predicts(&self) -> bool {
        false
    }
    /// The metric of V's kinematic and depth terms when the controller's gain on them varies
    /// (the composite adaptation's `P^-1`, `(n_k + n_z)^2`, column-major, at the instant of the
    /// last [`Command`], over `rho(t)`); None: `rho(t) diag(L_k, L_z)`, as (26)/(46).
    fn kinematic_information(&self) -> Option<&[f64]> {
        None
    }
}

/// What a controller of the paper's fixed sizes (3 joints, 1 point) returns.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FixedCommand {
    pub u: Vector3<f64>,
    pub x_d: Vector2<f64>,
    pub xd_d: Vector2<f64>,
    pub z_hat: f64,
    pub estimates: Option<Estimates>,
    pub s: Option<Vector3<f64>>,
}

/// A controller written for the paper's arm and camera (3 joints, 1 point) in fixed-size types;
/// it runs in the loop through the blanket [`Controller`] implementation, which refuses any
/// other size.
pub trait FixedController {
    fn update(&mut self, m: &Measurement, period: f64) -> std::result::Result<FixedCommand, Cause>;
}

impl<T: FixedController> Controller for T {
    fn n_estimates(&self) -> (usize, usize, usize) {
        (0, 0, 0)
    }
    fn update(
        &mut self,
        m: &MultiMeasurement,
        period: f64,
        cmd: &mut Command,
    ) -> std::result::Result<(), Cause> {
        if m.q.len() != 3 || m.x.len() != 2 {
            return Err(Cause::WrongLength(
                "a measurement of 3 joints and 1 point (this controller is written for the paper's arm)",
            ));
        }
        let fm = Measurement {
            t: m.t,
            q: Vector3::from_column_slice(m.q),
            qd: Vector3::from_column_slice(m.qd),
            x: Vector2::from_column_slice(m.x),
            xdot: Vector2::from_column_slice(m.xdot),
        };
        let c = FixedController::update(self, &fm, period)?;
        cmd.u.copy_from_slice(c.u.as_slice());
        cmd.x_d.copy_from_slice(c.x_d.as_slice());
        cmd.xd_d.copy_from_slice(c.xd_d.as_slice());
        cmd.z_hat[0] = c.z_hat;
        cmd.has_estimates = false;
        cmd.has_s = c.s.is_some();
        if let Some(s) = c.s {
            cmd.s.copy_from_slice(s.as_slice());
        }
        Ok(())
    }
}

/// Which adaptation laws of the paper's controller are on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Adaptation {
    /// (21)/(41), dynamics.
    pub dynamics: bool,
    /// (22)/(42), kinematics.
    pub kinematics: bool,
    /// (23)-(24)/(43), depth.
    pub depth: bool,
}

impl Adaptation {
    /// All three laws (the paper's controller).
    pub const ALL: Adaptation = Adaptation {
        dynamics: true,
        kinematics: true,
        depth: true,
    };
    /// None: the control law (20) with fixed (wrong) estimates.
    pub const NONE: Adaptation = Adaptation {
        dynamics: false,
        kinematics: false,
        depth: false,
    };
    /// Kinematics and dynamics only, the depth held at its initial estimate: the adaptive
    /// Jacobian tracker that the paper extends.
    pub const FIXED_DEPTH: Adaptation = Adaptation {
        dynamics: true,
        kinematics: true,
        depth: false,
    };
}

/// The paper's controller (the one tracker, any robot and camera side) in a fixed-rate loop.
/// At each update it evaluates (20)–(24)/(40)–(43) at the measurement and its estimates, then
/// advances the enabled estimates by one explicit Euler step of the period (the measurement is
/// held over the period, like the torque) and clips theta_z_hat into its bounds. With every law
/// on, it is the standalone controller's step ([`crate::control::standalone::Standalone`],
/// `avservo.AdaptiveController`).
#[derive(Debug, Clone)]
pub struct AdaptiveSampled<R: RobotModel, C: CameraSide<R>, S: Sizes> {
    pub tracker: Tracker<R, C, S>,
    pub theta_d: Vec<f64>,
    pub theta_k: Vec<f64>,
    pub theta_z: Vec<f64>,
    pub adaptation: Adaptation,
    ws: Workspace<R, C, S>,
    /// The latency compensation (`gains.predict_image`), once [`Self::behind`] has sized it.
    predictor: Option<ImagePredictor>,
    /// With the predictor: the kinematic and depth rates of the adaptation's measurement.
    rate_k: Vec<f64>,
    rate_z: Vec<f64>,
    /// The composite adaptation (`gains.composite > 0`), once [`Self::behind`] has sized it.
    composite: Option<Box<Composite<R, C, S>>>,
    /// The exposure time of the held frame (NaN before the first, or without a camera).
    frame_time: f64,
}

impl<R: RobotModel, C: CameraSide<R>, S: Sizes> AdaptiveSampled<R, C, S> {
    /// From the tracker and its initial estimates (theta_z_hat inside the bounds).
    pub fn build(
        tracker: Tracker<R, C, S>,
        theta_d: &[f64],
        theta_k: &[f64],
        theta_z: &[f64],
        adaptation: Adaptation,
    ) -> Result<Self> {
        let DynSizes { p, nk, nz, .. } = tracker.dims();
        for (field, v, len) in [
            ("estimate.theta_d", theta_d, p),
            ("estimate.theta_k", theta_k, nk),
            ("estimate.theta_z", theta_z, nz),
        ] {
            if v.len() != len || v.iter().any(|x| !x.is_finite()) {
                let got = if v.len() != len {
                    format!("{} numbers", v.len())
                } else {
                    "a non-finite entry".to_string()
                };
                return Err(Error::config(field, format!("{len} finite numbers"), got));
            }
        }
        if !tracker.bounds.contains(theta_z) {
            // the initial estimates come from the scenario's estimate: the bounds refused them
            // (the paper's scenario is checked per field first, control::check_estimates)
            return Err(Error::config(
                "bounds",
                "projection bounds that contain the initial depth estimates",
                format!("theta_z = {theta_z:?}"),
            ));
        }
        let ws = tracker.workspace();
        Ok(AdaptiveSampled {
            tracker,
            theta_d: theta_d.to_vec(),
            theta_k: theta_k.to_vec(),
            theta_z: theta_z.to_vec(),
            adaptation,
            ws,
            predictor: None,
            rate_k: vec![0.0; nk],
            rate_z: vec![0.0; nz],
            composite: None,
            frame_time: f64::NAN,
        })
    }

    /// Readies the controller for the loop it will run in, at control `period` (s) behind a
    /// camera of `(latency (s), frame rate (Hz))`, or `None` for exact measurements: with
    /// `gains.predict_image`, the [`ImagePredictor`] sized for the camera's latency and frame
    /// period; refused without a camera (there is no delay to compensate: the setting would
    /// have no effect). With `gains.composite > 0`, the composite adaptation
    /// ([`crate::control::composite`]), which learns from the camera's frames (refused without
    /// a camera).
    pub fn behind(&mut self, camera: Option<(f64, f64)>, period: f64) -> Result<()> {
        self.composite = None;
        self.frame_time = f64::NAN;
        self.ws.composite_gain.clear();
        // the composite adaptation belongs with the kinematic and depth laws: a variant that
        // switches either off (no_adaptation, fixed_depth) runs without it
        let laws = self.adaptation.kinematics && self.adaptation.depth;
        if self.tracker.gains.composite > 0.0 && laws {
            let Some((latency, rate_hz)) = camera else {
                return Err(Error::config(
                    "gains.composite",
                    "0 without a camera sensor (the composite adaptation learns from a camera's frames: set sampling.camera)",
                    self.tracker.gains.composite,
                ));
            };
            let n = self.tracker.dims().n;
            let history = EncoderHistory::reaching(
                n,
                latency + 2.0 / rate_hz,
                period,
                "the composite adaptation",
            )?;
            let c = Composite::new(&self.tracker, history)?;
            self.ws.composite_gain.extend_from_slice(c.gain());
            self.composite = Some(Box::new(c));
        }
        if !self.tracker.gains.predict_image {
            self.predictor = None;
            return Ok(());
        }
        let Some((latency, rate_hz)) = camera else {
            return Err(Error::config(
                "gains.image_prediction",
                "'none' without a camera sensor (the prediction compensates a camera's latency: set sampling.camera, or image_prediction = 'none')",
                "'encoders'",
            ));
        };
        let DynSizes { n, m, .. } = self.tracker.dims();
        let span = latency + 2.0 / rate_hz;
        self.predictor = Some(ImagePredictor::new(n, m, span, period)?);
        Ok(())
    }

    /// The workspace of the last [`Controller::update`]: its torque, laws, errors and the
    /// camera side's z_hat (read by [`crate::control::standalone`]).
    #[inline]
    pub fn workspace(&self) -> &Workspace<R, C, S> {
        &self.ws
    }

    /// The kinematic and depth rates the last update applied: with the image prediction, those
    /// of the adaptation's measurement (the camera's image and velocity), else the workspace's.
    #[inline]
    pub fn applied_rates(&self) -> (&[f64], &[f64]) {
        match self.predictor {
            Some(_) => (&self.rate_k, &self.rate_z),
            None => (self.ws.rate_k(), self.ws.rate_z()),
        }
    }

    /// Whether [`Controller::frame_exposed`] must precede each update: the image prediction
    /// or the composite adaptation reads the held frame's exposure time.
    #[inline]
    pub fn reads_frame_time(&self) -> bool {
        self.predictor.is_some() || self.composite.is_some()
    }
}

impl<R: RobotModel, C: CameraSide<R>, S: Sizes> Controller for AdaptiveSampled<R, C, S> {
    fn n_estimates(&self) -> (usize, usize, usize) {
        let DynSizes { p, nk, nz, .. } = self.tracker.dims();
        (p, nk, nz)
    }

    #[inline]
    fn update(
        &mut self,
        m: &MultiMeasurement,
        period: f64,
        cmd: &mut Command,
    ) -> std::result::Result<(), Cause> {
        if let Some(c) = self.composite.as_mut() {
            // learn from a new frame first: the control law below runs on what it taught
            let exposure = self.frame_time;
            if c.update(
                &self.tracker,
                m.t,
                m.q,
                m.x,
                exposure,
                &mut self.theta_k,
                &mut self.theta_z,
            )? {
                self.ws.composite_gain.copy_from_slice(c.gain());
            }
        } else if self.tracker.gains.composite > 0.0
            && self.adaptation.kinematics
            && self.adaptation.depth
        {
            return Err(Cause::Unprepared(
                "gains.composite is on but the controller has not sized its composite adaptation (call AdaptiveSampled::behind before the loop)",
            ));
        }
        let est = MultiEstimates {
            theta_d: &self.theta_d,
            theta_k: &self.theta_k,
            theta_z: &self.theta_z,
        };
        match self.predictor.as_mut() {
            Some(p) => {
                p.predict(m.t, m.q, m.qd, m.x, m.xdot);
                let (x, xdot) = p.measurement();
                // the adaptation laws (22)-(23)/(42)-(43) on the predicted image and the
                // camera's velocity: P qd is the estimates' own output, and in the laws that
                // estimate P it would teach them their own prediction (they drift until P qd
                // matches the desired velocity, not the image's)
                let am = MultiMeasurement { x, ..*m };
                self.tracker.adaptation_rates(&am, &est, &mut self.ws)?;
                self.rate_k.copy_from_slice(self.ws.rate_k());
                self.rate_z.copy_from_slice(self.ws.rate_z());
                // the control law (13)-(21)/(36)-(41) on the predicted image and velocity
                let pm = MultiMeasurement { x, xdot, ..*m };
                self.tracker.run(&pm, &est, &mut self.ws)?;
                cmd.has_prediction = true;
                cmd.x_pred.copy_from_slice(x);
                cmd.xdot_pred.copy_from_slice(xdot);
                let cam = &self.ws.camera;
                p.learn(
                    self.tracker.camera.jhat(cam),
                    self.tracker.camera.z_hat(cam),
                );
            }
            None if self.tracker.gains.predict_image => {
                return Err(Cause::Unprepared(
                    "gains.predict_image is on but the controller does not know the camera's timing (call AdaptiveSampled::behind before the loop)",
                ));
            }
            None => self.tracker.run(m, &est, &mut self.ws)?,
        }
        let ws = &self.ws;
        cmd.u.copy_from_slice(ws.u());
        cmd.x_d.copy_from_slice(ws.x_d());
        cmd.xd_d.copy_from_slice(ws.xd_d());
        cmd.z_hat
            .copy_from_slice(self.tracker.camera.z_hat(&ws.camera));
        cmd.has_estimates = true;
        cmd.theta_d.copy_from_slice(&self.theta_d);
        cmd.theta_k.copy_from_slice(&self.theta_k);
        cmd.theta_z.copy_from_slice(&self.theta_z);
        cmd.has_s = true;
        cmd.s.copy_from_slice(ws.s());
        let a = self.adaptation;
        let euler = |th: &mut [f64], rate: &[f64]| {
            for (t, r) in th.iter_mut().zip(rate) {
                *t += r * period;
            }
        };
        if a.dynamics {
            euler(&mut self.theta_d, ws.rate_d());
            if let Some(box_d) = &self.tracker.bounds_d {
                box_d.clip_out_of_line(&mut self.theta_d);
            }
        }
        let (rk, rz) = match self.predictor {
            Some(_) => (&self.rate_k[..], &self.rate_z[..]),
            None => (ws.rate_k(), ws.rate_z()),
        };
        if a.kinematics {
            euler(&mut self.theta_k, rk);
        }
        if a.depth {
            euler(&mut self.theta_z, rz);
        }
        match self.composite.as_mut() {
            // the box in P's metric (theta_k moves with theta_z)
            Some(c) => c.project(&self.tracker.bounds, &mut self.theta_k, &mut self.theta_z),
            None if a.depth => self.tracker.bounds.clip(&mut self.theta_z),
            None => {}
        }
        Ok(())
    }

    #[inline]
    fn frame_exposed(&mut self, t_exposure: f64) {
        if let Some(p) = self.predictor.as_mut() {
            p.set_frame_time(t_exposure);
        }
        self.frame_time = t_exposure;
    }

    fn predicts(&self) -> bool {
        self.predictor.is_some()
    }

    fn kinematic_information(&self) -> Option<&[f64]> {
        self.composite.as_ref().map(|c| c.information())
    }
}
