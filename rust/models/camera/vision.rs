//! A general fixed pinhole camera watching `m` feature points on a [`SerialChain`], and the
//! automatic linear parameterisations of Property 4 for them (Section IV):
//! the depth regressor `z_i = y_z0_i(q) + Y_z,i(q) theta_z` (6), the kinematic regressor
//! `z_i xdot_i = y_k0_i(q, qd, x) + Y_k,i(q, qd, x) theta_k` (7), the approximate Jacobians
//! `Jhat_i(q, x, theta_k)` with `Jhat_i qd = y_k0_i + Y_k,i theta_k` (8)/(34), and the exact
//! time derivatives that the derivative of the reference velocity (36) (the multi-point form
//! of (14)) needs.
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

use std::collections::BTreeMap;

use nalgebra::{DMatrix, DVector, Matrix3, Vector2, Vector3};

use crate::algebra::error::{Error, Result};
use crate::models::robot::chain::{Kinematics, SerialChain};

/// A fixed pinhole camera.
#[derive(Debug, Clone, PartialEq)]
pub struct PinholeCamera {
    /// Orientation in the base frame: columns are the image u axis, the image v axis and the
    /// optical axis.
    pub rotation: Matrix3<f64>,
    /// Optical centre in the base frame (m).
    pub position: Vector3<f64>,
    /// Scale factors (px).
    pub alpha_x: f64,
    pub alpha_y: f64,
    /// Principal point (px).
    pub u0: f64,
    pub v0: f64,
}

impl PinholeCamera {
    /// Checks: finite, a proper rotation (orthonormal to 1e-9, det +1), alpha_x, alpha_y > 0.
    pub fn validate(&self, prefix: &str) -> Result<()> {
        let r = &self.rotation;
        if r.iter().chain(self.position.iter()).any(|v| !v.is_finite()) {
            return Err(Error::config(
                format!("{prefix}.rotation/position"),
                "finite numbers",
                "a non-finite entry",
            ));
        }
        let err = (r.transpose() * r - Matrix3::identity()).amax();
        if err > 1e-9 || r.determinant() < 0.0 {
            return Err(Error::config(
                format!("{prefix}.rotation"),
                "a rotation matrix (orthonormal columns u, v, optical axis; det +1)",
                format!("orthonormality error {err:.2e}, det {:.4}", r.determinant()),
            ));
        }
        for (name, v, pos) in [
            ("alpha_x", self.alpha_x, true),
            ("alpha_y", self.alpha_y, true),
            ("u0", self.u0, false),
            ("v0", self.v0, false),
        ] {
            if !v.is_finite() || (pos && v <= 0.0) {
                let e = if pos {
                    "a finite number > 0 (px)"
                } else {
                    "a finite number (px)"
                };
                return Err(Error::config(format!("{prefix}.{name}"), e, v));
            }
        }
        Ok(())
    }

    /// Depth of a base-frame point along the optical axis (m).
    #[inline]
    pub fn depth(&self, r: &Vector3<f64>) -> f64 {
        self.rotation.column(2).dot(&(r - self.position))
    }

    /// Depth, image point and image velocity of a base-frame point moving at `rdot`.
    #[inline]
    pub fn observe(
        &self,
        r: &Vector3<f64>,
        rdot: &Vector3<f64>,
    ) -> (f64, Vector2<f64>, Vector2<f64>) {
        let d = r - self.position;
        let (cu, cv, cz) = (
            self.rotation.column(0),
            self.rotation.column(1),
            self.rotation.column(2),
        );
        let z = cz.dot(&d);
        let inv = 1.0 / z;
        let x = Vector2::new(
            self.alpha_x * cu.dot(&d) * inv + self.u0,
            self.alpha_y * cv.dot(&d) * inv + self.v0,
        );
        let zd = cz.dot(rdot);
        let xdot = Vector2::new(
            (self.alpha_x * cu.dot(rdot) - (x[0] - self.u0) * zd) * inv,
            (self.alpha_y * cv.dot(rdot) - (x[1] - self.v0) * zd) * inv,
        );
        (z, x, xdot)
    }
}

/// A feature point fixed on link `link` at `offset` (link frame, m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FeaturePoint {
    pub link: usize,
    pub offset: Vector3<f64>,
}

/// Checks feature points on a chain of `n` links: at least one, each on a link in `0..n` with
/// a finite offset. Errors name `points[i].link` or `points[i].offset`.
pub fn validate_points(points: &[FeaturePoint], n: usize) -> Result<()> {
    if points.is_empty() {
        return Err(Error::config(
            "points",
            "at least one feature point",
            "none",
        ));
    }
    for (i, p) in points.iter().enumerate() {
        if p.link >= n {
            return Err(Error::config(
                format!("points[{i}].link"),
                format!("a link index in 0..{n}"),
                p.link,
            ));
        }
        if p.offset.iter().any(|v| !v.is_finite()) {
            return Err(Error::config(
                format!("points[{i}].offset"),
                "a finite 3-vector (m)",
                "non-finite",
            ));
        }
    }
    Ok(())
}

/// An uncertain scalar of the kinematics or the camera.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Quantity {
    /// Component `axis` (0 = x, 1 = y, 2 = z) of joint `joint`'s origin translation.
    Translation {
        joint: usize,
        axis: usize,
    },
    /// Component `axis` of feature point `point`'s offset.
    Offset {
        point: usize,
        axis: usize,
    },
    /// Component of the camera centre.
    CameraPosition(usize),
    /// Entry `(row, col)` of the camera rotation.
    CameraRotation(usize, usize),
    AlphaX,
    AlphaY,
    U0,
    V0,
}

