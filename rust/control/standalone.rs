//! The paper's controller driven from outside at a fixed rate (a physics engine, a real arm,
//! `avservo.AdaptiveController`): [`Standalone`], the sampled loop's own controller
//! ([`AdaptiveSampled`] with every law on) with a pure evaluation at given estimates beside it
//! and a step that commits only finite estimates; [`TrackerState`], the same in the paper's
//! fixed sizes.
//!
//! One step is one [`Controller::update`] of the sampled-data loop, so everything the loop's
//! controller does behind a camera the standalone one does too: the image predicted from the
//! encoders (`gains.predict_image`, [`crate::control::predict`]) and the composite adaptation
//! (`gains.composite`, [`crate::control::composite`]), both told the held frame's exposure time
//! by the caller.

use crate::algebra::error::{Cause, Result};
use crate::control::paper::Measurement;
use crate::control::paper::{check_estimates, AdaptiveTracker, ControlOutput, Estimates};
use crate::control::sampled::{Adaptation, AdaptiveSampled, Command, Controller};
use crate::control::tracker::PaperSizes;
use crate::control::tracker::{
    CameraModel, DynSizes, MultiEstimates, MultiMeasurement, RobotModel, Sizes, Tracker, Workspace,
};
use crate::models::camera::paper::PaperCamera;
use crate::models::robot::arm3::Arm3Model;

/// What each of the 11 outputs is, in the order of `avservo.ControlOutput`'s fields (u, the
/// rates of theta_d, theta_k, theta_z, qd_r, qdd_r, s, z_hat, x_d, dx, dxd), for the error that
/// names a non-finite one.
const OUTPUTS: [&str; 11] = [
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

/// The outputs of one evaluation in `ws`, with the kinematic and depth rates `rk`, `rz`.
fn fields<'a, R: RobotModel, C: CameraModel<R>, S: Sizes>(
    tracker: &'a Tracker<R, C, S>,
    ws: &'a Workspace<R, C, S>,
    (rk, rz): (&'a [f64], &'a [f64]),
) -> [&'a [f64]; 11] {
    [
        ws.u(),
        ws.rate_d(),
        rk,
        rz,
        ws.qd_r(),
        ws.qdd_r(),
        ws.s(),
        tracker.camera.z_hat(&ws.camera),
        ws.x_d(),
        ws.dx(),
        ws.dxd(),
    ]
}

/// `Err` naming the first output that is not finite.
fn check_outputs(f: &[&[f64]; 11]) -> std::result::Result<(), Cause> {
    match f.iter().position(|v| !v.iter().all(|x| x.is_finite())) {
        Some(i) => Err(Cause::NotFinite(OUTPUTS[i])),
        None => Ok(()),
    }
}

/// One evaluation at `est` into `ws`; `Err` if an output is not finite.
fn evaluate_in<R: RobotModel, C: CameraModel<R>, S: Sizes>(
    tracker: &Tracker<R, C, S>,
    m: &MultiMeasurement,
    est: &MultiEstimates,
    ws: &mut Workspace<R, C, S>,
) -> std::result::Result<(), Cause> {
    tracker.run(m, est, ws)?;
    check_outputs(&fields(tracker, ws, (ws.rate_k(), ws.rate_z())))
}

/// The paper's controller (any robot and camera side) with its own estimates, for a fixed-rate
/// loop the caller runs. [`Self::step`] is one update of the sampled-data loop's controller:
/// it evaluates (13)-(24)/(36)-(43) at the measurement and its estimates and advances them by
/// one explicit Euler step of dt, then clips theta_z_hat into its bounds (24) (with the
/// composite adaptation: learns from a new frame first, and projects in P's metric). On any
/// error (a non-finite output, estimates that would overflow) the estimates stay as they were
/// (the composite adaptation's gain matrix keeps a frame learnt in the failed step: a step
/// fails only where the loop would stop as diverged).
/// [`Self::evaluate`] is a pure function of a measurement and given estimates. Allocation-free
/// once built.
#[derive(Debug, Clone)]
pub struct Standalone<R: RobotModel, C: CameraModel<R>, S: Sizes> {
    ctl: AdaptiveSampled<R, C, S>,
    cmd: Command,
    /// The workspace of [`Self::evaluate`] (the step's is the controller's own; an evaluation
    /// uses no composite gain, so its laws have the initial gain `rho(t) diag(L_k, L_z)`).
    eval: Workspace<R, C, S>,
    /// The estimates before the step, restored if it fails.
    saved: [Vec<f64>; 3],
}

