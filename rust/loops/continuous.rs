//! The one continuous-time closed loop of the paper's analysis, for every plant and both
//! seams of the tracker: the state `[q, qd, theta_d_hat, theta_k_hat, theta_z_hat]`, classical
//! RK4 at a fixed step with the controller evaluated at every stage, the clip of theta_z_hat
//! into its box after each step, divergence detection, the recorder (with the Lyapunov function
//! (26)/(46)) and a summary that keeps no trajectory.
//!
//! [`crate::loops::sim::Simulation`] (the paper's arm) and [`crate::loops::multisim::MultiSim`] (any chain, m
//! points) are its two instantiations.

use nalgebra::DVector;

use crate::algebra::error::{Cause, Error, Result};
use crate::algebra::isa::Isa;
use crate::control::tracker::{CameraModel, MultiEstimates, MultiMeasurement, RobotModel, Sizes};
use crate::control::tracker::{DynSizes, Tracker, Workspace};
use crate::loops::lyapunov::Lyapunov;
use crate::plants::plant::Coupled;

/// Largest number of recorded rows a run may keep. 2e6 rows of the recorded arrays take about
/// 0.7 GB for the paper's arm; record every k-th step, or use a summary, beyond that.
pub const MAX_STEPS: usize = 2_000_000;

/// Largest number of integration steps of one run (duration / dt), recorded or not: 1e9 steps
/// are about an hour of computation for one run, far beyond any study this is meant for.
pub const MAX_TOTAL_STEPS: usize = 1_000_000_000;

/// Index ranges of the closed-loop state `[q, qd, theta_d, theta_k, theta_z]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Layout {
    pub n: usize,
    pub nd: usize,
    pub nk: usize,
    pub nz: usize,
}

impl Layout {
    pub fn len(&self) -> usize {
        2 * self.n + self.nd + self.nk + self.nz
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    pub fn td(&self) -> std::ops::Range<usize> {
        2 * self.n..2 * self.n + self.nd
    }
    pub fn tk(&self) -> std::ops::Range<usize> {
        let a = 2 * self.n + self.nd;
        a..a + self.nk
    }
    pub fn tz(&self) -> std::ops::Range<usize> {
        let a = 2 * self.n + self.nd + self.nk;
        a..a + self.nz
    }
    /// Checks that a closed-loop state `xs` is finite after a step: q and qd first, then the
    /// estimates; the error names the part that is not.
    #[inline]
    pub fn check_finite(&self, xs: &[f64]) -> std::result::Result<(), Cause> {
        let (joints, estimates) = xs.split_at(2 * self.n);
        if !crate::control::tracker::all_finite(joints) {
            return Err(Cause::NonFiniteState("q, qd"));
        }
        if !crate::control::tracker::all_finite(estimates) {
            return Err(Cause::NonFiniteState("the estimates"));
        }
        Ok(())
    }
    /// The three estimates held in a closed-loop state `xs`.
    pub fn estimates<'a>(&self, xs: &'a [f64]) -> MultiEstimates<'a> {
        MultiEstimates {
            theta_d: &xs[self.td()],
            theta_k: &xs[self.tk()],
            theta_z: &xs[self.tz()],
        }
    }
}

/// The recorded arrays, row-major, one row per recorded step (n joints, m points).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Record {
    pub rows: usize,
    pub t: Vec<f64>,
    pub q: Vec<f64>,
    pub qd: Vec<f64>,
    /// Image points and velocities (2m per row), desired points and velocities.
    pub x: Vec<f64>,
    pub xdot: Vec<f64>,
    pub x_d: Vec<f64>,
    pub xd_d: Vec<f64>,
    pub u: Vec<f64>,
    /// True and estimated depths (m per row).
    pub z: Vec<f64>,
    pub z_hat: Vec<f64>,
    /// The sliding vector s (15)/(37).
    pub s: Vec<f64>,
    pub theta_d: Vec<f64>,
    pub theta_k: Vec<f64>,
    pub theta_z: Vec<f64>,
    /// V (26)/(46).
    pub lyapunov: Vec<f64>,
}

