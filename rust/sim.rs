//! The closed loop: state vector, fixed-step RK4 with the controller evaluated at every stage,
//! divergence detection, the Lyapunov function (26) and the recorder.

use nalgebra::{Matrix2, Matrix3, SMatrix, SVector, Vector3};

use crate::camera::{N_THETA_K, N_THETA_Z};
use crate::control::{AdaptiveTracker, ControlOutput, Estimates, Measurement};
use crate::error::{Cause, Error, Result};
use crate::plant::Plant;
use crate::robot::arm3::N_THETA_D;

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
            l_d_inv: spd_inverse(&g.l_d),
            l_k_inv: spd_inverse(&g.l_k),
            l_z_inv: spd_inverse(&g.l_z),
            kp_alpha_kv: g.kp + g.kv * g.alpha,
        }
    }

    /// V of (26) at one instant.
    #[inline]
    pub fn value(&self, m_q: &Matrix3<f64>, est: &Estimates, out: &ControlOutput) -> f64 {
        let dd = self.truth.theta_d - est.theta_d;
        let dk = self.truth.theta_k - est.theta_k;
        let dz = self.truth.theta_z - est.theta_z;
        0.5 * (out.s.dot(&(m_q * out.s))
            + dd.dot(&(self.l_d_inv * dd))
            + dk.dot(&(self.l_k_inv * dk))
            + dz.dot(&(self.l_z_inv * dz))
            + out.dx.dot(&(self.kp_alpha_kv * out.dx)))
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

/// Largest number of recorded steps a run may have (duration / dt). 2e6 rows of the recorded
/// arrays take about 0.7 GB; longer studies should raise dt or split the run.
pub const MAX_STEPS: usize = 2_000_000;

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
    /// Validates everything and builds the simulation.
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
        if steps > MAX_STEPS as f64 {
            return Err(Error::config(
                "duration",
                format!("at most {MAX_STEPS} recorded steps (duration / dt), since every step is a row of about 350 bytes in memory"),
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
        let q = q_of(x);
        let qd = qd_of(x);
        let obs = self.plant.observe(t, &q, &qd);
        let est = estimates_of(x);
        let c = self.tracker.evaluate(&obs.measurement, &est)?;
        let qdd = self.plant.acceleration(&q, &qd, &c.u)?;
        let r = Estimates {
            theta_d: c.rates.theta_d,
            theta_k: c.rates.theta_k,
            theta_z: c.rates.theta_z,
        };
        let derivative = state_from(&qd, &qdd, &r);
        Ok(Stage {
            measurement: obs.measurement,
            z: obs.z,
            control: c,
            derivative,
        })
    }

    /// Completes one classical RK4 step from (t, x) given its first stage's derivative k1, then
    /// clips theta_z_hat into its bounds and checks the state. Allocation-free.
    #[inline]
    pub fn advance(&self, t: f64, x: &mut State, k1: &State) -> std::result::Result<(), Cause> {
        let h = self.dt;
        let k2 = self.stage(t + 0.5 * h, &(*x + k1 * (0.5 * h)))?.derivative;
        let k3 = self.stage(t + 0.5 * h, &(*x + k2 * (0.5 * h)))?.derivative;
        let k4 = self.stage(t + h, &(*x + k3 * h))?.derivative;
        *x += (k1 + (k2 + k3) * 2.0 + k4) * (h / 6.0);
        let mut tz = x.fixed_rows::<N_THETA_Z>(I_TZ).into_owned();
        self.tracker.bounds.clip(&mut tz);
        x.fixed_rows_mut::<N_THETA_Z>(I_TZ).copy_from(&tz);
        state_finite(x)
    }

    /// One whole 1-step of the closed loop from (t, x): four stages and the update.
    /// Returns the first stage (the quantities at time t). Allocation-free.
    #[inline]
    pub fn step(&self, t: f64, x: &mut State) -> std::result::Result<Stage, Cause> {
        let s1 = self.stage(t, x)?;
        self.advance(t, x, &s1.derivative)?;
        Ok(s1)
    }

    /// Runs the whole simulation, recording at every t_k = k dt from the state at t_k.
    pub fn run(&self) -> Outcome {
        let n = self.n_steps;
        let mut rec = Record::with_capacity(n + 1);
        let mut x = self.x0;
        for k in 0..=n {
            let t = k as f64 * self.dt;
            let st = match self.stage(t, &x) {
                Ok(s) => s,
                Err(c) => {
                    return Outcome {
                        record: rec,
                        divergence: Some(c.at(t)),
                    }
                }
            };
            let est = estimates_of(&x);
            let v = self.lyapunov.value(
                &self.plant.robot.inertia(&st.measurement.q),
                &est,
                &st.control,
            );
            rec.push(&x, &st, v);
            if k == n {
                break;
            }
            if let Err(c) = self.advance(t, &mut x, &st.derivative) {
                return Outcome {
                    record: rec,
                    divergence: Some(c.at(t)),
                };
            }
        }
        Outcome {
            record: rec,
            divergence: None,
        }
    }
}
