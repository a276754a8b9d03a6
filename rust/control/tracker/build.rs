//! Building a tracker: the checks of its settings and models, its sizes and workspace.

use std::sync::Arc;

use nalgebra::DMatrix;

use super::kernels::is_diagonal;
use super::seams::{CameraModel, RobotModel};
use super::settings::{check_l_z_diagonal, Bounds, Gains, NullSpaceFn, Redundancy};
use super::sizes::{DynSizes, Sizes};
use super::workspace::Workspace;
use super::Tracker;
use crate::algebra::error::{Error, Result};
use crate::algebra::trajectory::{Trajectory, TrigMemo};

impl<R: RobotModel, C: CameraModel<R>, S: Sizes> Tracker<R, C, S> {
    /// A validated tracker. Field names in errors: `gains.*`, `bounds_field`, `trajectory[i]`,
    /// `redundancy.*`, `points`.
    #[allow(clippy::too_many_arguments)]
    pub fn build(
        robot: R,
        camera: C,
        gains: Gains,
        bounds: Bounds,
        bounds_field: &str,
        trajectories: Vec<Trajectory>,
        redundancy: Redundancy,
        custom: Option<Arc<dyn NullSpaceFn>>,
        sizes: S,
    ) -> Result<Self> {
        let n = robot.dof();
        let m = camera.n_points();
        let dims = DynSizes {
            n,
            m,
            p: robot.n_theta_d(),
            nk: camera.n_theta_k(),
            nz: camera.n_theta_z(),
        };
        if sizes.dims() != dims {
            return Err(Error::config(
                "points",
                format!("the sizes of the models ({dims})"),
                sizes.dims(),
            ));
        }
        if 2 * m > n {
            return Err(Error::config(
                "points",
                format!("2m <= n: at most {} feature points for a {n}-joint arm (the pseudoinverse of (36) needs a full-row-rank 2m x n Jhat)", n / 2),
                format!("{m} points"),
            ));
        }
        if trajectories.len() != m {
            let field = if m == 1 { "trajectory" } else { "trajectories" };
            return Err(Error::config(
                field,
                format!("one desired path per feature point ({m})"),
                trajectories.len(),
            ));
        }
        for (i, t) in trajectories.iter().enumerate() {
            if m == 1 {
                t.validate("trajectory")?;
            } else {
                t.validate(&format!("trajectory[{i}]"))?;
            }
        }
        gains.validate("gains", dims)?;
        check_l_z_diagonal("gains.l_z", &gains.l_z)?;
        bounds.validate(bounds_field, dims.nz, &|i| camera.theta_z_name(i))?;
        camera.check_bounds(&bounds, bounds_field)?;
        let gain_ok = |gain: &f64| -> Result<()> {
            if !(gain.is_finite() && *gain >= 0.0) {
                return Err(Error::config(
                    "redundancy.gain",
                    "a finite number >= 0",
                    gain,
                ));
            }
            Ok(())
        };
        match &redundancy {
            Redundancy::None => {}
            Redundancy::RestPosture { gain, q_rest } => {
                gain_ok(gain)?;
                if q_rest.len() != n || q_rest.iter().any(|v| !v.is_finite()) {
                    return Err(Error::config(
                        "redundancy.q_rest",
                        format!("{n} finite joint angles"),
                        q_rest.len(),
                    ));
                }
            }
            Redundancy::JointLimits { gain } => {
                gain_ok(gain)?;
                if (0..n).all(|i| robot.joint_limits(i).is_none()) {
                    return Err(Error::config(
                        "redundancy",
                        "an objective the controller's robot model supports (joint_limits needs finite joint limits)",
                        "joint_limits on a model without joint limits",
                    ));
                }
            }
            Redundancy::Manipulability { gain, link, offset } => {
                gain_ok(gain)?;
                if !robot.has_point_jacobians() {
                    return Err(Error::config(
                        "redundancy",
                        "an objective the controller's robot model supports (manipulability needs a serial chain)",
                        "manipulability",
                    ));
                }
                if *link >= n || offset.iter().any(|v| !v.is_finite()) {
                    return Err(Error::config(
                        "redundancy.link",
                        format!("a link in 0..{n} and a finite offset"),
                        link,
                    ));
                }
            }
        }
        let diagonal = [
            is_diagonal(&gains.l_d),
            is_diagonal(&gains.l_k),
            is_diagonal(&gains.l_z),
        ];
        let diag = [
            gains.l_d.diagonal().as_slice().to_vec(),
            gains.l_k.diagonal().as_slice().to_vec(),
            gains.l_z.diagonal().as_slice().to_vec(),
        ];
        Ok(Tracker {
            robot,
            camera,
            gains,
            bounds,
            trajectories,
            redundancy,
            custom,
            bounds_d: None,
            max_null_speed: f64::INFINITY,
            sizes,
            diagonal,
            diag,
        })
    }

