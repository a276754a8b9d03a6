//! A general fixed pinhole camera watching `m` feature points on a
//! [`SerialChain`](crate::models::robot::chain::SerialChain), and the automatic linear
//! parameterisations of Property 4 for them (Section IV): the depth regressor `z_i = y_z0_i(q) +
//! Y_z,i(q) theta_z` (6), the kinematic regressor `z_i xdot_i = y_k0_i(q, qd, x) + Y_k,i(q, qd, x)
//! theta_k` (7), the approximate Jacobians `Jhat_i(q, x, theta_k)` with `Jhat_i qd = y_k0_i + Y_k,i
//! theta_k` (8)/(34), and the exact time derivatives that the derivative of the reference velocity
//! (36) (the multi-point form of (14)) needs.
//!
//! # Model
//! The camera's orientation `R` (columns: image u axis, image v axis, optical axis, in the base
//! frame) and centre `c`, scale factors `alpha_x, alpha_y` (px/m at unit depth) and principal
//! point `(u0, v0)` (px). A base-frame point `r` has depth `z = R_z'(r - c)` and image point
//! `x = [alpha_x R_u'(r - c) / z + u0, alpha_y R_v'(r - c) / z + v0]`, so
//! `z xdot_u = (alpha_x R_u + (u0 - x_u) R_z)' rdot` (likewise v): linear in rdot, with a
//! coefficient that depends on the measured image point (the paper's L(x) of (4)).
//!
//! A feature point on link `l` with offset `p` is `r = sum_{j<=l} R_{j-1}(q) t_j + R_l(q) p`,
//! linear in the joint-origin translations `t_j` (in the parent frame) and in `p`.
//!
//! # Parameterisation
//! The user names the uncertain scalars ([`Quantity`]): translation components, offset
//! components, camera position and rotation entries, scale factors, principal point. Each row
//! (`z`, `z xdot_u`, `z xdot_v`) is then a sum of products (camera factor) x (robot factor), and
//! every distinct product of uncertain scalars is one lumped parameter (a monomial, e.g.
//! `alpha_x*shoulder_lift.z`), shared by every row and point it appears in. Known scalars are
//! folded into the coefficients, with the controller's nominal values. The parameters of the
//! depth rows form theta_z, those of the velocity rows theta_k; both are named.
//!
//! The controller builds [`VisionModel`] from its *nominal* chain, camera and points; the same
//! structure evaluated at the true values gives the true theta_k, theta_z ([`VisionModel::values`])
//! for the Lyapunov function in simulation.

use nalgebra::{DMatrix, DVector, Vector3};

mod build;
mod eval;
mod pinhole;
mod quantity;
mod terms;
#[cfg(test)]
mod tests;

pub use pinhole::{validate_points, FeaturePoint, PinholeCamera};
pub use quantity::Quantity;
use terms::{CamFactor, Mono, Pair, RobSets, RobotVector, Term};

/// The structure of one feature point's three rows.
#[derive(Debug, Clone, PartialEq)]
struct PointModel {
    link: usize,
    rob: Vec<RobotVector>,
    /// Camera factors of the rows z, u, v.
    cam: [Vec<CamFactor>; 3],
    /// Terms of the z row (params index theta_z).
    z_pairs: Vec<Pair>,
    /// Terms of the u and v rows (params index theta_k), grouped by robot vector.
    k_pairs: [Vec<Pair>; 2],
    /// The regressors' form of the same terms: grouped by camera factor and parameter, each
    /// over a set of robot vectors (summed once per point and shared by the terms and rows
    /// that use it).
    z_terms: Vec<Term>,
    z_sets: RobSets,
    k_terms: [Vec<Term>; 2],
    k_sets: RobSets,
    /// Jhat's form: per moving robot vector `(rob, frame, [class in the u row, in the v
    /// row])`. Class `c` of a row is the list `k_cols[row][a..b]`, `(a, b) =
    /// k_classes[row][c]`, of `(cam, col)` with `col` indexing theta_k extended by the known
    /// part's 1 (its rate 0), so the loop has no branch; vectors with the same list (the
    /// known translations of the links, typically) share one effective camera vector.
    k_groups: Vec<(usize, usize, [usize; 2])>,
    k_classes: [Vec<(usize, usize)>; 2],
    k_cols: [Vec<(usize, usize)>; 2],
}

/// The parameterisation of Property 4 for `m` points, built from a nominal model and the
/// list of uncertain quantities.
#[derive(Debug, Clone, PartialEq)]
pub struct VisionModel {
    n: usize,
    quantities: Vec<Quantity>,
    quantity_names: Vec<String>,
    points: Vec<PointModel>,
    /// Monomials of theta_z and theta_k.
    mono_z: Vec<Mono>,
    mono_k: Vec<Mono>,
    names_z: Vec<String>,
    names_k: Vec<String>,
    /// The robot vectors of all points, each once (the points' terms index this list).
    robs: Vec<RobotVector>,
    /// The per-point buffer counts of [`VisionEval`] (`VisionModel::count_buffers`).
    counts: (usize, usize, usize),
}

/// Evaluation of a [`VisionModel`] at one instant, for all points (preallocated).
#[derive(Debug, Clone)]
pub struct VisionEval {
    /// Estimated depths z_hat_i (m).
    pub z_hat: DVector<f64>,
    /// Their time derivatives.
    pub z_hat_dot: DVector<f64>,
    /// Depth regressor rows Y_z,i (m x n_z): `z_i = y_z0_i + Y_z,i theta_z`.
    pub y_z: DMatrix<f64>,
    /// Known parts y_z0_i.
    pub y_z0: DVector<f64>,
    /// Kinematic regressor (2m x n_k) and known part: `z_i xdot_i = y_k0 + Y_k theta_k`.
    pub y_k: DMatrix<f64>,
    pub y_k0: DVector<f64>,
    /// Approximate Jacobian Jhat (2m x n) of (34), and its total time derivative.
    pub jhat: DMatrix<f64>,
    pub jhat_dot: DMatrix<f64>,
    rho: Vec<Vector3<f64>>,
    rho_dot: Vec<Vector3<f64>>,
    omega: Vec<Vector3<f64>>,
    axis_dot: Vec<Vector3<f64>>,
    gf: Vec<Vector3<f64>>,
    gdf: Vec<Vector3<f64>>,
    /// theta_k and its rate extended by the known part's 1 and 0.
    th_ext: Vec<f64>,
    thr_ext: Vec<f64>,
    /// Per camera factor of the current point's u row, then (from half the length) its v row:
    /// `coef(x) ell` and `coef_dot(xdot) ell`.
    cam_e: Vec<Vector3<f64>>,
    cam_ed: Vec<Vector3<f64>>,
    /// Per robot vector set of the current point: the sums of rho and of rho_dot.
    set_sum: Vec<Vector3<f64>>,
    set_sum_dot: Vec<Vector3<f64>>,
    /// Per class of the current point's u row, then (from half the length) its v row: the
    /// effective camera vector and its rate.
    l_eff: Vec<Vector3<f64>>,
    l_eff_dot: Vec<Vector3<f64>>,
}
