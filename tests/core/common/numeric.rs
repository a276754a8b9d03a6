//! Numerical helpers shared by the model, camera and control tests: a deterministic generator
//! (SplitMix64, no dependency) and an eighth-order central difference.
#![allow(dead_code)]

use nalgebra::{Vector2, Vector3};

/// Deterministic PRNG (splitmix64).
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
    pub fn vec3(&mut self, lo: f64, hi: f64) -> Vector3<f64> {
        Vector3::new(self.range(lo, hi), self.range(lo, hi), self.range(lo, hi))
    }
    pub fn vec2(&mut self, lo: f64, hi: f64) -> Vector2<f64> {
        Vector2::new(self.range(lo, hi), self.range(lo, hi))
    }
}

/// Eighth-order central difference `d/dt f(t)` at t = 0 with step h.
pub fn d8<T, F>(f: F, h: f64) -> T
where
    F: Fn(f64) -> T,
    T: std::ops::Sub<Output = T> + std::ops::Mul<f64, Output = T> + std::ops::Add<Output = T>,
{
    const W: [f64; 4] = [4.0 / 5.0, -1.0 / 5.0, 4.0 / 105.0, -1.0 / 280.0];
    let mut acc = (f(h) - f(-h)) * (W[0] / h);
    for (k, w) in W.iter().enumerate().skip(1) {
        let s = (k + 1) as f64 * h;
        acc = acc + (f(s) - f(-s)) * (w / h);
    }
    acc
}
