//! The pieces of a row: camera factors times robot vectors, grouped into monomials of the
//! uncertain scalars, and the probes that find the terms that vanish.

use nalgebra::{Vector2, Vector3};

use crate::models::robot::chain::{Kinematics, SerialChain};

/// A monomial: a sorted set of uncertain quantity indices (the empty set is "known").
pub(super) type Mono = Vec<u16>;

pub(super) fn mono_union(a: &Mono, b: &Mono) -> Mono {
    let mut m: Mono = a.iter().chain(b.iter()).copied().collect();
    m.sort_unstable();
    m
}

/// A camera-side factor of one row: `(c0 + cu x_u + cv x_v) * ell' (robot vector)`.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct CamFactor {
    pub(super) ell: Vector3<f64>,
    pub(super) c0: f64,
    pub(super) cu: f64,
    pub(super) cv: f64,
}

impl CamFactor {
    #[inline]
    pub(super) fn coef(&self, x: &Vector2<f64>) -> f64 {
        self.c0 + self.cu * x[0] + self.cv * x[1]
    }
    #[inline]
    pub(super) fn coef_dot(&self, xdot: &Vector2<f64>) -> f64 {
        self.cu * xdot[0] + self.cv * xdot[1]
    }
}

/// A robot-side vector `R_frame(q) v` (`frame = None`: the base, constant).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct RobotVector {
    pub(super) frame: Option<usize>,
    pub(super) v: Vector3<f64>,
}

/// One product term of a row: camera factor `cam` times robot vector `rob`, multiplied by the
/// lumped parameter `param` (or 1 when everything in it is known).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Pair {
    pub(super) cam: usize,
    pub(super) rob: usize,
    pub(super) param: Option<usize>,
}

/// Sets of robot vectors (indices into the model's shared list): set `s` is
/// `robs[ranges[s].0..ranges[s].1]`.
#[derive(Debug, Clone, PartialEq, Default)]
pub(super) struct RobSets {
    pub(super) ranges: Vec<(usize, usize)>,
    pub(super) robs: Vec<usize>,
}

impl RobSets {
    /// The index of `set`, appended if new.
    pub(super) fn intern(&mut self, set: &[usize]) -> usize {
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
pub(super) struct Term {
    pub(super) cam: usize,
    pub(super) param: Option<usize>,
    pub(super) set: usize,
}

/// `pairs` grouped by (camera factor, parameter) in order of appearance, known ones first (the
/// evaluation loop then branches predictably).
pub(super) fn grouped_terms(pairs: &[Pair], sets: &mut RobSets) -> Vec<Term> {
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
pub(super) struct Probes(pub(super) Vec<Kinematics>);

impl Probes {
    pub(super) fn of(chain: &SerialChain) -> Self {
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
    pub(super) fn rates<'a>(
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
pub(super) fn is_constant(probes: &Probes, f: usize, v: &Vector3<f64>) -> bool {
    let tol = 1e-12 * v.norm();
    probes.rates(f, v).all(|w| w.norm() <= tol)
}

/// Whether a depth-row term `ell' R_f(q) v` is zero for every q (a camera axis orthogonal to
/// a vector that stays in a plane, like a horizontal link moved by a vertical first joint).
pub(super) fn depth_term_vanishes(probes: &Probes, ell: &Vector3<f64>, r: &RobotVector) -> bool {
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
pub(super) fn velocity_term_vanishes(
    probes: &Probes,
    ell: &Vector3<f64>,
    f: usize,
    v: &Vector3<f64>,
) -> bool {
    let tol = 1e-12 * ell.norm() * v.norm();
    probes.rates(f, v).all(|w| ell.dot(&w).abs() <= tol)
}
