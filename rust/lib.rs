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
//! The controller on its own, for another plant, is [`control::paper::AdaptiveTracker`] (one
//! evaluation of (13)–(24) from a measurement and the estimates) with
//! [`control::standalone::TrackerState`] (the estimates advanced by explicit Euler); any chain
//! with m points is [`control::multi::MultiTracker`] and [`loops::multisim::MultiSim`], driven
//! from outside by [`control::standalone::Standalone`].
//!
//! The modules are layers (docs/architecture.md, "Layers"); each imports only itself and the
//! layers listed after it (`tests/layers.rs` checks it):
//!
//! - bindings (`rust/python/`, feature `python`): conversion
//!   and errors only.
//! - [`runs`]: run descriptions and presets, many runs, the analysis of a recorded run.
//! - [`loops`]: the RK4 closed loop with the controller at every stage, the sampled-data loop
//!   with its sensors and actuators, the Lyapunov functions (26)/(46), linearisation.
//! - [`plants`]: the true robot and camera (own model, MuJoCo).
//! - [`control`]: the one adaptive tracker (9)–(24)/(32)–(46), its paper and chain forms, the
//!   baselines.
//! - [`models`]: the robot side (the paper's arm, serial chains) and the camera side (the
//!   paper's camera, a pinhole camera with m points).
//! - [`algebra`]: the small dense algebra, trajectories, errors.

pub mod algebra;
pub mod control;
pub mod loops;
pub mod models;
pub mod plants;
pub mod runs;

#[cfg(feature = "python")]
mod python;

pub use algebra::error::{Cause, Error, Result};
pub use runs::scenario::Scenario;
