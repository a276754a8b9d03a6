//! The closed loops: RK4 with the controller at every stage, and the sampled-data loop (ZOH,
//! sensors, actuators).
//!
//! - [`continuous`]: the one RK4 loop, generic over plant, robot and camera side.
//! - [`sim`], [`multisim`]: that loop on the paper's arm and on a chain with m points.
//! - [`lyapunov`]: the Lyapunov functions (26)/(46) along a run.
//! - [`sampled`], [`sensors`]: the sampled-data loop and its sensor and actuator models.
//! - [`linearise`]: the closed loop linearised at a state (the stiffness check's and the
//!   loop-aware verdict's Jacobians).
//! - [`monodromy`]: the sampled-data loop behind its sensors linearised over one window of
//!   control periods, from those Jacobians (the loop-aware verdict's map).
//! - [`memory`]: the bytes a run records, checked against a limit before it starts, and the
//!   recorders' fallible allocations.
//! - [`interrupt`]: stopping a run from outside.

pub mod continuous;
pub mod interrupt;
pub mod linearise;
pub mod lyapunov;
pub mod memory;
pub mod monodromy;
pub mod multisim;
pub mod sampled;
pub mod sensors;
pub mod sim;
