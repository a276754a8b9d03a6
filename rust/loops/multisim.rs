//! The closed loop of Section IV on a generic chain: the true plant (chain dynamics, camera,
//! feature points), the [`MultiTracker`], fixed-step RK4 with the controller evaluated at every
//! stage, divergence detection, the recorder and the Lyapunov function (46).

use nalgebra::{DVector, Vector3};

use crate::algebra::error::{Cause, Error, Result};
use crate::control::multi::{
    ChainModel, DynParams, MultiEstimates, MultiMeasurement, MultiTracker,
};
use crate::control::tracker::DynSizes;
pub use crate::loops::continuous::Layout;
use crate::loops::continuous::{Loop, Record, MAX_TOTAL_STEPS};
use crate::loops::lyapunov::Lyapunov;
use crate::models::camera::vision::VisionModel;
use crate::models::robot::chain::Kinematics;
use crate::plants::chain::ChainPlant;

/// The recorded arrays of a chain run (the one loop's record).
pub type MultiRecord = Record;

/// A closed-loop run on a generic chain: the one loop with a [`ChainPlant`] and the
/// [`MultiTracker`].
pub type MultiSim = Loop<ChainPlant, ChainModel, VisionModel, DynSizes>;

/// All buffers of a run (allocated once).
pub type SimWork = crate::loops::continuous::Work<ChainPlant, ChainModel, VisionModel, DynSizes>;

