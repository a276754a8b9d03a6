//! What a run does with every step: a summary that keeps no trajectory, or the recorder.

use super::record::Record;
use super::setup::{Loop, Work};
use crate::algebra::error::{Cause, Error};
use crate::control::tracker::{CameraModel, RobotModel, Sizes};
use crate::plants::plant::Coupled;

/// The field a refused recording names: `duration` for a full recording (`every` = 1), which
/// a shorter run fixes, `record_every` for a decimated one.
pub(super) fn recording_field(every: usize) -> &'static str {
    if every == 1 {
        "duration"
    } else {
        "record_every"
    }
}

/// Receives the quantities of every step of a run.
pub trait Observer<P, R, C, S>
where
    P: Coupled<R>,
    R: RobotModel,
    C: CameraModel<R>,
    S: Sizes,
{
    /// Step k at time t, its state x and the buffers holding its first RK4 stage (controller
    /// outputs, camera view). An `Err` (a quantity it keeps is not finite) stops the run there.
    fn observe(
        &mut self,
        sim: &Loop<P, R, C, S>,
        k: usize,
        t: f64,
        x: &[f64],
        ws: &mut Work<P, R, C, S>,
    ) -> std::result::Result<(), Cause>;
}

/// Per-run figures without trajectories (image errors in px, torque in N m). The image error
/// of a step is the largest |x_i - x_d,i| over its points.
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    /// The image error at the last step reached.
    pub final_error: f64,
    /// Largest image error over the run.
    pub peak_error: f64,
    /// Root mean square of the image error over the steps reached.
    pub rms_error: f64,
    /// Largest image error from `tail_from` on (NaN if the run stopped before).
    pub tail_peak_error: f64,
    /// Largest |u_i| over the run.
    pub peak_torque: f64,
    /// Number of steps observed (n_steps + 1 for a complete run).
    pub steps: usize,
    /// Time of the divergence (NaN if none).
    pub t_diverged: f64,
    /// Why the run diverged (None if it did not).
    pub cause: Option<String>,
    /// Whether a requested stop ([`crate::loops::interrupt`]) cut the run short.
    pub interrupted: bool,
    tail_from: f64,
    sum_sq: f64,
}

impl Summary {
    /// An empty summary; `tail_from` is the time (s) from which the tail peak error is taken.
    pub(crate) fn new(tail_from: f64) -> Self {
        Summary {
            final_error: f64::NAN,
            peak_error: 0.0,
            rms_error: f64::NAN,
            tail_peak_error: f64::NAN,
            peak_torque: 0.0,
            steps: 0,
            t_diverged: f64::NAN,
            cause: None,
            interrupted: false,
            tail_from,
            sum_sq: 0.0,
        }
    }

    /// Takes one row: its time, its image error (px, the worst point's) and its largest |u_i|.
    #[inline]
    pub(crate) fn add(&mut self, t: f64, e: f64, umax: f64) {
        self.final_error = e;
        self.peak_error = self.peak_error.max(e);
        self.sum_sq += e * e;
        if t >= self.tail_from - 1e-12 {
            self.tail_peak_error = if self.tail_peak_error.is_nan() {
                e
            } else {
                self.tail_peak_error.max(e)
            };
        }
        self.peak_torque = self.peak_torque.max(umax);
        self.steps += 1;
    }

    /// The image error of a row: the largest `|x_i - x_d,i|` over its points, from each point's
    /// `(u, v)` difference.
    #[inline]
    pub(crate) fn worst_point(dx: impl Iterator<Item = (f64, f64)>) -> f64 {
        dx.map(|(a, b)| (a * a + b * b).sqrt()).fold(0.0, f64::max)
    }

    /// The summary of the rows taken, with the run's divergence or stop, if any.
    pub(crate) fn finish(mut self, div: Option<Error>) -> Self {
        if self.steps > 0 {
            self.rms_error = (self.sum_sq / self.steps as f64).sqrt();
        }
        match div {
            Some(Error::Divergence { t, cause }) => {
                self.t_diverged = t;
                self.cause = Some(cause);
            }
            Some(Error::Interrupted { .. }) => self.interrupted = true,
            _ => {}
        }
        self
    }

    /// Whether the run diverged.
    pub fn diverged(&self) -> bool {
        self.cause.is_some()
    }
}

impl<P, R, C, S> Observer<P, R, C, S> for Summary
where
    P: Coupled<R>,
    R: RobotModel,
    C: CameraModel<R>,
    S: Sizes,
{
    #[inline]
    fn observe(
        &mut self,
        _sim: &Loop<P, R, C, S>,
        _k: usize,
        t: f64,
        _x: &[f64],
        ws: &mut Work<P, R, C, S>,
    ) -> std::result::Result<(), Cause> {
        let e = Summary::worst_point(ws.ctl.dx().chunks_exact(2).map(|d| (d[0], d[1])));
        let umax = ws.ctl.u().iter().fold(0.0f64, |a, v| a.max(v.abs()));
        self.add(t, e, umax);
        Ok(())
    }
}

/// Records every `every`-th step and the last.
pub(super) struct Recorder {
    pub(super) every: usize,
    pub(super) record: Record,
}

impl<P, R, C, S> Observer<P, R, C, S> for Recorder
where
    P: Coupled<R>,
    R: RobotModel,
    C: CameraModel<R>,
    S: Sizes,
{
    #[inline]
    fn observe(
        &mut self,
        sim: &Loop<P, R, C, S>,
        k: usize,
        t: f64,
        xs: &[f64],
        ws: &mut Work<P, R, C, S>,
    ) -> std::result::Result<(), Cause> {
        if !(k % self.every == 0 || k == sim.n_steps) {
            return Ok(());
        }
        let v = sim.lyapunov_of(t, xs, ws);
        if !v.is_finite() {
            return Err(Cause::NotFinite(
                "the Lyapunov function V (26)/(46) (M(q), the gains or the estimation errors overflow)",
            ));
        }
        let z_hat = sim.tracker.camera.z_hat(&ws.ctl.camera);
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        for (what, vals) in [
            ("the image points x", &ws.x[..]),
            ("the image velocities xdot", &ws.xdot[..]),
            ("the true depths z", &ws.z[..]),
            ("the depth estimates z_hat", z_hat),
            ("the sliding vector s", ws.ctl.s()),
            ("the desired image points x_d", ws.ctl.x_d()),
        ] {
            if !finite(vals) {
                return Err(Cause::NotFinite(what));
            }
        }
        let l = sim.layout;
        self.record.push(
            t,
            &xs[0..l.n],
            &xs[l.n..2 * l.n],
            &ws.x,
            &ws.xdot,
            ws.ctl.x_d(),
            ws.ctl.xd_d(),
            ws.ctl.u(),
            &ws.z,
            z_hat,
            ws.ctl.s(),
            [&xs[l.td()], &xs[l.tk()], &xs[l.tz()]],
            v,
        );
        Ok(())
    }
}