const AXES: [&str; 3] = ["x", "y", "z"];

impl Quantity {
    /// Its name: `{joint}.x`, `point{i}.x`, `camera.x`, `camera.R02`, `alpha_x`, `u0`, ...
    pub fn name(&self, chain: &SerialChain) -> String {
        match *self {
            Quantity::Translation { joint, axis } => {
                format!("{}.{}", chain.joints[joint].name, AXES[axis])
            }
            Quantity::Offset { point, axis } => format!("point{point}.{}", AXES[axis]),
            Quantity::CameraPosition(a) => format!("camera.{}", AXES[a]),
            Quantity::CameraRotation(r, c) => format!("camera.R{r}{c}"),
            Quantity::AlphaX => "alpha_x".into(),
            Quantity::AlphaY => "alpha_y".into(),
            Quantity::U0 => "u0".into(),
            Quantity::V0 => "v0".into(),
        }
    }

    /// Its value in a given model.
    pub fn value(&self, chain: &SerialChain, cam: &PinholeCamera, points: &[FeaturePoint]) -> f64 {
        match *self {
            Quantity::Translation { joint, axis } => {
                chain.joints[joint].origin.translation.vector[axis]
            }
            Quantity::Offset { point, axis } => points[point].offset[axis],
            Quantity::CameraPosition(a) => cam.position[a],
            Quantity::CameraRotation(r, c) => cam.rotation[(r, c)],
            Quantity::AlphaX => cam.alpha_x,
            Quantity::AlphaY => cam.alpha_y,
            Quantity::U0 => cam.u0,
            Quantity::V0 => cam.v0,
        }
    }

    /// Parses names and groups into quantities (sorted, deduplicated). Groups:
    /// `link_translations` (every non-zero component of the nominal joint origins),
    /// `point_offsets` (every non-zero component of the nominal offsets), `camera_position`,
    /// `camera_rotation` (9 entries), `scale_factors` (alpha_x, alpha_y), `principal_point`
    /// (u0, v0), `intrinsics` (all four). Single names as [`Quantity::name`] gives them; a
    /// nominally zero component that is uncertain must be named singly.
    pub fn parse(
        names: &[String],
        chain: &SerialChain,
        points: &[FeaturePoint],
        field: &str,
    ) -> Result<Vec<Quantity>> {
        let mut all = Vec::new();
        let mut singles: BTreeMap<String, Quantity> = BTreeMap::new();
        for (j, jt) in chain.joints.iter().enumerate() {
            for (a, ax) in AXES.iter().enumerate() {
                let q = Quantity::Translation { joint: j, axis: a };
                singles.insert(format!("{}.{ax}", jt.name), q);
            }
        }
        for p in 0..points.len() {
            for (a, ax) in AXES.iter().enumerate() {
                singles.insert(
                    format!("point{p}.{ax}"),
                    Quantity::Offset { point: p, axis: a },
                );
            }
        }
        for (a, ax) in AXES.iter().enumerate() {
            singles.insert(format!("camera.{ax}"), Quantity::CameraPosition(a));
            for c in 0..3 {
                singles.insert(format!("camera.R{a}{c}"), Quantity::CameraRotation(a, c));
            }
        }
        for q in [
            Quantity::AlphaX,
            Quantity::AlphaY,
            Quantity::U0,
            Quantity::V0,
        ] {
            singles.insert(q.name(chain), q);
        }
        for name in names {
            match name.as_str() {
                "link_translations" => {
                    for (j, jt) in chain.joints.iter().enumerate() {
                        for a in 0..3 {
                            if jt.origin.translation.vector[a].abs() > 1e-12 {
                                all.push(Quantity::Translation { joint: j, axis: a });
                            }
                        }
                    }
                }
                "point_offsets" => {
                    for (p, pt) in points.iter().enumerate() {
                        for a in 0..3 {
                            if pt.offset[a].abs() > 1e-12 {
                                all.push(Quantity::Offset { point: p, axis: a });
                            }
                        }
                    }
                }
                "camera_position" => all.extend((0..3).map(Quantity::CameraPosition)),
                "camera_rotation" => {
                    for r in 0..3 {
                        for c in 0..3 {
                            all.push(Quantity::CameraRotation(r, c));
                        }
                    }
                }
                "scale_factors" => all.extend([Quantity::AlphaX, Quantity::AlphaY]),
                "principal_point" => all.extend([Quantity::U0, Quantity::V0]),
                "intrinsics" => all.extend([Quantity::AlphaX, Quantity::AlphaY, Quantity::U0, Quantity::V0]),
                other => match singles.get(other) {
                    Some(q) => all.push(*q),
                    None => {
                        return Err(Error::config(
                            field,
                            "groups link_translations, point_offsets, camera_position, camera_rotation, \
                             scale_factors, principal_point, intrinsics, or single names like \
                             '<joint>.x', 'point0.z', 'camera.y', 'camera.R02', 'alpha_x', 'u0'",
                            format!("'{other}'"),
                        ))
                    }
                },
            }
        }
        all.sort();
        all.dedup();
        Ok(all)
    }
}

/// A monomial: a sorted set of uncertain quantity indices (the empty set is "known").
type Mono = Vec<u16>;

