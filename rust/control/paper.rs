//! The paper's Section III tracker (3 joints, one point) on the one tracker
//! ([`crate::control::tracker::Tracker`]): its configuration in the paper's fixed sizes ([`Gains`],
//! [`DepthBounds`]), the fixed-size measurement and output types, and [`AdaptiveTracker`], the
//! tracker with the paper's arm ([`Arm3Model`]) and camera ([`PaperCamera`]): reference
//! velocity qd_r (13) and its exact derivative qdd_r (14), control law (20), adaptation laws
//! (21)–(23) with the projection (24).
//!
//! [`AdaptiveTracker::evaluate`] is a pure function of the measurements (t, q, qd, x, xdot)
//! and the controller's own estimates; it returns the torque and the estimates' rates. It knows
//! only the *structure* of the robot and camera (the regressors) and never the true parameters,
//! so it can drive any plant: our simulator, a physics engine or a real arm.
//! [`crate::control::standalone::TrackerState`] drives it at a fixed rate against an external
//! plant.

use nalgebra::{DMatrix, DVector, Matrix2, Matrix3, SMatrix, SVector, Vector2, Vector3};

use crate::algebra::error::{Cause, Error, Result};
use crate::algebra::trajectory::Trajectory;
use crate::control::tracker::{
    self, MultiEstimates, MultiMeasurement, PaperSizes, Redundancy, Tracker,
};
use crate::models::camera::paper::{
    PaperCamera, ThetaK, ThetaZ, DEPTH_REGRESSOR_RANGE, N_THETA_K, N_THETA_Z,
};
use crate::models::robot::arm3::{Arm3Model, JointTrig, ThetaD, N_THETA_D};

/// Control and adaptation gains in the paper's sizes. All matrices symmetric positive
/// definite, alpha > 0.
#[derive(Debug, Clone, PartialEq)]
pub struct Gains {
    /// K_p of (20), on pixel errors.
    pub kp: Matrix2<f64>,
    /// K_v of (20), on pixel velocity errors.
    pub kv: Matrix2<f64>,
    /// alpha of (9).
    pub alpha: f64,
    /// L_d of (21).
    pub l_d: SMatrix<f64, N_THETA_D, N_THETA_D>,
    /// L_k of (22).
    pub l_k: SMatrix<f64, N_THETA_K, N_THETA_K>,
    /// L_z of (23): diagonal, since the projection argument of (30)-(31) needs L_z to commute
    /// with Phi (a full matrix is a `ConfigError`, see
    /// [`crate::control::tracker::check_l_z_diagonal`]).
    pub l_z: Matrix3<f64>,
    /// Optional joint-space damping K_s (N m s/rad): the control law (20) gets `- K_s s`, which
    /// adds `-s' K_s s <= 0` to the Lyapunov derivative (31), so the proof still holds. Zero
    /// (the paper's law) or symmetric positive definite.
    pub k_s: Matrix3<f64>,
    /// The schedule of L_k and L_z (see [`tracker::Ramp`]).
    pub ramp: tracker::Ramp,
    /// The depth law's regressor velocity (see [`tracker::Gains::depth_desired`]).
    pub depth_desired: bool,
    /// The image measurement predicted from the encoders in the sampled-data loop (see
    /// [`tracker::Gains::predict_image`]).
    pub predict_image: bool,
    /// The composite adaptation's frame weight (see [`tracker::Gains::composite`]).
    pub composite: f64,
}

/// Checks that a square matrix is symmetric positive definite (see [`tracker::check_spd`]).
pub fn check_spd<const N: usize>(field: &str, m: &SMatrix<f64, N, N>) -> Result<()> {
    tracker::check_spd(field, &dyn_matrix(m), N)
}

fn dyn_matrix<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> DMatrix<f64> {
    DMatrix::from_column_slice(R, C, m.as_slice())
}

impl Gains {
    /// Checks every gain.
    pub fn validate(&self, prefix: &str) -> Result<()> {
        self.to_tracker()
            .validate(prefix, tracker::Sizes::dims(&tracker::PaperSizes))
    }

