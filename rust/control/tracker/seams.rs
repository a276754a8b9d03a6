//! The tracker's two seams: the robot side ([`RobotModel`]) and the camera side
//! ([`CameraModel`]).

use nalgebra::Vector3;

use super::settings::Bounds;
use crate::algebra::error::{Cause, Result};

/// The robot side of the tracker: the controller's nominal model of the arm.
pub trait RobotModel: Send + Sync {
    /// Per-evaluation buffers (joint kinematics shared with the camera side, the products).
    type Ws: Clone + Send + std::fmt::Debug;
    /// Number of joints n.
    fn dof(&self) -> usize;
    /// Number of dynamic parameters p (the length of theta_d).
    fn n_theta_d(&self) -> usize;
    /// A workspace.
    fn workspace(&self) -> Self::Ws;
    /// The joint kinematics at the measured (q, qd), for the camera side and the products.
    fn update(&self, ws: &mut Self::Ws, q: &[f64], qd: &[f64]);
    /// (19)/(39): `(Y_d(q, qd, v, a) theta_d, Y_d(q, qd, v, a)' s)` with `v = qd_r`,
    /// `a = qdd_r`, after [`Self::update`] at (q, qd).
    #[allow(clippy::too_many_arguments)]
    fn products<'w>(
        &self,
        ws: &'w mut Self::Ws,
        q: &[f64],
        qd: &[f64],
        v: &[f64],
        a: &[f64],
        theta_d: &[f64],
        s: &[f64],
    ) -> (&'w [f64], &'w [f64]);
    /// Finite position limits of joint i, if it has them (for [`Redundancy::JointLimits`](super::Redundancy::JointLimits)).
    fn joint_limits(&self, i: usize) -> Option<(f64, f64)>;
    /// `gain grad w(q)` of the manipulability `w = sqrt(det(J J'))` of the point `offset` on
    /// `link` into `out`; `Ok(false)` when the model cannot give it (the tracker refuses the
    /// objective at construction: see [`Self::has_point_jacobians`]).
    fn manipulability_gradient(
        &self,
        ws: &mut Self::Ws,
        q: &[f64],
        link: usize,
        offset: &Vector3<f64>,
        gain: f64,
        out: &mut [f64],
    ) -> std::result::Result<(), Cause>;
    /// Whether [`Self::manipulability_gradient`] is implemented.
    fn has_point_jacobians(&self) -> bool;
}

/// The camera side of the tracker: the parameterisation of Property 4 for m points.
pub trait CameraModel<R: RobotModel>: Send + Sync {
    /// Per-evaluation buffers.
    type Ws: Clone + Send + std::fmt::Debug;
    /// Number of feature points m.
    fn n_points(&self) -> usize;
    /// Lengths of theta_k and theta_z.
    fn n_theta_k(&self) -> usize;
    fn n_theta_z(&self) -> usize;
    /// Names of the theta_z entries (for messages).
    fn theta_z_name(&self, i: usize) -> String;
    /// A workspace.
    fn workspace(&self) -> Self::Ws;
    /// Any check of the projection box that this parameterisation can make without a state
    /// (the paper's camera: z_hat > 0 over the whole workspace); `field` names the bounds.
    fn check_bounds(&self, bounds: &Bounds, field: &str) -> Result<()>;
    /// After the robot side's update: the depth regressors (6)/(44) and z_hat_i at theta_z, and
    /// whatever the products below need. `x` is the measured image, `[u0, v0, u1, v1, ...]`.
    fn regressors(&self, rob: &R::Ws, qd: &[f64], x: &[f64], theta_z: &[f64], ws: &mut Self::Ws);
    /// The estimated depths z_hat_i (after [`Self::regressors`]).
    fn z_hat<'w>(&self, ws: &'w Self::Ws) -> &'w [f64];
    /// `out = Y_k(q, qd, x)' w` (22)/(42).
    fn y_k_tr_mul(&self, rob: &R::Ws, ws: &Self::Ws, x: &[f64], w: &[f64], out: &mut [f64]);
    /// `out = sum_i c_i Y_z,i'` (23)/(43), one `c_i` per point.
    fn y_z_tr_mul(&self, ws: &Self::Ws, c: &[f64], out: &mut [f64]);
    /// Jhat (8)/(34), its total time derivative along (qd, xdot, the estimates' rates), and
    /// z_hat_dot.
    #[allow(clippy::too_many_arguments)]
    fn jacobians(
        &self,
        rob: &R::Ws,
        x: &[f64],
        xdot: &[f64],
        theta_k: &[f64],
        theta_z: &[f64],
        rate_z: &[f64],
        rate_k: &[f64],
        ws: &mut Self::Ws,
    );
    /// Jhat and Jhat_dot (`2m x n`, column-major) and z_hat_dot (m), after [`Self::jacobians`].
    fn jhat<'w>(&self, ws: &'w Self::Ws) -> &'w [f64];
    fn jhat_dot<'w>(&self, ws: &'w Self::Ws) -> &'w [f64];
    fn z_hat_dot<'w>(&self, ws: &'w Self::Ws) -> &'w [f64];
}
