//! Sensors and actuators of a sampled-data loop: a camera with a frame rate, latency, Gaussian
//! pixel noise and quantisation, whose image velocity is estimated from the frames; joint
//! encoders with a resolution, whose velocity is estimated likewise; torque saturation and
//! rate limits. All noise comes from a seeded generator: the same seed gives the same run.

use crate::algebra::error::{Error, Result};
use crate::algebra::filter::DifferenceFilter;
use crate::algebra::trig::sin_cos;

/// A small deterministic generator (SplitMix64) with Gaussian draws (Box–Muller). It is
/// portable and stable across versions, so a seed always gives the same noise.
#[derive(Debug, Clone, PartialEq)]
pub struct Rng {
    state: u64,
    spare: Option<f64>,
}

impl Rng {
    /// A generator from a seed.
    pub fn new(seed: u64) -> Self {
        Rng {
            state: seed ^ 0x9E37_79B9_7F4A_7C15,
            spare: None,
        }
    }

    /// The next 64 random bits.
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in (0, 1].
    #[inline]
    pub fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 1.0) * (1.0 / (1u64 << 53) as f64)
    }

    /// Standard normal.
    #[inline]
    pub fn normal(&mut self) -> f64 {
        if let Some(s) = self.spare.take() {
            return s;
        }
        let r = (-2.0 * self.uniform().ln()).sqrt();
        let (s, c) = sin_cos(2.0 * std::f64::consts::PI * self.uniform());
        self.spare = Some(r * s);
        r * c
    }
}

/// How the camera is modelled.
#[derive(Debug, Clone, PartialEq)]
pub enum CameraModel {
    /// Exact image point and exact image velocity at every control instant.
    Ideal,
    /// A real camera.
    Real(RealCamera),
}

/// A camera with a frame rate, a latency, noise and quantisation. A frame is exposed at
/// `k / rate` (rounded to the plant's integration grid), delivered `latency` seconds later, and
/// held until the next one is delivered. The image velocity is estimated from successive
/// delivered frames by a [`DifferenceFilter`].
#[derive(Debug, Clone, PartialEq)]
pub struct RealCamera {
    /// Frames per second.
    pub rate_hz: f64,
    /// Delay from exposure to delivery (s).
    pub latency: f64,
    /// Standard deviation of Gaussian pixel noise, per coordinate (px).
    pub noise_px: f64,
    /// Quantisation step of the image coordinates (px); 0 for none.
    pub quantization_px: f64,
    /// The image-velocity estimator.
    pub velocity: DifferenceFilter,
}

/// How the joint sensors are modelled.
#[derive(Debug, Clone, PartialEq)]
pub enum EncoderModel {
    /// Exact q and qd at every control instant.
    Ideal,
    /// Encoders with a resolution; qd from filtered differences at the control rate.
    Real(Encoders),
}

/// Joint encoders.
#[derive(Debug, Clone, PartialEq)]
pub struct Encoders {
    /// Angle resolution (rad); 0 for none.
    pub resolution: f64,
    /// The joint-velocity estimator.
    pub velocity: DifferenceFilter,
}

/// Torque limits of the actuators, per joint.
#[derive(Debug, Clone, PartialEq)]
pub struct Actuators {
    /// |u_i| <= max_torque_i (N m); infinite for none. One entry per joint, or one for all.
    pub max_torque: Vec<f64>,
    /// |du_i/dt| <= max_rate_i (N m/s) between control updates; infinite for none. One entry
    /// per joint, or one for all.
    pub max_rate: Vec<f64>,
}

impl Actuators {
    /// No limits.
    pub fn unlimited() -> Self {
        Actuators {
            max_torque: vec![f64::INFINITY],
            max_rate: vec![f64::INFINITY],
        }
    }

