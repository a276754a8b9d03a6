//! Sampled-data closed loop: the controller runs at its own rate and holds its torque between
//! updates (zero-order hold), the sensors sample the plant (camera frames with latency and
//! noise, encoders), the actuators saturate, and the plant is integrated with RK4 at an integer
//! number of substeps per control period.
//!
//! Any [`Controller`] runs here: the paper's adaptive tracker (with or without its adaptation
//! laws) and the baselines of [`crate::baselines`].

use nalgebra::{Vector2, Vector3};

use crate::camera::{N_THETA_K, N_THETA_Z};
use crate::control::{Estimates, Measurement, TrackerState};
use crate::error::{Cause, Error, Result};
use crate::plant::Plant;
use crate::robot::arm3::N_THETA_D;
use crate::sensors::{Actuators, CameraModel, CameraState, EncoderModel, EncoderState, Rng};
use crate::sim::Lyapunov;

/// What a controller returns at a control instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Command {
    /// Torque command (N m), held until the next update.
    pub u: Vector3<f64>,
    /// Desired image point at this instant (px).
    pub x_d: Vector2<f64>,
    /// The controller's depth estimate (m), NaN if it has none.
    pub z_hat: f64,
    /// The controller's parameter estimates after this update, if it has any.
    pub estimates: Option<Estimates>,
    /// Joint-space sliding vector s (15), if the controller has one (for the Lyapunov function).
    pub s: Option<Vector3<f64>>,
}

/// A controller for a fixed-rate loop: measurements in, torque out; it advances its own state
/// (estimates, filters) over the period.
pub trait Controller {
    /// The torque command at a control instant; `period` is the time to the next update.
    fn update(&mut self, m: &Measurement, period: f64) -> std::result::Result<Command, Cause>;
}

/// Which adaptation laws of the paper's controller are on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Adaptation {
    /// (21), dynamics.
    pub dynamics: bool,
    /// (22), kinematics.
    pub kinematics: bool,
    /// (23)-(24), depth.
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

/// The paper's controller in a fixed-rate loop. At each update it evaluates (20)-(24) at the
/// measurement and its estimates, then advances the enabled estimates by one explicit Euler step
/// of the period (the measurement is held over the period, like the torque) and clips
/// theta_z_hat into its bounds.
#[derive(Debug, Clone, PartialEq)]
pub struct AdaptiveSampled {
    pub state: TrackerState,
    pub adaptation: Adaptation,
}

impl Controller for AdaptiveSampled {
    #[inline]
    fn update(&mut self, m: &Measurement, period: f64) -> std::result::Result<Command, Cause> {
        let a = self.adaptation;
        if a == Adaptation::ALL {
            // exactly the standalone controller (TrackerState::step, what AdaptiveController runs)
            let out = self.state.step(m, period)?;
            return Ok(Command {
                u: out.u,
                x_d: out.x_d,
                z_hat: out.z_hat,
                estimates: Some(self.state.estimates),
                s: Some(out.s),
            });
        }
        let out = self.state.evaluate(m)?;
        let e = &mut self.state.estimates;
        if a.dynamics {
            e.theta_d += out.rates.theta_d * period;
        }
        if a.kinematics {
            e.theta_k += out.rates.theta_k * period;
        }
        if a.depth {
            e.theta_z += out.rates.theta_z * period;
            self.state.tracker.bounds.clip(e.theta_z.as_mut_slice());
        }
        Ok(Command {
            u: out.u,
            x_d: out.x_d,
            z_hat: out.z_hat,
            estimates: Some(*e),
            s: Some(out.s),
        })
    }
}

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
    /// Checks the settings.
    pub fn validate(&self) -> Result<()> {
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
            c.validate()?;
        }
        if let EncoderModel::Real(e) = &self.encoders {
            e.validate()?;
        }
        self.actuators.validate()
    }
}

/// The arrays recorded at every control instant.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SampledRecord {
    pub rows: usize,
    pub t: Vec<f64>,
    pub q: Vec<f64>,
    pub qd: Vec<f64>,
    /// True image point and velocity.
    pub x: Vec<f64>,
    pub xdot: Vec<f64>,
    /// What the controller saw.
    pub x_meas: Vec<f64>,
    pub xdot_meas: Vec<f64>,
    pub q_meas: Vec<f64>,
    pub qd_meas: Vec<f64>,
    pub x_d: Vec<f64>,
    /// Applied (after the actuator limits) and commanded torques.
    pub u: Vec<f64>,
    pub u_cmd: Vec<f64>,
    pub theta_d: Vec<f64>,
    pub theta_k: Vec<f64>,
    pub theta_z: Vec<f64>,
    pub z: Vec<f64>,
    pub z_hat: Vec<f64>,
    pub lyapunov: Vec<f64>,
    /// Per joint: number of control periods in which the command was clipped.
    pub saturated: [usize; 3],
}