    /// The tracker with theta_d_hat kept in the box `[min, max]` (`field` names it in errors):
    /// the projection (24) on (21)/(41), which never moves the estimate away from a truth inside
    /// the box in the metric of `L_d^-1`, so the Lyapunov function (26)/(46) keeps its
    /// derivative (the parameter drift that measurement noise drives along the unexcited
    /// directions stops at the box). Needs a diagonal `L_d` (the projection is componentwise)
    /// and a box around the initial estimate, checked by the caller.
    #[allow(clippy::neg_cmp_op_on_partial_ord)] // `!(min <= max)` is also true for NaN, on purpose
    pub fn with_theta_d_bounds(mut self, b: Bounds, field: &str) -> Result<Self> {
        let nd = self.robot.n_theta_d();
        if b.min.len() != nd || b.max.len() != nd {
            return Err(Error::config(
                field,
                format!("a box of {nd} dynamic parameters"),
                b.min.len(),
            ));
        }
        if let Some(i) = (0..nd).find(|&i| !(b.min[i] <= b.max[i])) {
            return Err(Error::config(
                field,
                format!("min <= max for every parameter (theta_d[{i}])"),
                format!("[{}, {}]", b.min[i], b.max[i]),
            ));
        }
        if !self.diagonal[0] {
            return Err(Error::config(
                "gains.l_d",
                format!("a diagonal L_d with {field} (the projection keeps each parameter in its interval)"),
                "a non-diagonal L_d",
            ));
        }
        self.bounds_d = Some(b);
        Ok(self)
    }

    /// The tracker with the null-space speed limited to `v` rad/s (`saturate_null_space`);
    /// `f64::INFINITY` removes the limit. A finite `v` must be > 0 (field `redundancy.max_speed`).
    pub fn with_max_null_speed(mut self, v: f64) -> Result<Self> {
        if v.is_nan() || v <= 0.0 {
            return Err(Error::config(
                "redundancy.max_speed",
                "a number > 0 (rad/s) or None (no limit)",
                v,
            ));
        }
        self.max_null_speed = v;
        Ok(self)
    }

    /// The null-space speed limit (rad/s; infinite: none).
    pub fn max_null_speed(&self) -> f64 {
        self.max_null_speed
    }

    #[inline(always)]
    pub(super) fn diag_of(&self, i: usize) -> Option<&[f64]> {
        self.diagonal[i].then_some(self.diag[i].as_slice())
    }

    /// n joints, m points, p = n_theta_d, n_k, n_z.
    #[inline(always)]
    pub fn dims(&self) -> DynSizes {
        self.sizes.dims()
    }

    /// Number of dynamic parameters.
    pub fn n_theta_d(&self) -> usize {
        self.dims().p
    }

    /// A workspace for [`Self::run`].
    pub fn workspace(&self) -> Workspace<R, C, S> {
        let n = self.dims().n;
        let k = if self.has_objective() { n } else { 0 };
        Workspace {
            robot: self.robot.workspace(),
            camera: self.camera.workspace(),
            psi_jac: DMatrix::zeros(k, k),
            buf: self.sizes.buffer(),
            sizes: self.sizes,
            composite_gain: Vec::new(),
            path_trig: TrigMemo::default(),
        }
    }
}
