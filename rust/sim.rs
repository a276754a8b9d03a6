//! The closed loop: state vector, fixed-step RK4 with the controller evaluated at every stage,
//! divergence detection, the Lyapunov function (26) and the recorder.

use nalgebra::{Matrix2, Matrix3, SMatrix, SVector, Vector3};

use crate::camera::{N_THETA_K, N_THETA_Z};
use crate::control::{AdaptiveTracker, ControlOutput, Estimates, Measurement, PaperWorkspace};
use crate::error::{Cause, Error, Result};
use crate::plant::Plant;
use crate::robot::arm3::{JointTrig, N_THETA_D};

/// Size of the closed-loop state `[q, qd, theta_d_hat, theta_k_hat, theta_z_hat]`.
pub const N_STATE: usize = 6 + N_THETA_D + N_THETA_K + N_THETA_Z;
/// The closed-loop state.
pub type State = SVector<f64, N_STATE>;

const I_TD: usize = 6;
const I_TK: usize = I_TD + N_THETA_D;
const I_TZ: usize = I_TK + N_THETA_K;

/// Joint angles of a state.
#[inline]
pub fn q_of(x: &State) -> Vector3<f64> {
    x.fixed_rows::<3>(0).into_owned()
}
/// Joint velocities of a state.
#[inline]
pub fn qd_of(x: &State) -> Vector3<f64> {
    x.fixed_rows::<3>(3).into_owned()
}
/// The estimates held in a state.
#[inline]
pub fn estimates_of(x: &State) -> Estimates {
    Estimates {
        theta_d: x.fixed_rows::<N_THETA_D>(I_TD).into_owned(),
        theta_k: x.fixed_rows::<N_THETA_K>(I_TK).into_owned(),
        theta_z: x.fixed_rows::<N_THETA_Z>(I_TZ).into_owned(),
    }
}

/// Assembles a state.
pub fn state_from(q: &Vector3<f64>, qd: &Vector3<f64>, e: &Estimates) -> State {
    let mut x = State::zeros();
    x.fixed_rows_mut::<3>(0).copy_from(q);
    x.fixed_rows_mut::<3>(3).copy_from(qd);
    x.fixed_rows_mut::<N_THETA_D>(I_TD).copy_from(&e.theta_d);
    x.fixed_rows_mut::<N_THETA_K>(I_TK).copy_from(&e.theta_k);
    x.fixed_rows_mut::<N_THETA_Z>(I_TZ).copy_from(&e.theta_z);
    x
}

/// The Lyapunov-like function (26), from the known truth (simulation only):
/// `V = 1/2 s'Ms + 1/2 dth_d' L_d^-1 dth_d + 1/2 dth_k' L_k^-1 dth_k + 1/2 dth_z' L_z^-1 dth_z
///      + 1/2 dx' (K_p + alpha K_v) dx`.
#[derive(Debug, Clone, PartialEq)]
pub struct Lyapunov {
    truth: Estimates,
    l_d_inv: SMatrix<f64, N_THETA_D, N_THETA_D>,
    l_k_inv: SMatrix<f64, N_THETA_K, N_THETA_K>,
    l_z_inv: Matrix3<f64>,
    kp_alpha_kv: Matrix2<f64>,
}

fn fixed<const N: usize>(m: &nalgebra::DMatrix<f64>) -> SMatrix<f64, N, N> {
    SMatrix::from_column_slice(m.as_slice())
}

fn spd_inverse<const N: usize>(m: &SMatrix<f64, N, N>) -> SMatrix<f64, N, N> {
    // Gains are validated SPD before this is called.
    m.cholesky()
        .map(|c| c.inverse())
        .unwrap_or_else(SMatrix::zeros)
}

impl Lyapunov {
    /// For a tracker's gains and the plant's truth.
    pub fn new(tracker: &AdaptiveTracker, truth: Estimates) -> Self {
        let g = &tracker.gains;
        Lyapunov {
            truth,
            l_d_inv: spd_inverse(&fixed(&g.l_d)),
            l_k_inv: spd_inverse(&fixed(&g.l_k)),
            l_z_inv: spd_inverse(&fixed(&g.l_z)),
            kp_alpha_kv: fixed(&g.kp) + fixed::<2>(&g.kv) * g.alpha,
        }
    }

    /// V of (26) at one instant.
    #[inline]
    pub fn value(&self, m_q: &Matrix3<f64>, est: &Estimates, out: &ControlOutput) -> f64 {
        self.value_parts(m_q, est, &out.s, &out.dx)
    }