/// A sampled run's record and its divergence, if any.
#[derive(Debug, Clone, PartialEq)]
pub struct SampledOutcome {
    pub record: SampledRecord,
    pub divergence: Option<Error>,
}

/// The sampled-data simulation of a plant from an initial state.
#[derive(Debug, Clone, PartialEq)]
pub struct SampledSim {
    pub plant: Plant,
    pub sampling: Sampling,
    pub q0: Vector3<f64>,
    pub qd0: Vector3<f64>,
    /// Number of control periods.
    pub n_periods: usize,
    /// For the Lyapunov function (26) of the paper's controller (None for others).
    pub lyapunov: Option<Lyapunov>,
}

impl SampledSim {
    /// Validates and builds.
    pub fn new(
        plant: Plant,
        sampling: Sampling,
        q0: Vector3<f64>,
        qd0: Vector3<f64>,
        duration: f64,
        lyapunov: Option<Lyapunov>,
    ) -> Result<Self> {
        plant.validate()?;
        sampling.validate()?;
        if !(duration.is_finite() && duration > 0.0) {
            return Err(Error::config(
                "duration",
                "a finite length > 0 (s)",
                duration,
            ));
        }
        let n = (duration / sampling.period).round();
        if n < 1.0 {
            return Err(Error::config(
                "duration",
                "at least one control period",
                duration,
            ));
        }
        if n > crate::sim::MAX_STEPS as f64 {
            return Err(Error::config(
                "duration",
                format!(
                    "at most {} control periods (duration x control rate), each a recorded row",
                    crate::sim::MAX_STEPS
                ),
                format!("{n:.0} periods"),
            ));
        }
        Ok(SampledSim {
            plant,
            sampling,
            q0,
            qd0,
            n_periods: n as usize,
            lyapunov,
        })
    }

    #[inline]
    fn rk4(
        &self,
        q: &mut Vector3<f64>,
        qd: &mut Vector3<f64>,
        u: &Vector3<f64>,
        h: f64,
    ) -> std::result::Result<(), Cause> {
        let p = &self.plant;
        let a1 = p.acceleration(q, qd, u)?;
        let (q2, v2) = (*q + *qd * (0.5 * h), *qd + a1 * (0.5 * h));
        let a2 = p.acceleration(&q2, &v2, u)?;
        let (q3, v3) = (*q + v2 * (0.5 * h), *qd + a2 * (0.5 * h));
        let a3 = p.acceleration(&q3, &v3, u)?;
        let (q4, v4) = (*q + v3 * h, *qd + a3 * h);
        let a4 = p.acceleration(&q4, &v4, u)?;
        *q += (*qd + (v2 + v3) * 2.0 + v4) * (h / 6.0);
        *qd += (a1 + (a2 + a3) * 2.0 + a4) * (h / 6.0);
        if q.iter().chain(qd.iter()).all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err(Cause::NonFiniteState("q, qd"))
        }
    }

    /// Runs the loop with a controller.
    pub fn run<C: Controller>(&self, ctl: &mut C) -> SampledOutcome {
        let s = &self.sampling;
        let (period, m) = (s.period, s.substeps);
        let h = period / m as f64;
        let n = self.n_periods;
        let mut rec = SampledRecord::with_capacity(n + 1);
        let mut rng = Rng::new(s.seed);
        let (mut q, mut qd) = (self.q0, self.qd0);
        let mut cam = match &s.camera {
            CameraModel::Real(c) => match CameraState::new(c.clone()) {
                Ok(mut st) => {
                    st.prime(&self.plant.observe(0.0, &q, &qd).measurement.x, &mut rng);
                    Some(st)
                }
                Err(e) => {
                    return SampledOutcome {
                        record: rec,
                        divergence: Some(e),
                    }
                }
            },
            CameraModel::Ideal => None,
        };
        let mut enc = match &s.encoders {
            EncoderModel::Real(e) => match EncoderState::new(e.clone()) {
                Ok(st) => Some(st),
                Err(e) => {
                    return SampledOutcome {
                        record: rec,
                        divergence: Some(e),
                    }
                }
            },
            EncoderModel::Ideal => None,
        };
        let mut u_prev = Vector3::zeros();
        for j in 0..=n {
            let t = j as f64 * period;
            let obs = self.plant.observe(t, &q, &qd);
            let truth = obs.measurement;
            let mut meas = truth;
            if let Some(c) = cam.as_mut() {
                c.deliver(t);
                if let Some((x, xd)) = c.reading() {
                    meas.x = x;
                    meas.xdot = xd;
                }
            }
            if let Some(e) = enc.as_mut() {
                let (qm, qdm) = e.read(&q, period);
                meas.q = qm;
                meas.qd = qdm;
            }
            let cmd = match ctl.update(&meas, period) {
                Ok(c) => c,
                Err(c) => {
                    return SampledOutcome {
                        record: rec,
                        divergence: Some(c.at(t)),
                    }
                }
            };
            let first = j == 0;
            let (u, clipped) = s.actuators.apply(
                &cmd.u,
                if first { &cmd.u } else { &u_prev },
                if first { f64::INFINITY } else { period },
            );
            for (i, c) in clipped.iter().enumerate() {
                rec.saturated[i] += *c as usize;
            }
            let v = match (&self.lyapunov, cmd.estimates, cmd.s) {
                (Some(l), Some(est), Some(sv)) => l.value_parts(
                    &self.plant.robot.inertia(&q),
                    &est,
                    &sv,
                    &(truth.x - cmd.x_d),
                ),
                _ => f64::NAN,
            };
            rec.push(&truth, obs.z, &meas, &cmd, &u, v);
            if j == n {
                break;
            }
            for i in 0..m {
                let ts = t + i as f64 * h;
                if let Some(c) = cam.as_mut() {
                    while c.next_exposure() <= ts + 0.5 * h {
                        let x = self.plant.observe(ts, &q, &qd).measurement.x;
                        c.expose(&x, &mut rng);
                    }
                }
                if let Err(c) = self.rk4(&mut q, &mut qd, &u, h) {
                    return SampledOutcome {
                        record: rec,
                        divergence: Some(c.at(t)),
                    };
                }
            }
            u_prev = u;
        }
        SampledOutcome {
            record: rec,
            divergence: None,
        }
    }
}

