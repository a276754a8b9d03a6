//! Sensors and actuators of a sampled-data loop: a camera with a frame rate, latency, Gaussian
//! pixel noise and quantisation, whose image velocity is estimated from the frames; joint
//! encoders with a resolution, whose velocity is estimated likewise; torque saturation and
//! rate limits. All noise comes from a seeded generator: the same seed gives the same run.

use nalgebra::{Vector2, Vector3};

use crate::error::{Error, Result};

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
        let (s, c) = (2.0 * std::f64::consts::PI * self.uniform()).sin_cos();
        self.spare = Some(r * s);
        r * c
    }
}

/// First-order low-pass on finite differences: the estimator of a velocity from samples taken
/// every `period`. `v <- v + a (d - v)`, `d = (y_k - y_{k-1}) / period`,
/// `a = 1 - exp(-2 pi f_c period)`; `f_c = inf` gives the raw difference (a = 1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DifferenceFilter {
    /// Cut-off frequency f_c (Hz); `f64::INFINITY` for no filtering.
    pub cutoff_hz: f64,
}

impl DifferenceFilter {
    /// The smoothing factor a for a sampling period.
    pub fn factor(&self, period: f64) -> f64 {
        if self.cutoff_hz.is_infinite() {
            1.0
        } else {
            1.0 - (-2.0 * std::f64::consts::PI * self.cutoff_hz * period).exp()
        }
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

/// Torque limits of the actuators.
#[derive(Debug, Clone, PartialEq)]
pub struct Actuators {
    /// |u_i| <= max_torque_i (N m); infinite for none.
    pub max_torque: Vector3<f64>,
    /// |du_i/dt| <= max_rate_i (N m/s) between control updates; infinite for none.
    pub max_rate: Vector3<f64>,
}

impl Actuators {
    /// No limits.
    pub fn unlimited() -> Self {
        Actuators {
            max_torque: Vector3::repeat(f64::INFINITY),
            max_rate: Vector3::repeat(f64::INFINITY),
        }
    }

    /// Checks the limits (positive; infinity allowed).
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("actuators.max_torque", &self.max_torque),
            ("actuators.max_rate", &self.max_rate),
        ] {
            if let Some(i) = v.iter().position(|x| x.is_nan() || *x <= 0.0) {
                return Err(Error::config(
                    name,
                    "3 numbers > 0 (inf for no limit)",
                    format!("element {i} = {}", v[i]),
                ));
            }
        }
        Ok(())
    }

    /// The torque applied for a command, given the torque applied over the previous period of
    /// length `period`: rate limit first, then saturation. Returns it and, per joint, whether
    /// the command was clipped.
    #[inline]
    pub fn apply(
        &self,
        cmd: &Vector3<f64>,
        prev: &Vector3<f64>,
        period: f64,
    ) -> (Vector3<f64>, [bool; 3]) {
        let mut u = *cmd;
        let mut clipped = [false; 3];
        for i in 0..3 {
            let step = self.max_rate[i] * period;
            let lo = (prev[i] - step).max(-self.max_torque[i]);
            let hi = (prev[i] + step).min(self.max_torque[i]);
            // if the rate window lies outside the torque box, saturation wins
            let (lo, hi) = if lo <= hi {
                (lo, hi)
            } else {
                (-self.max_torque[i], self.max_torque[i])
            };
            let v = cmd[i].clamp(lo, hi);
            clipped[i] = v != cmd[i];
            u[i] = v;
        }
        (u, clipped)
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
                "sensors.camera.rate_hz",
                "a finite frame rate > 0 (Hz)",
                self.rate_hz,
            ));
        }
        if !(self.latency.is_finite() && self.latency >= 0.0) {
            return Err(Error::config(
                "sensors.camera.latency",
                "a finite delay >= 0 (s)",
                self.latency,
            ));
        }
        if !(self.noise_px.is_finite() && self.noise_px >= 0.0) {
            return Err(Error::config(
                "sensors.camera.noise_px",
                "a finite standard deviation >= 0 (px)",
                self.noise_px,
            ));
        }
        if !(self.quantization_px.is_finite() && self.quantization_px >= 0.0) {
            return Err(Error::config(
                "sensors.camera.quantization_px",
                "a finite step >= 0 (px)",
                self.quantization_px,
            ));
        }
        check_filter("sensors.camera.velocity_cutoff_hz", &self.velocity)
    }
}

