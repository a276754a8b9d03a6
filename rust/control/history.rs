//! The encoders' recent readings: a fixed ring buffer of (time, q) and q at any time within it,
//! linear between the readings that bracket it. What the latency compensation
//! ([`crate::control::predict`]) and the composite adaptation ([`crate::control::composite`])
//! read the joints at a frame's exposure time with. Allocation-free once built.

use crate::algebra::error::{Error, Result};

/// Ring buffer of the last `cap` encoder readings (time, q) of n joints.
#[derive(Debug, Clone, PartialEq)]
pub struct EncoderHistory {
    n: usize,
    times: Vec<f64>,
    qs: Vec<f64>,
    head: usize,
    len: usize,
}

impl EncoderHistory {
    /// Room for `cap` readings (at least 1) of n joints.
    pub fn new(n: usize, cap: usize) -> Self {
        let cap = cap.max(1);
        EncoderHistory {
            n,
            times: vec![f64::NAN; cap],
            qs: vec![0.0; cap * n],
            head: 0,
            len: 0,
        }
    }

    /// Room for the readings of n joints `span` seconds back (a camera's latency and frame
    /// periods) at a control `period`, for `user` (named in the errors: "the image prediction").
    pub fn reaching(n: usize, span: f64, period: f64, user: &str) -> Result<Self> {
        if !(span.is_finite() && span >= 0.0 && period.is_finite() && period > 0.0) {
            return Err(Error::config(
                "sampling.camera",
                format!("a finite latency and frame rate ({user} reaches that far back)"),
                format!("{span} s at a {period} s control period"),
            ));
        }
        let cap = (span / period).ceil() as usize + 3;
        if cap > 1 << 20 {
            return Err(Error::config(
                "sampling.camera.latency",
                format!("a latency and frame period of at most 2^20 control periods for {user}"),
                format!("{span} s at a {period} s control period"),
            ));
        }
        Ok(Self::new(n, cap))
    }

    /// Records the reading `q` at time `t` (the control instants, in order); the oldest one
    /// goes when the buffer is full.
    #[inline]
    pub fn push(&mut self, t: f64, q: &[f64]) {
        let cap = self.times.len();
        let slot = (self.head + self.len) % cap;
        self.times[slot] = t;
        self.qs[slot * self.n..(slot + 1) * self.n].copy_from_slice(q);
        if self.len < cap {
            self.len += 1;
        } else {
            self.head = (self.head + 1) % cap;
        }
    }

    /// q at `te` into `out` (n): linear between the readings that bracket it, the oldest or the
    /// newest one outside them. Needs at least one reading.
    #[inline]
    pub fn q_at(&self, te: f64, out: &mut [f64]) {
        let (cap, n) = (self.times.len(), self.n);
        let at = |k: usize| (self.head + k) % cap;
        let (first, last) = (at(0), at(self.len - 1));
        let pick =
            |slot: usize, out: &mut [f64]| out.copy_from_slice(&self.qs[slot * n..(slot + 1) * n]);
        if te <= self.times[first] {
            return pick(first, out);
        }
        if te >= self.times[last] {
            return pick(last, out);
        }
        let mut k = self.len - 1;
        while k > 0 && self.times[at(k - 1)] > te {
            k -= 1;
        }
        let (a, b) = (at(k - 1), at(k));
        let (ta, tb) = (self.times[a], self.times[b]);
        let w = if tb > ta { (te - ta) / (tb - ta) } else { 1.0 };
        for (i, o) in out.iter_mut().enumerate().take(n) {
            let (qa, qb) = (self.qs[a * n + i], self.qs[b * n + i]);
            *o = qa + w * (qb - qa);
        }
    }
}
