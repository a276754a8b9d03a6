//! Helpers of the sampled-loop tests: a controller that holds one torque, the loop's settings
//! with ideal sensors, and the paper's controller on a chain preset with its plant.

use avservo::control::sampled::{Adaptation, AdaptiveSampled, Command, Controller};
use avservo::control::tracker::MultiMeasurement;
use avservo::loops::lyapunov::Lyapunov;
use avservo::loops::multisim::MultiSim;
use avservo::loops::sampled::Sampling;
use avservo::loops::sensors::{Actuators, CameraModel, EncoderModel};
use avservo::plants::chain::ChainPlant;
use avservo::runs::chain_scenario::ChainScenario;

/// A controller that holds one torque whatever it measures (the plant then moves under gravity
/// and that torque), so that two loops on the same plant grid integrate the same trajectory.
pub struct Hold(pub Vec<f64>);

impl Controller for Hold {
    fn n_estimates(&self) -> (usize, usize, usize) {
        (0, 0, 0)
    }
    fn update(
        &mut self,
        m: &MultiMeasurement,
        _period: f64,
        cmd: &mut Command,
    ) -> Result<(), avservo::algebra::error::Cause> {
        cmd.u.copy_from_slice(&self.0);
        cmd.x_d.copy_from_slice(m.x);
        Ok(())
    }
}

/// The loop's settings: control period, plant substeps, a camera; ideal encoders, no limits.
pub fn sampling(period: f64, substeps: usize, camera: CameraModel) -> Sampling {
    Sampling {
        period,
        substeps,
        camera,
        encoders: EncoderModel::Ideal,
        actuators: Actuators::unlimited(),
        seed: 0,
    }
}

/// Ideal sensors at `rate` Hz with `substeps` plant steps a period.
pub fn ideal(rate: f64, substeps: usize) -> Sampling {
    sampling(1.0 / rate, substeps, CameraModel::Ideal)
}

/// The paper's controller on a chain scenario, its plant, initial state and V (46).
pub struct ChainLoop<C> {
    pub plant: ChainPlant,
    pub controller: C,
    pub q0: Vec<f64>,
    pub qd0: Vec<f64>,
    pub lyapunov: Lyapunov,
}

pub fn chain_loop(cs: &ChainScenario) -> ChainLoop<impl Controller> {
    let (msim, init) = cs.build(None).unwrap();
    let n = msim.layout.n;
    let x0 = msim.x0.as_slice().to_vec();
    let lyapunov = msim.lyapunov_function().clone();
    let MultiSim { plant, tracker, .. } = msim;
    let controller = AdaptiveSampled::build(
        tracker,
        init.theta_d.as_slice(),
        init.theta_k.as_slice(),
        init.theta_z.as_slice(),
        Adaptation::ALL,
    )
    .unwrap();
    ChainLoop {
        plant,
        controller,
        q0: x0[..n].to_vec(),
        qd0: x0[n..2 * n].to_vec(),
        lyapunov,
    }
}