fn mono_union(a: &Mono, b: &Mono) -> Mono {
    let mut m: Mono = a.iter().chain(b.iter()).copied().collect();
    m.sort_unstable();
    m
}

/// A camera-side factor of one row: `(c0 + cu x_u + cv x_v) * ell' (robot vector)`.
#[derive(Debug, Clone, PartialEq)]
struct CamFactor {
    ell: Vector3<f64>,
    c0: f64,
    cu: f64,
    cv: f64,
}

impl CamFactor {
    #[inline]
    fn coef(&self, x: &Vector2<f64>) -> f64 {
        self.c0 + self.cu * x[0] + self.cv * x[1]
    }
    #[inline]
    fn coef_dot(&self, xdot: &Vector2<f64>) -> f64 {
        self.cu * xdot[0] + self.cv * xdot[1]
    }
}

/// A robot-side vector `R_frame(q) v` (`frame = None`: the base, constant).
#[derive(Debug, Clone, Copy, PartialEq)]
struct RobotVector {
    frame: Option<usize>,
    v: Vector3<f64>,
}

/// One product term of a row: camera factor `cam` times robot vector `rob`, multiplied by the
/// lumped parameter `param` (or 1 when everything in it is known).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Pair {
    cam: usize,
    rob: usize,
    param: Option<usize>,
}

/// Sets of robot vectors (indices into the model's shared list): set `s` is
/// `robs[ranges[s].0..ranges[s].1]`.
#[derive(Debug, Clone, PartialEq, Default)]
struct RobSets {
    ranges: Vec<(usize, usize)>,
    robs: Vec<usize>,
}

impl RobSets {
    /// The index of `set`, appended if new.
    fn intern(&mut self, set: &[usize]) -> usize {
        if let Some(s) = self
            .ranges
            .iter()
            .position(|&(a, b)| &self.robs[a..b] == set)
        {
            return s;
        }
        let a = self.robs.len();
        self.robs.extend_from_slice(set);
        self.ranges.push((a, self.robs.len()));
        self.ranges.len() - 1
    }
}

/// The terms of one row that share a camera factor and a parameter, evaluated as one:
/// `coef_cam(x) ell_cam' (sum of the robot vectors of set)`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Term {
    cam: usize,
    param: Option<usize>,
    set: usize,
}

/// `pairs` grouped by (camera factor, parameter) in order of appearance, known ones first (the
/// evaluation loop then branches predictably).
fn grouped_terms(pairs: &[Pair], sets: &mut RobSets) -> Vec<Term> {
    let mut keys: Vec<(usize, Option<usize>)> = Vec::new();
    for p in pairs {
        if !keys.contains(&(p.cam, p.param)) {
            keys.push((p.cam, p.param));
        }
    }
    keys.sort_by_key(|k| k.1.is_some());
    keys.iter()
        .map(|&(cam, param)| {
            let set: Vec<usize> = pairs
                .iter()
                .filter(|p| (p.cam, p.param) == (cam, param))
                .map(|p| p.rob)
                .collect();
            Term {
                cam,
                param,
                set: sets.intern(&set),
            }
        })
        .collect()
}

/// The kinematics at four fixed generic configurations, at which the structure of the robot
/// vectors is probed: a property of `R_f(q) v` that holds at all four holds for every q (a
/// product of sines and cosines of q that is not identically zero vanishes only on a set of
/// measure zero, which these miss).
struct Probes(Vec<Kinematics>);

impl Probes {
    fn of(chain: &SerialChain) -> Self {
        let n = chain.dof();
        Probes(
            (0..4)
                .map(|s| {
                    let q: Vec<f64> = (0..n)
                        .map(|j| 0.7 * s as f64 + 0.37 * j as f64 + 0.11)
                        .collect();
                    let mut k = Kinematics::new(chain);
                    k.update(&q);
                    k
                })
                .collect(),
        )
    }

    /// At each probe, the rate of `R_f(q) v` along each joint `j <= f`: `axis_j x R_f v`.
    fn rates<'a>(
        &'a self,
        f: usize,
        v: &'a Vector3<f64>,
    ) -> impl Iterator<Item = Vector3<f64>> + 'a {
        self.0.iter().flat_map(move |k| {
            let rho = k.rot[f] * v;
            (0..=f).map(move |j| k.axis[j].cross(&rho))
        })
    }
}

/// Whether `R_f(q) v` is the same for every q: `axis_j x R_f v = 0` for every joint `j <= f`.
fn is_constant(probes: &Probes, f: usize, v: &Vector3<f64>) -> bool {
    let tol = 1e-12 * v.norm();
    probes.rates(f, v).all(|w| w.norm() <= tol)
}

/// Whether a depth-row term `ell' R_f(q) v` is zero for every q (a camera axis orthogonal to
/// a vector that stays in a plane, like a horizontal link moved by a vertical first joint).
fn depth_term_vanishes(probes: &Probes, ell: &Vector3<f64>, r: &RobotVector) -> bool {
    let tol = 1e-12 * ell.norm() * r.v.norm();
    match r.frame {
        None => ell.dot(&r.v).abs() <= tol,
        Some(f) => probes
            .0
            .iter()
            .all(|k| ell.dot(&(k.rot[f] * r.v)).abs() <= tol),
    }
}

