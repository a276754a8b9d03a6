//! Sampled-data closed loop: the controller runs at its own rate and holds its torque between
//! updates (zero-order hold), the sensors sample the plant (camera frames of every feature
//! point with latency and noise, encoders), the actuators saturate, and the plant is integrated
//! with RK4 at an integer number of substeps per control period.
//!
//! One loop for every plant ([`PlantModel`]: the paper's arm and camera, or any chain with m
//! points) and every [`Controller`]: the paper's adaptive tracker on either kind
//! ([`AdaptiveSampled`](crate::control::sampled::AdaptiveSampled), with or without its adaptation
//! laws) and the baselines of [`crate::control::baselines`]. Its rows go to a [`Rows`]: the
//! record ([`SampledSim::run_on`]) or a summary that keeps none ([`SampledSim::run_summary`]).

use crate::algebra::error::{Cause, Error, Result};
use crate::control::sampled::{Command, Controller};
use crate::control::tracker::{MultiEstimates, MultiMeasurement};
use crate::loops::continuous::{Record, Summary};
use crate::loops::lyapunov::Lyapunov;
use crate::loops::sensors::{Actuators, CameraModel, CameraState, EncoderModel, EncoderState, Rng};
use crate::plants::plant::{PlantModel, SteppedPlant};

/// The sampled-data loop's settings.
#[derive(Debug, Clone, PartialEq)]
pub struct Sampling {
    /// Control period T (s).
    pub period: f64,
    /// Plant RK4 steps per control period.
    pub substeps: usize,
    pub camera: CameraModel,
    pub encoders: EncoderModel,
    pub actuators: Actuators,
    /// Seed of the sensor noise.
    pub seed: u64,
}

impl Sampling {
    /// The camera's `(latency (s), frame rate (Hz))`, None for exact image measurements (what
    /// [`crate::control::sampled::AdaptiveSampled::behind`] sizes its latency compensation by).
    pub fn camera_timing(&self) -> Option<(f64, f64)> {
        match &self.camera {
            CameraModel::Real(c) => Some((c.latency, c.rate_hz)),
            CameraModel::Ideal => None,
        }
    }

    /// Checks the settings for a plant of `n` joints.
    pub fn validate(&self, n: usize) -> Result<()> {
        if !(self.period.is_finite() && self.period > 0.0) {
            return Err(Error::config(
                "sampling.control_rate_hz",
                "a finite rate > 0 (Hz)",
                1.0 / self.period,
            ));
        }
        if self.substeps == 0 || self.substeps > 10_000 {
            return Err(Error::config(
                "sampling.substeps",
                "an integer in 1..=10000",
                self.substeps,
            ));
        }
        if let CameraModel::Real(c) = &self.camera {
            // the grid first: a frame rate beyond it is the error, not the latency's frames
            CameraState::check_grid(c, self.period / self.substeps as f64)?;
            c.validate()?;
        }
        if let EncoderModel::Real(e) = &self.encoders {
            e.validate()?;
        }
        self.actuators.validate(n)
    }
}

/// The arrays recorded at every control instant, row-major (n joints, m points): the columns
/// every loop records, and what the sensors and actuators did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SampledRecord {
    /// The columns of every loop (the continuous loop's [`Record`]): t, q, qd, the true image
    /// points, velocities and depths, x_d, xd_d, the applied torque u, z_hat, s (NaN for a
    /// controller without), the estimates the controller used at each instant (NaN for a
    /// controller without), and V (26)/(46) from one consistent state (NaN without estimates).
    pub run: Record,
    /// What the controller saw (2m, 2m, n, n per row).
    pub x_meas: Vec<f64>,
    pub xdot_meas: Vec<f64>,
    pub q_meas: Vec<f64>,
    pub qd_meas: Vec<f64>,
    /// The commanded torque, before the actuator limits (n per row).
    pub u_cmd: Vec<f64>,
    /// With a controller that predicts the image to the control instant
    /// ([`Controller::predicts`]): the image and velocity its control law used (2m each per
    /// row); empty otherwise.
    pub x_pred: Vec<f64>,
    pub xdot_pred: Vec<f64>,
    /// Per joint: number of control periods in which the command was clipped.
    pub saturated: Vec<usize>,
}

