//! The simulated plant: the true arm and the true camera. The controller never sees this.

use nalgebra::Vector3;

use crate::algebra::error::{Cause, Result};
use crate::control::paper::{Estimates, Measurement};
use crate::models::camera::paper::Camera;
use crate::models::robot::arm3::JointTrig;
use crate::models::robot::Arm3;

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
        self.robot.forward_dynamics(trig, qd, u).ok_or_else(|| {
            // M(q) of a validated arm is positive definite for every finite q: a failure at a
            // non-finite state or torque is theirs
            let t = [
                trig.s1, trig.c1, trig.s2, trig.c2, trig.s3, trig.c3, trig.s23,
            ];
            if !(t.iter().chain(qd.iter()).all(|v| v.is_finite())) {
                Cause::NonFiniteState("q, qd")
            } else if qd.iter().any(|v| v.abs() > 1e100) {
                Cause::NotFinite("the plant's dynamics at the blown-up joint velocities qd")
            } else if !u.iter().all(|v| v.is_finite()) {
                Cause::NotFinite("the torque u")
            } else {
                Cause::InertiaNotPositive
            }
        })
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

/// A plant coupled with the controller's robot side in the simulator: what the plant computed
/// at the measured q that depends on q alone (joint trigonometry, link poses of the same joint
/// geometry) may be handed to the controller, which would compute the same bits. This changes
/// no result, only the work done.
pub trait Coupled<R: crate::control::tracker::RobotModel>: PlantModel {
    /// When a run's buffers are made: lets the controller's buffers share what they can with
    /// the plant's for the whole run.
    fn adopt(&self, _pws: &Self::Ws, _rws: &mut R::Ws) {}
    /// After [`PlantModel::observe`] at (q, qd): prepares the controller's robot side; `true`
    /// when it is then up to date at (q, qd) (its own update is skipped).
    fn share(&self, pws: &mut Self::Ws, rws: &mut R::Ws, q: &[f64], qd: &[f64]) -> bool;
    /// [`PlantModel::acceleration`] at the (q, qd) of the last observation (it may reuse it).
    #[inline(always)]
    fn acceleration_observed(
        &self,
        pws: &mut Self::Ws,
        q: &[f64],
        qd: &[f64],
        u: &[f64],
        qdd: &mut [f64],
    ) -> std::result::Result<(), Cause> {
        self.acceleration(pws, q, qd, u, qdd)
    }
}

#[inline(always)]
fn v3(v: &[f64]) -> Vector3<f64> {
    Vector3::new(v[0], v[1], v[2])
}

/// The paper plant's buffers: the joint trigonometry of the last observed q.
#[derive(Debug, Clone, Copy)]
pub struct PaperPlantWs {
    pub trig: JointTrig,
    /// The q of `trig`.
    q: [f64; 3],
}

impl PaperPlantWs {
    /// The trigonometry of q: the stored one when q is the last observed q (bit for bit).
    #[inline(always)]
    fn trig_of(&mut self, q: &[f64]) -> JointTrig {
        let same = (0..3).all(|i| self.q[i].to_bits() == q[i].to_bits());
        if !same {
            self.q.copy_from_slice(&q[..3]);
            self.trig = JointTrig::new(&v3(q));
        }
        self.trig
    }
}

impl PlantModel for Plant {
    type Ws = PaperPlantWs;
    fn dof(&self) -> usize {
        3
    }
    fn n_points(&self) -> usize {
        1
    }
    fn validate(&self) -> Result<()> {
        Plant::validate(self)
    }
    fn workspace(&self) -> PaperPlantWs {
        PaperPlantWs {
            trig: JointTrig::new(&Vector3::zeros()),
            q: [0.0; 3],
        }
    }
    #[inline(always)]
    fn observe(
        &self,
        ws: &mut PaperPlantWs,
        q: &[f64],
        qd: &[f64],
        z: &mut [f64],
        x: &mut [f64],
        xdot: &mut [f64],
    ) {
        let trig = ws.trig_of(q);
        let (q, qd) = (v3(q), v3(qd));
        let o = self.observe_trig(0.0, &trig, &q, &qd);
        z[0] = o.z;
        x[..2].copy_from_slice(o.measurement.x.as_slice());
        xdot[..2].copy_from_slice(o.measurement.xdot.as_slice());
    }
    #[inline]
    fn acceleration(
        &self,
        _ws: &mut PaperPlantWs,
        q: &[f64],
        qd: &[f64],
        u: &[f64],
        qdd: &mut [f64],
    ) -> std::result::Result<(), Cause> {
        let a = Plant::acceleration(self, &v3(q), &v3(qd), &v3(u))?;
        qdd[..3].copy_from_slice(a.as_slice());
        Ok(())
    }
    fn mass_matrix(&self, ws: &mut PaperPlantWs, q: &[f64], out: &mut [f64]) {
        let trig = ws.trig_of(q);
        out[..9].copy_from_slice(self.robot.inertia_trig(&trig).as_slice());
    }
}

/// The paper's plant hands the controller the joint trigonometry of the measured q (sines and
/// cosines of measured angles only, no model parameter).
impl Coupled<crate::models::robot::arm3::Arm3Model> for Plant {
    #[inline(always)]
    fn share(
        &self,
        pws: &mut PaperPlantWs,
        rws: &mut crate::models::robot::arm3::Arm3Ws,
        _q: &[f64],
        qd: &[f64],
    ) -> bool {
        rws.set(&pws.trig, &v3(qd));
        true
    }
    #[inline(always)]
    fn acceleration_observed(
        &self,
        pws: &mut PaperPlantWs,
        _q: &[f64],
        qd: &[f64],
        u: &[f64],
        qdd: &mut [f64],
    ) -> std::result::Result<(), Cause> {
        let a = self.acceleration_trig(&pws.trig, &v3(qd), &v3(u))?;
        qdd[..3].copy_from_slice(a.as_slice());
        Ok(())
    }
}

/// The plant as the sampled loop drives it: the seam of an external plant (a physics engine,
/// a real arm's driver). It reports its state, gives the camera's exact view of the feature
/// points and M(q) (for V (26)/(46)), and advances by a step under the held torque. avservo's
/// own plant is integrated by RK4 ([`Rk4Plant`](crate::loops::sampled::Rk4Plant)); the Python
/// bindings drive a Python object (the MuJoCo plant of `avservo.mujoco_plant`). The loop, its
/// sensors, actuators and record are the same for every plant.
pub trait SteppedPlant {
    /// The joint angles and velocities now (n each).
    fn q(&self) -> &[f64];
    fn qd(&self) -> &[f64];
    /// The exact view now: true depths `z` (m), image points `x` and velocities `xdot` (2m).
    fn observe(
        &mut self,
        z: &mut [f64],
        x: &mut [f64],
        xdot: &mut [f64],
    ) -> std::result::Result<(), Cause>;
    /// M(q) now, `n x n` column-major, into `out`.
    fn mass_matrix(&mut self, out: &mut [f64]) -> std::result::Result<(), Cause>;
    /// Advances the plant by `h` (s) under the torque `u` (N m, n).
    fn step(&mut self, u: &[f64], h: f64) -> std::result::Result<(), Cause>;
}