/// Whether a velocity-row term `ell' d/dt (R_f(q) v)` is zero for every q and qd: `ell'
/// (axis_j x R_f v) = 0` for every joint `j <= f` (`ell' R_f v` is the same for every q).
fn velocity_term_vanishes(probes: &Probes, ell: &Vector3<f64>, f: usize, v: &Vector3<f64>) -> bool {
    let tol = 1e-12 * ell.norm() * v.norm();
    probes.rates(f, v).all(|w| ell.dot(&w).abs() <= tol)
}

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

impl VisionModel {
    /// Builds the parameterisation from the controller's nominal chain, camera and points, and
    /// the uncertain quantities (see [`Quantity::parse`]).
    pub fn build(
        chain: &SerialChain,
        cam: &PinholeCamera,
        points: &[FeaturePoint],
        uncertain: &[Quantity],
    ) -> Result<Self> {
        let n = chain.dof();
        validate_points(points, n)?;
        let probes = Probes::of(chain);
        let idx = |q: Quantity| uncertain.iter().position(|u| *u == q).map(|i| i as u16);
        let val = |q: Quantity| q.value(chain, cam, points);

        // camera factors, keyed by (ell bits, mono) per row
        let cam_rows = {
            let mut rows: [Vec<(CamFactor, Mono)>; 3] = [Vec::new(), Vec::new(), Vec::new()];
            let rot_unc =
                (0..3).any(|r| (0..3).any(|c| idx(Quantity::CameraRotation(r, c)).is_some()));
            // a column of R as a list of (ell, scale, mono)
            let column = |c: usize| -> Vec<(Vector3<f64>, Mono)> {
                if rot_unc {
                    (0..3)
                        .map(|r| {
                            let mut e = Vector3::zeros();
                            e[r] = 1.0;
                            match idx(Quantity::CameraRotation(r, c)) {
                                Some(k) => (e, vec![k]),
                                None => (e * cam.rotation[(r, c)], vec![]),
                            }
                        })
                        .collect()
                } else {
                    vec![(cam.rotation.column(c).into_owned(), vec![])]
                }
            };
            let scalar = |q: Quantity| -> (f64, Mono) {
                match idx(q) {
                    Some(k) => (1.0, vec![k]),
                    None => (val(q), vec![]),
                }
            };
            let mut push = |row: usize, ell: Vector3<f64>, c: [f64; 3], mono: Mono| {
                if ell.iter().all(|v| *v == 0.0) || c.iter().all(|v| *v == 0.0) {
                    return;
                }
                for (f, m) in rows[row].iter_mut() {
                    if *m == mono && f.ell == ell {
                        f.c0 += c[0];
                        f.cu += c[1];
                        f.cv += c[2];
                        return;
                    }
                }
                rows[row].push((
                    CamFactor {
                        ell,
                        c0: c[0],
                        cu: c[1],
                        cv: c[2],
                    },
                    mono,
                ));
            };
            for (ell, m) in column(2) {
                push(0, ell, [1.0, 0.0, 0.0], m);
            }
            for (row, axis_col, alpha, pp) in [
                (1usize, 0usize, Quantity::AlphaX, Quantity::U0),
                (2, 1, Quantity::AlphaY, Quantity::V0),
            ] {
                let (sa, ma) = scalar(alpha);
                for (ell, m) in column(axis_col) {
                    push(row, ell, [sa, 0.0, 0.0], mono_union(&ma, &m));
                }
                let (sp, mp) = scalar(pp);
                let mut cx = [0.0; 3];
                cx[row] = -1.0; // -x_u (row 1) or -x_v (row 2)
                for (ell, m) in column(2) {
                    push(row, ell, [sp, 0.0, 0.0], mono_union(&mp, &m));
                    push(row, ell, cx, m.clone());
                }
            }
            rows
        };

        let mut mono_z: Vec<Mono> = Vec::new();
        let mut mono_k: Vec<Mono> = Vec::new();
        let intern = |list: &mut Vec<Mono>, m: Mono| -> Option<usize> {
            if m.is_empty() {
                return None;
            }
            Some(match list.iter().position(|x| *x == m) {
                Some(i) => i,
                None => {
                    list.push(m);
                    list.len() - 1
                }
            })
        };

        // a constant vector is expressed in the base at q = 0
        let mut at_zero = Kinematics::new(chain);
        at_zero.update(&vec![0.0; n]);
        let mut pms = Vec::with_capacity(points.len());
        for (pi, p) in points.iter().enumerate() {
            // robot vectors: per frame, the known sum, and one unit vector per uncertain component
            let mut rob: Vec<(RobotVector, Mono)> = Vec::new();
            let add_known =
                |rob: &mut Vec<(RobotVector, Mono)>, frame: Option<usize>, v: Vector3<f64>| {
                    if v.iter().all(|x| *x == 0.0) {
                        return;
                    }
                    for (r, m) in rob.iter_mut() {
                        if m.is_empty() && r.frame == frame {
                            r.v += v;
                            return;
                        }
                    }
                    rob.push((RobotVector { frame, v }, vec![]));
                };
            for j in 0..=p.link {
                let frame = if j == 0 { None } else { Some(j - 1) };
                let t = chain.joints[j].origin.translation.vector;
                for a in 0..3 {
                    let mut e = Vector3::zeros();
                    e[a] = 1.0;
                    match idx(Quantity::Translation { joint: j, axis: a }) {
                        Some(k) => rob.push((RobotVector { frame, v: e }, vec![k])),
                        None => add_known(&mut rob, frame, e * t[a]),
                    }
                }
            }
            for a in 0..3 {
                let mut e = Vector3::zeros();
                e[a] = 1.0;
                match idx(Quantity::Offset { point: pi, axis: a }) {
                    Some(k) => rob.push((
                        RobotVector {
                            frame: Some(p.link),
                            v: e,
                        },
                        vec![k],
                    )),
                    None => add_known(&mut rob, Some(p.link), e * p.offset[a]),
                }
            }
            // a vector that no joint moves (parallel to every axis before it, like a first
            // joint's offset along its own axis) is a constant: it has no velocity terms
            for (r, _) in rob.iter_mut() {
                if let Some(f) = r.frame {
                    if is_constant(&probes, f, &r.v) {
                        *r = RobotVector {
                            frame: None,
                            v: at_zero.rot[f] * r.v,
                        };
                    }
                }
            }
            let n_moving = rob.len();
            // camera centre: -c, constant, depth row only
            let mut cpos: Vec<(RobotVector, Mono)> = Vec::new();
            for a in 0..3 {
                let mut e = Vector3::zeros();
                e[a] = -1.0;
                match idx(Quantity::CameraPosition(a)) {
                    Some(k) => cpos.push((RobotVector { frame: None, v: e }, vec![k])),
                    None => add_known(&mut cpos, None, e * cam.position[a]),
                }
            }
            rob.extend(cpos);

            // the terms, but none that is zero whatever q: a parameter would multiply nothing
            let mut z_pairs = Vec::new();
            for (ci, (fac, cm)) in cam_rows[0].iter().enumerate() {
                for (ri, (r, rm)) in rob.iter().enumerate() {
                    if depth_term_vanishes(&probes, &fac.ell, r) {
                        continue;
                    }
                    let param = intern(&mut mono_z, mono_union(cm, rm));
                    z_pairs.push(Pair {
                        cam: ci,
                        rob: ri,
                        param,
                    });
                }
            }
            let mut k_pairs: [Vec<Pair>; 2] = [Vec::new(), Vec::new()];
            for row in 0..2 {
                for (ri, (r, rm)) in rob.iter().enumerate().take(n_moving) {
                    let Some(f) = r.frame else {
                        continue; // constant: no velocity
                    };
                    for (ci, (fac, cm)) in cam_rows[row + 1].iter().enumerate() {
                        if velocity_term_vanishes(&probes, &fac.ell, f, &r.v) {
                            continue;
                        }
                        let param = intern(&mut mono_k, mono_union(cm, rm));
                        k_pairs[row].push(Pair {
                            cam: ci,
                            rob: ri,
                            param,
                        });
                    }
                }
            }
            pms.push(PointModel {
                link: p.link,
                rob: rob.iter().map(|(r, _)| *r).collect(),
                cam: [
                    cam_rows[0].iter().map(|(f, _)| f.clone()).collect(),
                    cam_rows[1].iter().map(|(f, _)| f.clone()).collect(),
                    cam_rows[2].iter().map(|(f, _)| f.clone()).collect(),
                ],
                z_pairs,
                k_pairs,
                z_terms: Vec::new(),
                z_sets: RobSets::default(),
                k_terms: [Vec::new(), Vec::new()],
                k_sets: RobSets::default(),
                k_groups: Vec::new(),
                k_classes: [Vec::new(), Vec::new()],
                k_cols: [Vec::new(), Vec::new()],
            });
        }
        let quantity_names: Vec<String> = uncertain.iter().map(|q| q.name(chain)).collect();
        let name = |m: &Mono| {
            m.iter()
                .map(|&k| quantity_names[k as usize].as_str())
                .collect::<Vec<_>>()
                .join("*")
        };
        let names_z = mono_z.iter().map(name).collect();
        let names_k = mono_k.iter().map(name).collect();
        // robot vectors that several points share (same frame and vector: the chain's known
        // translations, the camera centre, unit offsets of points on one link) are evaluated
        // once; the terms then index the shared list
        let mut robs: Vec<RobotVector> = Vec::new();
        for pm in pms.iter_mut() {
            let map: Vec<usize> = pm
                .rob
                .iter()
                .map(|r| match robs.iter().position(|s| s == r) {
                    Some(i) => i,
                    None => {
                        robs.push(*r);
                        robs.len() - 1
                    }
                })
                .collect();
            for p in pm.z_pairs.iter_mut().chain(pm.k_pairs.iter_mut().flatten()) {
                p.rob = map[p.rob];
            }
        }
        let nk = mono_k.len();
        for pm in pms.iter_mut() {
            let mut z_sets = RobSets::default();
            pm.z_terms = grouped_terms(&pm.z_pairs, &mut z_sets);
            pm.z_sets = z_sets;
            let mut k_sets = RobSets::default();
            for row in 0..2 {
                pm.k_terms[row] = grouped_terms(&pm.k_pairs[row], &mut k_sets);
            }
            pm.k_sets = k_sets;
            // Jhat: the pairs of each row come in runs of one robot vector, in the order of the
            // vectors; a vector may have terms in one row only (its run in the other is empty),
            // so both rows list the vectors of either, in the order they first appear
            let mut moving: Vec<usize> = Vec::new();
            for p in pm.k_pairs.iter().flatten() {
                if !moving.contains(&p.rob) {
                    moving.push(p.rob);
                }
            }
            let mut runs: [Vec<(usize, usize)>; 2] = [Vec::new(), Vec::new()];
            for (row, run) in runs.iter_mut().enumerate() {
                let mut cols: Vec<(usize, usize)> = Vec::new();
                for &rob in &moving {
                    let list: Vec<(usize, usize)> = pm.k_pairs[row]
                        .iter()
                        .filter(|p| p.rob == rob)
                        .map(|p| (p.cam, p.param.unwrap_or(nk)))
                        .collect();
                    let class = match pm.k_classes[row]
                        .iter()
                        .position(|&(a, b)| cols[a..b] == list[..])
                    {
                        Some(c) => c,
                        None => {
                            let a = cols.len();
                            cols.extend_from_slice(&list);
                            pm.k_classes[row].push((a, cols.len()));
                            pm.k_classes[row].len() - 1
                        }
                    };
                    run.push((rob, class));
                }
                pm.k_cols[row] = cols;
            }
            pm.k_groups = runs[0]
                .iter()
                .zip(&runs[1])
                // velocity rows only hold moving vectors (frame is Some)
                .map(|(&(rob, cu), &(_, cv))| (rob, robs[rob].frame.unwrap_or(0), [cu, cv]))
                .collect();
        }
        Ok(VisionModel {
            robs,
            n,
            quantities: uncertain.to_vec(),
            quantity_names,
            points: pms,
            mono_z,
            mono_k,
            names_z,
            names_k,
        })
    }