/// One control instant's row of the sampled loop: the true state and image, the measurement
/// the controller received, its command and the torque applied, and V (NaN when not computed).
pub struct Row<'a> {
    pub t: f64,
    pub q: &'a [f64],
    pub qd: &'a [f64],
    pub x: &'a [f64],
    pub xdot: &'a [f64],
    pub z: &'a [f64],
    pub meas: &'a MultiMeasurement<'a>,
    pub cmd: &'a Command,
    pub u: &'a [f64],
    pub v: f64,
}

/// Where the sampled loop puts its rows: the record ([`SampledRecord`]) or a summary that
/// keeps none.
pub trait Rows {
    /// One control instant's row.
    fn push(&mut self, row: &Row<'_>);
    /// Per joint: the control periods in which the command was clipped.
    fn saturated(&mut self) -> &mut [usize];
}

/// The [`Summary`] of a sampled run: each row's image error (the true image against the
/// desired one, the worst point) and applied torque, as the record's would give.
struct SummaryRows {
    summary: Summary,
    saturated: Vec<usize>,
}

impl Rows for SummaryRows {
    #[inline]
    fn push(&mut self, row: &Row<'_>) {
        let d = row.x.chunks_exact(2).zip(row.cmd.x_d.chunks_exact(2));
        let e = Summary::worst_point(d.map(|(a, b)| (a[0] - b[0], a[1] - b[1])));
        let umax = row.u.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        self.summary.add(row.t, e, umax);
    }
    fn saturated(&mut self) -> &mut [usize] {
        &mut self.saturated
    }
}

/// A sampled run's record and its divergence, if any.
#[derive(Debug, Clone, PartialEq)]
pub struct SampledOutcome {
    pub record: SampledRecord,
    pub divergence: Option<Error>,
}

/// The sampled-data simulation of a plant from an initial state.
#[derive(Debug, Clone, PartialEq)]
pub struct SampledSim<P: PlantModel> {
    pub plant: P,
    pub sampling: Sampling,
    pub q0: Vec<f64>,
    pub qd0: Vec<f64>,
    /// Number of control periods.
    pub n_periods: usize,
    /// The Lyapunov function (26)/(46) of the paper's controller (None for others).
    pub lyapunov: Option<Lyapunov>,
}

/// A [`PlantModel`] integrated by fixed-step RK4 (one step per call of [`SteppedPlant::step`]).
pub struct Rk4Plant<'a, P: PlantModel> {
    plant: &'a P,
    ws: P::Ws,
    q: Vec<f64>,
    v: Vec<f64>,
    a: [Vec<f64>; 4],
    vs: [Vec<f64>; 3],
    qs: Vec<f64>,
}

impl<'a, P: PlantModel> Rk4Plant<'a, P> {
    /// The plant at (q0, qd0) (n each).
    pub fn new(plant: &'a P, q0: &[f64], qd0: &[f64]) -> Self {
        let n = plant.dof();
        Rk4Plant {
            plant,
            ws: plant.workspace(),
            q: q0.to_vec(),
            v: qd0.to_vec(),
            a: std::array::from_fn(|_| vec![0.0; n]),
            vs: std::array::from_fn(|_| vec![0.0; n]),
            qs: vec![0.0; n],
        }
    }
}

impl<P: PlantModel> SteppedPlant for Rk4Plant<'_, P> {
    #[inline]
    fn q(&self) -> &[f64] {
        &self.q
    }
    #[inline]
    fn qd(&self) -> &[f64] {
        &self.v
    }
    #[inline]
    fn observe(
        &mut self,
        z: &mut [f64],
        x: &mut [f64],
        xdot: &mut [f64],
    ) -> std::result::Result<(), Cause> {
        self.plant
            .observe(&mut self.ws, &self.q, &self.v, z, x, xdot);
        Ok(())
    }
    #[inline]
    fn mass_matrix(&mut self, out: &mut [f64]) -> std::result::Result<(), Cause> {
        self.plant.mass_matrix(&mut self.ws, &self.q, out);
        Ok(())
    }
    /// One RK4 step of (1) under the held torque u.
    #[inline]
    fn step(&mut self, u: &[f64], h: f64) -> std::result::Result<(), Cause> {
        let p = self.plant;
        let n = self.q.len();
        let Rk4Plant {
            ws,
            q,
            v,
            a,
            vs,
            qs,
            ..
        } = self;
        p.acceleration(ws, q, v, u, &mut a[0])?;
        for (stage, c) in [0.5 * h, 0.5 * h, h].into_iter().enumerate() {
            let (done, rest) = vs.split_at_mut(stage);
            let vprev: &[f64] = if stage == 0 { v } else { &done[stage - 1] };
            let vnext = &mut rest[0];
            for i in 0..n {
                qs[i] = q[i] + vprev[i] * c;
                vnext[i] = v[i] + a[stage][i] * c;
            }
            let (_, next) = a.split_at_mut(stage + 1);
            p.acceleration(ws, qs, vnext, u, &mut next[0])?;
        }
        for i in 0..n {
            q[i] += (v[i] + (vs[0][i] + vs[1][i]) * 2.0 + vs[2][i]) * (h / 6.0);
            v[i] += (a[0][i] + (a[1][i] + a[2][i]) * 2.0 + a[3][i]) * (h / 6.0);
        }
        if q.iter().chain(v.iter()).all(|x| x.is_finite()) {
            Ok(())
        } else {
            Err(Cause::NonFiniteState("q, qd"))
        }
    }
}

