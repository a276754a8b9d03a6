//! The closed loop linearised at one of its states: what the stiffness check and the
//! loop-aware verdict behind a camera read (`python/avservo/stiffness.py`,
//! `python/avservo/loop_model.py`).
//!
//! At a state `s = [q, qd, theta_d, theta_k, theta_z]` and time `t` of a [`Loop`] (the true
//! plant and camera, the scenario's controller (20)/(40) with the adaptation laws
//! (21)–(23)/(41)–(43)), [`Loop::linearise`] differentiates, by central differences:
//!
//! - the closed-loop vector field `f(s)` of the continuous-time loop (`a` = df/ds), and the
//!   controller's output `[u, rates](s)` through the true measurement (`jc`);
//! - with `sampled`, the pieces of the sampled-data loop: the plant `[qd, qdd](q, qd, u)` (`jp`,
//!   at the controller's u), the camera's measurement `[x, xdot](q, qd)` (`jm`) and the
//!   controller `[u, rates](q, qd, x, xdot, theta)` (`g`).
//!
//! Each column j is `(f(s + h e_j) - f(s - h e_j)) / 2h` with `h = 1e-6 max(|s_j|, 1)`. A depth
//! parameter held on a bound by the projection (24) (`side` +1 on its lower bound, -1 on its
//! upper one) is differenced on the inside only, `(f(s + 2dh) - f(s + dh)) / dh`, so the
//! projection's switch does not enter. Rates of estimates a controller variant does not adapt
//! (`adapt` false for theta_d, theta_k or theta_z) are zero. One call replaces some hundred
//! evaluations through the bindings; the numbers are those the Python differences gave, up to
//! the rounding of the measurement's arithmetic.

use nalgebra::DMatrix;

use crate::algebra::error::{Cause, Error, Result};
use crate::control::tracker::{CameraModel, MultiEstimates, MultiMeasurement, RobotModel, Sizes};
use crate::loops::continuous::Loop;
use crate::plants::plant::Coupled;

/// The Jacobians of [`Loop::linearise`] at one state (column-major matrices).
#[derive(Debug, Clone)]
pub struct Linearisation {
    /// The vector field at the state, and the controller's torque and rates there.
    pub f0: Vec<f64>,
    pub u0: Vec<f64>,
    pub rates0: Vec<f64>,
    /// The true image and its velocity at the state (2m each).
    pub x0: Vec<f64>,
    pub xdot0: Vec<f64>,
    /// df/ds (len x len).
    pub a: DMatrix<f64>,
    /// d[u, rates]/ds through the true measurement ((n + nt) x len).
    pub jc: DMatrix<f64>,
    /// With `sampled`: d[qd, qdd]/d[q, qd, u] (2n x 3n), d[x, xdot]/d[q, qd] (4m x 2n) and
    /// d[u, rates]/d[q, qd, x, xdot, theta] ((n + nt) x (2n + 4m + nt)); empty otherwise.
    pub jp: DMatrix<f64>,
    pub jm: DMatrix<f64>,
    pub g: DMatrix<f64>,
    /// With `sampled`: the controller's image Jacobian `Zhat^-1 Jhat` (8)/(32) at the state
    /// (2m x n), what its latency compensation (`gains.predict_image`,
    /// [`crate::control::predict::ImagePredictor`]) carries the held frame forward by.
    pub p_hat: DMatrix<f64>,
}

/// The difference step of component `v`.
#[inline]
fn step(v: f64) -> f64 {
    1e-6 * v.abs().max(1.0)
}

/// Central differences of `fun: R^k -> R^rows` at `w` (see the module docs), `side` per
/// component (0, +1 or -1).
fn central<F>(
    w: &[f64],
    side: &[f64],
    rows: usize,
    mut fun: F,
) -> std::result::Result<DMatrix<f64>, Cause>
where
    F: FnMut(&[f64], &mut [f64]) -> std::result::Result<(), Cause>,
{
    let k = w.len();
    let mut out = DMatrix::zeros(rows, k);
    let mut p = w.to_vec();
    let mut hi = vec![0.0; rows];
    let mut lo = vec![0.0; rows];
    for j in 0..k {
        let h = step(w[j]);
        let d = side[j];
        let (a, b, den) = if d == 0.0 {
            (h, -h, 2.0 * h)
        } else {
            (2.0 * d * h, d * h, d * h)
        };
        p[j] = w[j] + a;
        fun(&p, &mut hi)?;
        p[j] = w[j] + b;
        fun(&p, &mut lo)?;
        p[j] = w[j];
        let mut col = out.column_mut(j);
        for i in 0..rows {
            col[i] = (hi[i] - lo[i]) / den;
        }
    }
    Ok(out)
}