    /// The same gains as the one tracker holds them.
    pub fn to_tracker(&self) -> tracker::Gains {
        tracker::Gains {
            kp: dyn_matrix(&self.kp),
            kv: dyn_matrix(&self.kv),
            alpha: self.alpha,
            l_d: dyn_matrix(&self.l_d),
            l_k: dyn_matrix(&self.l_k),
            l_z: dyn_matrix(&self.l_z),
            k_s: dyn_matrix(&self.k_s),
            ramp: self.ramp,
            depth_desired: self.depth_desired,
            predict_image: self.predict_image,
            composite: self.composite,
        }
    }
}

/// The box `[theta_min, theta_max]` of the projection (24) for the paper's theta_z.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthBounds {
    pub min: ThetaZ,
    pub max: ThetaZ,
}

impl DepthBounds {
    /// Checks `min < max` and that every theta_z in the box gives `z_hat > 0` at every joint
    /// configuration. The check is an interval bound: each entry of Y_z(q) ranges over
    /// [`DEPTH_REGRESSOR_RANGE`] as q varies, so `min_{q, theta} Y_z(q) theta >=
    /// sum_i min(y_lo theta_min, y_lo theta_max, y_hi theta_min, y_hi theta_max)`, and the box is
    /// accepted when that lower bound is > 0. It is conservative (it treats the entries as
    /// independent), which errs on the safe side.
    pub fn validate(&self, field: &str) -> Result<()> {
        for i in 0..N_THETA_Z {
            let (lo, hi) = (self.min[i], self.max[i]);
            if !(lo.is_finite() && hi.is_finite()) {
                return Err(Error::config(
                    field,
                    "a pair (min, max) of 3 finite numbers each",
                    format!("element {i}: ({lo}, {hi})"),
                ));
            }
            if lo >= hi {
                return Err(Error::config(
                    field,
                    "min < max in every element",
                    format!("element {i}: min {lo} >= max {hi}"),
                ));
            }
        }
        let zmin = self.depth_lower_bound();
        if zmin <= 0.0 {
            return Err(Error::config(
                field,
                "bounds under which z_hat = Y_z(q) theta_z > 0 for every q (interval bound: d_min - max|l2| - max|l3| > 0)",
                format!("bounds allowing z_hat down to {zmin} m"),
            ));
        }
        Ok(())
    }

    /// A lower bound of z_hat over every q and every theta_z in the box (see [`Self::validate`]).
    pub fn depth_lower_bound(&self) -> f64 {
        (0..N_THETA_Z)
            .map(|i| {
                let (ylo, yhi) = DEPTH_REGRESSOR_RANGE[i];
                let (a, b) = (self.min[i], self.max[i]);
                (ylo * a).min(ylo * b).min(yhi * a).min(yhi * b)
            })
            .sum()
    }

    /// The same box as the one tracker holds it.
    pub fn to_tracker(&self) -> tracker::Bounds {
        tracker::Bounds {
            min: DVector::from_column_slice(self.min.as_slice()),
            max: DVector::from_column_slice(self.max.as_slice()),
        }
    }
}

/// What the controller measures at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    /// Time (s).
    pub t: f64,
    /// Joint angles (rad).
    pub q: Vector3<f64>,
    /// Joint velocities (rad/s).
    pub qd: Vector3<f64>,
    /// Image point (px).
    pub x: Vector2<f64>,
    /// Image velocity (px/s).
    pub xdot: Vector2<f64>,
}

impl Measurement {
    /// The same measurement as the shared tracker reads it.
    #[inline(always)]
    pub fn view(&self) -> MultiMeasurement<'_> {
        MultiMeasurement {
            t: self.t,
            q: self.q.as_slice(),
            qd: self.qd.as_slice(),
            x: self.x.as_slice(),
            xdot: self.xdot.as_slice(),
        }
    }
}

/// The controller's estimates (or their rates).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimates {
    pub theta_d: ThetaD,
    pub theta_k: ThetaK,
    pub theta_z: ThetaZ,
}