impl<P: PlantModel> SampledSim<P> {
    /// Validates and builds.
    pub fn build(
        plant: P,
        sampling: Sampling,
        q0: &[f64],
        qd0: &[f64],
        duration: f64,
        lyapunov: Option<Lyapunov>,
    ) -> Result<Self> {
        plant.validate()?;
        let n = plant.dof();
        sampling.validate(n)?;
        for (field, v) in [("q0", q0), ("qd0", qd0)] {
            if v.len() != n || v.iter().any(|x| !x.is_finite()) {
                return Err(Error::config(
                    field,
                    format!("{n} finite numbers"),
                    format!("{v:?}"),
                ));
            }
        }
        if !(duration.is_finite() && duration > 0.0) {
            return Err(Error::config(
                "duration",
                "a finite length > 0 (s)",
                duration,
            ));
        }
        let periods = (duration / sampling.period).round();
        if periods < 1.0 {
            return Err(Error::config(
                "duration",
                "at least one control period (duration >= 1 / sampling.control_rate_hz)",
                duration,
            ));
        }
        if periods > crate::loops::sim::MAX_STEPS as f64 {
            return Err(Error::config(
                "duration",
                format!(
                    "at most {} control periods (duration x control rate), each a recorded row",
                    crate::loops::sim::MAX_STEPS
                ),
                format!("{periods:.0} periods"),
            ));
        }
        let total = periods * sampling.substeps as f64;
        if total > crate::loops::sim::MAX_TOTAL_STEPS as f64 {
            return Err(Error::config(
                "sampling.substeps",
                format!(
                    "at most {} plant steps in all (duration x control rate x substeps)",
                    crate::loops::sim::MAX_TOTAL_STEPS
                ),
                format!("{total:.0} steps"),
            ));
        }
        Ok(SampledSim {
            plant,
            sampling,
            q0: q0.to_vec(),
            qd0: qd0.to_vec(),
            n_periods: periods as usize,
            lyapunov,
        })
    }

    /// Runs the loop with a controller, the camera's frames from the exact projection.
    pub fn run<C: Controller>(&self, ctl: &mut C) -> SampledOutcome {
        self.run_with_frames(ctl, &mut crate::loops::sensors::ExactFrames)
    }

    /// Runs the loop with a controller and the camera's frames from `frames` (called at each
    /// exposure with the plant's q, qd and the exact projection, and once at t = 0 for the frames
    /// primed before the start, the robot at rest; not called with an ideal camera). See
    /// [`crate::loops::sensors::FrameSource`].
    pub fn run_with_frames<C: Controller, F: crate::loops::sensors::FrameSource>(
        &self,
        ctl: &mut C,
        frames: &mut F,
    ) -> SampledOutcome {
        let mut plant = Rk4Plant::new(&self.plant, &self.q0, &self.qd0);
        self.run_on(&mut plant, ctl, frames)
    }