impl<R: RobotModel, C: CameraModel<R>, S: Sizes> Standalone<R, C, S> {
    /// From the tracker and its initial estimates, readied for a control `period` (s) behind a
    /// camera of `(latency (s), frame rate (Hz))`, or `None` without one
    /// ([`AdaptiveSampled::behind`]: the image prediction and the composite adaptation are
    /// refused without a camera).
    pub fn new(
        tracker: Tracker<R, C, S>,
        theta: (&[f64], &[f64], &[f64]),
        camera: Option<(f64, f64)>,
        period: f64,
    ) -> Result<Self> {
        let DynSizes { n, m, p, nk, nz } = tracker.dims();
        let eval = tracker.workspace();
        let mut ctl = AdaptiveSampled::build(tracker, theta.0, theta.1, theta.2, Adaptation::ALL)?;
        ctl.behind(camera, period)?;
        Ok(Standalone {
            ctl,
            cmd: Command::new(n, m, (p, nk, nz)),
            eval,
            saved: [vec![0.0; p], vec![0.0; nk], vec![0.0; nz]],
        })
    }

    /// The tracker.
    #[inline]
    pub fn tracker(&self) -> &Tracker<R, C, S> {
        &self.ctl.tracker
    }

    /// The current estimates (theta_d, theta_k, theta_z).
    #[inline]
    pub fn estimates(&self) -> (&[f64], &[f64], &[f64]) {
        (&self.ctl.theta_d, &self.ctl.theta_k, &self.ctl.theta_z)
    }

    /// Whether [`Self::step`] needs the held frame's exposure time (the image prediction or the
    /// composite adaptation is on).
    #[inline]
    pub fn reads_frame_time(&self) -> bool {
        self.ctl.reads_frame_time()
    }

    /// The outputs (at `est`) into the evaluation's workspace, read by
    /// [`Self::evaluated`]; `Err` if one is not finite.
    #[inline]
    pub fn evaluate(
        &mut self,
        m: &MultiMeasurement,
        est: &MultiEstimates,
    ) -> std::result::Result<(), Cause> {
        evaluate_in(&self.ctl.tracker, m, est, &mut self.eval)
    }

    /// [`Self::evaluate`] at the own estimates (which it leaves unchanged).
    #[inline]
    pub fn evaluate_own(&mut self, m: &MultiMeasurement) -> std::result::Result<(), Cause> {
        let c = &self.ctl;
        let est = MultiEstimates {
            theta_d: &c.theta_d,
            theta_k: &c.theta_k,
            theta_z: &c.theta_z,
        };
        evaluate_in(&c.tracker, m, &est, &mut self.eval)
    }

    /// The last evaluation's outputs, in the order of `avservo.ControlOutput`'s fields.
    #[inline]
    pub fn evaluated(&self) -> [&[f64]; 11] {
        let ws = &self.eval;
        fields(&self.ctl.tracker, ws, (ws.rate_k(), ws.rate_z()))
    }

    /// Evaluates at the own estimates and advances them by `dt` (s), as the sampled loop's
    /// controller does over a control period; `frame_time` is the exposure time (s) of the
    /// frame that `m.x` holds, required when [`Self::reads_frame_time`] (ignored otherwise).
    /// The outputs (the rates those the step applied) are read by [`Self::stepped`].
    pub fn step(
        &mut self,
        m: &MultiMeasurement,
        dt: f64,
        frame_time: Option<f64>,
    ) -> std::result::Result<(), Cause> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(Cause::NonFiniteInput("the step dt (a finite number > 0)"));
        }
        if self.ctl.reads_frame_time() {
            match frame_time {
                Some(ft) if ft.is_finite() => self.ctl.frame_exposed(ft),
                Some(_) => return Err(Cause::NonFiniteInput("the frame's exposure time")),
                None => {
                    return Err(Cause::Unprepared(
                        "the frame's exposure time is needed at every step (the image prediction or the composite adaptation reads it)",
                    ))
                }
            }
        }
        let c = &self.ctl;
        for (dst, src) in self
            .saved
            .iter_mut()
            .zip([&c.theta_d, &c.theta_k, &c.theta_z])
        {
            dst.copy_from_slice(src);
        }
        let r = self
            .ctl
            .update(m, dt, &mut self.cmd)
            .and_then(|_| check_outputs(&self.stepped()))
            .and_then(|_| {
                let c = &self.ctl;
                let all = c.theta_d.iter().chain(&c.theta_k).chain(&c.theta_z);
                match all.into_iter().all(|v| v.is_finite()) {
                    true => Ok(()),
                    false => Err(Cause::NotFinite(
                        "the estimates after the step (theta + dt rate overflows)",
                    )),
                }
            });
        if r.is_err() {
            let c = &mut self.ctl;
            for (src, dst) in
                self.saved
                    .iter()
                    .zip([&mut c.theta_d, &mut c.theta_k, &mut c.theta_z])
            {
                dst.copy_from_slice(src);
            }
        }
        r
    }

    /// The last step's outputs, in the order of `avservo.ControlOutput`'s fields.
    #[inline]
    pub fn stepped(&self) -> [&[f64]; 11] {
        fields(
            &self.ctl.tracker,
            self.ctl.workspace(),
            self.ctl.applied_rates(),
        )
    }
}

