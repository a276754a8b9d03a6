//! The one continuous-time closed loop of the paper's analysis, for every plant and both
//! seams of the tracker: the state `[q, qd, theta_d_hat, theta_k_hat, theta_z_hat]`, classical
//! RK4 at a fixed step with the controller evaluated at every stage, the clip of theta_z_hat
//! into its box after each step, divergence detection, the recorder (with the Lyapunov function
//! (26)/(46)) and a summary that keeps no trajectory.
//!
//! [`crate::loops::sim::Simulation`] (the paper's arm) and [`crate::loops::multisim::MultiSim`]
//! (any chain, m points) are its two instantiations.

mod observe;
mod record;
mod setup;
mod step;

pub use observe::{Observer, Summary};
pub use record::{Layout, Outcome, Record};
pub use setup::{Loop, Work};

/// Largest number of recorded rows a run may keep. 2e6 rows of the recorded arrays take about
/// 0.7 GB for the paper's arm; record every k-th step, or use a summary, beyond that.
pub const MAX_STEPS: usize = 2_000_000;

/// Largest number of integration steps of one run (duration / dt), recorded or not: 1e9 steps
/// are about an hour of computation for one run, far beyond any study this is meant for.
pub const MAX_TOTAL_STEPS: usize = 1_000_000_000;
