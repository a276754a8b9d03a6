//! The estimator of a velocity from samples: a first-order low-pass on finite differences (the
//! sensors' velocity estimates and the baselines' feedforward share it).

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
