//! The checks of a chain, down to a positive definite M(q) at q = 0 (which needs the
//! dynamics).

use std::fmt;

use super::dynamics;
use super::SerialChain;
use crate::algebra::error::{Error, Result};

impl SerialChain {
    /// Checks the chain: at least one joint, one inertial per joint, unit (non-zero) axes,
    /// finite origins, physical inertials, armature and friction >= 0, lower <= upper, finite
    /// gravity, and a positive definite M(q) at q = 0 (a chain whose first joints carry no
    /// inertia at all is singular).
    pub fn validate(&self, prefix: &str) -> Result<()> {
        let n = self.dof();
        if n == 0 {
            return Err(Error::config(
                format!("{prefix}.joints"),
                "at least one revolute joint",
                "none",
            ));
        }
        if self.links.len() != n {
            return Err(Error::config(
                format!("{prefix}.links"),
                format!("one inertial per joint ({n})"),
                self.links.len(),
            ));
        }
        for (i, j) in self.joints.iter().enumerate() {
            if self.joints[..i].iter().any(|o| o.name == j.name) {
                return Err(Error::config(
                    format!("{prefix}.joints[{i}].name"),
                    "distinct joint names (parameters are named after them)",
                    format!("a second '{}'", j.name),
                ));
            }
            // the field is the user's path; the joint's name goes with the value
            let f = |what: &str| format!("{prefix}.joints[{i}].{what}");
            let of = |v: &dyn fmt::Display| format!("{v} (joint '{}')", j.name);
            let t = j.origin.translation.vector;
            let qv = j.origin.rotation.coords;
            if t.iter().any(|v| !v.is_finite()) {
                return Err(Error::config(
                    f("origin_xyz"),
                    "a finite 3-vector (m)",
                    of(&"non-finite"),
                ));
            }
            if qv.iter().any(|v| !v.is_finite()) {
                return Err(Error::config(
                    f("origin_rotation"),
                    "a finite rotation",
                    of(&"non-finite"),
                ));
            }
            let an = j.axis.norm();
            if !(an.is_finite() && (an - 1.0).abs() < 1e-9) {
                return Err(Error::config(
                    f("axis"),
                    "a unit 3-vector",
                    of(&format!("norm {an}")),
                ));
            }
            if j.lower.is_nan() || j.upper.is_nan() || j.lower > j.upper {
                return Err(Error::config(
                    f(if j.lower.is_nan() { "lower" } else { "upper" }),
                    "lower <= upper (rad)",
                    of(&format!("({}, {})", j.lower, j.upper)),
                ));
            }
            if !(j.armature.is_finite() && j.armature >= 0.0) {
                return Err(Error::config(
                    f("armature"),
                    "a finite number >= 0",
                    of(&j.armature),
                ));
            }
            if !(j.friction.is_finite() && j.friction >= 0.0) {
                return Err(Error::config(
                    f("friction"),
                    "a finite number >= 0",
                    of(&j.friction),
                ));
            }
            self.links[i].validate(&format!("{prefix}.links[{i}]"))?;
        }
        if self.gravity.iter().any(|v| !v.is_finite()) {
            return Err(Error::config(
                format!("{prefix}.gravity"),
                "a finite 3-vector (m/s^2)",
                "non-finite",
            ));
        }
        let mut dynws = dynamics::Dynamics::new(self);
        let q = vec![0.0; n];
        let m = dynws.mass_matrix(self, &q);
        if m.clone().cholesky().is_none() {
            return Err(Error::config(
                format!("{prefix}.links"),
                "inertials (and armature) giving a positive definite M(q)",
                "a singular M(q) at q = 0: some joint moves no inertia",
            ));
        }
        Ok(())
    }
}