impl Standalone<Arm3Model, PaperCamera, PaperSizes> {
    /// [`Self::new`] for the paper's tracker from its fixed-size estimates, each checked first
    /// and named by the scenario's own field ([`check_estimates`]).
    pub fn paper(
        tracker: AdaptiveTracker,
        estimates: &Estimates,
        camera: Option<(f64, f64)>,
        period: f64,
    ) -> Result<Self> {
        check_estimates(&tracker.bounds, estimates)?;
        let e = estimates;
        let theta = (
            e.theta_d.as_slice(),
            e.theta_k.as_slice(),
            e.theta_z.as_slice(),
        );
        Standalone::new(tracker, theta, camera, period)
    }
}

/// [`Standalone`] on the paper's arm and camera, in the paper's fixed sizes.
#[derive(Debug, Clone)]
pub struct TrackerState {
    inner: Standalone<Arm3Model, PaperCamera, PaperSizes>,
}

fn paper_output(f: &[&[f64]; 11]) -> ControlOutput {
    use nalgebra::{Vector2, Vector3};
    let v3 = |s: &[f64]| Vector3::from_column_slice(s);
    let v2 = |s: &[f64]| Vector2::from_column_slice(s);
    ControlOutput {
        u: v3(f[0]),
        rates: Estimates {
            theta_d: nalgebra::SVector::from_column_slice(f[1]),
            theta_k: nalgebra::SVector::from_column_slice(f[2]),
            theta_z: nalgebra::SVector::from_column_slice(f[3]),
        },
        qd_r: v3(f[4]),
        qdd_r: v3(f[5]),
        s: v3(f[6]),
        z_hat: f[7][0],
        x_d: v2(f[8]),
        dx: v2(f[9]),
        dxd: v2(f[10]),
    }
}

impl TrackerState {
    /// A tracker starting from the given estimates (theta_z_hat must lie in the bounds), with
    /// exact measurements (no camera: the image prediction and the composite adaptation are
    /// refused).
    pub fn new(tracker: AdaptiveTracker, estimates: Estimates) -> Result<Self> {
        Ok(TrackerState {
            inner: Standalone::paper(tracker, &estimates, None, f64::NAN)?,
        })
    }

    /// The tracker.
    pub fn tracker(&self) -> &AdaptiveTracker {
        self.inner.tracker()
    }

    /// The current estimates.
    pub fn estimates(&self) -> Estimates {
        let (d, k, z) = self.inner.estimates();
        Estimates {
            theta_d: nalgebra::SVector::from_column_slice(d),
            theta_k: nalgebra::SVector::from_column_slice(k),
            theta_z: nalgebra::SVector::from_column_slice(z),
        }
    }

    /// Evaluates the controller at the measurement and the current estimates (which it leaves
    /// unchanged); `Err` if any output is not finite.
    pub fn evaluate(&mut self, m: &Measurement) -> std::result::Result<ControlOutput, Cause> {
        self.inner.evaluate_own(&m.view())?;
        Ok(paper_output(&self.inner.evaluated()))
    }

    /// Evaluates the controller and advances the estimates by dt (s): the explicit Euler step
    /// of the adaptation laws (21)-(23), then the clip of (24) ([`Standalone::step`]). On any
    /// error the estimates stay as they were.
    pub fn step(&mut self, m: &Measurement, dt: f64) -> std::result::Result<ControlOutput, Cause> {
        self.inner.step(&m.view(), dt, None)?;
        Ok(paper_output(&self.inner.stepped()))
    }
}
