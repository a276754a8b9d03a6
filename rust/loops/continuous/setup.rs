//! What a run is made of: the loop (plant, tracker, step, initial state) and the buffers it
//! runs in.

use nalgebra::DVector;

use crate::algebra::isa::Isa;
use crate::control::tracker::{CameraModel, RobotModel, Sizes};
use crate::control::tracker::{Tracker, Workspace};
use crate::loops::lyapunov::Lyapunov;
use crate::plants::plant::Coupled;

use super::record::Layout;

/// A closed-loop simulation: plant, controller, initial state, fixed step and length.
pub struct Loop<P, R, C, S>
where
    P: Coupled<R>,
    R: RobotModel,
    C: CameraModel<R>,
    S: Sizes,
{
    pub plant: P,
    pub tracker: Tracker<R, C, S>,
    pub x0: DVector<f64>,
    pub dt: f64,
    pub n_steps: usize,
    pub layout: Layout,
    /// V (26)/(46) from the plant's truth (simulation only).
    pub lyapunov: Lyapunov,
    pub(super) isa: Isa,
}

impl<P, R, C, S> Clone for Loop<P, R, C, S>
where
    P: Coupled<R> + Clone,
    R: RobotModel + Clone,
    C: CameraModel<R> + Clone,
    S: Sizes,
{
    fn clone(&self) -> Self {
        Loop {
            plant: self.plant.clone(),
            tracker: self.tracker.clone(),
            x0: self.x0.clone(),
            dt: self.dt,
            n_steps: self.n_steps,
            layout: self.layout,
            lyapunov: self.lyapunov.clone(),
            isa: self.isa,
        }
    }
}

impl<P, R, C, S> std::fmt::Debug for Loop<P, R, C, S>
where
    P: Coupled<R> + std::fmt::Debug,
    R: RobotModel + std::fmt::Debug,
    C: CameraModel<R> + std::fmt::Debug,
    S: Sizes,
{
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Loop")
            .field("plant", &self.plant)
            .field("tracker", &self.tracker)
            .field("dt", &self.dt)
            .field("n_steps", &self.n_steps)
            .finish()
    }
}

/// All buffers of a run (allocated once): the controller's and the plant's, what the camera
/// reported at the last evaluation, the RK4 stages.
#[derive(Debug, Clone)]
pub struct Work<P, R, C, S>
where
    P: Coupled<R>,
    R: RobotModel,
    C: CameraModel<R>,
    S: Sizes,
{
    pub ctl: Workspace<R, C, S>,
    pub plant: P::Ws,
    /// True depths, image points and velocities at the last evaluation.
    pub z: Vec<f64>,
    pub x: Vec<f64>,
    pub xdot: Vec<f64>,
    /// The RK4 stages (the first: the vector field at the step's start).
    pub k: [Vec<f64>; 4],
    pub(super) tmp: Vec<f64>,
    pub(super) mq: Vec<f64>,
}
