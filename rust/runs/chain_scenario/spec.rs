//! A Section IV run description: the chain, camera and points of the plant and of the
//! controller's model, the gains, the bounds, the initial estimates, the path.

use nalgebra::{DMatrix, DVector};

use crate::algebra::error::{Error, Result};
use crate::algebra::trajectory::Circle;
use crate::control::multi::Redundancy;
use crate::models::camera::vision::{FeaturePoint, PinholeCamera};
use crate::models::robot::chain::SerialChain;

/// A gain given as `s I`, a diagonal, or a full matrix.
#[derive(Debug, Clone, PartialEq)]
pub enum GainSpec {
    Scalar(f64),
    Diagonal(Vec<f64>),
    Full(DMatrix<f64>),
}

impl GainSpec {
    /// The `n x n` matrix.
    pub fn matrix(&self, n: usize, field: &str) -> Result<DMatrix<f64>> {
        match self {
            GainSpec::Scalar(s) => Ok(DMatrix::identity(n, n) * *s),
            GainSpec::Diagonal(d) => {
                if d.len() != n {
                    return Err(Error::config(
                        field,
                        format!("a scalar, {n} diagonal entries or a {n}x{n} matrix"),
                        format!("{} entries", d.len()),
                    ));
                }
                Ok(DMatrix::from_diagonal(&DVector::from_column_slice(d)))
            }
            GainSpec::Full(m) => {
                if m.nrows() != n || m.ncols() != n {
                    return Err(Error::config(
                        field,
                        format!("a scalar, {n} diagonal entries or a {n}x{n} matrix"),
                        format!("a {}x{} matrix", m.nrows(), m.ncols()),
                    ));
                }
                Ok(m.clone())
            }
        }
    }
}

/// Gains of a chain scenario. L_k and L_z may be scaled per parameter by the square of the
/// parameter's initial estimate (`scale_by_estimate`), so that a scalar gain adapts every
/// parameter at the same *relative* rate whatever its units (px m, m, px); entries whose
/// estimate is below `1e-3` in size use `1e-3`.
#[derive(Debug, Clone, PartialEq)]
pub struct ChainGains {
    pub kp: GainSpec,
    pub kv: GainSpec,
    pub alpha: f64,
    pub l_d: GainSpec,
    pub l_k: GainSpec,
    pub l_z: GainSpec,
    pub k_s: GainSpec,
    pub scale_by_estimate: bool,
    /// The schedule of L_k and L_z (see [`crate::control::tracker::Ramp`]).
    pub ramp: crate::control::tracker::Ramp,
    /// The depth law's regressor velocity (see [`crate::control::tracker::Gains::depth_desired`]).
    pub depth_desired: bool,
    /// The image measurement predicted from the encoders (see
    /// [`crate::control::tracker::Gains::predict_image`]).
    pub predict_image: bool,
    /// The composite adaptation's frame weight (see
    /// [`crate::control::tracker::Gains::composite`]).
    pub composite: f64,
}

/// Projection bounds of theta_z: explicit, or `theta_z(0) +- max(relative |theta_z(0)|, absolute)`.
#[derive(Debug, Clone, PartialEq)]
pub enum BoundsSpec {
    Explicit { min: Vec<f64>, max: Vec<f64> },
    Relative { relative: f64, absolute: f64 },
}

/// Initial dynamic estimate.
#[derive(Debug, Clone, PartialEq)]
pub enum ThetaDInit {
    /// Zero (nothing known about the dynamics).
    Zero,
    /// The nominal chain's inertials.
    Nominal,
    /// Given values (standard or base, matching `dynamics`).
    Values(Vec<f64>),
}

/// The controller's side: nominal model, initial values of the uncertain quantities.
#[derive(Debug, Clone, PartialEq)]
pub struct ChainEstimate {
    /// Nominal chain: its joint structure is the controller's (kinematics and Y_d); its known
    /// translations fold into the regressors; its inertials may seed theta_d.
    pub robot: SerialChain,
    pub camera: PinholeCamera,
    pub points: Vec<FeaturePoint>,
    /// Initial values of uncertain quantities, by name (default: the nominal values).
    pub initial: Vec<(String, f64)>,
    pub theta_d: ThetaDInit,
}

/// A Section IV run.
#[derive(Debug, Clone, PartialEq)]
pub struct ChainScenario {
    pub name: String,
    pub robot: SerialChain,
    pub camera: PinholeCamera,
    pub points: Vec<FeaturePoint>,
    pub estimate: ChainEstimate,
    pub uncertain: Vec<String>,
    /// Base (identifiable) dynamic parameters instead of the 12 n standard ones.
    pub base_parameters: bool,
    pub gains: ChainGains,
    pub bounds: BoundsSpec,
    /// The box theta_d_hat is kept in, as its relative width rho: every dynamic parameter
    /// within `rho (|K| s)_i` of the nominal chain's (K the base map, or K = I; `s` each
    /// standard parameter's size from its own link, see `build::theta_d_box`); a parameter to
    /// which the nominal chain gives no size is left unbounded. None: no box, the paper's laws.
    pub theta_d_bounds: Option<f64>,
    pub trajectory: Vec<Circle>,
    pub redundancy: Redundancy,
    /// The null-space speed limit (rad/s) of the controller
    /// ([`crate::control::tracker::Tracker::with_max_null_speed`]); None: no limit.
    pub max_null_speed: Option<f64>,
    pub q0: Vec<f64>,
    pub qd0: Vec<f64>,
    pub dt: f64,
    pub duration: f64,
}

/// The initial estimates a scenario implies, with names.
#[derive(Debug, Clone, PartialEq)]
pub struct Initial {
    pub theta_d: DVector<f64>,
    pub theta_k: DVector<f64>,
    pub theta_z: DVector<f64>,
}
