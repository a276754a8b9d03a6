//! The one adaptive visual tracker: reference velocity (13)/(36) with the null-space term psi,
//! its exact derivative (14), control law (20)/(40), adaptation laws (21)–(23)/(41)–(43) with
//! the projection (24), and the optional joint damping `-K_s s`. Written once, generic over two
//! seams:
//!
//! - the **robot side** ([`RobotModel`]): the controller's nominal kinematic structure and the
//!   Slotine–Li products `Y_d(q, qd, qd_r, qdd_r) theta_d` and `Y_d' s` of (19)/(39). The
//!   paper's arm with its 10 hand-derived parameters ([`crate::models::robot::arm3::Arm3Model`]) is
//!   one implementation, a [`crate::models::robot::chain::SerialChain`]
//!   ([`crate::control::multi::ChainModel`]) another;
//! - the **camera side** ([`CameraModel`]): the depth and kinematic regressors Y_z, Y_k of
//!   Property 4 / (44), the approximate Jacobian Jhat (8)/(34) and their rates. The paper's
//!   camera with its 6 theta_k and 3 theta_z ([`crate::models::camera::paper::PaperCamera`]) is
//!   one, the automatic [`crate::models::camera::vision::VisionModel`] of m points the other.
//!
//! A third parameter, [`Sizes`], says whether the buffers of one evaluation have sizes known at
//! compile time (the paper's case, [`PaperSizes`]: everything on the stack, loops unrolled) or
//! at run time ([`DynSizes`]); the algorithm and the order of its arithmetic are the same.
//!
//! [`Tracker::run`] is a function of the measurements and the controller's own estimates; the
//! tracker holds only the controller's *nominal* models and never sees the plant.
//!
//! With `b = Z_hat xdot_r - Jhat psi`, `A = Jhat Jhat'` and `lambda = A^-1 b`, (36) is
//! `qd_r = Jhat' lambda + psi` (for one point, (13): `Z_hat = z_hat I`), so its total time
//! derivative (14) is `qdd_r = Jhat_dot' lambda + Jhat' A^-1 (b_dot - A_dot lambda) + psi_dot`
//! with `A_dot = Jhat_dot Jhat' + Jhat Jhat_dot'` and
//! `b_dot = Z_hat_dot xdot_r + Z_hat xddot_r - Jhat_dot psi - Jhat psi_dot`; Jhat_dot and
//! Z_hat_dot include the estimates' rates (22)–(23)/(42)–(43), which do not depend on qdd_r.

use std::sync::Arc;

use crate::algebra::trajectory::Trajectory;

mod build;
mod eval;
mod frames;
mod kernels;
mod seams;
mod settings;
mod sizes;
#[cfg(test)]
mod tests;
mod workspace;

pub(crate) use kernels::all_finite;
pub use seams::{CameraModel, RobotModel};
pub use settings::{check_l_z_diagonal, check_spd, Bounds, Gains, NullSpaceFn, Ramp, Redundancy};
pub use sizes::{buffer_len, DynSizes, PaperSizes, Sizes};
pub use workspace::Workspace;

/// The controller's inputs at one instant.
#[derive(Debug, Clone, Copy)]
pub struct MultiMeasurement<'a> {
    pub t: f64,
    pub q: &'a [f64],
    pub qd: &'a [f64],
    /// Image points and velocities, `[u0, v0, u1, v1, ...]` (px, px/s).
    pub x: &'a [f64],
    pub xdot: &'a [f64],
}

/// The estimates (or their rates).
#[derive(Debug, Clone, Copy)]
pub struct MultiEstimates<'a> {
    pub theta_d: &'a [f64],
    pub theta_k: &'a [f64],
    pub theta_z: &'a [f64],
}

/// The tracker (immutable; evaluation state lives in [`Workspace`]).
pub struct Tracker<R: RobotModel, C: CameraModel<R>, S: Sizes> {
    /// The controller's nominal robot model.
    pub robot: R,
    /// The controller's camera parameterisation.
    pub camera: C,
    pub gains: Gains,
    pub bounds: Bounds,
    /// The box theta_d_hat is kept in (the projection (24) applied to theta_d, its rate zeroed
    /// where it sits on a bound and pushes out), or None: unbounded, the paper's (21)/(41). Set
    /// through [`Tracker::with_theta_d_bounds`].
    pub bounds_d: Option<Bounds>,
    /// One desired path per feature point.
    pub trajectories: Vec<Trajectory>,
    pub redundancy: Redundancy,
    pub custom: Option<Arc<dyn NullSpaceFn>>,
    /// The null-space speed limit v (rad/s) of `saturate_null_space`; infinite (the default
    /// of [`Tracker::build`]): none. Set through [`Tracker::with_max_null_speed`].
    max_null_speed: f64,
    sizes: S,
    /// Whether L_d, L_k, L_z are diagonal (then their products cost one multiply per entry).
    diagonal: [bool; 3],
    /// Their diagonals, contiguous (so that the products vectorise).
    diag: [Vec<f64>; 3],
}

impl<R, C, S> Clone for Tracker<R, C, S>
where
    R: RobotModel + Clone,
    C: CameraModel<R> + Clone,
    S: Sizes,
{
    fn clone(&self) -> Self {
        Tracker {
            robot: self.robot.clone(),
            camera: self.camera.clone(),
            gains: self.gains.clone(),
            bounds: self.bounds.clone(),
            bounds_d: self.bounds_d.clone(),
            trajectories: self.trajectories.clone(),
            redundancy: self.redundancy.clone(),
            custom: self.custom.clone(),
            max_null_speed: self.max_null_speed,
            sizes: self.sizes,
            diagonal: self.diagonal,
            diag: self.diag.clone(),
        }
    }
}

/// Equal models and settings, and the same callback object (if any).
impl<R, C, S> PartialEq for Tracker<R, C, S>
where
    R: RobotModel + PartialEq,
    C: CameraModel<R> + PartialEq,
    S: Sizes,
{
    fn eq(&self, other: &Self) -> bool {
        let same_custom = match (&self.custom, &other.custom) {
            (None, None) => true,
            (Some(a), Some(b)) => Arc::ptr_eq(a, b),
            _ => false,
        };
        self.robot == other.robot
            && self.camera == other.camera
            && self.gains == other.gains
            && self.bounds == other.bounds
            && self.bounds_d == other.bounds_d
            && self.trajectories == other.trajectories
            && self.redundancy == other.redundancy
            && self.max_null_speed == other.max_null_speed
            && same_custom
    }
}

impl<R, C, S> std::fmt::Debug for Tracker<R, C, S>
where
    R: RobotModel + std::fmt::Debug,
    C: CameraModel<R> + std::fmt::Debug,
    S: Sizes,
{
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Tracker")
            .field("robot", &self.robot)
            .field("camera", &self.camera)
            .field("gains", &self.gains)
            .field("bounds", &self.bounds)
            .field("bounds_d", &self.bounds_d)
            .field("trajectories", &self.trajectories)
            .field("redundancy", &self.redundancy)
            .field("custom", &self.custom.is_some())
            .field("max_null_speed", &self.max_null_speed)
            .finish()
    }
}
