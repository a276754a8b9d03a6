//! Desired image paths x_d(t) with exact first and second derivatives (used in (9), (10)).

use nalgebra::Vector2;

use crate::algebra::error::{Error, Result};
use crate::algebra::trig::sin_cos;

/// Desired image position, velocity and acceleration at one instant (px, px/s, px/s^2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Desired {
    pub x: Vector2<f64>,
    pub xd: Vector2<f64>,
    pub xdd: Vector2<f64>,
}

/// The most further circles a [`Circle`]'s path may carry ([`Harmonics`]).
pub const MAX_HARMONICS: usize = 3;

/// `sin_cos` of the last two angles asked for, by their bits ([`Trajectory::eval_cached`]):
/// a hit returns the value `sin_cos` gave for the same bits, so a result never depends on
/// what the memo holds.
#[derive(Debug, Clone, Copy, Default)]
pub struct TrigMemo {
    slots: [Option<(u64, (f64, f64))>; 2],
    /// The slot the next miss replaces (the older one).
    next: usize,
}

impl TrigMemo {
    /// `sin_cos(arg)`, from the memo when it holds `arg`.
    #[inline(always)]
    pub fn sin_cos(&mut self, arg: f64) -> (f64, f64) {
        let bits = arg.to_bits();
        for (b, sc) in self.slots.iter().flatten() {
            if *b == bits {
                return *sc;
            }
        }
        let sc = sin_cos(arg);
        self.slots[self.next] = Some((bits, sc));
        self.next ^= 1;
        sc
    }
}

/// Further circles added to a [`Circle`]'s path, `sum_j r_j [sin(w_j t + p_j), cos(w_j t + p_j)]`
/// with `terms[j] = [r_j, w_j, p_j]` for `j < len`: a path with several frequencies excites
/// more directions of the estimates than one circle (`scenario_for(..., path="excite")`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Harmonics {
    pub len: usize,
    pub terms: [[f64; 3]; MAX_HARMONICS],
}

impl Harmonics {
    /// None: the plain circle.
    pub const NONE: Harmonics = Harmonics {
        len: 0,
        terms: [[0.0; 3]; MAX_HARMONICS],
    };

    /// From `[radius, omega, phase]` terms (at most [`MAX_HARMONICS`], checked by validate).
    pub fn from_terms(terms: &[[f64; 3]]) -> Result<Harmonics> {
        if terms.len() > MAX_HARMONICS {
            return Err(Error::config(
                "trajectory.harmonics",
                format!("at most {MAX_HARMONICS} (radius, omega, phase) terms"),
                format!("{} terms", terms.len()),
            ));
        }
        let mut h = Harmonics::NONE;
        h.len = terms.len();
        h.terms[..terms.len()].copy_from_slice(terms);
        Ok(h)
    }

    /// The terms in use.
    pub fn terms(&self) -> &[[f64; 3]] {
        &self.terms[..self.len]
    }

    #[inline(always)]
    fn add(&self, t: f64, d: &mut Desired) {
        for &[r, w, p] in self.terms() {
            let (s, c) = sin_cos(w * t + p);
            d.x += Vector2::new(r * s, r * c);
            d.xd += Vector2::new(r * w * c, -r * w * s);
            d.xdd += Vector2::new(-r * w * w * s, -r * w * w * c);
        }
    }
}