    /// Number of joints.
    pub fn dof(&self) -> usize {
        self.n
    }
    /// Number of feature points m.
    pub fn n_points(&self) -> usize {
        self.points.len()
    }
    /// Number of depth parameters.
    pub fn n_theta_z(&self) -> usize {
        self.mono_z.len()
    }
    /// Number of kinematic parameters.
    pub fn n_theta_k(&self) -> usize {
        self.mono_k.len()
    }
    /// Names of theta_z (products of uncertain quantities, `*`-joined).
    pub fn theta_z_names(&self) -> &[String] {
        &self.names_z
    }
    /// Names of theta_k.
    pub fn theta_k_names(&self) -> &[String] {
        &self.names_k
    }
    /// The uncertain quantities and their names.
    pub fn quantities(&self) -> &[Quantity] {
        &self.quantities
    }
    pub fn quantity_names(&self) -> &[String] {
        &self.quantity_names
    }

    /// `(theta_z, theta_k)` of a model with the same structure (same uncertain quantities): the
    /// initial estimates from the nominal model, the truth from the plant.
    pub fn values(
        &self,
        chain: &SerialChain,
        cam: &PinholeCamera,
        points: &[FeaturePoint],
    ) -> (DVector<f64>, DVector<f64>) {
        let qv: Vec<f64> = self
            .quantities
            .iter()
            .map(|q| q.value(chain, cam, points))
            .collect();
        let eval = |m: &Mono| m.iter().map(|&k| qv[k as usize]).product::<f64>();
        (
            DVector::from_iterator(self.mono_z.len(), self.mono_z.iter().map(eval)),
            DVector::from_iterator(self.mono_k.len(), self.mono_k.iter().map(eval)),
        )
    }

