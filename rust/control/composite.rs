//! Composite adaptation: theta_k and theta_z learnt from the camera's frames as well as from the
//! image error (Slotine and Li's composite adaptive control, on the identity (7)/(44) the laws
//! (22)-(23)/(42)-(43) rest on).
//!
//! **Why.** The laws (22)-(23) are gradients of the image error. Behind a camera the measured
//! image velocity is a filtered difference of frames a latency late, so the identity
//! `Zhat xdot = Jhat qd` that they exploit is out of step with the encoders; and the directions
//! of theta_k that a path excites differ by orders of magnitude, so a gradient law learns the
//! weak ones in hours (docs/loop-design.md, "Composite adaptation").
//!
//! **What.** Each new frame `x_b` (exposed at `t_b`) and the previous one `x_a` (at `t_a`)
//! give, with the encoders read at the two exposures ([`EncoderHistory`]),
//!
//! ```text
//! x_b - x_a = Zhat^-1(q_m) Jhat(q_m, x_m) (q_b - q_a) + eps,      e = (x_b - x_a) - dx_hat
//! ```
//!
//! (`q_m`, `x_m` half way; [`Tracker::frame_prediction`], second order in the motion). With `W`
//! the derivative of `dx_hat` in `theta = (theta_k, theta_z)`, the estimate is the recursive
//! least squares of the frames' output error with the prior `diag(L_k, L_z)`:
//!
//! ```text
//! P^-1 = diag(L_k, L_z)^-1 + Omega,   Omega += Gamma W' W,   theta += Gamma P W' e,
//! ```
//!
//! at each frame (`Gamma = rho(t_b) Gamma_0`, `Gamma_0` =
//! [`crate::control::tracker::Gains::composite`], 1/px^2, `rho` the schedule
//! [`crate::control::tracker::Ramp`] at the newer frame's exposure: the frames of the initial
//! transient, whose large corrections would cost the transient's error, weigh as little as the
//! image error's part of the learning then), and between frames the laws (22)-(23) run with
//! `rho(t) P` in place of `rho(t) diag(L_k, L_z)`. The output error
//! keeps the frames' noise additive (fitting `Zhat dx = Jhat dq` instead multiplies it with the
//! depth estimate and biases theta_z towards zero).
//!
//! **The guarantee.** V (26)/(46) with `1/2 dth' P^-1 dth / rho(t)` in place of the kinematic
//! and depth terms: between frames P is constant and the feedback terms cancel as in (27)-(31)
//! (the cancellation needs only `(rho P)^-1 rho P = I`); rho never decreases. At a frame, in the
//! exact case (`e = -W dth`), the update is the information form of a Kalman step,
//! `dth+ = P+ P^-1 dth`, so `dth+' P+^-1 dth+ = dth' P^-1 P+ P^-1 dth <= dth' P^-1 dth`
//! (`P+ <= P`). The box of (24) is kept by the projection in P's metric (the nearest
//! point of the box in `|.|_{P^-1}`), which moves no estimate farther from a truth inside the
//! box in that norm. Allocation-free once built.

use nalgebra::DMatrix;

use crate::algebra::error::{Cause, Error, Result};
use crate::algebra::spd;
use crate::control::history::EncoderHistory;
use crate::control::tracker::{
    Bounds, CameraModel, DynSizes, MultiEstimates, RobotModel, Sizes, Tracker, Workspace,
};

/// The shortest time between the two frames of a pair (s): a newer frame pairs with the pair's
/// first one once it is at least 0.9 of this later (the frames of a camera up to 60 frames/s
/// pair in turn, a faster one's every few frames). Over a shorter baseline the joints' motion
/// is too few encoder steps: 16-bit encoders resolve 9.6e-5 rad, a joint at 0.5 rad/s moves 8.3
/// mrad in 1/60 s (86 steps) but 0.5 mrad in 1 ms (5 steps), and the pair's regressor carries
/// that quantisation.
pub const PAIR_BASELINE: f64 = 1.0 / 60.0;