impl SampledRecord {
    fn with_capacity(n: usize) -> Self {
        let v = |k: usize| Vec::with_capacity(k * n);
        SampledRecord {
            rows: 0,
            t: v(1),
            q: v(3),
            qd: v(3),
            x: v(2),
            xdot: v(2),
            x_meas: v(2),
            xdot_meas: v(2),
            q_meas: v(3),
            qd_meas: v(3),
            x_d: v(2),
            u: v(3),
            u_cmd: v(3),
            theta_d: v(N_THETA_D),
            theta_k: v(N_THETA_K),
            theta_z: v(N_THETA_Z),
            z: v(1),
            z_hat: v(1),
            lyapunov: v(1),
            saturated: [0; 3],
        }
    }

    fn push(
        &mut self,
        truth: &Measurement,
        z: f64,
        meas: &Measurement,
        cmd: &Command,
        u: &Vector3<f64>,
        v: f64,
    ) {
        self.t.push(truth.t);
        self.q.extend_from_slice(truth.q.as_slice());
        self.qd.extend_from_slice(truth.qd.as_slice());
        self.x.extend_from_slice(truth.x.as_slice());
        self.xdot.extend_from_slice(truth.xdot.as_slice());
        self.x_meas.extend_from_slice(meas.x.as_slice());
        self.xdot_meas.extend_from_slice(meas.xdot.as_slice());
        self.q_meas.extend_from_slice(meas.q.as_slice());
        self.qd_meas.extend_from_slice(meas.qd.as_slice());
        self.x_d.extend_from_slice(cmd.x_d.as_slice());
        self.u.extend_from_slice(u.as_slice());
        self.u_cmd.extend_from_slice(cmd.u.as_slice());
        match &cmd.estimates {
            Some(e) => {
                self.theta_d.extend_from_slice(e.theta_d.as_slice());
                self.theta_k.extend_from_slice(e.theta_k.as_slice());
                self.theta_z.extend_from_slice(e.theta_z.as_slice());
            }
            None => {
                self.theta_d
                    .extend(std::iter::repeat_n(f64::NAN, N_THETA_D));
                self.theta_k
                    .extend(std::iter::repeat_n(f64::NAN, N_THETA_K));
                self.theta_z
                    .extend(std::iter::repeat_n(f64::NAN, N_THETA_Z));
            }
        }
        self.z.push(z);
        self.z_hat.push(cmd.z_hat);
        self.lyapunov.push(v);
        self.rows += 1;
    }
}