    /// A preallocated evaluation buffer.
    pub fn workspace(&self) -> VisionEval {
        let m = self.points.len();
        let nr = self.robs.len();
        // the largest of two per-point counts over the points
        let most =
            |f: fn(&PointModel) -> [usize; 2]| self.points.iter().flat_map(f).max().unwrap_or(0);
        let n_cam = most(|p| [p.cam[1].len(), p.cam[2].len()]);
        let n_sets = most(|p| [p.z_sets.ranges.len(), p.k_sets.ranges.len()]);
        let n_classes = most(|p| [p.k_classes[0].len(), p.k_classes[1].len()]);
        VisionEval {
            z_hat: DVector::zeros(m),
            z_hat_dot: DVector::zeros(m),
            y_z: DMatrix::zeros(m, self.mono_z.len()),
            y_z0: DVector::zeros(m),
            y_k: DMatrix::zeros(2 * m, self.mono_k.len()),
            y_k0: DVector::zeros(2 * m),
            jhat: DMatrix::zeros(2 * m, self.n),
            jhat_dot: DMatrix::zeros(2 * m, self.n),
            rho: vec![Vector3::zeros(); nr],
            rho_dot: vec![Vector3::zeros(); nr],
            omega: vec![Vector3::zeros(); self.n],
            axis_dot: vec![Vector3::zeros(); self.n],
            gf: vec![Vector3::zeros(); 2 * self.n],
            gdf: vec![Vector3::zeros(); 2 * self.n],
            th_ext: vec![0.0; self.mono_k.len() + 1],
            thr_ext: vec![0.0; self.mono_k.len() + 1],
            cam_e: vec![Vector3::zeros(); 2 * n_cam],
            cam_ed: vec![Vector3::zeros(); 2 * n_cam],
            set_sum: vec![Vector3::zeros(); n_sets],
            set_sum_dot: vec![Vector3::zeros(); n_sets],
            l_eff: vec![Vector3::zeros(); 2 * n_classes],
            l_eff_dot: vec![Vector3::zeros(); 2 * n_classes],
        }
    }

