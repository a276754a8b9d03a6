//! Running the loop: the state, RK4 with the controller at every stage, the clip of
//! theta_z_hat into its box, divergence detection.

use nalgebra::DVector;

use super::observe::{recording_field, Observer, Recorder, Summary};
use super::record::{Layout, Outcome, Record};
use super::setup::{Loop, Work};
use super::{MAX_STEPS, MAX_TOTAL_STEPS};
use crate::algebra::error::{Cause, Error, Result};
use crate::algebra::isa::Isa;
use crate::control::tracker::{CameraModel, MultiMeasurement, RobotModel, Sizes};
use crate::control::tracker::{DynSizes, Tracker};
use crate::loops::lyapunov::Lyapunov;
use crate::plants::plant::Coupled;

impl<P, R, C, S> Loop<P, R, C, S>
where
    P: Coupled<R>,
    R: RobotModel,
    C: CameraModel<R>,
    S: Sizes,
{
    /// Assembles a run from parts that the caller has validated together (see
    /// [`crate::loops::sim::Simulation::new`], [`crate::loops::multisim::MultiSim::new`]); checks
    /// the step and the length, and the initial state's finiteness.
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
    pub(super) fn field_inline(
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
    pub(super) fn runs_v3(&self) -> bool {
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
        if let Some(box_d) = &self.tracker.bounds_d {
            box_d.clip_out_of_line(&mut x[l.td()]);
        }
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
    /// exceed the memory limit ([`crate::loops::memory::check`]), naming `duration` (or
    /// `record_every` when it is not 1).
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
pub(super) fn stage_input(out: &mut [f64], x: &[f64], k: &[f64], c: f64) {
    for ((o, xi), ki) in out.iter_mut().zip(x).zip(k) {
        *o = xi + c * ki;
    }
}

/// The RK4 update `x += h6 (k0 + 2 k1 + 2 k2 + k3)`.
#[inline(always)]
pub(super) fn rk4_combine(x: &mut [f64], k: &[Vec<f64>; 4], h6: f64) {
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