impl Record {
    /// An empty record with room for `rows` rows of a run of layout `l` and `m` points. Every
    /// buffer is reserved with `try_reserve_exact`: the system's refusal is an
    /// [`Error::Memory`], not an abort.
    pub fn with_capacity(rows: usize, l: Layout, m: usize) -> Result<Self> {
        use crate::loops::memory::reserve_rows as r;
        let mut c = Record::default();
        r(&mut c.t, rows, 1, "the recorded t")?;
        r(&mut c.q, rows, l.n, "the recorded q")?;
        r(&mut c.qd, rows, l.n, "the recorded qd")?;
        r(&mut c.x, rows, 2 * m, "the recorded x")?;
        r(&mut c.xdot, rows, 2 * m, "the recorded xdot")?;
        r(&mut c.x_d, rows, 2 * m, "the recorded x_d")?;
        r(&mut c.xd_d, rows, 2 * m, "the recorded xd_d")?;
        r(&mut c.u, rows, l.n, "the recorded u")?;
        r(&mut c.z, rows, m, "the recorded z")?;
        r(&mut c.z_hat, rows, m, "the recorded z_hat")?;
        r(&mut c.s, rows, l.n, "the recorded s")?;
        r(&mut c.theta_d, rows, l.nd, "the recorded theta_d")?;
        r(&mut c.theta_k, rows, l.nk, "the recorded theta_k")?;
        r(&mut c.theta_z, rows, l.nz, "the recorded theta_z")?;
        r(&mut c.lyapunov, rows, 1, "the recorded V")?;
        Ok(c)
    }

    /// Appends a row (every loop's one way to record): `s` empty for a controller without a
    /// sliding vector (recorded as NaN, n of them), `theta` the estimates (theta_d, theta_k,
    /// theta_z) used at this instant, `v` V (26)/(46) there.
    #[allow(clippy::too_many_arguments)]
    #[inline]
    pub fn push(
        &mut self,
        t: f64,
        q: &[f64],
        qd: &[f64],
        x: &[f64],
        xdot: &[f64],
        x_d: &[f64],
        xd_d: &[f64],
        u: &[f64],
        z: &[f64],
        z_hat: &[f64],
        s: &[f64],
        theta: [&[f64]; 3],
        v: f64,
    ) {
        self.rows += 1;
        self.t.push(t);
        self.q.extend_from_slice(q);
        self.qd.extend_from_slice(qd);
        self.x.extend_from_slice(x);
        self.xdot.extend_from_slice(xdot);
        self.x_d.extend_from_slice(x_d);
        self.xd_d.extend_from_slice(xd_d);
        self.u.extend_from_slice(u);
        self.z.extend_from_slice(z);
        self.z_hat.extend_from_slice(z_hat);
        if s.is_empty() {
            self.s.extend(std::iter::repeat_n(f64::NAN, q.len()));
        } else {
            self.s.extend_from_slice(s);
        }
        self.theta_d.extend_from_slice(theta[0]);
        self.theta_k.extend_from_slice(theta[1]);
        self.theta_z.extend_from_slice(theta[2]);
        self.lyapunov.push(v);
    }
}

/// The result of a run: the record up to the last good step, and the divergence if any.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    pub record: Record,
    /// `Some(Error::Divergence { .. })` when the run stopped early.
    pub divergence: Option<Error>,
}

/// A closed-loop simulation: plant, controller, initial state, fixed step and length.
pub struct Loop<P, R, C, S>
where
    P: Coupled<R>,
    R: RobotModel,
    C: CameraModel<R>,
    S: Sizes,
{
    pub plant: P,
    pub tracker: Tracker<R, C, S>,
    pub x0: DVector<f64>,
    pub dt: f64,
    pub n_steps: usize,
    pub layout: Layout,
    /// V (26)/(46) from the plant's truth (simulation only).
    pub lyapunov: Lyapunov,
    isa: Isa,
}

impl<P, R, C, S> Clone for Loop<P, R, C, S>
where
    P: Coupled<R> + Clone,
    R: RobotModel + Clone,
    C: CameraModel<R> + Clone,
    S: Sizes,
{
    fn clone(&self) -> Self {
        Loop {
            plant: self.plant.clone(),
            tracker: self.tracker.clone(),
            x0: self.x0.clone(),
            dt: self.dt,
            n_steps: self.n_steps,
            layout: self.layout,
            lyapunov: self.lyapunov.clone(),
            isa: self.isa,
        }
    }
}

impl<P, R, C, S> std::fmt::Debug for Loop<P, R, C, S>
where
    P: Coupled<R> + std::fmt::Debug,
    R: RobotModel + std::fmt::Debug,
    C: CameraModel<R> + std::fmt::Debug,
    S: Sizes,
{
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Loop")
            .field("plant", &self.plant)
            .field("tracker", &self.tracker)
            .field("dt", &self.dt)
            .field("n_steps", &self.n_steps)
            .finish()
    }
}