    /// Checks the limits (positive; infinity allowed) for `n` joints: one entry for all joints,
    /// or one per joint.
    pub fn validate(&self, n: usize) -> Result<()> {
        for (name, v) in [
            ("sampling.actuators.max_torque", &self.max_torque),
            ("sampling.actuators.max_rate", &self.max_rate),
        ] {
            if v.len() != 1 && v.len() != n {
                return Err(Error::config(
                    name,
                    format!("one number or {n} (one per joint), each > 0 (inf for no limit)"),
                    format!("{} numbers", v.len()),
                ));
            }
            if let Some(i) = v.iter().position(|x| x.is_nan() || *x <= 0.0) {
                return Err(Error::config(
                    name,
                    format!("one number or {n} (one per joint), each > 0 (inf for no limit)"),
                    format!("element {i} = {}", v[i]),
                ));
            }
        }
        Ok(())
    }

    /// The torque applied for a command, given the torque applied over the previous period of
    /// length `period`: rate limit first, then saturation, into `u`; `clipped[i]` is increased
    /// for each joint whose command was clipped.
    #[inline]
    pub fn apply(
        &self,
        cmd: &[f64],
        prev: &[f64],
        period: f64,
        u: &mut [f64],
        clipped: &mut [usize],
    ) {
        let pick = |v: &[f64], i: usize| if v.len() == 1 { v[0] } else { v[i] };
        for i in 0..cmd.len() {
            let (tmax, rmax) = (pick(&self.max_torque, i), pick(&self.max_rate, i));
            let step = rmax * period;
            let lo = (prev[i] - step).max(-tmax);
            let hi = (prev[i] + step).min(tmax);
            // if the rate window lies outside the torque box, saturation wins
            let (lo, hi) = if lo <= hi { (lo, hi) } else { (-tmax, tmax) };
            let v = cmd[i].clamp(lo, hi);
            clipped[i] += (v != cmd[i]) as usize;
            u[i] = v;
        }
    }
}

fn check_filter(field: &str, f: &DifferenceFilter) -> Result<()> {
    if f.cutoff_hz.is_nan() || f.cutoff_hz <= 0.0 {
        return Err(Error::config(
            field,
            "a cut-off frequency > 0 Hz (inf for the raw difference)",
            f.cutoff_hz,
        ));
    }
    Ok(())
}

impl RealCamera {
    /// Checks the parameters.
    pub fn validate(&self) -> Result<()> {
        if !(self.rate_hz.is_finite() && self.rate_hz > 0.0) {
            return Err(Error::config(
                "sampling.camera.rate_hz",
                "a finite frame rate > 0 (Hz)",
                self.rate_hz,
            ));
        }
        if !(self.latency.is_finite() && self.latency >= 0.0) {
            return Err(Error::config(
                "sampling.camera.latency",
                "a finite delay >= 0 (s)",
                self.latency,
            ));
        }
        if !(self.noise_px.is_finite() && self.noise_px >= 0.0) {
            return Err(Error::config(
                "sampling.camera.noise_px",
                "a finite standard deviation >= 0 (px)",
                self.noise_px,
            ));
        }
        if !(self.quantization_px.is_finite() && self.quantization_px >= 0.0) {
            return Err(Error::config(
                "sampling.camera.quantization_px",
                "a finite step >= 0 (px)",
                self.quantization_px,
            ));
        }
        self.latency_frames()?;
        check_filter("sampling.camera.velocity_cutoff_hz", &self.velocity)
    }

    /// The latency in whole frames, `ceil(latency x rate_hz)`, range-checked before the cast:
    /// at most [`MAX_LATENCY_FRAMES`]. A product within 1e-9 (relative) of an integer counts as
    /// that integer, so that `latency = k / rate_hz` is k frames, not k + 1 after the rounding
    /// of the division.
    pub fn latency_frames(&self) -> Result<usize> {
        let k = self.latency * self.rate_hz;
        let r = k.round();
        let near = (k - r).abs() <= 1e-9 * r.max(1.0);
        let whole = if near { r } else { k.ceil() };
        // NaN and inf too: `as usize` would saturate them, and the `+ 2` of the queue's margin
        // would then wrap
        if whole.is_nan() || whole > MAX_LATENCY_FRAMES as f64 {
            return Err(Error::config(
                "sampling.camera.latency",
                format!(
                    "at most {MAX_LATENCY_FRAMES} frames of latency (latency x rate_hz <= {MAX_LATENCY_FRAMES})"
                ),
                format!("{} frames", if near { r } else { k }),
            ));
        }
        Ok(whole as usize)
    }
}