/// The composite adaptation's state (see the module documentation).
#[derive(Debug, Clone)]
pub struct Composite<R: RobotModel, C: CameraModel<R>, S: Sizes> {
    gamma: f64,
    n: usize,
    m2: usize,
    nk: usize,
    nz: usize,
    /// `diag(L_k, L_z)^-1` (k x k, k = n_k + n_z), `P^-1` and `P`, column-major.
    l_inv: Vec<f64>,
    /// `W P` (2m x k) and `S` (2m x 2m), the Kalman step's buffers.
    wp: Vec<f64>,
    s: Vec<f64>,
    info: Vec<f64>,
    gain: Vec<f64>,
    history: EncoderHistory,
    /// The exposure of the pair's first frame, and of the newest frame seen.
    last_exposure: f64,
    seen_exposure: f64,
    has_prev: bool,
    q_prev: Vec<f64>,
    x_prev: Vec<f64>,
    q_e: Vec<f64>,
    q_m: Vec<f64>,
    dq: Vec<f64>,
    x_m: Vec<f64>,
    dxh: Vec<f64>,
    e: Vec<f64>,
    /// `W` (2m x k), `theta` stacked and its unprojected copy (k), the projection's buffers.
    w: Vec<f64>,
    theta: Vec<f64>,
    theta_u: Vec<f64>,
    side: Vec<i8>,
    idx: Vec<usize>,
    sub: Vec<f64>,
    nu: Vec<f64>,
    ws: Workspace<R, C, S>,
}

fn block_inverse(out: &mut [f64], k: usize, at: usize, l: &DMatrix<f64>) -> Result<()> {
    let d = l.nrows();
    let (mut work, mut col, mut inv) = (vec![0.0; d * d], vec![0.0; d], vec![0.0; d * d]);
    if !spd::inverse(l.as_slice(), d, &mut work, &mut col, &mut inv) {
        return Err(Error::config(
            "gains.l_k",
            "symmetric positive definite L_k and L_z (the composite adaptation's prior)",
            "a matrix that is not positive definite",
        ));
    }
    for j in 0..d {
        for i in 0..d {
            out[(at + j) * k + at + i] = inv[j * d + i];
        }
    }
    Ok(())
}

impl<R: RobotModel, C: CameraModel<R>, S: Sizes> Composite<R, C, S> {
    /// For the tracker's gains (`gains.composite > 0`), its encoders read into `history` (long
    /// enough to reach a frame's exposure from its delivery, [`EncoderHistory::reaching`]).
    pub fn new(tracker: &Tracker<R, C, S>, history: EncoderHistory) -> Result<Self> {
        let DynSizes { n, m, nk, nz, .. } = tracker.dims();
        let g = &tracker.gains;
        if !(g.composite.is_finite() && g.composite > 0.0) {
            return Err(Error::config(
                "gains.composite",
                "a finite number > 0 for the composite adaptation",
                g.composite,
            ));
        }
        let (m2, k) = (2 * m, nk + nz);
        let mut l_inv = vec![0.0; k * k];
        block_inverse(&mut l_inv, k, 0, &g.l_k)?;
        block_inverse(&mut l_inv, k, nk, &g.l_z)?;
        let mut c = Composite {
            gamma: g.composite,
            n,
            m2,
            nk,
            nz,
            l_inv,
            wp: vec![0.0; m2 * k],
            s: vec![0.0; m2 * m2],
            info: vec![0.0; k * k],
            gain: vec![0.0; k * k],
            history,
            last_exposure: f64::NAN,
            seen_exposure: f64::NAN,
            has_prev: false,
            q_prev: vec![0.0; n],
            x_prev: vec![0.0; m2],
            q_e: vec![0.0; n],
            q_m: vec![0.0; n],
            dq: vec![0.0; n],
            x_m: vec![0.0; m2],
            dxh: vec![0.0; m2],
            e: vec![0.0; m2],
            w: vec![0.0; m2 * k],
            theta: vec![0.0; k],
            theta_u: vec![0.0; k],
            side: vec![0; nz],
            idx: vec![0; nz],
            sub: vec![0.0; nz * nz],
            nu: vec![0.0; nz],
            ws: tracker.workspace(),
        };
        // P = diag(L_k, L_z) to the last bit (the gradient laws' gains), P^-1 its inverse
        for (blk, at) in [(&g.l_k, 0), (&g.l_z, nk)] {
            let d = blk.nrows();
            for j in 0..d {
                for i in 0..d {
                    c.gain[(at + j) * k + at + i] = blk[(i, j)];
                }
            }
        }
        c.info.copy_from_slice(&c.l_inv);
        Ok(c)
    }

    /// The gain matrix P (k x k, column-major): the laws (22)-(23) run with `rho(t) P`.
    #[inline]
    pub fn gain(&self) -> &[f64] {
        &self.gain
    }