impl Estimates {
    /// The same estimates as the shared tracker reads them.
    #[inline(always)]
    pub fn view(&self) -> MultiEstimates<'_> {
        MultiEstimates {
            theta_d: self.theta_d.as_slice(),
            theta_k: self.theta_k.as_slice(),
            theta_z: self.theta_z.as_slice(),
        }
    }
}

/// Everything one evaluation of the controller produces.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlOutput {
    /// Joint torques u of (20) (N m).
    pub u: Vector3<f64>,
    /// Rates of the estimates: (21), (22), and (23) after the projection (24).
    pub rates: Estimates,
    /// Reference joint velocity qd_r of (13).
    pub qd_r: Vector3<f64>,
    /// Its exact time derivative qdd_r of (14).
    pub qdd_r: Vector3<f64>,
    /// Joint-space sliding vector s = qd - qd_r of (15).
    pub s: Vector3<f64>,
    /// Estimated depth z_hat = Y_z(q) theta_z_hat (m).
    pub z_hat: f64,
    /// Desired image point x_d (px).
    pub x_d: Vector2<f64>,
    /// Image error x - x_d (px).
    pub dx: Vector2<f64>,
    /// Image velocity error xdot - xd_d (px/s).
    pub dxd: Vector2<f64>,
}

/// The adaptive visual tracker of Section III: the one tracker with the paper's arm and camera
/// and the paper's fixed sizes (everything on the stack). Its gains, projection bounds, desired
/// path and the gravity acceleration its dynamic regressor assumes (a known constant, not a
/// plant parameter read from the plant) are validated at construction.
pub type AdaptiveTracker = Tracker<Arm3Model, PaperCamera, PaperSizes>;

/// Its buffers (on the stack).
pub type PaperWorkspace = tracker::Workspace<Arm3Model, PaperCamera, PaperSizes>;

impl AdaptiveTracker {
    /// A tracker with validated gains, bounds and path.
    pub fn new(
        gains: Gains,
        bounds: DepthBounds,
        trajectory: Trajectory,
        gravity: f64,
    ) -> Result<Self> {
        gains.validate("gains")?;
        bounds.validate("theta_z_bounds")?;
        if !gravity.is_finite() {
            return Err(Error::config(
                "estimate.gravity_acceleration",
                "a finite number (m/s^2)",
                gravity,
            ));
        }
        Tracker::build(
            Arm3Model { gravity },
            PaperCamera,
            gains.to_tracker(),
            bounds.to_tracker(),
            "theta_z_bounds",
            vec![trajectory],
            Redundancy::None,
            None,
            PaperSizes,
        )
    }

    /// The desired image path.
    pub fn trajectory(&self) -> &Trajectory {
        &self.trajectories[0]
    }

    /// The gravity acceleration of the controller's dynamic regressor.
    pub fn gravity(&self) -> f64 {
        self.robot.gravity
    }

    /// One evaluation of the control law (20) and the adaptation laws (21)–(24) from the
    /// measurements and the current estimates. Allocation-free.
    ///
    /// Fails (without allocating) when an input is not finite, when z_hat <= 0, or when
    /// `Jhat Jhat^T` loses rank (see [`RANK_TOLERANCE`](crate::algebra::pinv::RANK_TOLERANCE)).
    #[inline]
    pub fn evaluate(
        &self,
        m: &Measurement,
        est: &Estimates,
    ) -> std::result::Result<ControlOutput, Cause> {
        self.evaluate_trig(m, &JointTrig::new(&m.q), est)
    }

    /// [`Self::evaluate`] with the joint trigonometry of the measured angles supplied by the
    /// caller: `trig` must be `JointTrig::new(&m.q)` (a simulator computes it once per stage and
    /// shares it with the plant; it holds only sines and cosines of measured angles, no model
    /// parameter).
    #[inline(always)]
    pub fn evaluate_trig(
        &self,
        m: &Measurement,
        trig: &JointTrig,
        est: &Estimates,
    ) -> std::result::Result<ControlOutput, Cause> {
        self.evaluate_in(m, trig, est, &mut self.workspace())
    }