impl Encoders {
    /// Checks the parameters.
    pub fn validate(&self) -> Result<()> {
        if !(self.resolution.is_finite() && self.resolution >= 0.0) {
            return Err(Error::config(
                "sampling.encoders.resolution",
                "a finite step >= 0 (rad)",
                self.resolution,
            ));
        }
        check_filter("sampling.encoders.velocity_cutoff_hz", &self.velocity)
    }
}

#[inline]
fn quantize(v: f64, step: f64) -> f64 {
    if step > 0.0 {
        (v / step).round() * step
    } else {
        v
    }
}

/// The running state of the camera model for m points: frames in flight, the held frame, the
/// velocity estimate. Fixed capacity, allocated once (no allocation while running).
///
/// Timing: a frame is exposed at the point of the plant's integration grid nearest
/// `k / rate_hz` ([`Self::due`]; the loop calls [`Self::expose`] there, after the control update
/// of that instant when the point is a control instant, so that update does not see it even at
/// zero latency), delivered `latency` later and held until the next one. The image velocity is
/// the filtered difference of successive delivered frames divided by the time between their
/// actual exposures.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraState {
    model: RealCamera,
    /// The latency in whole frames ([`RealCamera::latency_frames`]).
    latency_frames: usize,
    /// Number of image coordinates (2m).
    m2: usize,
    /// Frames exposed and not yet delivered, a ring buffer: (delivery time, exposure time) and
    /// the frames themselves (2m each).
    queue: [(f64, f64); QUEUE],
    frames: Vec<f64>,
    head: usize,
    len: usize,
    next_frame: u64,
    held: Vec<f64>,
    has_held: bool,
    held_exposure: f64,
    velocity: Vec<f64>,
}

const QUEUE: usize = 64;

/// The most frames of latency a camera may have: the ring buffer holds the frames in flight
/// (latency x rate, rounded up) plus the one being exposed and one of margin for the grid.
pub const MAX_LATENCY_FRAMES: usize = QUEUE - 2;

impl CameraState {
    /// A camera of `m` points that has delivered no frame yet.
    pub fn new(model: RealCamera, m: usize) -> Result<Self> {
        model.validate()?;
        let latency_frames = model.latency_frames()?;
        let m2 = 2 * m;
        Ok(CameraState {
            model,
            latency_frames,
            m2,
            queue: [(0.0, 0.0); QUEUE],
            frames: vec![0.0; QUEUE * m2],
            head: 0,
            len: 0,
            next_frame: 0,
            held: vec![0.0; m2],
            has_held: false,
            held_exposure: f64::NAN,
            velocity: vec![0.0; m2],
        })
    }

    /// Checks that the frames can be placed on an integration grid of step `h` (s): at most one
    /// frame per step (a faster camera would expose several frames at the same instant).
    pub fn check_grid(model: &RealCamera, h: f64) -> Result<()> {
        if model.rate_hz * h > 1.0 + 1e-9 {
            return Err(Error::config(
                "sampling.camera.rate_hz",
                format!(
                    "at most one frame per integration step: rate_hz <= {:.6} Hz (control rate x substeps); raise sampling.substeps or lower the frame rate",
                    1.0 / h
                ),
                model.rate_hz,
            ));
        }
        Ok(())
    }

    /// Noise and quantisation of one frame of the true image `x` into ring slot `slot`.
    #[inline]
    fn store(&mut self, slot: usize, x: &[f64], rng: &mut Rng) {
        let m = &self.model;
        let f = &mut self.frames[slot * self.m2..(slot + 1) * self.m2];
        for (y, xi) in f.iter_mut().zip(x) {
            *y = quantize(xi + m.noise_px * rng.normal(), m.quantization_px);
        }
    }

