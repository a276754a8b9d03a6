//! The trigonometry of the hot loop: the sine and the cosine of one angle.
//!
//! Every joint angle (the paper's arm (8), a chain's joint transforms), the desired paths and
//! the sensors' noise take `(sin x, cos x)` from [`sin_cos`]. It is the `libm` crate's
//! `sincos` (FreeBSD's msun: one reduction by pi/2 shared by both, then the two kernels' minimax
//! polynomials, each within 1 ulp of the exact value), where `f64::sin_cos` calls the system's
//! `sin` and `cos` one after the other. It costs about two thirds of that pair
//! (docs/performance.md), and gives the same bits on every platform (the system's libm may
//! differ from one C library to another).

/// `(sin x, cos x)`, each within 1 ulp of the exact value (NaN for an infinite or NaN `x`).
#[inline]
pub fn sin_cos(x: f64) -> (f64, f64) {
    libm::sincos(x)
}

#[cfg(test)]
mod tests {
    use super::sin_cos;

    #[test]
    fn both_are_within_one_ulp_of_the_system_libm_and_special_values_hold() {
        let ulp = |a: f64, b: f64| (a.to_bits() as i64 - b.to_bits() as i64).unsigned_abs();
        let mut x = -40.0;
        while x < 40.0 {
            let (s, c) = sin_cos(x);
            let (s0, c0) = x.sin_cos();
            assert!(
                ulp(s, s0) <= 1 && ulp(c, c0) <= 1,
                "x = {x}: {s} {c} against {s0} {c0}"
            );
            x += 0.000_731;
        }
        assert_eq!(sin_cos(0.0), (0.0, 1.0));
        let (s, c) = sin_cos(f64::INFINITY);
        assert!(s.is_nan() && c.is_nan());
        assert!(sin_cos(f64::NAN).0.is_nan());
    }
}