    /// V of (26) from M(q), the estimates, the sliding vector s and the image error dx.
    #[inline]
    pub fn value_parts(
        &self,
        m_q: &Matrix3<f64>,
        est: &Estimates,
        s: &Vector3<f64>,
        dx: &nalgebra::Vector2<f64>,
    ) -> f64 {
        let dd = self.truth.theta_d - est.theta_d;
        let dk = self.truth.theta_k - est.theta_k;
        let dz = self.truth.theta_z - est.theta_z;
        0.5 * (s.dot(&(m_q * s))
            + dd.dot(&(self.l_d_inv * dd))
            + dk.dot(&(self.l_k_inv * dk))
            + dz.dot(&(self.l_z_inv * dz))
            + dx.dot(&(self.kp_alpha_kv * dx)))
    }
}

/// One evaluation of the closed loop at a state: what the plant reported, what the
/// controller returned, and the state's time derivative.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stage {
    pub measurement: Measurement,
    pub z: f64,
    pub control: ControlOutput,
    pub derivative: State,
    /// The joint trigonometry of the stage's q.
    pub trig: JointTrig,
}

/// Checks that a vector is finite.
pub fn check_vector(field: &str, v: &Vector3<f64>) -> Result<()> {
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(Error::config(
            field,
            "3 finite numbers",
            format!("element {i} = {}", v[i]),
        ));
    }
    Ok(())
}

/// Largest number of recorded rows a run may keep (duration / (dt record_every)). 2e6 rows of
/// the recorded arrays take about 0.7 GB; record every k-th step, or use a summary, beyond that.
pub const MAX_STEPS: usize = 2_000_000;

/// Largest number of integration steps of one run (duration / dt), recorded or not: 1e9 steps
/// are about an hour of computation for one run, far beyond any study this is meant for.
pub const MAX_TOTAL_STEPS: usize = 1_000_000_000;

/// What V (26) needs of the paper's plant and controller together to be non-increasing along
/// a run (30)–(31), each a `ConfigError` naming the field (any loop that reports V of this
/// pair should check it; [`Simulation::new`] does):
/// - the controller's gravity acceleration equals the plant's (`estimate.gravity_acceleration`,
///   relative 1e-12): Y_d carries it as a known constant in the columns of theta_d 7 and 8, so
///   with another value no theta_d makes `Y_d theta_d` the plant's torque (gravity is never an
///   adapted quantity);
/// - the true theta_z = [d, l2, l3] lies in the projection box (`theta_z_bounds`), the premise
///   of (24): the left-over term of (30) is <= 0 only then.
///
/// The third premise, L_z diagonal, is a property of the controller alone, checked when it is
/// built ([`crate::tracker::check_l_z_diagonal`]).
pub fn check_lyapunov_premises(plant: &Plant, tracker: &AdaptiveTracker) -> Result<()> {
    let (g_plant, g_est) = (plant.robot.gravity, tracker.gravity());
    if (g_plant - g_est).abs() > 1e-12 * g_plant.abs().max(g_est.abs()) {
        return Err(Error::config(
            "estimate.gravity_acceleration",
            format!("the plant's gravity acceleration (robot.gravity_acceleration = {g_plant} m/s^2): the dynamic regressor Y_d carries it as a known constant, else V (26) is no Lyapunov function of the run"),
            format!("{g_est} m/s^2"),
        ));
    }
    let truth = plant.truth();
    let b = &tracker.bounds;
    for (i, name) in ["d (camera distance)", "l2", "l3"].iter().enumerate() {
        let v = truth.theta_z[i];
        if !(v >= b.min[i] && v <= b.max[i]) {
            return Err(Error::config(
                "theta_z_bounds",
                "a projection box that contains the true theta_z = [d, l2, l3] (the premise of (24))",
                format!("the true {name} = {v} outside [{}, {}]", b.min[i], b.max[i]),
            ));
        }
    }
    Ok(())
}

/// A closed-loop simulation: plant, controller, initial state, fixed step and length.
#[derive(Debug, Clone, PartialEq)]
pub struct Simulation {
    pub plant: Plant,
    pub tracker: AdaptiveTracker,
    pub x0: State,
    pub dt: f64,
    pub n_steps: usize,
    pub lyapunov: Lyapunov,
}