    /// Runs the loop against `plant` instead of this simulation's own RK4 plant (which then
    /// only gives the sizes): an external plant, which must start at `q0`, `qd0`. Everything
    /// else (sensors, actuators, controller, V, record, failure times) is the same loop.
    pub fn run_on<S: SteppedPlant, C: Controller, F: crate::loops::sensors::FrameSource>(
        &self,
        plant: &mut S,
        ctl: &mut C,
        frames: &mut F,
    ) -> SampledOutcome {
        let n_per = self.n_periods;
        let (n, m) = (self.plant.dof(), self.plant.n_points());
        let dims = ctl.n_estimates();
        let predicts = ctl.predicts();
        let columns = SampledRecord::columns(n, m, dims) + if predicts { 4 * m } else { 0 };
        let failed = |e: Error| SampledOutcome {
            record: SampledRecord {
                saturated: vec![0; n],
                ..SampledRecord::default()
            },
            divergence: Some(e),
        };
        if let Err(e) = crate::loops::memory::check(
            crate::loops::memory::record_bytes((n_per + 1) as f64, columns),
            "duration",
            &format!(
                "{} rows (one per control period) of {columns} numbers",
                n_per + 1
            ),
            "shorten duration or lower sampling.control_rate_hz",
        ) {
            return failed(e);
        }
        let mut rec = match SampledRecord::with_capacity(n_per + 1, n, m, dims) {
            Ok(r) => r,
            Err(e) => return failed(e),
        };
        if predicts {
            use crate::loops::memory::reserve_rows as r;
            let reserved =
                r(&mut rec.x_pred, n_per + 1, 2 * m, "the recorded x_pred").and_then(|_| {
                    r(
                        &mut rec.xdot_pred,
                        n_per + 1,
                        2 * m,
                        "the recorded xdot_pred",
                    )
                });
            if let Err(e) = reserved {
                return failed(e);
            }
        }
        let divergence = self.drive(plant, ctl, frames, &mut rec);
        SampledOutcome {
            record: rec,
            divergence,
        }
    }

    /// Runs the loop with the camera's exact frames keeping only a [`Summary`] (`tail_from`: the
    /// time (s) from which its tail peak error is taken): the rows [`Self::run`] records, each
    /// taken as it comes, with the same divergence.
    pub fn run_summary<C: Controller>(&self, ctl: &mut C, tail_from: f64) -> Summary {
        let mut plant = Rk4Plant::new(&self.plant, &self.q0, &self.qd0);
        let mut sink = SummaryRows {
            summary: Summary::new(tail_from),
            saturated: vec![0; self.plant.dof()],
        };
        let div = self.drive(
            &mut plant,
            ctl,
            &mut crate::loops::sensors::ExactFrames,
            &mut sink,
        );
        sink.summary.finish(div)
    }

