//! A complete scenario: plant, controller, initial state, step and length. The paper preset
//! is [`Scenario::paper`], exactly the spec `docs/paper-scenario.md`.

use nalgebra::{Matrix2, Matrix3, SMatrix, Vector2, Vector3};

use crate::algebra::error::Result;
use crate::algebra::trajectory::{Circle, Trajectory};
use crate::control::paper::{check_estimates, AdaptiveTracker, DepthBounds, Estimates, Gains};
use crate::control::standalone::TrackerState;
use crate::loops::sim::{state_from, Simulation};
use crate::models::camera::paper::{Camera, ThetaK, ThetaZ, N_THETA_K};
use crate::models::robot::arm3::{ThetaD, N_THETA_D};
use crate::models::robot::Arm3;
use crate::plants::plant::Plant;

/// Everything a run needs.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    pub robot: Arm3,
    pub camera: Camera,
    /// Initial estimates theta_d_hat(0), theta_k_hat(0), theta_z_hat(0).
    pub estimate: Estimates,
    /// Gravity acceleration assumed by the controller's dynamic regressor (m/s^2).
    pub estimate_gravity: f64,
    pub gains: Gains,
    pub theta_z_bounds: DepthBounds,
    pub trajectory: Trajectory,
    pub q0: Vector3<f64>,
    pub qd0: Vector3<f64>,
    pub dt: f64,
    pub duration: f64,
}

/// theta_k_hat = [alpha_x l2, alpha_x l3, alpha_y l2, alpha_y l3, l2, l3] from estimated
/// lengths and scale factors.
pub fn theta_k_from(l2: f64, l3: f64, alpha_x: f64, alpha_y: f64) -> ThetaK {
    ThetaK::from_column_slice(&[
        alpha_x * l2,
        alpha_x * l3,
        alpha_y * l2,
        alpha_y * l3,
        l2,
        l3,
    ])
}

impl Scenario {
    /// The paper's Section V scenario as fixed by the spec.
    pub fn paper() -> Self {
        let lh = 0.4;
        let mut l_k = SMatrix::<f64, N_THETA_K, N_THETA_K>::zeros();
        for (i, v) in [10.0, 10.0, 10.0, 10.0, 1e-5, 1e-5].into_iter().enumerate() {
            l_k[(i, i)] = v;
        }
        Scenario {
            robot: Arm3::paper(),
            camera: Camera {
                distance: 2.0,
                height: 0.5,
                alpha_x: 1000.0,
                alpha_y: 1000.0,
            },
            estimate: Estimates {
                theta_d: ThetaD::zeros(),
                theta_k: theta_k_from(lh, lh, 800.0, 800.0),
                theta_z: ThetaZ::new(1.5, lh, lh),
            },
            estimate_gravity: 9.81,
            gains: Gains {
                kp: Matrix2::identity() * 0.3,
                kv: Matrix2::identity() * 0.03,
                alpha: 0.1,
                l_d: SMatrix::<f64, N_THETA_D, N_THETA_D>::identity() * 10.0,
                l_k,
                l_z: Matrix3::from_diagonal(&Vector3::new(1e-2, 1e-3, 1e-3)),
                k_s: Matrix3::zeros(),
                ramp: crate::control::tracker::Ramp::NONE,
                depth_desired: false,
                predict_image: false,
                composite: 0.0,
            },
            theta_z_bounds: DepthBounds {
                min: ThetaZ::new(1.3, 0.25, 0.25),
                max: ThetaZ::new(3.0, 0.6, 0.6),
            },
            trajectory: Trajectory::Circle(Circle {
                center: Vector2::new(250.0, 250.0),
                radius: 30.0,
                omega: 1.0,
                phase: std::f64::consts::FRAC_PI_2,
                harmonics: crate::algebra::trajectory::Harmonics::NONE,
            }),
            q0: Vector3::new(0.3, -0.6, 0.6),
            qd0: Vector3::zeros(),
            dt: 1e-3,
            duration: 20.0,
        }
    }

    /// The validated tracker of this scenario (what an external plant would be driven with).
    pub fn tracker(&self) -> Result<AdaptiveTracker> {
        AdaptiveTracker::new(
            self.gains.clone(),
            self.theta_z_bounds.clone(),
            self.trajectory,
            self.estimate_gravity,
        )
    }

    /// The tracker with its initial estimates, for a fixed-rate loop.
    pub fn tracker_state(&self) -> Result<TrackerState> {
        TrackerState::new(self.tracker()?, self.estimate)
    }

    /// The validated closed-loop simulation.
    pub fn simulation(&self) -> Result<Simulation> {
        let tracker = self.tracker()?;
        check_estimates(&tracker.bounds, &self.estimate)?;
        let plant = Plant {
            robot: self.robot.clone(),
            camera: self.camera.clone(),
        };
        crate::loops::sim::check_vector("q0", &self.q0)?;
        crate::loops::sim::check_vector("qd0", &self.qd0)?;
        let x0 = state_from(&self.q0, &self.qd0, &self.estimate);
        Simulation::new(plant, tracker, x0, self.dt, self.duration)
    }
}