/// The recorded arrays, row-major, one row per recorded step.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Record {
    pub rows: usize,
    pub t: Vec<f64>,
    pub q: Vec<f64>,
    pub qd: Vec<f64>,
    pub x: Vec<f64>,
    pub xdot: Vec<f64>,
    pub x_d: Vec<f64>,
    pub xd_d: Vec<f64>,
    pub u: Vec<f64>,
    pub theta_d: Vec<f64>,
    pub theta_k: Vec<f64>,
    pub theta_z: Vec<f64>,
    pub z: Vec<f64>,
    pub z_hat: Vec<f64>,
    pub lyapunov: Vec<f64>,
}

impl Record {
    fn with_capacity(n: usize) -> Self {
        Record {
            rows: 0,
            t: Vec::with_capacity(n),
            q: Vec::with_capacity(3 * n),
            qd: Vec::with_capacity(3 * n),
            x: Vec::with_capacity(2 * n),
            xdot: Vec::with_capacity(2 * n),
            x_d: Vec::with_capacity(2 * n),
            xd_d: Vec::with_capacity(2 * n),
            u: Vec::with_capacity(3 * n),
            theta_d: Vec::with_capacity(N_THETA_D * n),
            theta_k: Vec::with_capacity(N_THETA_K * n),
            theta_z: Vec::with_capacity(N_THETA_Z * n),
            z: Vec::with_capacity(n),
            z_hat: Vec::with_capacity(n),
            lyapunov: Vec::with_capacity(n),
        }
    }

    fn push(&mut self, x: &State, st: &Stage, v: f64) {
        let m = &st.measurement;
        let c = &st.control;
        self.t.push(m.t);
        self.q.extend_from_slice(m.q.as_slice());
        self.qd.extend_from_slice(m.qd.as_slice());
        self.x.extend_from_slice(m.x.as_slice());
        self.xdot.extend_from_slice(m.xdot.as_slice());
        self.x_d.extend_from_slice(c.x_d.as_slice());
        self.xd_d.extend_from_slice((m.xdot - c.dxd).as_slice());
        self.u.extend_from_slice(c.u.as_slice());
        self.theta_d
            .extend_from_slice(x.fixed_rows::<N_THETA_D>(I_TD).as_slice());
        self.theta_k
            .extend_from_slice(x.fixed_rows::<N_THETA_K>(I_TK).as_slice());
        self.theta_z
            .extend_from_slice(x.fixed_rows::<N_THETA_Z>(I_TZ).as_slice());
        self.z.push(st.z);
        self.z_hat.push(c.z_hat);
        self.lyapunov.push(v);
        self.rows += 1;
    }
}

/// The result of a run: the record up to the last good step, and the divergence if any.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    pub record: Record,
    /// `Some(Error::Divergence { .. })` when the run stopped early.
    pub divergence: Option<Error>,
}

