//! The simulated plant: the true arm and the true camera. The controller never sees this.

use nalgebra::Vector3;

use crate::camera::Camera;
use crate::control::{Estimates, Measurement};
use crate::error::{Cause, Result};
use crate::robot::arm3::JointTrig;
use crate::robot::Arm3;

/// True robot plus true camera.
#[derive(Debug, Clone, PartialEq)]
pub struct Plant {
    pub robot: Arm3,
    pub camera: Camera,
}

/// What the plant reports at one instant besides the measurement: the true depth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    pub measurement: Measurement,
    /// True depth z of the feature point (m).
    pub z: f64,
}

impl Plant {
    /// Checks both models.
    pub fn validate(&self) -> Result<()> {
        self.robot.validate("robot")?;
        self.camera.validate("camera")
    }

    /// The exact measurement at (t, q, qd): image point (2) + (camera) and its true velocity (5).
    #[inline]
    pub fn observe(&self, t: f64, q: &Vector3<f64>, qd: &Vector3<f64>) -> Observation {
        self.observe_trig(t, &JointTrig::new(q), q, qd)
    }

    /// [`Self::observe`] from the joint trigonometry of q (computed once per state and shared
    /// with [`Self::acceleration_trig`]).
    #[inline(always)]
    pub fn observe_trig(
        &self,
        t: f64,
        trig: &JointTrig,
        q: &Vector3<f64>,
        qd: &Vector3<f64>,
    ) -> Observation {
        let r = self.robot.tip_position(trig);
        let rdot = self.robot.tip_velocity(trig, qd);
        let (z, x, xdot) = self.camera.observe(&r, &rdot);
        Observation {
            measurement: Measurement {
                t,
                q: *q,
                qd: *qd,
                x,
                xdot,
            },
            z,
        }
    }

    /// Forward dynamics, eq. (1): `qdd = M(q)^-1 (u - C(q, qd) qd - g(q))`.
    #[inline]
    pub fn acceleration(
        &self,
        q: &Vector3<f64>,
        qd: &Vector3<f64>,
        u: &Vector3<f64>,
    ) -> std::result::Result<Vector3<f64>, Cause> {
        self.acceleration_trig(&JointTrig::new(q), qd, u)
    }

    /// [`Self::acceleration`] from the joint trigonometry of q: the closed-form bias torque
    /// `C(q, qd) qd + g(q)` and the block-diagonal solve of M(q) (see [`Arm3::forward_dynamics`]).
    #[inline(always)]
    pub fn acceleration_trig(
        &self,
        trig: &JointTrig,
        qd: &Vector3<f64>,
        u: &Vector3<f64>,
    ) -> std::result::Result<Vector3<f64>, Cause> {
        self.robot
            .forward_dynamics(trig, qd, u)
            .ok_or(Cause::InertiaNotPositive)
    }

    /// The true parameters (theta_d, theta_k, theta_z): what the estimates would converge to
    /// with persistent excitation. Only the simulator's Lyapunov function uses them.
    pub fn truth(&self) -> Estimates {
        let [_, l2, l3] = self.robot.link_lengths;
        Estimates {
            theta_d: self.robot.base_parameters(),
            theta_k: self.camera.theta_k(l2, l3),
            theta_z: self.camera.theta_z(l2, l3),
        }
    }
}

/// The plant side of a loop: the true robot and camera, whatever their kind. A loop integrates
/// the plant's state (q, qd) and reads the camera through this; it never hands the plant's
/// parameters to the controller.
pub trait PlantModel: Send + Sync {
    /// Buffers of the plant's own computations.
    type Ws: Clone + Send;
    /// Number of joints n and of feature points m.
    fn dof(&self) -> usize;
    fn n_points(&self) -> usize;
    /// Checks the plant.
    fn validate(&self) -> Result<()>;
    /// A workspace.
    fn workspace(&self) -> Self::Ws;
    /// The camera's exact view at (q, qd): true depths `z` (m), image points `x` and their
    /// velocities `xdot` (2m, `[u0, v0, u1, v1, ...]`).
    #[allow(clippy::too_many_arguments)]
    fn observe(
        &self,
        ws: &mut Self::Ws,
        q: &[f64],
        qd: &[f64],
        z: &mut [f64],
        x: &mut [f64],
        xdot: &mut [f64],
    );
    /// Forward dynamics (1): `qdd = M(q)^-1 (u - C(q, qd) qd - g(q) - friction)`.
    fn acceleration(
        &self,
        ws: &mut Self::Ws,
        q: &[f64],
        qd: &[f64],
        u: &[f64],
        qdd: &mut [f64],
    ) -> std::result::Result<(), Cause>;
    /// M(q), `n x n` column-major, into `out` (for the Lyapunov function).
    fn mass_matrix(&self, ws: &mut Self::Ws, q: &[f64], out: &mut [f64]);
}

#[inline(always)]
fn v3(v: &[f64]) -> Vector3<f64> {
    Vector3::new(v[0], v[1], v[2])
}

impl PlantModel for Plant {
    type Ws = ();
    fn dof(&self) -> usize {
        3
    }
    fn n_points(&self) -> usize {
        1
    }
    fn validate(&self) -> Result<()> {
        Plant::validate(self)
    }
    fn workspace(&self) {}
    #[inline]
    fn observe(
        &self,
        _ws: &mut (),
        q: &[f64],
        qd: &[f64],
        z: &mut [f64],
        x: &mut [f64],
        xdot: &mut [f64],
    ) {
        let o = Plant::observe(self, 0.0, &v3(q), &v3(qd));
        z[0] = o.z;
        x[..2].copy_from_slice(o.measurement.x.as_slice());
        xdot[..2].copy_from_slice(o.measurement.xdot.as_slice());
    }
    #[inline]
    fn acceleration(
        &self,
        _ws: &mut (),
        q: &[f64],
        qd: &[f64],
        u: &[f64],
        qdd: &mut [f64],
    ) -> std::result::Result<(), Cause> {
        let a = Plant::acceleration(self, &v3(q), &v3(qd), &v3(u))?;
        qdd[..3].copy_from_slice(a.as_slice());
        Ok(())
    }
    fn mass_matrix(&self, _ws: &mut (), q: &[f64], out: &mut [f64]) {
        out[..9].copy_from_slice(self.robot.inertia(&v3(q)).as_slice());
    }
}