/// A circle in the image: `x_d(t) = center + radius [sin(omega t + phase), cos(omega t + phase)]`,
/// plus its [`Harmonics`] when it has any. The paper's path is center (250, 250), radius 30,
/// omega 1 rad/s, phase pi/2.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Circle {
    pub center: Vector2<f64>,
    pub radius: f64,
    pub omega: f64,
    pub phase: f64,
    pub harmonics: Harmonics,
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
        if self.harmonics.len > MAX_HARMONICS {
            return Err(Error::config(
                format!("{prefix}.harmonics"),
                format!("at most {MAX_HARMONICS} terms"),
                self.harmonics.len,
            ));
        }
        for (j, term) in self.harmonics.terms().iter().enumerate() {
            if !(term.iter().all(|v| v.is_finite()) && term[0] >= 0.0) {
                return Err(Error::config(
                    format!("{prefix}.harmonics[{j}]"),
                    "(radius >= 0 px, omega rad/s, phase rad), finite",
                    format!("{term:?}"),
                ));
            }
        }
        Ok(())
    }

    /// x_d, its derivative and its second derivative at t.
    #[inline(always)]
    pub fn eval(&self, t: f64) -> Desired {
        let mut d = self.eval_sc(sin_cos(self.omega * t + self.phase));
        self.harmonics.add(t, &mut d);
        d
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

    /// [`Self::eval`] with the sine and cosine of its angle from `memo` when it holds that
    /// angle: paths that move together (same omega and phase, as the points of one rigid
    /// pattern) evaluate them once, and a memo kept across evaluations serves RK4's second and
    /// third stages (one time) and its last stage's time when it is the next step's first. The
    /// result is the same as [`Self::eval`]'s.
    #[inline(always)]
    pub fn eval_cached(&self, t: f64, memo: &mut TrigMemo) -> Desired {
        match self {
            Trajectory::Circle(c) => {
                let mut d = c.eval_sc(memo.sin_cos(c.omega * t + c.phase));
                c.harmonics.add(t, &mut d);
                d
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
                harmonics: Harmonics::NONE,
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
            let mut memo = TrigMemo::default();
            for p in &paths {
                assert_eq!(p.eval_cached(t, &mut memo), p.eval(t), "t = {t}");
            }
        }
        // one memo across the times of RK4 steps (each time twice, then a third, then back):
        // a hit only ever returns its own angle's value
        let mut memo = TrigMemo::default();
        for t in [0.0, 0.0005, 0.0005, 0.001, 0.001, 0.0015, 0.0005, 0.37, 0.0] {
            for p in &paths {
                assert_eq!(p.eval_cached(t, &mut memo), p.eval(t), "t = {t}");
            }
        }
    }

    fn rich() -> Circle {
        Circle {
            center: Vector2::new(300.0, 240.0),
            radius: 20.0,
            omega: 0.5,
            phase: 1.5,
            harmonics: Harmonics::from_terms(&[[10.0, -1.309, 0.0], [5.0, 2.118, 1.0]]).unwrap(),
        }
    }

    /// The velocity and acceleration of a path with harmonics are the derivatives of its
    /// position (central differences); its cached evaluation is the plain one; each term adds
    /// its own circle.
    #[test]
    fn harmonics_add_circles_with_exact_derivatives() {
        let c = rich();
        let h = 1e-5;
        for t in [0.0, 0.4, 3.7, 11.0] {
            let d = c.eval(t);
            let (p, m) = (c.eval(t + h), c.eval(t - h));
            assert!(((p.x - m.x) / (2.0 * h) - d.xd).norm() < 1e-6 * d.xd.norm().max(1.0));
            assert!(((p.xd - m.xd) / (2.0 * h) - d.xdd).norm() < 1e-6 * d.xdd.norm().max(1.0));
            let mut memo = TrigMemo::default();
            assert_eq!(Trajectory::Circle(c).eval_cached(t, &mut memo), d);
            let plain = Circle {
                harmonics: Harmonics::NONE,
                ..c
            }
            .eval(t);
            let mut want = plain.x;
            for &[r, w, ph] in c.harmonics.terms() {
                want += Vector2::new(r * (w * t + ph).sin(), r * (w * t + ph).cos());
            }
            assert!((d.x - want).norm() < 1e-12 * want.norm());
        }
    }

    #[test]
    fn harmonics_are_checked() {
        assert!(Harmonics::from_terms(&[[1.0, 1.0, 0.0]; 4]).is_err());
        let mut c = rich();
        c.harmonics.terms[1][0] = -1.0;
        let e = c.validate("trajectory").unwrap_err().to_string();
        assert!(e.contains("trajectory.harmonics[1]"), "{e}");
        c.harmonics.terms[1] = [1.0, f64::NAN, 0.0];
        assert!(c.validate("trajectory").is_err());
        assert!(rich().validate("trajectory").is_ok());
    }
}