    /// The loop itself: every control period's row goes to `rec` as it comes; the run's
    /// divergence or stop, if any.
    fn drive<S: SteppedPlant, C: Controller, F: crate::loops::sensors::FrameSource, W: Rows>(
        &self,
        plant: &mut S,
        ctl: &mut C,
        frames: &mut F,
        rec: &mut W,
    ) -> Option<Error> {
        let s = &self.sampling;
        let (period, substeps) = (s.period, s.substeps);
        let h = period / substeps as f64;
        let n_per = self.n_periods;
        let (n, m) = (self.plant.dof(), self.plant.n_points());
        let dims = ctl.n_estimates();
        let mut rng = Rng::new(s.seed);
        // (slices of another length compare unequal too)
        if plant.q() != self.q0.as_slice() || plant.qd() != self.qd0.as_slice() {
            return Some(Error::config(
                "plant",
                format!("a plant of {n} joints that starts at the scenario's q0 and qd0"),
                format!("q = {:?}, qd = {:?}", plant.q(), plant.qd()),
            ));
        }
        let (mut z, mut x, mut xdot) = (vec![0.0; m], vec![0.0; 2 * m], vec![0.0; 2 * m]);
        let (mut zs, mut xs, mut xds) = (vec![0.0; m], vec![0.0; 2 * m], vec![0.0; 2 * m]);
        let (mut qm, mut qdm) = (vec![0.0; n], vec![0.0; n]);
        let (mut xm, mut xdm) = (vec![0.0; 2 * m], vec![0.0; 2 * m]);
        let mut xf = vec![0.0; 2 * m];
        let mut mq = vec![0.0; n * n];
        let mut dx = vec![0.0; 2 * m];
        let mut cmd = Command::new(n, m, dims);
        let (mut u, mut u_prev) = (vec![0.0; n], vec![0.0; n]);
        let mut cam = match &s.camera {
            CameraModel::Real(c) => match CameraState::new(c.clone(), m) {
                Ok(mut st) => {
                    if let Err(c) = plant.observe(&mut zs, &mut xs, &mut xds) {
                        return Some(c.at(0.0));
                    }
                    if let Err(c) = frames.frame(0.0, plant.q(), plant.qd(), &xs, &mut xf) {
                        return Some(c.at(0.0));
                    }
                    st.prime(&xf, &mut rng);
                    Some(st)
                }
                Err(e) => return Some(e),
            },
            CameraModel::Ideal => None,
        };
        let mut enc = match &s.encoders {
            EncoderModel::Real(e) => match EncoderState::new(e.clone(), n) {
                Ok(st) => Some(st),
                Err(e) => return Some(e),
            },
            EncoderModel::Ideal => None,
        };
        let mut watch = crate::loops::interrupt::Watch::new();
        for j in 0..=n_per {
            let t = j as f64 * period;
            if watch.tick(t) {
                return Some(Error::Interrupted { t });
            }
            if let Err(c) = plant.observe(&mut z, &mut x, &mut xdot) {
                return Some(c.at(t));
            }
            if let Err(c) = Cause::in_front(&z) {
                return Some(c.at(t));
            }
            xm.copy_from_slice(&x);
            xdm.copy_from_slice(&xdot);
            if let Some(c) = cam.as_mut() {
                c.deliver(t);
                if let Some((xr, xdr)) = c.reading() {
                    xm.copy_from_slice(xr);
                    xdm.copy_from_slice(xdr);
                    ctl.frame_exposed(c.held_exposure());
                }
            }
            qm.copy_from_slice(plant.q());
            qdm.copy_from_slice(plant.qd());
            if let Some(e) = enc.as_mut() {
                e.read(plant.q(), period, &mut qm, &mut qdm);
            }
            let meas = MultiMeasurement {
                t,
                q: &qm,
                qd: &qdm,
                x: &xm,
                xdot: &xdm,
            };
            if let Err(c) = ctl.update(&meas, period, &mut cmd) {
                return Some(c.at(t));
            }
            if !cmd.u.iter().all(|v| v.is_finite()) {
                return Some(Cause::NotFinite("the torque command u").at(t));
            }
            if j == 0 {
                s.actuators
                    .apply(&cmd.u, &cmd.u, f64::INFINITY, &mut u, rec.saturated());
            } else {
                s.actuators
                    .apply(&cmd.u, &u_prev, period, &mut u, rec.saturated());
            }
            let has_v = self.lyapunov.is_some() && cmd.has_estimates && cmd.has_s;
            let v = match (&self.lyapunov, has_v) {
                (Some(l), true) => {
                    if let Err(c) = plant.mass_matrix(&mut mq) {
                        return Some(c.at(t));
                    }
                    for (d, (xi, xdi)) in dx.iter_mut().zip(x.iter().zip(&cmd.x_d)) {
                        *d = xi - xdi;
                    }
                    let est = MultiEstimates {
                        theta_d: &cmd.theta_d,
                        theta_k: &cmd.theta_k,
                        theta_z: &cmd.theta_z,
                    };
                    l.value_in(t, &mq, &cmd.s, &est, &dx, ctl.kinematic_information())
                }
                _ => f64::NAN,
            };
            if let Err(c) = row_finite(&x, &xdot, &cmd, has_v.then_some(v)) {
                return Some(c.at(t));
            }
            rec.push(&Row {
                t,
                q: plant.q(),
                qd: plant.qd(),
                x: &x,
                xdot: &xdot,
                z: &z,
                meas: &meas,
                cmd: &cmd,
                u: &u,
                v,
            });
            if j == n_per {
                break;
            }
            for i in 0..substeps {
                let ts = t + i as f64 * h;
                if watch.tick(ts) {
                    return Some(Error::Interrupted { t: ts });
                }
                if let Some(c) = cam.as_mut() {
                    while c.due(ts, h) {
                        if let Err(c) = plant.observe(&mut zs, &mut xs, &mut xds) {
                            return Some(c.at(ts));
                        }
                        if let Err(c) = Cause::in_front(&zs) {
                            return Some(c.at(ts));
                        }
                        if let Err(e) = frames.frame(ts, plant.q(), plant.qd(), &xs, &mut xf) {
                            return Some(e.at(ts));
                        }
                        c.expose(ts, &xf, &mut rng);
                    }
                }
                if let Err(c) = plant.step(&u, h) {
                    return Some(c.at(t));
                }
            }
            u_prev.copy_from_slice(&u);
        }
        None
    }
}

