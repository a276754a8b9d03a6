//! The paper's closed loop (Section III, Section V): the one continuous-time loop
//! ([`crate::loops::continuous::Loop`]) with the paper's plant and tracker, and the paper's
//! fixed-size views of its state and of one evaluation (for tests and the fixed-size API).

use nalgebra::{DVector, Matrix3, SVector, Vector2, Vector3};

use crate::algebra::error::{Cause, Error, Result};
use crate::control::paper::{AdaptiveTracker, ControlOutput, Estimates, Measurement};
use crate::control::tracker::PaperSizes;
use crate::loops::continuous::Loop;
use crate::models::camera::paper::PaperCamera;
use crate::models::camera::paper::{N_THETA_K, N_THETA_Z};
use crate::models::robot::arm3::Arm3Model;
use crate::models::robot::arm3::{JointTrig, N_THETA_D};
use crate::plants::plant::Plant;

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

/// V (26) of the paper's loop: [`crate::loops::lyapunov::Lyapunov`] with the tracker's gains and
/// the plant's truth.
pub fn paper_lyapunov(
    tracker: &AdaptiveTracker,
    truth: Estimates,
) -> crate::loops::lyapunov::Lyapunov {
    crate::loops::lyapunov::Lyapunov::new(
        &tracker.gains,
        truth.theta_d.as_slice(),
        truth.theta_k.as_slice(),
        truth.theta_z.as_slice(),
    )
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

pub use crate::loops::continuous::{Outcome, Record, Summary, MAX_STEPS, MAX_TOTAL_STEPS};

/// The paper's closed-loop simulation: the one loop with the paper's plant and tracker.
pub type Simulation = Loop<Plant, Arm3Model, PaperCamera, PaperSizes>;

/// What V (26) needs of the paper's plant and controller together to be non-increasing along
/// a run (30)–(31), each a `ConfigError` naming the field (any loop that reports V of this
/// pair checks it: [`Simulation::new`] and the sampled-data bindings):
/// - the controller's gravity acceleration equals the plant's (`estimate.gravity_acceleration`,
///   relative 1e-12): Y_d carries it as a known constant in the columns of theta_d 7 and 8, so
///   with another value no theta_d makes `Y_d theta_d` the plant's torque (gravity is never an
///   adapted quantity);
/// - the true theta_z = [d, l2, l3] lies in the projection box (`theta_z_bounds`), the premise
///   of (24): the left-over term of (30) is <= 0 only then.
///
/// The third premise, L_z diagonal, is a property of the controller alone, checked when it is
/// built ([`crate::control::tracker::check_l_z_diagonal`]).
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

/// Its buffers.
pub type Work = crate::loops::continuous::Work<Plant, Arm3Model, PaperCamera, PaperSizes>;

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
    ///
    /// Besides each part on its own, what V (26) needs of plant and controller together to be
    /// non-increasing along the run (30)–(31), each a `ConfigError` naming the field:
    /// - the controller's gravity acceleration equals the plant's (`estimate.gravity_acceleration`,
    ///   relative 1e-12): Y_d carries it as a known constant, not an adapted parameter;
    /// - the true theta_z = [d, l2, l3] lies in the projection box (`theta_z_bounds`), the
    ///   premise of (24);
    /// - L_z diagonal ([`crate::control::tracker::check_l_z_diagonal`], at the tracker's
    ///   construction).
    pub fn new(
        plant: Plant,
        tracker: AdaptiveTracker,
        x0: State,
        dt: f64,
        duration: f64,
    ) -> Result<Self> {
        plant.validate()?;
        state_finite(&x0).map_err(|_| {
            Error::config(
                "q0, qd0 or estimate",
                "finite numbers",
                "a non-finite entry",
            )
        })?;
        check_lyapunov_premises(&plant, &tracker)?;
        let truth = plant.truth();
        let lyapunov = paper_lyapunov(&tracker, truth);
        Loop::assemble(
            plant,
            tracker,
            DVector::from_column_slice(x0.as_slice()),
            dt,
            duration,
            lyapunov,
        )
    }

    /// The initial state.
    pub fn state0(&self) -> State {
        State::from_column_slice(self.x0.as_slice())
    }

    /// The closed-loop vector field at (t, x) with everything one evaluation computes: the
    /// plant reports (x, xdot), the controller returns u and the estimates' rates, the plant's
    /// dynamics give qdd.
    #[inline]
    pub fn stage(&self, t: f64, x: &State) -> std::result::Result<Stage, Cause> {
        self.stage_in(t, x, &mut self.work())
    }

    /// [`Self::stage`] in the caller's buffers.
    #[inline]
    pub fn stage_in(&self, t: f64, x: &State, ws: &mut Work) -> std::result::Result<Stage, Cause> {
        self.first_stage(t, x.as_slice(), ws)?;
        let v3 = |s: &[f64]| Vector3::new(s[0], s[1], s[2]);
        let v2 = |s: &[f64]| Vector2::new(s[0], s[1]);
        let c = &ws.ctl;
        let control = ControlOutput {
            u: v3(c.u()),
            rates: Estimates {
                theta_d: SVector::from_column_slice(c.rate_d()),
                theta_k: SVector::from_column_slice(c.rate_k()),
                theta_z: SVector::from_column_slice(c.rate_z()),
            },
            qd_r: v3(c.qd_r()),
            qdd_r: v3(c.qdd_r()),
            s: v3(c.s()),
            z_hat: crate::control::tracker::CameraModel::z_hat(&self.tracker.camera, &c.camera)[0],
            x_d: v2(c.x_d()),
            dx: v2(c.dx()),
            dxd: v2(c.dxd()),
        };
        Ok(Stage {
            measurement: Measurement {
                t,
                q: q_of(x),
                qd: qd_of(x),
                x: v2(&ws.x),
                xdot: v2(&ws.xdot),
            },
            z: ws.z[0],
            control,
            derivative: State::from_column_slice(self.stage_derivative(ws)),
            trig: ws.plant.trig,
        })
    }

    /// The closed-loop vector field only.
    #[inline]
    pub fn derivative(&self, t: f64, x: &State) -> std::result::Result<State, Cause> {
        self.derivative_in(t, x, &mut self.work())
    }

    /// [`Self::derivative`] in the caller's buffers.
    #[inline]
    pub fn derivative_in(
        &self,
        t: f64,
        x: &State,
        ws: &mut Work,
    ) -> std::result::Result<State, Cause> {
        let mut out = State::zeros();
        self.field(t, x.as_slice(), ws, out.as_mut_slice())?;
        Ok(out)
    }

    /// Completes one classical RK4 step from (t, x) given its first stage's derivative k1, then
    /// clips theta_z_hat into its bounds and checks the state.
    #[inline]
    pub fn advance(&self, t: f64, x: &mut State, k1: &State) -> std::result::Result<(), Cause> {
        self.advance_in(t, x, k1, &mut self.work())
    }

    /// [`Self::advance`] in the caller's buffers. Allocation-free.
    #[inline]
    pub fn advance_in(
        &self,
        t: f64,
        x: &mut State,
        k1: &State,
        ws: &mut Work,
    ) -> std::result::Result<(), Cause> {
        ws.k[0].copy_from_slice(k1.as_slice());
        self.advance_rk4(t, x.as_mut_slice(), ws)
    }

    /// One whole step of the closed loop from (t, x): four stages and the update. Returns the
    /// first stage (the quantities at time t).
    #[inline]
    pub fn step(&self, t: f64, x: &mut State) -> std::result::Result<Stage, Cause> {
        self.step_in(t, x, &mut self.work())
    }

    /// [`Self::step`] in the caller's buffers. Allocation-free.
    #[inline]
    pub fn step_in(
        &self,
        t: f64,
        x: &mut State,
        ws: &mut Work,
    ) -> std::result::Result<Stage, Cause> {
        let s1 = self.stage_in(t, x, ws)?;
        self.advance_rk4(t, x.as_mut_slice(), ws)?;
        Ok(s1)
    }

    /// V (26) at a state and its first stage.
    #[inline]
    pub fn lyapunov_at(&self, x: &State, st: &Stage) -> f64 {
        self.lyapunov_value(
            st.measurement.t,
            &self.plant.robot.inertia_trig(&st.trig),
            &estimates_of(x),
            &st.control,
        )
    }

    /// V (26) from M(q), the estimates and one evaluation's s and image error.
    #[inline]
    pub fn lyapunov_value(
        &self,
        t: f64,
        m_q: &Matrix3<f64>,
        est: &Estimates,
        out: &ControlOutput,
    ) -> f64 {
        let e = crate::control::tracker::MultiEstimates {
            theta_d: est.theta_d.as_slice(),
            theta_k: est.theta_k.as_slice(),
            theta_z: est.theta_z.as_slice(),
        };
        self.lyapunov
            .value(t, m_q.as_slice(), out.s.as_slice(), &e, out.dx.as_slice())
    }

    /// Runs the whole simulation, recording at every t_k = k dt from the state at t_k.
    pub fn run(&self) -> Outcome {
        self.run_recorded(1)
    }
}