    /// Starts the camera as if it had been running before t = 0 with the robot at rest at its
    /// initial image `x0`: the frames exposed in [-latency - 1/rate, 0) are in flight or
    /// delivered, so a frame is held at t = 0 and the velocity estimate starts at zero.
    pub fn prime(&mut self, x0: &[f64], rng: &mut Rng) {
        let k = self.latency_frames + 1;
        let period = 1.0 / self.model.rate_hz;
        for j in (1..=k).rev() {
            let te = -(j as f64) * period;
            let slot = (self.head + self.len) % QUEUE;
            self.store(slot, x0, rng);
            self.queue[slot] = (te + self.model.latency, te);
            self.len += 1;
        }
        // frames before t = 0 show a robot at rest: no velocity from their (noisy) differences
        let before = self.len;
        self.deliver(0.0);
        if self.len < before {
            self.velocity.fill(0.0);
        }
    }

    /// The nominal exposure time of the next frame.
    #[inline]
    pub fn next_exposure(&self) -> f64 {
        self.next_frame as f64 / self.model.rate_hz
    }

    /// Whether the next frame is exposed at the grid point `ts` of an integration grid of step
    /// `h`: the grid point nearest its nominal time (the one rule of every loop's camera).
    #[inline]
    pub fn due(&self, ts: f64, h: f64) -> bool {
        self.next_exposure() <= ts + 0.5 * h
    }

    /// Exposes the next frame of the true image `x` at time `t` (adds noise and quantisation).
    #[inline]
    pub fn expose(&mut self, t: f64, x: &[f64], rng: &mut Rng) {
        let slot = (self.head + self.len) % QUEUE;
        self.store(slot, x, rng);
        self.queue[slot] = (t + self.model.latency, t);
        self.len = (self.len + 1).min(QUEUE);
        self.next_frame += 1;
    }

    /// Delivers every frame due by time t, updating the held frame and the velocity estimate.
    #[inline]
    pub fn deliver(&mut self, t: f64) {
        while self.len > 0 && self.queue[self.head].0 <= t + 1e-12 {
            let (_, te) = self.queue[self.head];
            let slot = self.head;
            self.head = (self.head + 1) % QUEUE;
            self.len -= 1;
            let f = &self.frames[slot * self.m2..(slot + 1) * self.m2];
            if self.has_held {
                let dt = te - self.held_exposure;
                let a = self.model.velocity.factor(dt);
                for ((v, y), p) in self.velocity.iter_mut().zip(f).zip(&self.held) {
                    *v += ((y - p) / dt - *v) * a;
                }
            }
            self.held.copy_from_slice(f);
            self.has_held = true;
            self.held_exposure = te;
        }
    }

    /// The exposure time of the held frame (s; NaN before the first).
    #[inline]
    pub fn held_exposure(&self) -> f64 {
        self.held_exposure
    }

    /// The held frame and the estimated image velocity (2m each), once a frame has been
    /// delivered.
    #[inline]
    pub fn reading(&self) -> Option<(&[f64], &[f64])> {
        self.has_held
            .then_some((self.held.as_slice(), self.velocity.as_slice()))
    }
}

/// The running state of the encoders of n joints: last reading and velocity estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct EncoderState {
    model: Encoders,
    last: Vec<f64>,
    has_last: bool,
    velocity: Vec<f64>,
}

impl EncoderState {
    /// Encoders of `n` joints that have not been read yet.
    pub fn new(model: Encoders, n: usize) -> Result<Self> {
        model.validate()?;
        Ok(EncoderState {
            model,
            last: vec![0.0; n],
            has_last: false,
            velocity: vec![0.0; n],
        })
    }

    /// Reads the true angles at a control instant, `period` after the previous reading, into
    /// the quantised angles `qm` and the estimated velocity `qdm`.
    #[inline]
    pub fn read(&mut self, q: &[f64], period: f64, qm: &mut [f64], qdm: &mut [f64]) {
        let r = self.model.resolution;
        let a = self.model.velocity.factor(period);
        for i in 0..q.len() {
            let v = quantize(q[i], r);
            if self.has_last {
                self.velocity[i] += ((v - self.last[i]) / period - self.velocity[i]) * a;
            }
            self.last[i] = v;
            qm[i] = v;
        }
        self.has_last = true;
        qdm.copy_from_slice(&self.velocity);
    }
}