/// All buffers of a run (allocated once): the controller's and the plant's, what the camera
/// reported at the last evaluation, the RK4 stages.
#[derive(Debug, Clone)]
pub struct Work<P, R, C, S>
where
    P: Coupled<R>,
    R: RobotModel,
    C: CameraModel<R>,
    S: Sizes,
{
    pub ctl: Workspace<R, C, S>,
    pub plant: P::Ws,
    /// True depths, image points and velocities at the last evaluation.
    pub z: Vec<f64>,
    pub x: Vec<f64>,
    pub xdot: Vec<f64>,
    /// The RK4 stages (the first: the vector field at the step's start).
    pub k: [Vec<f64>; 4],
    tmp: Vec<f64>,
    mq: Vec<f64>,
}

/// The field a refused recording names: `duration` for a full recording (`every` = 1), which
/// a shorter run fixes, `record_every` for a decimated one.
fn recording_field(every: usize) -> &'static str {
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
    fn new(tail_from: f64) -> Self {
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

    fn finish(mut self, div: Option<Error>) -> Self {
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
        let e = ws
            .ctl
            .dx()
            .chunks_exact(2)
            .map(|d| (d[0] * d[0] + d[1] * d[1]).sqrt())
            .fold(0.0, f64::max);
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
        let umax = ws.ctl.u().iter().fold(0.0f64, |a, v| a.max(v.abs()));
        self.peak_torque = self.peak_torque.max(umax);
        self.steps += 1;
        Ok(())
    }
}

