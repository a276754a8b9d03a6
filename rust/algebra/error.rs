//! Errors of the crate: invalid configuration, and a closed loop that diverged.
//!
//! Every variant names what went wrong in words a user can act on; the Python bindings map
//! [`Error::Config`] to `avservo.ConfigError` (a `ValueError`) and [`Error::Divergence`] to
//! `avservo.DivergenceError` (a `RuntimeError`) carrying `t` and `cause`, and
//! [`Error::Memory`] to Python's `MemoryError`.

use std::fmt;

/// The crate's error type.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Error {
    /// A configuration value is wrong: `field` is its dotted path as in the Python API
    /// (e.g. `gains.kp`), `expected` the form it must have, `got` what was given.
    #[error("invalid {field}: expected {expected}, got {got}")]
    Config {
        field: String,
        expected: String,
        got: String,
    },
    /// The closed loop left the region where the controller is defined.
    #[error("the run diverged at t = {t} s: {cause}")]
    Divergence { t: f64, cause: String },
    /// The run was asked to stop (Ctrl-C) and stopped at simulated time t.
    #[error("the run was interrupted at t = {t} s")]
    Interrupted { t: f64 },
    /// The system refused an allocation (`try_reserve`) of about `bytes` bytes for `what`;
    /// the bindings raise Python's `MemoryError`.
    #[error("out of memory: {bytes:.0} bytes for {what} could not be allocated (record fewer rows: raise record_every, shorten duration, or run fewer scenarios at once)")]
    Memory { what: String, bytes: f64 },
}

/// Shorthand for results of this crate.
pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    /// A configuration error for `field`.
    pub fn config(
        field: impl Into<String>,
        expected: impl Into<String>,
        got: impl fmt::Display,
    ) -> Self {
        Error::Config {
            field: field.into(),
            expected: expected.into(),
            got: got.to_string(),
        }
    }
}

/// Why a controller evaluation or a closed-loop step failed. Allocation-free, so the hot
/// path can return it; [`Cause::describe`] turns it into a sentence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Cause {
    /// A measurement or an estimate handed to the controller is not finite.
    NonFiniteInput(&'static str),
    /// The estimated depth z_hat = Y_z(q) theta_z_hat left (0, inf).
    DepthNotPositive(f64),
    /// Jhat Jhat^T is (numerically) singular: its reciprocal condition number.
    JacobianRankLost(f64),
    /// The integrated state is no longer finite (NaN or inf) in the named block.
    NonFiniteState(&'static str),
    /// A computed quantity (the controller's torque or rates, V, a recorded value) is not
    /// finite (NaN or inf): it names the quantity.
    NotFinite(&'static str),
    /// The plant's inertia matrix is not positive definite (physically impossible parameters).
    InertiaNotPositive,
    /// A user-supplied null-space function psi(q) failed (its own error is reported with it).
    NullSpaceCallback,
    /// An input of the wrong length reached the controller (Rust API misuse; the Python API
    /// checks lengths first).
    WrongLength(&'static str),
    /// A feature point's true depth z (m) is no longer positive: it went behind the camera
    /// (or into its centre of projection), where its image (2) is undefined.
    BehindCamera { point: usize, z: f64 },
    /// The camera's frame source gave no frame (e.g. a rendered camera lost a feature for too
    /// long; its own error is reported with it).
    FrameSource,
    /// An external plant (a physics engine driven through [`crate::plants::plant::SteppedPlant`])
    /// failed to observe or step.
    ExternalPlant,
    /// A controller was run before the set-up it needs (Rust API misuse; the sentence says which).
    Unprepared(&'static str),
    /// MuJoCo counted the named unstable-simulation warning (e.g. `mjWARN_BADQACC`: a NaN, inf
    /// or huge acceleration) during a step; it would reset its state and carry on.
    Mujoco(&'static str),
}

/// A number for a message: fixed-point when of ordinary size, else scientific.
fn num(v: f64) -> String {
    if v == 0.0 || (1e-3..1e5).contains(&v.abs()) {
        format!("{v:.4}")
    } else {
        format!("{v:.3e}")
    }
}

impl Cause {
    /// `Ok` when every true depth in `z` is positive, else [`Cause::BehindCamera`] for the
    /// first point that is not (NaN counts as not positive).
    #[inline]
    pub fn in_front(z: &[f64]) -> std::result::Result<(), Cause> {
        match z.iter().position(|&zi| zi.is_nan() || zi <= 0.0) {
            None => Ok(()),
            Some(point) => Err(Cause::BehindCamera { point, z: z[point] }),
        }
    }

    /// A sentence saying what happened.
    pub fn describe(&self) -> String {
        match *self {
            Cause::NonFiniteInput(what) => format!("{what} is not finite (NaN or inf)"),
            Cause::DepthNotPositive(z) => {
                format!("the estimated depth z_hat = {} m left (0, inf)", num(z))
            }
            Cause::JacobianRankLost(rc) => format!(
                "Jhat Jhat^T lost rank (reciprocal condition number {rc:.2e} < {:.0e}): the pseudoinverse in (13) is undefined",
                crate::algebra::pinv::RANK_TOLERANCE
            ),
            Cause::NonFiniteState(what) => {
                format!("the state became non-finite (NaN or inf) in {what}")
            }
            Cause::NotFinite(what) => format!("{what} is not finite (NaN or inf)"),
            Cause::InertiaNotPositive => {
                "the plant's inertia matrix M(q) is not positive definite".to_string()
            }
            Cause::NullSpaceCallback => "the null-space callback psi(q) raised an error".to_string(),
            Cause::WrongLength(what) => format!("{what} has the wrong length"),
            Cause::BehindCamera { point, z } => format!(
                "feature point {point} went behind the camera (its true depth z = {} m is not \
                 positive): its image is undefined",
                num(z)
            ),
            Cause::FrameSource => "the camera's frame source gave no frame".to_string(),
            Cause::ExternalPlant => "the external plant failed".to_string(),
            Cause::Unprepared(what) => what.to_string(),
            Cause::Mujoco(warning) => format!(
                "MuJoCo reported an unstable simulation ({warning}) and would reset its state \
                 (the torque or the model drove it beyond what its integrator resolves)"
            ),
        }
    }

    /// The divergence error at time `t`.
    pub fn at(self, t: f64) -> Error {
        Error::Divergence {
            t,
            cause: self.describe(),
        }
    }
}
