//! The image measurement predicted to the control instant from the joint encoders: the
//! controller's compensation of the camera's latency.
//!
//! A camera delivers a frame `latency` after its exposure and holds it for a frame; the
//! encoders read the joints at every control instant. With `P = Zhat^-1 Jhat` the controller's
//! own estimate of the image Jacobian (8)/(32) at its last update, the image now is predicted
//! from the held frame `x_f`, exposed at `t_e`, and the joints' motion since:
//!
//! ```text
//! x_p(t) = x_f + P (q(t) - q(t_e)),        xdot_p(t) = P qd(t),
//! ```
//!
//! `q(t_e)` interpolated linearly between the encoder readings that bracket `t_e`. With
//! `Jhat / zhat` exact the prediction is the image at `t` (to the encoders' resolution and
//! the frame's noise), and the loop sees no delay. With a relative error `d` in the estimate,
//! the part of the image feedback that is delayed is `d` times the motion over the delay: the
//! loop `xdot = -alpha [(1 - d) x(t) + d x(t - tau)]` of one image coordinate is stable for
//! every delay while `d < 1/2` (a delay-independent bound: `1 - d > d`), where without the
//! prediction (`d = 1`) it needs `alpha tau < pi / 2`. The camera then bounds the accuracy
//! (its frames still carry the image's information: the estimates learn from it), not the
//! bandwidth.
//!
//! The ring buffer of encoder readings is sized at construction for the camera's latency and
//! frame period; [`ImagePredictor::predict`] allocates nothing.

use crate::algebra::error::Result;
use crate::control::history::EncoderHistory;

/// The latency compensation's state: the last encoder readings, the image Jacobian estimate
/// of the last update, the exposure time of the held frame, and the predicted measurement.
#[derive(Debug, Clone, PartialEq)]
pub struct ImagePredictor {
    n: usize,
    m2: usize,
    /// The last encoder readings.
    history: EncoderHistory,
    /// `P = Zhat^-1 Jhat` (2m x n, column-major) at the last update, once there has been one.
    p: Vec<f64>,
    has_p: bool,
    /// Exposure time of the held frame (NaN: none given yet).
    frame_time: f64,
    qe: Vec<f64>,
    x: Vec<f64>,
    xdot: Vec<f64>,
}

impl ImagePredictor {
    /// A predictor for n joints and m points that reaches `span` seconds back (the camera's
    /// latency plus a frame period, the oldest a held frame gets) at a control `period`.
    pub fn new(n: usize, m: usize, span: f64, period: f64) -> Result<Self> {
        Ok(ImagePredictor {
            n,
            m2: 2 * m,
            history: EncoderHistory::reaching(n, span, period, "the image prediction")?,
            p: vec![0.0; 2 * m * n],
            has_p: false,
            frame_time: f64::NAN,
            qe: vec![0.0; n],
            x: vec![0.0; 2 * m],
            xdot: vec![0.0; 2 * m],
        })
    }

    /// The held frame's exposure time (s).
    #[inline]
    pub fn set_frame_time(&mut self, t_exposure: f64) {
        self.frame_time = t_exposure;
    }

    /// The measurement the controller uses at time `t`: the held frame `x` carried forward by
    /// the joints' motion since its exposure, and `P qd`; the camera's own `x`, `xdot` before
    /// the first update (no estimate of P yet) or before a frame time is given.
    #[inline]
    pub fn predict(&mut self, t: f64, q: &[f64], qd: &[f64], x: &[f64], xdot: &[f64]) {
        self.history.push(t, q);
        if !self.has_p || !self.frame_time.is_finite() {
            self.x.copy_from_slice(x);
            self.xdot.copy_from_slice(xdot);
            return;
        }
        self.history.q_at(self.frame_time, &mut self.qe);
        let (n, m2) = (self.n, self.m2);
        self.x.copy_from_slice(x);
        self.xdot.fill(0.0);
        for j in 0..n {
            let (dq, v) = (q[j] - self.qe[j], qd[j]);
            let col = &self.p[j * m2..(j + 1) * m2];
            for ((x, xd), c) in self.x.iter_mut().zip(self.xdot.iter_mut()).zip(col) {
                *x += c * dq;
                *xd += c * v;
            }
        }
    }

    /// The predicted image points and velocities (2m each) of the last [`Self::predict`].
    #[inline]
    pub fn measurement(&self) -> (&[f64], &[f64]) {
        (&self.x, &self.xdot)
    }

    /// Keeps `P = Zhat^-1 Jhat` of an update: `jhat` 2m x n column-major, `z_hat` one per point.
    #[inline]
    pub fn learn(&mut self, jhat: &[f64], z_hat: &[f64]) {
        let m2 = self.m2;
        for (j, col) in self.p.chunks_exact_mut(m2).enumerate() {
            for (r, c) in col.iter_mut().enumerate() {
                *c = jhat[j * m2 + r] / z_hat[r / 2];
            }
        }
        self.has_p = true;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_prediction_carries_the_frame_by_p_times_the_joints_motion_since_its_exposure() {
        let mut p = ImagePredictor::new(2, 1, 0.01, 0.001).unwrap();
        // before an estimate of P: the camera's own reading
        p.predict(0.0, &[0.0, 0.0], &[1.0, 2.0], &[5.0, 6.0], &[7.0, 8.0]);
        assert_eq!(p.measurement(), (&[5.0, 6.0][..], &[7.0, 8.0][..]));
        // P = [[1, 2], [3, 4]] / 2 (column-major jhat, z_hat = 2)
        p.learn(&[2.0, 6.0, 4.0, 8.0], &[2.0]);
        for k in 1..=5 {
            let t = k as f64 * 0.001;
            p.predict(t, &[t, -t], &[1.0, 2.0], &[5.0, 6.0], &[0.0, 0.0]);
        }
        // frame exposed at 2.5 ms: q(t_e) = (0.0025, -0.0025) by interpolation
        p.set_frame_time(0.0025);
        p.predict(
            0.006,
            &[0.006, -0.006],
            &[1.0, 2.0],
            &[5.0, 6.0],
            &[0.0, 0.0],
        );
        let dq = [0.006 - 0.0025, -0.006 + 0.0025];
        let (x, xd) = p.measurement();
        let want_x = [5.0 + dq[0] + 2.0 * dq[1], 6.0 + 3.0 * dq[0] + 4.0 * dq[1]];
        assert!((x[0] - want_x[0]).abs() < 1e-15 && (x[1] - want_x[1]).abs() < 1e-15);
        assert_eq!(xd, &[1.0 + 4.0, 3.0 + 8.0][..]);
        // older than the buffer: its oldest reading
        p.set_frame_time(-1.0);
        p.predict(
            0.007,
            &[0.007, -0.007],
            &[0.0, 0.0],
            &[5.0, 6.0],
            &[0.0, 0.0],
        );
        let (x, _) = p.measurement();
        // (the reading at t = 0, q = 0)
        assert!((x[0] - (5.0 + 0.007 - 2.0 * 0.007)).abs() < 1e-12, "{x:?}");
    }
}