impl MultiSim {
    /// Validates and builds a run. `theta_d0`, `theta_k0`, `theta_z0` are the initial estimates.
    ///
    /// Besides each part on its own, what V (46) needs of plant and controller together to be
    /// non-increasing along the run (49)–(50), each a `ConfigError` naming the field:
    /// - the nominal chain's gravity equals the plant's (`estimate.robot.gravity_acceleration`,
    ///   relative 1e-12 of its size): Y_d carries it as a known constant, so with another value
    ///   no theta_d makes `Y_d theta_d` the plant's torque (gravity is never an adapted
    ///   quantity; with (0, 0, -5) against -9.81 V rises by 1e-2 in one step of `paper-chain`);
    /// - the true theta_z lies in the projection box (`bounds`), the premise of (24);
    /// - every z_hat_i > 0 over the whole box at q0, and the controller defined at q0;
    /// - L_z diagonal ([`crate::control::tracker::check_l_z_diagonal`], at the tracker's
    ///   construction).
    ///
    /// The rest of the nominal model (joint structure, points' links, every camera or offset
    /// quantity not declared uncertain) is compared with the plant by
    /// [`crate::runs::chain_scenario::ChainScenario::build`].
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        plant: ChainPlant,
        tracker: MultiTracker,
        q0: &[f64],
        qd0: &[f64],
        theta_d0: &[f64],
        theta_k0: &[f64],
        theta_z0: &[f64],
        dt: f64,
        duration: f64,
    ) -> Result<Self> {
        plant.validate()?;
        let n = plant.chain.dof();
        if tracker.chain().dof() != n {
            return Err(Error::config(
                "estimate.robot",
                format!("a {n}-joint chain like the plant"),
                tracker.chain().dof(),
            ));
        }
        if tracker.camera.n_points() != plant.points.len() {
            return Err(Error::config(
                "estimate.points",
                format!("{} points like the plant", plant.points.len()),
                tracker.camera.n_points(),
            ));
        }
        let (g_plant, g_est) = (plant.chain.gravity, tracker.chain().gravity);
        if (g_plant - g_est).amax() > 1e-12 * g_plant.amax().max(g_est.amax()) {
            let v = |g: &Vector3<f64>| format!("[{}, {}, {}]", g[0], g[1], g[2]);
            return Err(Error::config(
                "estimate.robot.gravity_acceleration",
                format!(
                    "the plant's gravity (robot.gravity_acceleration = {} m/s^2): the dynamic regressor Y_d carries it as a known constant, else V (46) is no Lyapunov function of the run",
                    v(&g_plant)
                ),
                format!("{} m/s^2", v(&g_est)),
            ));
        }
        let layout = Layout {
            n,
            nd: tracker.n_theta_d(),
            nk: tracker.camera.n_theta_k(),
            nz: tracker.camera.n_theta_z(),
        };
        for (field, v, len) in [
            ("q0", q0, n),
            ("qd0", qd0, n),
            ("estimate.theta_d", theta_d0, layout.nd),
            ("estimate.theta_k", theta_k0, layout.nk),
            ("estimate.theta_z", theta_z0, layout.nz),
        ] {
            if v.len() != len {
                return Err(Error::config(
                    field,
                    format!("{len} numbers"),
                    format!("{} numbers", v.len()),
                ));
            }
            if v.iter().any(|x| !x.is_finite()) {
                return Err(Error::config(field, "finite numbers", "a non-finite entry"));
            }
        }
        if !(dt.is_finite() && dt > 0.0) {
            return Err(Error::config("dt", "a finite step > 0 (s)", dt));
        }
        if !(duration.is_finite() && duration >= dt) {
            return Err(Error::config(
                "duration",
                format!("a finite length >= dt = {dt} s"),
                duration,
            ));
        }
        let steps = (duration / dt).round();
        if steps > MAX_TOTAL_STEPS as f64 {
            return Err(Error::config(
                "duration",
                format!("at most {MAX_TOTAL_STEPS} steps"),
                steps,
            ));
        }
        for (i, th) in theta_z0.iter().enumerate() {
            let (lo, hi) = (tracker.bounds.min[i], tracker.bounds.max[i]);
            if !(*th >= lo && *th <= hi) {
                // the initial estimate comes from the scenario's estimate (or
                // estimate.initial); the bounds (relative, absolute, min, max) refused it
                return Err(Error::config(
                    "bounds",
                    "projection bounds that contain the initial depth estimates (bounds.min, bounds.max, or estimate.initial)",
                    format!(
                        "{} = {th} outside [{lo}, {hi}]",
                        tracker.camera.theta_z_names()[i]
                    ),
                ));
            }
        }
        let mut x0 = DVector::zeros(layout.len());
        x0.rows_mut(0, n).copy_from_slice(q0);
        x0.rows_mut(n, n).copy_from_slice(qd0);
        x0.rows_mut(layout.td().start, layout.nd)
            .copy_from_slice(theta_d0);
        x0.rows_mut(layout.tk().start, layout.nk)
            .copy_from_slice(theta_k0);
        x0.rows_mut(layout.tz().start, layout.nz)
            .copy_from_slice(theta_z0);
        // z_hat > 0 over the whole box at q0 (the linear function's minimum over a box)
        {
            let mut kin = Kinematics::new(tracker.chain());
            kin.update(q0);
            let mut ev = tracker.camera.workspace();
            let mut pw = plant.workspace();
            plant.observe(q0, qd0, &mut pw);
            for (i, z) in pw.z.iter().enumerate() {
                if z.is_nan() || *z <= 0.0 {
                    return Err(Error::config(
                        format!("points[{i}]"),
                        "a point in front of the camera at q0 (depth > 0)",
                        format!("depth {z:.4} m"),
                    ));
                }
            }
            tracker
                .camera
                .regressors(&kin, qd0, pw.x.as_slice(), theta_z0, &mut ev);
            for i in 0..plant.points.len() {
                let mut zmin = ev.y_z0[i];
                for p in 0..layout.nz {
                    let y = ev.y_z[(i, p)];
                    zmin += (y * tracker.bounds.min[p]).min(y * tracker.bounds.max[p]);
                }
                if zmin <= 0.0 {
                    return Err(Error::config(
                        "bounds",
                        "theta_z bounds under which every z_hat_i > 0 (checked at q0 over the whole box)",
                        format!("z_hat of point {i} can reach {zmin:.4} m at q0"),
                    ));
                }
            }
        }
        // the controller must be defined at the start: full-rank Jhat, positive depths
        {
            let mut ctl = tracker.workspace();
            let mut pw = plant.workspace();
            plant.observe(q0, qd0, &mut pw);
            let meas = MultiMeasurement {
                t: 0.0,
                q: q0,
                qd: qd0,
                x: pw.x.as_slice(),
                xdot: pw.xdot.as_slice(),
            };
            let est = MultiEstimates {
                theta_d: theta_d0,
                theta_k: theta_k0,
                theta_z: theta_z0,
            };
            match tracker.evaluate(&meas, &est, &mut ctl) {
                Ok(()) => {}
                Err(Cause::JacobianRankLost(r)) => {
                    return Err(Error::config(
                        "points",
                        "points whose stacked 2m x n Jhat has full row rank at q0 (distinct points, a non-singular pose)",
                        format!("Jhat Jhat' singular at q0 (relative pivot {r:.2e})"),
                    ))
                }
                Err(c) => {
                    // name the field the cause points at
                    let field = match c {
                        Cause::DepthNotPositive(_) => "estimate",
                        Cause::NullSpaceCallback => "redundancy.psi",
                        Cause::NonFiniteInput("the null-space term psi") => "redundancy",
                        Cause::NotFinite(_) => "gains",
                        _ => "q0",
                    };
                    return Err(Error::config(
                        field,
                        "a controller defined at q0 with the initial estimates (t = 0): finite gains and outputs, z_hat > 0",
                        c.describe(),
                    ));
                }
            }
        }
        // the truth (simulation only, for V)
        let (tz, tk) = tracker
            .camera
            .values(&plant.chain, &plant.camera, &plant.points);
        for (i, v) in tz.iter().enumerate() {
            let (lo, hi) = (tracker.bounds.min[i], tracker.bounds.max[i]);
            if !(*v >= lo && *v <= hi) {
                return Err(Error::config(
                    "bounds",
                    "a projection box that contains the true theta_z (the premise of (24))",
                    format!(
                        "the true {} = {v:.6} outside [{lo}, {hi}]",
                        tracker.camera.theta_z_names()[i]
                    ),
                ));
            }
        }
        let theta_std = DVector::from_vec(plant.chain.parameters());
        let td = match &tracker.robot.dyn_params {
            DynParams::Standard => theta_std,
            DynParams::Base(b) => b.project(theta_std.as_slice()),
        };
        let lyap = Lyapunov::new(&tracker.gains, td.as_slice(), tk.as_slice(), tz.as_slice());
        let _ = steps;
        Loop::assemble(plant, tracker, x0, dt, duration, lyap)
    }

    /// The true (theta_d, theta_k, theta_z) in the controller's parameterisation.
    pub fn truth(&self) -> (DVector<f64>, DVector<f64>, DVector<f64>) {
        let (d, k, z) = self.lyapunov.truth();
        (
            DVector::from_column_slice(d),
            DVector::from_column_slice(k),
            DVector::from_column_slice(z),
        )
    }

    /// The Lyapunov function (46) of this run.
    pub fn lyapunov_function(&self) -> &Lyapunov {
        &self.lyapunov
    }

    /// The closed-loop vector field at `(t, x)` into `ws.k[which]` (the controller's outputs and
    /// the camera's view stay in `ws`). Allocation-free.
    pub fn derivative(
        &self,
        t: f64,
        x: &DVector<f64>,
        ws: &mut SimWork,
        which: usize,
    ) -> std::result::Result<(), Cause> {
        let mut k = std::mem::take(&mut ws.k[which]);
        let r = self.field(t, x.as_slice(), ws, &mut k);
        ws.k[which] = k;
        r
    }

    /// One RK4 step from `(t, x)`, assuming `ws.k[0]` already holds the derivative at `(t, x)`;
    /// clips theta_z into its bounds afterwards. Allocation-free.
    pub fn advance(
        &self,
        t: f64,
        x: &mut DVector<f64>,
        ws: &mut SimWork,
    ) -> std::result::Result<(), Cause> {
        self.advance_rk4(t, x.as_mut_slice(), ws)
    }

    /// The Lyapunov function (46) at time `t` and state `x`, after `derivative(t, x, ws, _)`.
    pub fn lyapunov(&self, t: f64, x: &DVector<f64>, ws: &mut SimWork) -> f64 {
        self.lyapunov_of(t, x.as_slice(), ws)
    }

    /// Runs the loop, recording every `every`-th step (and the last). On divergence the record
    /// holds every row up to the failure and the error says when (the start of the failed
    /// step) and why.
    pub fn run(&self, every: usize) -> (MultiRecord, Option<Error>) {
        let o = self.run_recorded(every);
        (o.record, o.divergence)
    }
}