    /// Everything at once: [`Self::regressors`] then [`Self::jacobians`].
    #[allow(clippy::too_many_arguments)]
    pub fn evaluate(
        &self,
        kin: &Kinematics,
        qd: &[f64],
        x: &[f64],
        xdot: &[f64],
        theta_z: &[f64],
        theta_k: &[f64],
        theta_z_rate: &[f64],
        theta_k_rate: &[f64],
        out: &mut VisionEval,
    ) {
        self.regressors(kin, qd, x, theta_z, out);
        self.jacobians(kin, x, xdot, theta_k, theta_z_rate, theta_k_rate, out);
    }

    /// The regressors at `(q, qd)` (`kin` already updated at q with the controller's nominal
    /// chain) and measured image points `x` (2m, `[u0, v0, u1, v1, ...]`): Y_z, y_z0, z_hat,
    /// Y_k, y_k0, and the part of z_hat_dot that does not depend on the estimates' rates.
    /// Allocation-free.
    #[inline(always)]
    pub fn regressors(
        &self,
        kin: &Kinematics,
        qd: &[f64],
        x: &[f64],
        theta_z: &[f64],
        out: &mut VisionEval,
    ) {
        let n = self.n;
        let (m, m2) = (self.points.len(), 2 * self.points.len());
        let mut w = Vector3::zeros();
        for (j, qdj) in qd.iter().enumerate().take(n) {
            out.axis_dot[j] = w.cross(&kin.axis[j]);
            w += kin.axis[j] * *qdj;
            out.omega[j] = w;
        }
        // (slice fills: nalgebra's own fill of a dynamic matrix writes entry by entry)
        out.y_z.as_mut_slice().fill(0.0);
        out.y_k.as_mut_slice().fill(0.0);
        for (k, r) in self.robs.iter().enumerate() {
            let (rho, rho_dot) = match r.frame {
                Some(f) => {
                    let rho = kin.rot[f] * r.v;
                    (rho, out.omega[f].cross(&rho))
                }
                None => (r.v, Vector3::zeros()),
            };
            out.rho[k] = rho;
            out.rho_dot[k] = rho_dot;
        }
        for (i, pm) in self.points.iter().enumerate() {
            let (rho, rho_dot) = (&out.rho[..], &out.rho_dot[..]);
            for (s, &(a, b)) in pm.z_sets.ranges.iter().enumerate() {
                let (mut r, mut rd) = (Vector3::zeros(), Vector3::zeros());
                for &k in &pm.z_sets.robs[a..b] {
                    r += rho[k];
                    rd += rho_dot[k];
                }
                out.set_sum[s] = r;
                out.set_sum_dot[s] = rd;
            }
            let (mut z0, mut z0d, mut zh, mut zhd) = (0.0, 0.0, 0.0, 0.0);
            for t in &pm.z_terms {
                let c = &pm.cam[0][t.cam];
                let y = c.c0 * c.ell.dot(&out.set_sum[t.set]);
                let yd = c.c0 * c.ell.dot(&out.set_sum_dot[t.set]);
                match t.param {
                    Some(p) => {
                        out.y_z.as_mut_slice()[p * m + i] += y;
                        zh += y * theta_z[p];
                        zhd += yd * theta_z[p];
                    }
                    None => {
                        z0 += y;
                        z0d += yd;
                    }
                }
            }
            out.y_z0[i] = z0;
            out.z_hat[i] = z0 + zh;
            out.z_hat_dot[i] = z0d + zhd;
            for (s, &(a, b)) in pm.k_sets.ranges.iter().enumerate() {
                let mut rd = Vector3::zeros();
                for &k in &pm.k_sets.robs[a..b] {
                    rd += rho_dot[k];
                }
                out.set_sum_dot[s] = rd;
            }
            let xi = Vector2::new(x[2 * i], x[2 * i + 1]);
            for row in 0..2 {
                let r_out = 2 * i + row;
                let cams = &pm.cam[row + 1];
                let mut y0 = 0.0;
                for t in &pm.k_terms[row] {
                    let c = &cams[t.cam];
                    let y = c.coef(&xi) * c.ell.dot(&out.set_sum_dot[t.set]);
                    match t.param {
                        Some(p) => out.y_k.as_mut_slice()[p * m2 + r_out] += y,
                        None => y0 += y,
                    }
                }
                out.y_k0[r_out] = y0;
            }
        }
    }