#[inline]
fn state_finite(x: &State) -> std::result::Result<(), Cause> {
    let blocks: [(usize, usize, &'static str); 5] = [
        (0, 3, "q"),
        (3, 6, "qd"),
        (I_TD, I_TK, "theta_d_hat"),
        (I_TK, I_TZ, "theta_k_hat"),
        (I_TZ, N_STATE, "theta_z_hat"),
    ];
    for (a, b, name) in blocks {
        if !x.as_slice()[a..b].iter().all(|v| v.is_finite()) {
            return Err(Cause::NonFiniteState(name));
        }
    }
    Ok(())
}

impl Simulation {
    /// Validates everything (each part on its own, and [`check_lyapunov_premises`]) and
    /// builds the simulation.
    pub fn new(
        plant: Plant,
        tracker: AdaptiveTracker,
        x0: State,
        dt: f64,
        duration: f64,
    ) -> Result<Self> {
        plant.validate()?;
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
        state_finite(&x0).map_err(|_| {
            Error::config(
                "q0, qd0 or estimate",
                "finite numbers",
                "a non-finite entry",
            )
        })?;
        check_lyapunov_premises(&plant, &tracker)?;
        let lyapunov = Lyapunov::new(&tracker, plant.truth());
        Ok(Simulation {
            plant,
            tracker,
            x0,
            dt,
            n_steps: steps as usize,
            lyapunov,
        })
    }

    /// The closed-loop vector field at (t, x): the plant reports (x, xdot), the controller
    /// returns u and the estimates' rates, the plant's dynamics give qdd.
    #[inline]
    pub fn stage(&self, t: f64, x: &State) -> std::result::Result<Stage, Cause> {
        self.stage_in(t, x, &mut self.work())
    }

    /// The controller's buffers for the `*_in` methods (a run keeps one).
    pub fn work(&self) -> PaperWorkspace {
        self.tracker.workspace()
    }

    /// [`Self::stage`] in the caller's controller buffers.
    #[inline]
    pub fn stage_in(
        &self,
        t: f64,
        x: &State,
        ws: &mut PaperWorkspace,
    ) -> std::result::Result<Stage, Cause> {
        let q = q_of(x);
        let qd = qd_of(x);
        // the joint trigonometry of the state, shared by plant and controller (it holds only
        // sines and cosines of q, no model parameter)
        let trig = JointTrig::new(&q);
        let obs = self.plant.observe_trig(t, &trig, &q, &qd);
        let est = estimates_of(x);
        let c = self
            .tracker
            .evaluate_in(&obs.measurement, &trig, &est, ws)?;
        let qdd = self.plant.acceleration_trig(&trig, &qd, &c.u)?;
        let derivative = state_from(&qd, &qdd, &c.rates);
        Ok(Stage {
            measurement: obs.measurement,
            z: obs.z,
            control: c,
            derivative,
            trig,
        })
    }

    /// The closed-loop vector field only (the later RK4 stages need nothing else).
    #[inline]
    pub fn derivative(&self, t: f64, x: &State) -> std::result::Result<State, Cause> {
        self.derivative_in(t, x, &mut self.work())
    }

    /// [`Self::derivative`] in the caller's controller buffers.
    #[inline]
    pub fn derivative_in(
        &self,
        t: f64,
        x: &State,
        ws: &mut PaperWorkspace,
    ) -> std::result::Result<State, Cause> {
        let q = q_of(x);
        let qd = qd_of(x);
        let trig = JointTrig::new(&q);
        let obs = self.plant.observe_trig(t, &trig, &q, &qd);
        let c = self
            .tracker
            .evaluate_in(&obs.measurement, &trig, &estimates_of(x), ws)?;
        let qdd = self.plant.acceleration_trig(&trig, &qd, &c.u)?;
        Ok(state_from(&qd, &qdd, &c.rates))
    }

    /// Completes one classical RK4 step from (t, x) given its first stage's derivative k1, then
    /// clips theta_z_hat into its bounds and checks the state. Allocation-free.
    #[inline]
    pub fn advance(&self, t: f64, x: &mut State, k1: &State) -> std::result::Result<(), Cause> {
        self.advance_in(t, x, k1, &mut self.work())
    }

    /// [`Self::advance`] in the caller's controller buffers.
    #[inline]
    pub fn advance_in(
        &self,
        t: f64,
        x: &mut State,
        k1: &State,
        ws: &mut PaperWorkspace,
    ) -> std::result::Result<(), Cause> {
        let h = self.dt;
        let k2 = self.derivative_in(t + 0.5 * h, &(*x + k1 * (0.5 * h)), ws)?;
        let k3 = self.derivative_in(t + 0.5 * h, &(*x + k2 * (0.5 * h)), ws)?;
        let k4 = self.derivative_in(t + h, &(*x + k3 * h), ws)?;
        *x += (k1 + (k2 + k3) * 2.0 + k4) * (h / 6.0);
        let mut tz = x.fixed_rows::<N_THETA_Z>(I_TZ).into_owned();
        self.tracker.bounds.clip(tz.as_mut_slice());
        x.fixed_rows_mut::<N_THETA_Z>(I_TZ).copy_from(&tz);
        state_finite(x)
    }

    /// One whole 1-step of the closed loop from (t, x): four stages and the update.
    /// Returns the first stage (the quantities at time t). Allocation-free.
    #[inline]
    pub fn step(&self, t: f64, x: &mut State) -> std::result::Result<Stage, Cause> {
        self.step_in(t, x, &mut self.work())
    }

    /// [`Self::step`] in the caller's controller buffers.
    #[inline]
    pub fn step_in(
        &self,
        t: f64,
        x: &mut State,
        ws: &mut PaperWorkspace,
    ) -> std::result::Result<Stage, Cause> {
        let s1 = self.stage_in(t, x, ws)?;
        self.advance_in(t, x, &s1.derivative, ws)?;
        Ok(s1)
    }

    /// Checks that recording every `every`-th step stays within [`MAX_STEPS`] rows.
    pub fn check_recording(&self, every: usize) -> Result<()> {
        if every == 0 {
            return Err(Error::config("record_every", "an integer >= 1", every));
        }
        let rows = self.n_steps / every;
        if rows > MAX_STEPS {
            return Err(Error::config(
                "duration",
                format!(
                    "at most {MAX_STEPS} recorded steps (duration / (dt record_every)), since every recorded step is a row of about 350 bytes in memory"
                ),
                format!("duration / (dt record_every) = {rows} steps"),
            ));
        }
        Ok(())
    }

    /// Runs the closed loop from x0 to n_steps dt, handing the quantities at every t_k = k dt
    /// (from the state at t_k) to `obs`. Returns the divergence, if any; its `t` is the start
    /// t_k of the integration step that failed (its first stage, a later RK4 stage or the
    /// updated state), the convention of every loop (also [`crate::multisim::MultiSim::run`]).
    pub fn run_observed<O: Observer>(&self, obs: &mut O) -> Option<Error> {
        let n = self.n_steps;
        let mut x = self.x0;
        let mut ws = self.work();
        for k in 0..=n {
            let t = k as f64 * self.dt;
            let st = match self.stage_in(t, &x, &mut ws) {
                Ok(s) => s,
                Err(c) => return Some(c.at(t)),
            };
            obs.observe(self, k, &x, &st);
            if k == n {
                break;
            }
            if let Err(c) = self.advance_in(t, &mut x, &st.derivative, &mut ws) {
                return Some(c.at(t));
            }
        }
        None
    }

    /// The Lyapunov function (26) at a state and its first stage.
    #[inline]
    pub fn lyapunov_at(&self, x: &State, st: &Stage) -> f64 {
        self.lyapunov.value(
            &self.plant.robot.inertia_trig(&st.trig),
            &estimates_of(x),
            &st.control,
        )
    }

    /// Runs the whole simulation, recording at every t_k = k dt from the state at t_k.
    pub fn run(&self) -> Outcome {
        self.run_recorded(1)
    }

    /// Runs the whole simulation, recording every `every`-th step (t_0, t_every, ...).
    pub fn run_recorded(&self, every: usize) -> Outcome {
        let every = every.max(1);
        let mut rec = Recorder {
            every,
            record: Record::with_capacity(self.n_steps / every + 1),
        };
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

/// Receives the quantities of every step of a run.
pub trait Observer {
    /// Step k, its state x (at t_k = k dt) and its first RK4 stage.
    fn observe(&mut self, sim: &Simulation, k: usize, x: &State, st: &Stage);
}

struct Recorder {
    every: usize,
    record: Record,
}

impl Observer for Recorder {
    #[inline]
    fn observe(&mut self, sim: &Simulation, k: usize, x: &State, st: &Stage) {
        if k % self.every == 0 {
            let v = sim.lyapunov_at(x, st);
            self.record.push(x, st, v);
        }
    }
}

/// Per-run figures without trajectories (image errors in px, torque in N m).
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    /// |x - x_d| at the last step reached.
    pub final_error: f64,
    /// Largest |x - x_d| over the run.
    pub peak_error: f64,
    /// Root mean square of |x - x_d| over the steps reached.
    pub rms_error: f64,
    /// Largest |x - x_d| from `tail_from` on (NaN if the run stopped before).
    pub tail_peak_error: f64,
    /// Largest |u_i| over the run.
    pub peak_torque: f64,
    /// Number of steps recorded (n_steps + 1 for a complete run).
    pub steps: usize,
    /// Time of the divergence (NaN if none).
    pub t_diverged: f64,
    /// Why the run diverged (None if it did not).
    pub cause: Option<String>,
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
            tail_from,
            sum_sq: 0.0,
        }
    }

    fn finish(mut self, div: Option<Error>) -> Self {
        if self.steps > 0 {
            self.rms_error = (self.sum_sq / self.steps as f64).sqrt();
        }
        if let Some(Error::Divergence { t, cause }) = div {
            self.t_diverged = t;
            self.cause = Some(cause);
        }
        self
    }

    /// Whether the run diverged.
    pub fn diverged(&self) -> bool {
        self.cause.is_some()
    }
}

impl Observer for Summary {
    #[inline]
    fn observe(&mut self, _sim: &Simulation, _k: usize, _x: &State, st: &Stage) {
        let e = st.control.dx.norm();
        self.final_error = e;
        self.peak_error = self.peak_error.max(e);
        self.sum_sq += e * e;
        if st.measurement.t >= self.tail_from - 1e-12 {
            self.tail_peak_error = if self.tail_peak_error.is_nan() {
                e
            } else {
                self.tail_peak_error.max(e)
            };
        }
        self.peak_torque = self.peak_torque.max(st.control.u.amax());
        self.steps += 1;
    }
}