impl Encoders {
    /// Checks the parameters.
    pub fn validate(&self) -> Result<()> {
        if !(self.resolution.is_finite() && self.resolution >= 0.0) {
            return Err(Error::config(
                "sensors.encoders.resolution",
                "a finite step >= 0 (rad)",
                self.resolution,
            ));
        }
        check_filter("sensors.encoders.velocity_cutoff_hz", &self.velocity)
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

/// The running state of the camera model: frames in flight, the held frame, the velocity
/// estimate. Fixed capacity (no allocation while running).
#[derive(Debug, Clone, PartialEq)]
pub struct CameraState {
    model: RealCamera,
    /// Frames exposed and not yet delivered: (delivery time, image point). A ring buffer.
    queue: [(f64, Vector2<f64>); QUEUE],
    head: usize,
    len: usize,
    next_frame: u64,
    held: Option<Vector2<f64>>,
    held_time: f64,
    velocity: Vector2<f64>,
}

const QUEUE: usize = 64;

impl CameraState {
    /// A camera that has delivered no frame yet.
    pub fn new(model: RealCamera) -> Result<Self> {
        model.validate()?;
        let in_flight = (model.latency * model.rate_hz).ceil() as usize + 2;
        if in_flight > QUEUE {
            return Err(Error::config(
                "sensors.camera.latency",
                format!("at most {} frames of latency (latency x rate)", QUEUE - 2),
                format!("{in_flight} frames"),
            ));
        }
        Ok(CameraState {
            model,
            queue: [(0.0, Vector2::zeros()); QUEUE],
            head: 0,
            len: 0,
            next_frame: 0,
            held: None,
            held_time: f64::NAN,
            velocity: Vector2::zeros(),
        })
    }

    /// Starts the camera as if it had been running before t = 0 with the robot at rest at its
    /// initial image point `x0`: the frames exposed in [-latency - 1/rate, 0) are in flight or
    /// delivered, so a frame is held at t = 0 and the velocity estimate starts at zero.
    pub fn prime(&mut self, x0: &Vector2<f64>, rng: &mut Rng) {
        let k = (self.model.latency * self.model.rate_hz).ceil() as i64 + 1;
        let period = 1.0 / self.model.rate_hz;
        for j in (1..=k).rev() {
            let te = -(j as f64) * period;
            let m = &self.model;
            let mut y = *x0;
            for i in 0..2 {
                y[i] = quantize(y[i] + m.noise_px * rng.normal(), m.quantization_px);
            }
            let slot = (self.head + self.len) % QUEUE;
            self.queue[slot] = (te + m.latency, y);
            self.len += 1;
        }
        // frames before t = 0 show a robot at rest: no velocity from their (noisy) differences
        let before = self.len;
        self.deliver(0.0);
        if self.len < before {
            self.velocity = Vector2::zeros();
        }
    }

    /// The exposure time of the next frame.
    #[inline]
    pub fn next_exposure(&self) -> f64 {
        self.next_frame as f64 / self.model.rate_hz
    }

    /// Exposes the next frame of the true image point `x` (adds noise and quantisation).
    #[inline]
    pub fn expose(&mut self, x: &Vector2<f64>, rng: &mut Rng) {
        let t = self.next_exposure();
        let m = &self.model;
        let mut y = *x;
        for i in 0..2 {
            y[i] = quantize(y[i] + m.noise_px * rng.normal(), m.quantization_px);
        }
        let slot = (self.head + self.len) % QUEUE;
        self.queue[slot] = (t + m.latency, y);
        self.len = (self.len + 1).min(QUEUE);
        self.next_frame += 1;
    }

    /// Delivers every frame due by time t, updating the held frame and the velocity estimate.
    #[inline]
    pub fn deliver(&mut self, t: f64) {
        while self.len > 0 && self.queue[self.head].0 <= t + 1e-12 {
            let (_, y) = self.queue[self.head];
            self.head = (self.head + 1) % QUEUE;
            self.len -= 1;
            let period = 1.0 / self.model.rate_hz;
            if let Some(prev) = self.held {
                let a = self.model.velocity.factor(period);
                self.velocity += ((y - prev) / period - self.velocity) * a;
            }
            self.held = Some(y);
            self.held_time = t;
        }
    }

    /// The held frame and the estimated image velocity, once a frame has been delivered.
    #[inline]
    pub fn reading(&self) -> Option<(Vector2<f64>, Vector2<f64>)> {
        self.held.map(|x| (x, self.velocity))
    }
}

/// The running state of the encoders: last reading and velocity estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct EncoderState {
    model: Encoders,
    last: Option<Vector3<f64>>,
    velocity: Vector3<f64>,
}

impl EncoderState {
    /// Encoders that have not been read yet.
    pub fn new(model: Encoders) -> Result<Self> {
        model.validate()?;
        Ok(EncoderState {
            model,
            last: None,
            velocity: Vector3::zeros(),
        })
    }

    /// Reads the true angles at a control instant, `period` after the previous reading;
    /// returns the quantised angles and the estimated velocity.
    #[inline]
    pub fn read(&mut self, q: &Vector3<f64>, period: f64) -> (Vector3<f64>, Vector3<f64>) {
        let r = self.model.resolution;
        let qm = q.map(|v| quantize(v, r));
        if let Some(prev) = self.last {
            let a = self.model.velocity.factor(period);
            self.velocity += ((qm - prev) / period - self.velocity) * a;
        }
        self.last = Some(qm);
        (qm, self.velocity)
    }
}