    /// [`Self::evaluate_trig`] in the caller's workspace (a loop keeps one, and saves setting
    /// up its buffers at every call).
    #[inline(always)]
    pub fn evaluate_in(
        &self,
        m: &Measurement,
        trig: &JointTrig,
        est: &Estimates,
        ws: &mut PaperWorkspace,
    ) -> std::result::Result<ControlOutput, Cause> {
        ws.robot.set(trig, &m.qd);
        self.run_shared(&m.view(), &est.view(), ws)?;
        let v3 = |s: &[f64]| Vector3::new(s[0], s[1], s[2]);
        let v2 = |s: &[f64]| Vector2::new(s[0], s[1]);
        Ok(ControlOutput {
            u: v3(ws.u()),
            rates: Estimates {
                theta_d: ThetaD::from_column_slice(ws.rate_d()),
                theta_k: ThetaK::from_column_slice(ws.rate_k()),
                theta_z: ThetaZ::from_column_slice(ws.rate_z()),
            },
            qd_r: v3(ws.qd_r()),
            qdd_r: v3(ws.qdd_r()),
            s: v3(ws.s()),
            z_hat: crate::control::tracker::CameraModel::z_hat(&self.camera, &ws.camera)[0],
            x_d: v2(ws.x_d()),
            dx: v2(ws.dx()),
            dxd: v2(ws.dxd()),
        })
    }
}

impl ControlOutput {
    /// `Err` naming the first output that is not finite (NaN or inf).
    pub fn check_finite(&self) -> std::result::Result<(), Cause> {
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        let checks: [(&'static str, bool); 11] = [
            ("the controller's torque u", finite(self.u.as_slice())),
            (
                "the controller's rate of theta_d",
                finite(self.rates.theta_d.as_slice()),
            ),
            (
                "the controller's rate of theta_k",
                finite(self.rates.theta_k.as_slice()),
            ),
            (
                "the controller's rate of theta_z",
                finite(self.rates.theta_z.as_slice()),
            ),
            ("the controller's qd_r", finite(self.qd_r.as_slice())),
            ("the controller's qdd_r", finite(self.qdd_r.as_slice())),
            ("the controller's s", finite(self.s.as_slice())),
            ("the controller's z_hat", self.z_hat.is_finite()),
            ("the controller's x_d", finite(self.x_d.as_slice())),
            ("the controller's dx", finite(self.dx.as_slice())),
            ("the controller's dxd", finite(self.dxd.as_slice())),
        ];
        match checks.iter().find(|(_, ok)| !ok) {
            Some((what, _)) => Err(Cause::NotFinite(what)),
            None => Ok(()),
        }
    }
}

/// Checks that estimates are finite and theta_z_hat lies within the bounds.
pub fn check_estimates(bounds: &tracker::Bounds, est: &Estimates) -> Result<()> {
    fn finite<const N: usize>(field: &str, v: &SVector<f64, N>) -> Result<()> {
        if let Some(i) = v.iter().position(|x| !x.is_finite()) {
            return Err(Error::config(
                field,
                format!("{N} finite numbers"),
                format!("element {i} = {}", v[i]),
            ));
        }
        Ok(())
    }
    finite("estimate.theta_d", &est.theta_d)?;
    finite("estimate.theta_k", &est.theta_k)?;
    finite("estimate.theta_z", &est.theta_z)?;
    // theta_z = [camera distance, l2, l3] of the estimate: name the field the user set
    const FIELDS: [&str; N_THETA_Z] = [
        "estimate.camera_distance",
        "estimate.link_lengths[1]",
        "estimate.link_lengths[2]",
    ];
    for (i, field) in FIELDS.iter().enumerate() {
        let v = est.theta_z[i];
        if v < bounds.min[i] || v > bounds.max[i] {
            return Err(Error::config(
                *field,
                format!(
                    "an initial estimate within theta_z_bounds[.][{i}] = [{}, {}] (theta_z = [camera_distance, l2, l3])",
                    bounds.min[i], bounds.max[i]
                ),
                format!("{v:e}"),
            ));
        }
    }
    Ok(())
}