/// Records every `every`-th step and the last.
struct Recorder {
    every: usize,
    record: Record,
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

impl<P, R, C, S> Loop<P, R, C, S>
where
    P: Coupled<R>,
    R: RobotModel,
    C: CameraModel<R>,
    S: Sizes,
{
    /// Assembles a run from parts that the caller has validated together (see
    /// [`crate::loops::sim::Simulation::new`], [`crate::loops::multisim::MultiSim::new`]); checks the step and
    /// the length, and the initial state's finiteness.
    pub fn assemble(
        plant: P,
        tracker: Tracker<R, C, S>,
        x0: DVector<f64>,
        dt: f64,
        duration: f64,
        lyapunov: Lyapunov,
    ) -> Result<Self> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(Error::config("dt", "a finite step > 0 (s)", dt));
        }
        if !(duration.is_finite() && duration > 0.0) {
            return Err(Error::config(
                "duration",
                "a finite length > 0 (s)",
                duration,
            ));
        }
        let steps = (duration / dt).round();
        if steps > MAX_TOTAL_STEPS as f64 {
            return Err(Error::config(
                "duration",
                format!("at most {MAX_TOTAL_STEPS} integration steps (duration / dt)"),
                format!("duration / dt = {steps:.0} steps"),
            ));
        }
        if steps < 1.0 {
            return Err(Error::config(
                "duration",
                "at least one step (duration >= dt)",
                format!("duration {duration} < dt {dt}"),
            ));
        }
        let DynSizes {
            n, p: nd, nk, nz, ..
        } = tracker.dims();
        let layout = Layout { n, nd, nk, nz };
        if plant.dof() != n {
            return Err(Error::config(
                "plant",
                format!("a plant of {n} joints, the controller's"),
                format!("{} joints", plant.dof()),
            ));
        }
        if x0.len() != layout.len() {
            return Err(Error::config(
                "q0, qd0 or estimate",
                format!("a state of {} numbers", layout.len()),
                x0.len(),
            ));
        }
        if !x0.iter().all(|v| v.is_finite()) {
            return Err(Error::config(
                "q0, qd0 or estimate",
                "finite numbers",
                "a non-finite entry",
            ));
        }
        Ok(Loop {
            plant,
            tracker,
            x0,
            dt,
            n_steps: steps as usize,
            layout,
            lyapunov,
            isa: crate::algebra::isa::preferred(),
        })
    }

    /// Buffers for the vector field and the runs.
    pub fn work(&self) -> Work<P, R, C, S> {
        let len = self.layout.len();
        let (n, m) = (self.layout.n, self.tracker.dims().m);
        let mut ctl = self.tracker.workspace();
        let plant = self.plant.workspace();
        self.plant.adopt(&plant, &mut ctl.robot);
        Work {
            ctl,
            plant,
            z: vec![0.0; m],
            x: vec![0.0; 2 * m],
            xdot: vec![0.0; 2 * m],
            k: std::array::from_fn(|_| vec![0.0; len]),
            tmp: vec![0.0; len],
            mq: vec![0.0; n * n],
        }
    }

    /// The instruction set the vector field runs with ([`crate::algebra::isa`]; the default is
    /// [`crate::algebra::isa::preferred`]).
    pub fn isa(&self) -> Isa {
        self.isa
    }

    /// Chooses the instruction set of the vector field (results are bit-identical; this only
    /// changes the speed). `Err` naming `isa` if this CPU cannot run it.
    pub fn set_isa(&mut self, isa: Isa) -> Result<()> {
        if !isa.supported() {
            return Err(Error::config(
                "isa",
                "an instruction set this CPU supports",
                isa.name(),
            ));
        }
        self.isa = isa;
        Ok(())
    }

    /// The closed-loop vector field at `(t, xs)` into `out`: the plant reports the image, the
    /// controller returns u and the rates, the plant's dynamics give qdd. Allocation-free.
    #[inline]
    pub fn field(
        &self,
        t: f64,
        xs: &[f64],
        ws: &mut Work<P, R, C, S>,
        out: &mut [f64],
    ) -> std::result::Result<(), Cause> {
        #[cfg(target_arch = "x86_64")]
        if self.isa == Isa::X86_64V3 {
            // SAFETY: `isa` is x86-64-v3 only on a CPU that supports it (`assemble`, `set_isa`)
            return unsafe { self.field_v3(t, xs, ws, out) };
        }
        self.field_inline(t, xs, ws, out)
    }

    crate::algebra::isa::v3_fn! {
        /// [`Self::field_inline`] compiled for x86-64-v3.
        unsafe fn field_v3(
            &self,
            t: f64,
            xs: &[f64],
            ws: &mut Work<P, R, C, S>,
            out: &mut [f64],
        ) -> std::result::Result<(), Cause> {
            self.field_inline(t, xs, ws, out)
        }
    }

    /// [`Self::field`]'s body: everything it calls is inlined, so it is compiled once per
    /// instruction set.
    #[inline(always)]
    fn field_inline(
        &self,
        t: f64,
        xs: &[f64],
        ws: &mut Work<P, R, C, S>,
        out: &mut [f64],
    ) -> std::result::Result<(), Cause> {
        let l = self.layout;
        let n = l.n;
        let (q, qd) = (&xs[0..n], &xs[n..2 * n]);
        let Work {
            ctl,
            plant,
            z,
            x,
            xdot,
            ..
        } = ws;
        self.plant.observe(plant, q, qd, z, x, xdot);
        Cause::in_front(z)?;
        let shared = self.plant.share(plant, &mut ctl.robot, q, qd);
        let meas = MultiMeasurement { t, q, qd, x, xdot };
        let est = l.estimates(xs);
        if shared {
            self.tracker.run_shared(&meas, &est, ctl)?;
        } else {
            self.tracker.run(&meas, &est, ctl)?;
        }
        let (head, rest) = out.split_at_mut(n);
        head.copy_from_slice(qd);
        self.plant
            .acceleration_observed(plant, q, qd, ctl.u(), &mut rest[..n])?;
        out[l.td()].copy_from_slice(ctl.rate_d());
        out[l.tk()].copy_from_slice(ctl.rate_k());
        out[l.tz()].copy_from_slice(ctl.rate_z());
        Ok(())
    }

    /// The vector field at `(t, xs)` into the first RK4 stage of `ws` (for [`Self::advance_rk4`]);
    /// the controller's outputs and the camera's view at `(t, xs)` stay in `ws`.
    #[inline]
    pub fn first_stage(
        &self,
        t: f64,
        xs: &[f64],
        ws: &mut Work<P, R, C, S>,
    ) -> std::result::Result<(), Cause> {
        let mut k0 = std::mem::take(&mut ws.k[0]);
        let r = self.field(t, xs, ws, &mut k0);
        ws.k[0] = k0;
        r
    }

    /// The first RK4 stage of `ws` (the vector field at the state of the last
    /// [`Self::first_stage`]).
    pub fn stage_derivative<'w>(&self, ws: &'w Work<P, R, C, S>) -> &'w [f64] {
        &ws.k[0]
    }

    /// Whether the loop runs the x86-64-v3 copy ([`Self::isa`]).
    #[inline(always)]
    fn runs_v3(&self) -> bool {
        cfg!(target_arch = "x86_64") && self.isa == Isa::X86_64V3
    }

    /// One RK4 step from `(t, x)`, with `ws`'s first stage already the vector field at `(t, x)`
    /// ([`Self::first_stage`]); then clips theta_z into its bounds and checks the state.
    /// Allocation-free.
    #[inline]
    pub fn advance_rk4(
        &self,
        t: f64,
        x: &mut [f64],
        ws: &mut Work<P, R, C, S>,
    ) -> std::result::Result<(), Cause> {
        let h = self.dt;
        let mut k = std::mem::take(&mut ws.k);
        let mut tmp = std::mem::take(&mut ws.tmp);
        let mut r = Ok(());
        for (stage, c) in [0.5 * h, 0.5 * h, h].into_iter().enumerate() {
            if self.runs_v3() {
                // SAFETY: `isa` is x86-64-v3 only on a CPU that supports it
                #[cfg(target_arch = "x86_64")]
                unsafe {
                    stage_input_v3(&mut tmp, x, &k[stage], c);
                }
            } else {
                stage_input(&mut tmp, x, &k[stage], c);
            }
            let (done, next) = k.split_at_mut(stage + 1);
            let _ = done;
            r = self.field(t + c, &tmp, ws, &mut next[0]);
            if r.is_err() {
                break;
            }
        }
        if r.is_ok() {
            let h6 = h / 6.0;
            if self.runs_v3() {
                // SAFETY: as above
                #[cfg(target_arch = "x86_64")]
                unsafe {
                    rk4_combine_v3(x, &k, h6);
                }
            } else {
                rk4_combine(x, &k, h6);
            }
        }
        ws.k = k;
        ws.tmp = tmp;
        r?;
        let l = self.layout;
        self.tracker.bounds.clip(&mut x[l.tz()]);
        l.check_finite(x)
    }

    /// The Lyapunov function (26)/(46) at state `x`, after [`Self::first_stage`] at `x` (which
    /// left s and the image error in `ws`).
    pub fn lyapunov_of(&self, t: f64, x: &[f64], ws: &mut Work<P, R, C, S>) -> f64 {
        let l = self.layout;
        self.plant
            .mass_matrix(&mut ws.plant, &x[0..l.n], &mut ws.mq);
        self.lyapunov
            .value(t, &ws.mq, ws.ctl.s(), &l.estimates(x), ws.ctl.dx())
    }

    /// The numbers a recorded row holds: t, q, qd, x, xdot, x_d, xd_d, u, z, z_hat, s, the three
    /// estimates and V.
    pub fn record_columns(&self) -> usize {
        let l = self.layout;
        let m = self.tracker.dims().m;
        2 + 4 * l.n + 10 * m + l.nd + l.nk + l.nz
    }

    /// The bytes a run records with `every` ([`Self::rows`] rows of [`Self::record_columns`]
    /// numbers).
    pub fn record_bytes(&self, every: usize) -> f64 {
        crate::loops::memory::record_bytes(self.rows(every.max(1)) as f64, self.record_columns())
    }

    /// The rows a run records with `every`: t = 0, every `every`-th step, and the last.
    pub fn rows(&self, every: usize) -> usize {
        let n = self.n_steps;
        n / every + 1 + usize::from(n % every != 0)
    }

    /// The number of rows a run records with `every` ([`Self::rows`]), checked: refused beyond
    /// `MAX_STEPS + 1` rows (t = 0 and [`MAX_STEPS`] recorded steps), or when the record's bytes
    /// exceed the memory limit ([`crate::loops::memory::check`]), naming `duration` (or `record_every`
    /// when it is not 1).
    pub fn check_recording(&self, every: usize) -> Result<usize> {
        let rows = self.check_rows(every)?;
        crate::loops::memory::check(
            self.record_bytes(every),
            recording_field(every),
            &format!(
                "{rows} rows of {} numbers (record_every = {every})",
                self.record_columns()
            ),
            "raise record_every, shorten duration, or keep a summary only",
        )?;
        Ok(rows)
    }

    /// [`Self::check_recording`] without the memory check.
    pub fn check_rows(&self, every: usize) -> Result<usize> {
        if every == 0 {
            return Err(Error::config("record_every", "an integer >= 1", every));
        }
        let rows = self.rows(every);
        if rows > MAX_STEPS + 1 {
            return Err(Error::config(
                recording_field(every),
                format!(
                    "at most {} recorded rows: t = 0 and {MAX_STEPS} recorded steps (duration / (dt record_every)); raise record_every or dt, or keep a summary only",
                    MAX_STEPS + 1
                ),
                format!("{rows} rows (record_every = {every})"),
            ));
        }
        Ok(rows)
    }

    /// Runs the closed loop from x0 to n_steps dt, handing the quantities at every
    /// t_k = k dt (from the state at t_k) to `obs`. A failed step is reported at its start t_k;
    /// a requested stop ([`crate::loops::interrupt`]) ends the run with [`Error::Interrupted`].
    pub fn run_observed<O: Observer<P, R, C, S>>(&self, obs: &mut O) -> Option<Error> {
        let n = self.n_steps;
        let mut x = self.x0.as_slice().to_vec();
        let mut ws = self.work();
        let mut watch = crate::loops::interrupt::Watch::new();
        for k in 0..=n {
            let t = k as f64 * self.dt;
            if watch.tick(t) {
                return Some(Error::Interrupted { t });
            }
            if let Err(c) = self.first_stage(t, &x, &mut ws) {
                return Some(c.at(t));
            }
            if let Err(c) = obs.observe(self, k, t, &x, &mut ws) {
                return Some(c.at(t));
            }
            if k == n {
                break;
            }
            if let Err(c) = self.advance_rk4(t, &mut x, &mut ws) {
                return Some(c.at(t));
            }
        }
        None
    }

    /// Runs the whole simulation, recording every `every`-th step and the last (t_0, t_every,
    /// ..., t_n). On divergence the record holds every row up to the failure.
    pub fn run_recorded(&self, every: usize) -> Outcome {
        let rows = match self.check_recording(every) {
            Ok(r) => r,
            Err(e) => {
                return Outcome {
                    record: Record::default(),
                    divergence: Some(e),
                }
            }
        };
        let l = self.layout;
        let m = self.tracker.dims().m;
        let record = match Record::with_capacity(rows, l, m) {
            Ok(r) => r,
            Err(e) => {
                return Outcome {
                    record: Record::default(),
                    divergence: Some(e),
                }
            }
        };
        let mut rec = Recorder { every, record };
        let divergence = self.run_observed(&mut rec);
        Outcome {
            record: rec.record,
            divergence,
        }
    }

    /// Runs the whole simulation keeping only a [`Summary`]; `tail_from` is the time (s) from
    /// which the tail peak error is taken.
    pub fn run_summary(&self, tail_from: f64) -> Summary {
        let mut s = Summary::new(tail_from);
        let div = self.run_observed(&mut s);
        s.finish(div)
    }
}