    /// `P^-1` (k x k): V's metric for the kinematic and depth estimates (over `rho(t)`).
    #[inline]
    pub fn information(&self) -> &[f64] {
        &self.info
    }

    /// At a control instant `t` with the encoders' `q` and the held frame `x`, exposed at
    /// `exposure`: records q, and when the frame is new, learns from it and the previous one
    /// (theta_k, theta_z updated in place, then projected into `bounds`). Returns whether P
    /// changed (then [`Self::gain`] is the new one).
    #[allow(clippy::too_many_arguments)]
    pub fn update(
        &mut self,
        tracker: &Tracker<R, C, S>,
        t: f64,
        q: &[f64],
        x: &[f64],
        exposure: f64,
        theta_k: &mut [f64],
        theta_z: &mut [f64],
    ) -> std::result::Result<bool, Cause> {
        self.history.push(t, q);
        if !exposure.is_finite() || exposure == self.seen_exposure {
            return Ok(false);
        }
        self.seen_exposure = exposure;
        if self.has_prev && exposure - self.last_exposure < 0.9 * PAIR_BASELINE {
            return Ok(false); // too close to the pair's first frame: the next one pairs with it
        }
        self.history.q_at(exposure, &mut self.q_e);
        let mut learnt = false;
        if self.has_prev && exposure > self.last_exposure {
            let (n, m2, nk) = (self.n, self.m2, self.nk);
            let k = nk + self.nz;
            for j in 0..n {
                self.q_m[j] = 0.5 * (self.q_prev[j] + self.q_e[j]);
                self.dq[j] = self.q_e[j] - self.q_prev[j];
            }
            for ((xm, xp), xb) in self.x_m.iter_mut().zip(&self.x_prev).zip(&x[..m2]) {
                *xm = 0.5 * (xp + xb);
            }
            let est = MultiEstimates {
                theta_d: &[],
                theta_k,
                theta_z,
            };
            tracker.frame_prediction(
                &self.q_m,
                &self.dq,
                &self.x_m,
                &est,
                &mut self.ws,
                &mut self.dxh,
                &mut self.w,
            )?;
            for (((e, xb), xp), d) in self
                .e
                .iter_mut()
                .zip(&x[..m2])
                .zip(&self.x_prev)
                .zip(&self.dxh)
            {
                *e = (xb - xp) - d;
            }
            // the Kalman step in covariance form (continuous as Gamma -> 0, where P stays
            // diag(L_k, L_z) to the last bit): S = W P W' + I / Gamma = L_S L_S',
            // U = L_S^-1 W P, theta += U' L_S^-1 e, P -= U' U
            // the frame's weight rides the schedule rho (module documentation)
            let (g, w) = (self.gamma * tracker.gains.ramp.at(exposure), &self.w);
            for j in 0..k {
                for r in 0..m2 {
                    let mut acc = 0.0;
                    for i in 0..k {
                        acc += w[i * m2 + r] * self.gain[j * k + i];
                    }
                    self.wp[j * m2 + r] = acc;
                }
            }
            for s_ in 0..m2 {
                for r in 0..m2 {
                    let mut acc = if r == s_ { 1.0 / g } else { 0.0 };
                    for j in 0..k {
                        acc += self.wp[j * m2 + r] * w[j * m2 + s_];
                    }
                    self.s[s_ * m2 + r] = acc;
                }
            }
            if !spd::cholesky(&mut self.s, m2) {
                return Err(Cause::NotFinite("the composite adaptation's gain matrix P"));
            }
            // U = L_S^-1 W P (columns of W P), v = L_S^-1 e: forward substitution
            let forward = |l: &[f64], b: &mut [f64]| {
                for i in 0..m2 {
                    let mut acc = b[i];
                    for c in 0..i {
                        acc -= l[c * m2 + i] * b[c];
                    }
                    b[i] = acc / l[i * m2 + i];
                }
            };
            for j in 0..k {
                forward(&self.s, &mut self.wp[j * m2..(j + 1) * m2]);
            }
            forward(&self.s, &mut self.e);
            for j in 0..k {
                let mut acc = 0.0;
                for r in 0..m2 {
                    acc += self.wp[j * m2 + r] * self.e[r];
                }
                if j < nk {
                    theta_k[j] += acc;
                } else {
                    theta_z[j - nk] += acc;
                }
            }
            for j in 0..k {
                for i in 0..=j {
                    let mut acc = 0.0;
                    for r in 0..m2 {
                        acc += self.wp[i * m2 + r] * self.wp[j * m2 + r];
                    }
                    self.gain[j * k + i] -= acc;
                    if i != j {
                        self.gain[i * k + j] -= acc;
                    }
                }
            }
            // P^-1 += Gamma W' W (V's metric)
            for j in 0..k {
                for i in 0..=j {
                    let mut acc = 0.0;
                    for r in 0..m2 {
                        acc += w[i * m2 + r] * w[j * m2 + r];
                    }
                    self.info[j * k + i] += g * acc;
                    if i != j {
                        self.info[i * k + j] += g * acc;
                    }
                }
            }
            if (0..k).any(|i| !(self.gain[i * k + i] > 0.0 && self.gain[i * k + i].is_finite())) {
                return Err(Cause::NotFinite("the composite adaptation's gain matrix P"));
            }
            if !(theta_k.iter().all(|v| v.is_finite()) && theta_z.iter().all(|v| v.is_finite())) {
                return Err(Cause::NotFinite("the composite adaptation's estimates"));
            }
            self.project(&tracker.bounds, theta_k, theta_z);
            learnt = true;
        }
        self.q_prev.copy_from_slice(&self.q_e);
        self.x_prev.copy_from_slice(x);
        self.last_exposure = exposure;
        self.has_prev = true;
        Ok(learnt)
    }