    /// After [`Self::regressors`]: Jhat (34) and its total time derivative (along qd, xdot and
    /// the estimates' rates), and the rate terms of z_hat_dot. Allocation-free.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    pub fn jacobians(
        &self,
        kin: &Kinematics,
        x: &[f64],
        xdot: &[f64],
        theta_k: &[f64],
        theta_z_rate: &[f64],
        theta_k_rate: &[f64],
        out: &mut VisionEval,
    ) {
        let (n, nk) = (self.n, self.mono_k.len());
        let (m, m2) = (self.points.len(), 2 * self.points.len());
        out.th_ext[..nk].copy_from_slice(&theta_k[..nk]);
        out.th_ext[nk] = 1.0;
        out.thr_ext[..nk].copy_from_slice(&theta_k_rate[..nk]);
        out.thr_ext[nk] = 0.0;
        for (i, pm) in self.points.iter().enumerate() {
            let mut zr = 0.0;
            for (p, r) in theta_z_rate.iter().enumerate().take(self.mono_z.len()) {
                zr += out.y_z.as_slice()[p * m + i] * r;
            }
            out.z_hat_dot[i] += zr;
            let xi = Vector2::new(x[2 * i], x[2 * i + 1]);
            let xdi = Vector2::new(xdot[2 * i], xdot[2 * i + 1]);
            let link = pm.link;
            // each camera factor of the u and v rows at x and xdot
            let off = out.cam_e.len() / 2;
            for row in 0..2 {
                for (k, c) in pm.cam[row + 1].iter().enumerate() {
                    out.cam_e[row * off + k] = c.ell * c.coef(&xi);
                    out.cam_ed[row * off + k] = c.ell * c.coef_dot(&xdi);
                }
            }
            // the effective camera vector of each class, and its rate
            let offc = out.l_eff.len() / 2;
            for row in 0..2 {
                for (cl, &(a, b)) in pm.k_classes[row].iter().enumerate() {
                    let mut l_eff = Vector3::zeros();
                    let mut l_eff_dot = Vector3::zeros();
                    for &(cam, col) in &pm.k_cols[row][a..b] {
                        let (e, ed) = (&out.cam_e[row * off + cam], &out.cam_ed[row * off + cam]);
                        let t = out.th_ext[col];
                        l_eff += e * t;
                        l_eff_dot += ed * t + e * out.thr_ext[col];
                    }
                    out.l_eff[row * offc + cl] = l_eff;
                    out.l_eff_dot[row * offc + cl] = l_eff_dot;
                }
            }
            let gf = &mut out.gf[..2 * (link + 1)];
            let gdf = &mut out.gdf[..2 * (link + 1)];
            gf.fill(Vector3::zeros());
            gdf.fill(Vector3::zeros());
            // the u and v rows hold the same robot vectors in the same order: one pass
            for &(rob, f, cls) in &pm.k_groups {
                let rho = out.rho[rob];
                let rho_dot = out.rho_dot[rob];
                for (row, cl) in cls.into_iter().enumerate() {
                    let l_eff = &out.l_eff[row * offc + cl];
                    let l_eff_dot = &out.l_eff_dot[row * offc + cl];
                    // Jhat[r, j] += axis_j . (rho x L_eff) for j <= f: accumulate per frame
                    gf[2 * f + row] += rho.cross(l_eff);
                    gdf[2 * f + row] += rho_dot.cross(l_eff) + rho.cross(l_eff_dot);
                }
            }
            // suffix sums over the frames: joint j moves every vector of frames f >= j;
            // the joints after the point's link do not move it
            let (mut au, mut av) = (Vector3::zeros(), Vector3::zeros());
            let (mut adu, mut adv) = (Vector3::zeros(), Vector3::zeros());
            let (jh, jd) = (out.jhat.as_mut_slice(), out.jhat_dot.as_mut_slice());
            let (ru, rv) = (2 * i, 2 * i + 1);
            for j in (0..=link).rev() {
                au += gf[2 * j];
                av += gf[2 * j + 1];
                adu += gdf[2 * j];
                adv += gdf[2 * j + 1];
                let (a, ad) = (&kin.axis[j], &out.axis_dot[j]);
                jh[j * m2 + ru] = a.dot(&au);
                jh[j * m2 + rv] = a.dot(&av);
                jd[j * m2 + ru] = ad.dot(&au) + a.dot(&adu);
                jd[j * m2 + rv] = ad.dot(&av) + a.dot(&adv);
            }
            for j in link + 1..n {
                jh[j * m2 + ru] = 0.0;
                jh[j * m2 + rv] = 0.0;
                jd[j * m2 + ru] = 0.0;
                jd[j * m2 + rv] = 0.0;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantity_names_parse_back() {
        let (chain, _) = crate::models::robot::chain::presets::ur5();
        let pts = [FeaturePoint {
            link: 5,
            offset: Vector3::new(0.0, 0.1, 0.0),
        }];
        let names: Vec<String> = [
            "link_translations",
            "point_offsets",
            "camera_position",
            "alpha_x",
            "u0",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        let qs = Quantity::parse(&names, &chain, &pts, "uncertain").unwrap();
        let back: Vec<String> = qs.iter().map(|q| q.name(&chain)).collect();
        assert_eq!(
            Quantity::parse(&back, &chain, &pts, "uncertain").unwrap(),
            qs
        );
        assert!(Quantity::parse(&["nope".to_string()], &chain, &pts, "uncertain").is_err());
    }

    /// `R_f(q) v` is constant exactly when v lies along the axes of joints 0..=f (here: along
    /// a tilted first axis, so that `R_0 v` carries rounding), whatever the length of v: a
    /// point 1 mm or 1 km out along the axis is constant, one off it is not.
    #[test]
    fn constancy_is_along_the_axes_whatever_the_length() {
        let (mut chain, _) = crate::models::robot::chain::presets::ur5();
        let axis = Vector3::new(1.0, 2.0, 3.0).normalize();
        chain.joints[0].axis = axis;
        let off = axis.cross(&Vector3::x()).normalize();
        let probes = Probes::of(&chain);
        for len in [1e-3, 1.0, 1e3] {
            assert!(
                is_constant(&probes, 0, &(axis * len)),
                "{len} along the axis"
            );
            assert!(!is_constant(&probes, 0, &(off * len)), "{len} off the axis");
            assert!(
                !is_constant(&probes, 1, &(axis * len)),
                "{len} moved by joint 1"
            );
        }
        assert!(is_constant(&probes, 0, &Vector3::zeros()));
    }
}