/// An RK4 stage's input `out = x + c k` (zipped: no index checks).
#[inline(always)]
fn stage_input(out: &mut [f64], x: &[f64], k: &[f64], c: f64) {
    for ((o, xi), ki) in out.iter_mut().zip(x).zip(k) {
        *o = xi + c * ki;
    }
}

/// The RK4 update `x += h6 (k0 + 2 k1 + 2 k2 + k3)`.
#[inline(always)]
fn rk4_combine(x: &mut [f64], k: &[Vec<f64>; 4], h6: f64) {
    let [k0, k1, k2, k3] = k;
    let ks = k0.iter().zip(k1).zip(k2).zip(k3);
    for (xi, (((a, b), c), d)) in x.iter_mut().zip(ks) {
        *xi += h6 * (a + 2.0 * b + 2.0 * c + d);
    }
}

crate::algebra::isa::v3_fn! {
    /// [`stage_input`] compiled for x86-64-v3 (the same bits, [`crate::algebra::isa`]).
    #[allow(clippy::unused_unit)]
    unsafe fn stage_input_v3(out: &mut [f64], x: &[f64], k: &[f64], c: f64) -> () {
        stage_input(out, x, k, c)
    }
}

crate::algebra::isa::v3_fn! {
    /// [`rk4_combine`] compiled for x86-64-v3.
    #[allow(clippy::unused_unit)]
    unsafe fn rk4_combine_v3(x: &mut [f64], k: &[Vec<f64>; 4], h6: f64) -> () {
        rk4_combine(x, k, h6)
    }
}
