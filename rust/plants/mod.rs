//! The true robot and camera: state derivative and measurements.
//!
//! - [`plant`]: the paper's arm and camera as a plant, and the seams of the loops: a plant
//!   they integrate ([`plant::PlantModel`], [`plant::Coupled`]) and one that steps itself
//!   ([`plant::SteppedPlant`]).
//! - [`chain`]: a serial chain with m points and a pinhole camera as a plant.
//! - [`mujoco`]: MuJoCo as a [`plant::SteppedPlant`].

pub mod chain;
pub mod mujoco;
pub mod plant;