impl<P, R, C, S> Loop<P, R, C, S>
where
    P: Coupled<R>,
    R: RobotModel,
    C: CameraModel<R>,
    S: Sizes,
{
    /// The loop linearised at state `s` and time `t` (see the module docs). `side` (len of the
    /// state) marks the components differenced on one side; `adapt` the estimates the
    /// controller variant adapts. `Err` naming `state` for a state of the wrong length, and a
    /// divergence at `t` where the loop cannot be evaluated (a point behind the camera, a depth
    /// estimate <= 0).
    pub fn linearise(
        &self,
        t: f64,
        s: &[f64],
        side: &[f64],
        adapt: [bool; 3],
        sampled: bool,
    ) -> Result<Linearisation> {
        let l = self.layout;
        let (n, len) = (l.n, l.len());
        if s.len() != len || side.len() != len {
            return Err(Error::config(
                "state",
                format!("{len} numbers [q, qd, theta_d, theta_k, theta_z] and as many sides"),
                format!("{} and {}", s.len(), side.len()),
            ));
        }
        let fail = |c: Cause| c.at(t);
        let m2 = 2 * self.tracker.dims().m;
        let nt = len - 2 * n;
        let mut ws = self.work();
        // which state components are rates of a non-adapted estimate
        let mut dead = vec![false; len];
        for (r, a) in [(l.td(), adapt[0]), (l.tk(), adapt[1]), (l.tz(), adapt[2])] {
            for i in r {
                dead[i] = !a;
            }
        }
        let mut u = vec![0.0; n];
        // the vector field and the controller's output through the true measurement
        let mut field =
            |w: &[f64], out: &mut [f64], uo: &mut [f64]| -> std::result::Result<(), Cause> {
                self.field(t, w, &mut ws, out)?;
                uo.copy_from_slice(ws.ctl.u());
                for (o, d) in out.iter_mut().zip(&dead) {
                    if *d {
                        *o = 0.0;
                    }
                }
                Ok(())
            };
        let mut f0 = vec![0.0; len];
        field(s, &mut f0, &mut u).map_err(fail)?;
        let u0 = u.clone();
        let rows = len + n;
        let both = central(s, side, rows, |w, out| {
            let (fo, uo) = out.split_at_mut(len);
            field(w, fo, uo)
        })
        .map_err(fail)?;
        let a = both.rows(0, len).into_owned();
        let mut jc = DMatrix::zeros(n + nt, len);
        jc.rows_mut(0, n).copy_from(&both.rows(len, n));
        jc.rows_mut(n, nt).copy_from(&both.rows(2 * n, nt));
        let rates0 = f0[2 * n..].to_vec();
        let mut ws = self.work();
        let (mut z, mut x0, mut xdot0) = (vec![0.0; m2 / 2], vec![0.0; m2], vec![0.0; m2]);
        self.plant.observe(
            &mut ws.plant,
            &s[..n],
            &s[n..2 * n],
            &mut z,
            &mut x0,
            &mut xdot0,
        );
        let (mut jp, mut jm, mut g, mut p_hat) = (
            DMatrix::zeros(0, 0),
            DMatrix::zeros(0, 0),
            DMatrix::zeros(0, 0),
            DMatrix::zeros(0, 0),
        );
        if sampled {
            let (mut zz, mut xx, mut xxd) = (z.clone(), x0.clone(), xdot0.clone());
            // the plant at the controller's torque
            let w: Vec<f64> = s[..2 * n].iter().chain(&u0).copied().collect();
            jp = central(&w, &vec![0.0; 3 * n], 2 * n, |w, out| {
                let (q, qd, uu) = (&w[..n], &w[n..2 * n], &w[2 * n..]);
                self.plant
                    .observe(&mut ws.plant, q, qd, &mut zz, &mut xx, &mut xxd);
                out[..n].copy_from_slice(qd);
                self.plant
                    .acceleration_observed(&mut ws.plant, q, qd, uu, &mut out[n..])
            })
            .map_err(fail)?;
            // the camera's measurement
            jm = central(&s[..2 * n], &vec![0.0; 2 * n], 2 * m2, |w, out| {
                let (xo, xdo) = out.split_at_mut(m2);
                self.plant
                    .observe(&mut ws.plant, &w[..n], &w[n..], &mut zz, xo, xdo);
                Ok(())
            })
            .map_err(fail)?;
            // the controller on its measurements and estimates
            let w: Vec<f64> = s[..2 * n]
                .iter()
                .chain(&x0)
                .chain(&xdot0)
                .chain(&s[2 * n..])
                .copied()
                .collect();
            let wside: Vec<f64> = std::iter::repeat_n(0.0, 2 * n + 2 * m2)
                .chain(side[2 * n..].iter().copied())
                .collect();
            let ctl = &mut ws.ctl;
            g = central(&w, &wside, n + nt, |w, out| {
                let (q, qd) = (&w[..n], &w[n..2 * n]);
                let (x, xdot) = (&w[2 * n..2 * n + m2], &w[2 * n + m2..2 * n + 2 * m2]);
                let th = &w[2 * n + 2 * m2..];
                let est = MultiEstimates {
                    theta_d: &th[..l.nd],
                    theta_k: &th[l.nd..l.nd + l.nk],
                    theta_z: &th[l.nd + l.nk..],
                };
                let meas = MultiMeasurement { t, q, qd, x, xdot };
                self.tracker.run(&meas, &est, ctl)?;
                out[..n].copy_from_slice(ctl.u());
                let r = &mut out[n..];
                r[..l.nd].copy_from_slice(ctl.rate_d());
                r[l.nd..l.nd + l.nk].copy_from_slice(ctl.rate_k());
                r[l.nd + l.nk..].copy_from_slice(ctl.rate_z());
                for (o, d) in r.iter_mut().zip(&dead[2 * n..]) {
                    if *d {
                        *o = 0.0;
                    }
                }
                Ok(())
            })
            .map_err(fail)?;
            let est = MultiEstimates {
                theta_d: &s[l.td()],
                theta_k: &s[l.tk()],
                theta_z: &s[l.tz()],
            };
            let meas = MultiMeasurement {
                t,
                q: &s[..n],
                qd: &s[n..2 * n],
                x: &x0,
                xdot: &xdot0,
            };
            self.tracker.run(&meas, &est, ctl).map_err(fail)?;
            let cam = &ctl.camera;
            let (jh, zh) = (
                self.tracker.camera.jhat(cam),
                self.tracker.camera.z_hat(cam),
            );
            p_hat = DMatrix::from_fn(m2, n, |r, j| jh[j * m2 + r] / zh[r / 2]);
        }
        Ok(Linearisation {
            f0,
            u0,
            rates0,
            x0,
            xdot0,
            a,
            jc,
            jp,
            jm,
            g,
            p_hat,
        })
    }
}