/// Where the pixels of a camera frame come from: the seam between the sampled loop's camera
/// timing ([`CameraState`]: exposure on the grid, latency, the held frame, the image velocity
/// from successive frames) and the image formation.
///
/// At each exposure the loop hands the source the time, the plant's joint angles `q` and
/// velocities `qd` (a renderer's motion blur) and the exact projection `x` of the m points
/// (2m, eq. (3)); the source writes the frame's 2m image
/// coordinates into `out`, which the camera then delays, holds and differentiates exactly as it
/// does the exact projection. [`ExactFrames`] copies `x` (the projection plus the camera's
/// Gaussian noise and quantisation: the default). A rendered camera renders the scene at `q`,
/// detects its markers and writes their centroids (the Python bindings call back into Python
/// at frame times only, so the control step itself still calls nothing and allocates nothing).
/// A source that cannot give a frame (a lost feature held too long) returns an error, which
/// ends the run as a divergence at `t` with the record so far.
pub trait FrameSource {
    /// The 2m image coordinates (px) of the frame exposed at `t` into `out`.
    fn frame(
        &mut self,
        t: f64,
        q: &[f64],
        qd: &[f64],
        x: &[f64],
        out: &mut [f64],
    ) -> std::result::Result<(), crate::algebra::error::Cause>;
}

/// The exact projection of the feature points as the frame (the default frame source).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ExactFrames;

impl FrameSource for ExactFrames {
    #[inline]
    fn frame(
        &mut self,
        _t: f64,
        _q: &[f64],
        _qd: &[f64],
        x: &[f64],
        out: &mut [f64],
    ) -> std::result::Result<(), crate::algebra::error::Cause> {
        out.copy_from_slice(x);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn camera(rate_hz: f64, latency: f64) -> RealCamera {
        RealCamera {
            rate_hz,
            latency,
            noise_px: 0.0,
            quantization_px: 0.0,
            velocity: DifferenceFilter { cutoff_hz: 15.0 },
        }
    }

    #[test]
    fn a_latency_beyond_the_queue_is_refused_before_the_cast() {
        // latency x rate at 2^53, 2^63 and 2^64 (and beyond): `as usize` would saturate and the
        // queue's `+ 2` wrap, giving an ideal camera; each is refused, naming the latency
        for product in [2f64.powi(53), 2f64.powi(63), 2f64.powi(64), 1e20, 1e300] {
            for rate in [1.0, 60.0, 1e6] {
                let c = camera(rate, product / rate);
                let e = CameraState::new(c.clone(), 1).unwrap_err();
                let s = e.to_string();
                assert!(s.contains("sampling.camera.latency"), "{s}");
                assert!(s.contains("at most 62 frames"), "{s}");
                assert!(c.validate().is_err());
            }
        }
        // an overflowing product (a finite latency and rate whose product is inf)
        assert!(camera(1e300, 1e300).latency_frames().is_err());
    }

    #[test]
    fn the_cap_counts_whole_frames() {
        // k / rate is k frames for every k up to the cap, whatever the rounding of the division
        for rate in [30.0, 60.0, 250.0, 1000.0, 7.0, 3e5] {
            for k in 0..=MAX_LATENCY_FRAMES {
                let c = camera(rate, k as f64 / rate);
                assert_eq!(c.latency_frames().unwrap(), k, "rate {rate}, {k} frames");
                CameraState::new(c, 2).unwrap();
            }
            let e = camera(rate, 63.0 / rate).latency_frames().unwrap_err();
            assert!(e.to_string().contains("got 63 frames"), "{e}");
        }
        // a fraction of a frame rounds up, and the refusal shows the product
        assert_eq!(camera(100.0, 0.015).latency_frames().unwrap(), 2);
        let e = camera(1.0, 62.5).latency_frames().unwrap_err();
        assert!(e.to_string().contains("got 62.5 frames"), "{e}");
    }
}