/// `Err` naming the first quantity of a row that is not finite: the plant's image, the desired
/// points, and what the controller has (s, the estimates, V; `v` is None when the run has no
/// V). The true depths need no check here: [`Cause::in_front`] has refused a NaN one already.
fn row_finite(
    x: &[f64],
    xdot: &[f64],
    cmd: &Command,
    v: Option<f64>,
) -> std::result::Result<(), Cause> {
    let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
    let checks: [(&'static str, bool); 6] = [
        ("the image points x", finite(x)),
        ("the image velocities xdot", finite(xdot)),
        ("the desired image points x_d", finite(&cmd.x_d)),
        ("the sliding vector s", !cmd.has_s || finite(&cmd.s)),
        (
            "the estimates",
            !cmd.has_estimates
                || finite(&cmd.theta_d) && finite(&cmd.theta_k) && finite(&cmd.theta_z),
        ),
        (
            "the Lyapunov function V (26)/(46) (M(q), the gains or the estimation errors overflow)",
            v.is_none_or(f64::is_finite),
        ),
    ];
    match checks.iter().find(|(_, ok)| !ok) {
        Some((what, _)) => Err(Cause::NotFinite(what)),
        None => Ok(()),
    }
}

/// A sampled record reads as the [`Record`] of every loop (`rec.q`, `rec.lyapunov`, ...) with
/// the sensor columns beside it.
impl std::ops::Deref for SampledRecord {
    type Target = Record;
    fn deref(&self) -> &Record {
        &self.run
    }
}

impl SampledRecord {
    /// The numbers a row holds for n joints, m points and estimates of lengths `dims`: those of
    /// [`Record`] (t, q, qd, x, xdot, x_d, xd_d, u, z, z_hat, s, the estimates, V) and x_meas,
    /// xdot_meas, q_meas, qd_meas, u_cmd.
    pub fn columns(n: usize, m: usize, dims: (usize, usize, usize)) -> usize {
        2 + 7 * n + 14 * m + dims.0 + dims.1 + dims.2
    }

    /// An empty record with room for `rows` rows; every buffer is reserved with
    /// `try_reserve_exact`, so the system's refusal is an [`Error::Memory`], not an abort.
    pub fn with_capacity(
        rows: usize,
        n: usize,
        m: usize,
        dims: (usize, usize, usize),
    ) -> Result<Self> {
        use crate::loops::memory::reserve_rows as r;
        let layout = crate::loops::continuous::Layout {
            n,
            nd: dims.0,
            nk: dims.1,
            nz: dims.2,
        };
        let mut c = SampledRecord {
            run: Record::with_capacity(rows, layout, m)?,
            saturated: vec![0; n],
            ..SampledRecord::default()
        };
        r(&mut c.x_meas, rows, 2 * m, "the recorded x_meas")?;
        r(&mut c.xdot_meas, rows, 2 * m, "the recorded xdot_meas")?;
        r(&mut c.q_meas, rows, n, "the recorded q_meas")?;
        r(&mut c.qd_meas, rows, n, "the recorded qd_meas")?;
        r(&mut c.u_cmd, rows, n, "the recorded u_cmd")?;
        Ok(c)
    }
}

impl Rows for SampledRecord {
    fn push(&mut self, row: &Row<'_>) {
        let &Row {
            t,
            q,
            qd,
            x,
            xdot,
            z,
            meas,
            cmd,
            u,
            v,
        } = row;
        let s: &[f64] = if cmd.has_s { &cmd.s } else { &[] };
        self.run.push(
            t,
            q,
            qd,
            x,
            xdot,
            &cmd.x_d,
            &cmd.xd_d,
            u,
            z,
            &cmd.z_hat,
            s,
            [&cmd.theta_d, &cmd.theta_k, &cmd.theta_z],
            v,
        );
        self.x_meas.extend_from_slice(meas.x);
        self.xdot_meas.extend_from_slice(meas.xdot);
        self.q_meas.extend_from_slice(meas.q);
        self.qd_meas.extend_from_slice(meas.qd);
        self.u_cmd.extend_from_slice(&cmd.u);
        if cmd.has_prediction {
            self.x_pred.extend_from_slice(&cmd.x_pred);
            self.xdot_pred.extend_from_slice(&cmd.xdot_pred);
        }
    }
    fn saturated(&mut self) -> &mut [usize] {
        &mut self.saturated
    }
}
