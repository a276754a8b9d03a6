//! # avservo
//!
//! Adaptive visual tracking control of robot manipulators with uncertain kinematics, dynamics
//! and depth: C. C. Cheah, C. Liu and J. J. E. Slotine, "Adaptive Vision based Tracking
//! Control of Robots with Uncertainty in Depth Information". Equation numbers in the docs are
//! the paper's; `docs/equations.md` maps each equation to the items implementing it.
//!
//! # Example
//!
//! The paper's Section V scenario (`docs/paper-scenario.md`), run for one second of RK4 at
//! 1 ms with the controller evaluated at every stage: the image error falls from 40.9 px to
//! below 1 px, and the Lyapunov function (26) never increases.
//!
//! ```
//! use avservo::Scenario;
//!
//! let mut sc = Scenario::paper(); // every field of the spec, editable
//! sc.duration = 1.0; // s
//! let sim = sc.simulation()?; // validates the scenario: a bad value is an Error::Config
//! let out = sim.run();
//! assert!(out.divergence.is_none());
//!
//! let r = &out.record; // one row per step: t, q, qd, x, x_d, u, the estimates, z, z_hat, V
//! assert_eq!(r.rows, 1001);
//! let err = |k: usize| (r.x[2 * k] - r.x_d[2 * k]).hypot(r.x[2 * k + 1] - r.x_d[2 * k + 1]);
//! assert!((err(0) - 40.9).abs() < 0.05); // px, as the spec says
//! assert!(err(r.rows - 1) < 1.0);
//! assert!(r.lyapunov.windows(2).all(|v| v[1] <= v[0]));
//! # Ok::<(), avservo::Error>(())
//! ```
//!
//! The controller on its own, for another plant, is [`control::AdaptiveTracker`] (one
//! evaluation of (13)–(24) from a measurement and the estimates) with
//! [`control::TrackerState`] (the estimates advanced by explicit Euler); any chain with m
//! points is [`multi::MultiTracker`] and [`multisim::MultiSim`].
//!
//! - [`robot`]: the paper's 3-DOF arm (true model, parameter-free regressor).
//! - [`chain`]: generic serial chains of revolute joints: kinematics, recursive dynamics,
//!   the Slotine–Li regressor, identifiable base parameters, presets (PUMA 560, UR5).
//! - [`camera`]: the fixed pinhole camera and the parameterisations of Property 4.
//! - [`trajectory`]: desired image paths.
//! - [`tracker`]: the one adaptive tracker, eqs. (9)–(24) and (32)–(46) written once, generic
//!   over the robot side ([`tracker::RobotModel`]: the paper's arm or a serial chain) and the
//!   camera side ([`tracker::CameraModel`]: the paper's camera or the automatic
//!   [`vision::VisionModel`] of m points).
//! - [`control`]: the paper's Section III tracker on it, in the paper's fixed sizes; usable on
//!   its own against any plant.
//! - [`plant`], [`sim`]: the simulated plant and the RK4 closed loop with recorder and the
//!   Lyapunov function (26).
//! - [`scenario`]: a full run description and the paper's preset.
//! - [`vision`]: a general pinhole camera and the automatic Y_z, Y_k, Jhat for m points.
//! - [`multi`], [`multisim`]: the Section IV tracker (the one tracker on a serial chain and
//!   m points, with a null-space objective), and its RK4 closed loop with the Lyapunov
//!   function (46).
//! - [`pinv`]: the small dense algebra of (36)/(40) (Jhat's pseudoinverse, qd_r, qdd_r, u),
//!   run with compile-time sizes for the common shapes.
//! - [`chain_scenario`]: a Section IV run description and the chain presets.
//! - [`isa`]: the run-time choice of the instruction set for the hot loop (x86-64-v3 or the
//!   portable baseline; bit-identical results).
//! - [`linearise`]: the closed loop linearised at a state (the stiffness check's and the
//!   loop-aware verdict's Jacobians).
//! - [`memory`]: the bytes a run records, checked against a limit before it starts, and the
//!   recorders' fallible allocations.

pub mod baselines;
pub mod batch;
pub mod camera;
pub mod chain;
pub mod chain_scenario;
pub mod continuous;
pub mod control;
pub mod error;
pub mod interrupt;
pub mod isa;
pub mod learning;
pub mod linearise;
pub mod lyapunov;
pub mod memory;
pub mod multi;
pub mod multisim;
pub mod pinv;
pub mod plant;
pub mod robot;
pub mod sampled;
pub mod scenario;
pub mod sensors;
pub mod sim;
pub mod tracker;
pub mod trajectory;
pub mod vision;

#[cfg(feature = "python")]
mod python;

pub use error::{Cause, Error, Result};
pub use scenario::Scenario;
