//! Desired image paths x_d(t) with exact first and second derivatives (used in (9), (10)).

use nalgebra::Vector2;

use crate::error::{Error, Result};

/// Desired image position, velocity and acceleration at one instant (px, px/s, px/s^2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Desired {
    pub x: Vector2<f64>,
    pub xd: Vector2<f64>,
    pub xdd: Vector2<f64>,
}

/// A circle in the image: `x_d(t) = center + radius [sin(omega t + phase), cos(omega t + phase)]`.
/// The paper's path is center (250, 250), radius 30, omega 1 rad/s, phase pi/2.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Circle {
    pub center: Vector2<f64>,
    pub radius: f64,
    pub omega: f64,
    pub phase: f64,
}

impl Circle {
    /// Checks the parameters.
    pub fn validate(&self, prefix: &str) -> Result<()> {
        if !(self.center[0].is_finite() && self.center[1].is_finite()) {
            return Err(Error::config(
                format!("{prefix}.center"),
                "2 finite numbers (px)",
                format!("{:?}", self.center.as_slice()),
            ));
        }
        for (name, v) in [
            ("radius", self.radius),
            ("omega", self.omega),
            ("phase", self.phase),
        ] {
            if !v.is_finite() {
                return Err(Error::config(
                    format!("{prefix}.{name}"),
                    "a finite number",
                    v,
                ));
            }
        }
        if self.radius < 0.0 {
            return Err(Error::config(
                format!("{prefix}.radius"),
                "a number >= 0 (px)",
                self.radius,
            ));
        }
        Ok(())
    }

    /// x_d, its derivative and its second derivative at t.
    #[inline(always)]
    pub fn eval(&self, t: f64) -> Desired {
        self.eval_sc((self.omega * t + self.phase).sin_cos())
    }

    /// The same from `sin_cos(omega t + phase)`.
    #[inline(always)]
    fn eval_sc(&self, (s, c): (f64, f64)) -> Desired {
        let (r, w) = (self.radius, self.omega);
        Desired {
            x: self.center + Vector2::new(r * s, r * c),
            xd: Vector2::new(r * w * c, -r * w * s),
            xdd: Vector2::new(-r * w * w * s, -r * w * w * c),
        }
    }
}

/// A desired image path. Only the circle exists so far.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Trajectory {
    Circle(Circle),
}

impl Trajectory {
    /// x_d, its derivative and its second derivative at t.
    #[inline(always)]
    pub fn eval(&self, t: f64) -> Desired {
        match self {
            Trajectory::Circle(c) => c.eval(t),
        }
    }

    /// [`Self::eval`] for several paths at one t: `cache` remembers the last angle and its
    /// sine and cosine, so paths that move together (same omega and phase, as the points of
    /// one rigid pattern) evaluate them once. The result is the same as [`Self::eval`]'s.
    #[inline(always)]
    pub fn eval_cached(&self, t: f64, cache: &mut Option<(u64, (f64, f64))>) -> Desired {
        match self {
            Trajectory::Circle(c) => {
                let arg = c.omega * t + c.phase;
                let sc = match *cache {
                    Some((bits, sc)) if bits == arg.to_bits() => sc,
                    _ => {
                        let sc = arg.sin_cos();
                        *cache = Some((arg.to_bits(), sc));
                        sc
                    }
                };
                c.eval_sc(sc)
            }
        }
    }

    /// Checks the parameters.
    pub fn validate(&self, prefix: &str) -> Result<()> {
        match self {
            Trajectory::Circle(c) => c.validate(prefix),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cached_evaluation_equals_the_plain_one() {
        let circle = |cx: f64, omega: f64, phase: f64| {
            Trajectory::Circle(Circle {
                center: Vector2::new(cx, 240.0),
                radius: 30.0,
                omega,
                phase,
            })
        };
        // two paths that move together, then one with another phase, then the first again
        let paths = [
            circle(300.0, 1.0, 0.5),
            circle(340.0, 1.0, 0.5),
            circle(320.0, 1.0, 2.0),
            circle(300.0, 1.0, 0.5),
        ];
        for t in [0.0, 0.37, 5.0] {
            let mut cache = None;
            for p in &paths {
                assert_eq!(p.eval_cached(t, &mut cache), p.eval(t), "t = {t}");
            }
        }
    }
}
