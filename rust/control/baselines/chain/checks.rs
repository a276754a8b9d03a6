//! The checks the chain baselines share: their model, paths and measurements.

use crate::algebra::error::{Cause, Error, Result};
use crate::algebra::trajectory::Trajectory;
use crate::control::sampled::Command;
use crate::control::tracker::MultiMeasurement;
use crate::models::camera::vision::{validate_points, FeaturePoint, PinholeCamera};
use crate::models::robot::chain::SerialChain;

pub(super) fn check_model(
    chain: &SerialChain,
    camera: &PinholeCamera,
    points: &[FeaturePoint],
    prefix: &str,
) -> Result<()> {
    chain.validate(&format!("{prefix}.robot"))?;
    camera.validate(&format!("{prefix}.camera"))?;
    validate_points(points, chain.dof()).map_err(|e| match e {
        Error::Config {
            field,
            expected,
            got,
        } => Error::Config {
            field: format!("{prefix}.{field}"),
            expected,
            got,
        },
        other => other,
    })
}

pub(super) fn check_paths(paths: &[Trajectory], m: usize) -> Result<()> {
    if paths.len() != m {
        return Err(Error::config(
            "baseline.trajectory",
            format!("{m} paths, one per point"),
            paths.len(),
        ));
    }
    for (i, p) in paths.iter().enumerate() {
        p.validate(&format!("baseline.trajectory[{i}]"))?;
    }
    Ok(())
}

/// The lengths and finiteness of a baseline's measurement, and the lengths of its command
/// buffers (n torques, 2m desired coordinates).
#[inline]
pub(super) fn check_update(
    m: &MultiMeasurement,
    cmd: &Command,
    n: usize,
    pts: usize,
) -> std::result::Result<(), Cause> {
    if m.q.len() != n || m.qd.len() != n || m.x.len() != 2 * pts || m.xdot.len() != 2 * pts {
        return Err(Cause::WrongLength(
            "a measurement (q, qd of n joints; x, xdot of 2m coordinates)",
        ));
    }
    let fin = |v: &[f64]| v.iter().fold(true, |ok, x| ok & x.is_finite());
    if !(m.t.is_finite() && fin(m.q) && fin(m.qd)) {
        return Err(Cause::NonFiniteInput("the joint measurement (t, q, qd)"));
    }
    if !(fin(m.x) && fin(m.xdot)) {
        return Err(Cause::NonFiniteInput("the image measurement (x, xdot)"));
    }
    if cmd.u.len() != n || cmd.x_d.len() != 2 * pts || cmd.xd_d.len() != 2 * pts {
        return Err(Cause::WrongLength("the command buffers"));
    }
    Ok(())
}