    /// The nearest point of the box of (24) in P's metric (`|.|_{P^-1}`), theta_k moving with
    /// theta_z: with the active bounds A, `theta = theta_u + P E_A (E_A' P E_A)^-1 (b_A -
    /// theta_u,A)`, the set found by adding violated bounds and dropping those whose multiplier
    /// has the wrong sign (KKT). A no-op inside the box.
    pub fn project(&mut self, bounds: &Bounds, theta_k: &mut [f64], theta_z: &mut [f64]) {
        if bounds.contains(theta_z) {
            return;
        }
        let (nk, nz) = (self.nk, self.nz);
        let k = nk + nz;
        self.theta_u[..nk].copy_from_slice(theta_k);
        self.theta_u[nk..].copy_from_slice(theta_z);
        self.theta.copy_from_slice(&self.theta_u);
        for (i, &v) in theta_z.iter().enumerate().take(nz) {
            self.side[i] = if v > bounds.max[i] {
                1
            } else if v < bounds.min[i] {
                -1
            } else {
                0
            };
        }
        for _ in 0..(4 * nz + 4) {
            // theta for the active set
            let mut a = 0;
            for i in 0..nz {
                if self.side[i] != 0 {
                    self.idx[a] = i;
                    a += 1;
                }
            }
            for (r, &i) in self.idx[..a].iter().enumerate() {
                let b = if self.side[i] > 0 {
                    bounds.max[i]
                } else {
                    bounds.min[i]
                };
                self.nu[r] = b - self.theta_u[nk + i];
                for (c, &j) in self.idx[..a].iter().enumerate() {
                    self.sub[c * a + r] = self.gain[(nk + j) * k + nk + i];
                }
            }
            if a > 0 && !spd::cholesky(&mut self.sub[..a * a], a) {
                break; // (P is SPD: only round-off can get here; the clip below still holds)
            }
            if a > 0 {
                spd::solve(&self.sub[..a * a], a, &mut self.nu[..a]);
            }
            for i in 0..k {
                let mut acc = self.theta_u[i];
                for (r, &j) in self.idx[..a].iter().enumerate() {
                    acc += self.gain[(nk + j) * k + i] * self.nu[r];
                }
                self.theta[i] = acc;
            }
            // KKT: an upper bound's multiplier nu <= 0, a lower bound's >= 0
            let mut changed = false;
            for r in 0..a {
                let i = self.idx[r];
                if (self.side[i] > 0 && self.nu[r] > 0.0) || (self.side[i] < 0 && self.nu[r] < 0.0)
                {
                    self.side[i] = 0;
                    changed = true;
                }
            }
            if !changed {
                for i in 0..nz {
                    let v = self.theta[nk + i];
                    if self.side[i] == 0 && v > bounds.max[i] {
                        self.side[i] = 1;
                        changed = true;
                    } else if self.side[i] == 0 && v < bounds.min[i] {
                        self.side[i] = -1;
                        changed = true;
                    }
                }
            }
            if !changed {
                break;
            }
        }
        theta_k.copy_from_slice(&self.theta[..nk]);
        theta_z.copy_from_slice(&self.theta[nk..]);
        bounds.clip(theta_z); // the active bounds exactly (round-off)
    }
}
