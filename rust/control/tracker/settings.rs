//! The tracker's settings: gains, the projection box of (24), the ramp, the redundancy
//! objective.

use nalgebra::{DMatrix, DVector, Vector3};

use super::kernels::is_diagonal;
use super::sizes::DynSizes;
use crate::algebra::error::{Cause, Error, Result};

/// A non-decreasing schedule `rho(t)` of the kinematic and depth adaptation gains:
/// `L_k(t) = rho(t) L_k`, `L_z(t) = rho(t) L_z` in (22)–(23)/(42)–(43), `rho = from` until
/// `start`, rising linearly to 1 at `end` and 1 after. Since `rho` never decreases,
/// `d/dt L(t)^-1 <= 0`, so V of (26)/(46) with `L(t)` gets the extra term
/// `1/2 dth' (d/dt L(t)^-1) dth <= 0` in its derivative, and (31)/(50) still holds: the
/// estimates can learn slowly through the initial transient (whose energy bounds how far they
/// can move) and faster once it is over. [`Ramp::NONE`] is the paper's constant gains.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ramp {
    pub start: f64,
    pub end: f64,
    pub from: f64,
}

impl Ramp {
    /// Constant gains (rho = 1).
    pub const NONE: Ramp = Ramp {
        start: 0.0,
        end: 0.0,
        from: 1.0,
    };

    /// rho(t).
    #[inline(always)]
    pub fn at(&self, t: f64) -> f64 {
        if t >= self.end {
            1.0
        } else if t <= self.start {
            self.from
        } else {
            self.from + (1.0 - self.from) * (t - self.start) / (self.end - self.start)
        }
    }

    /// `0 <= start <= end` finite, `0 < from <= 1`; fields named `{field}.start`, ...
    pub fn validate(&self, field: &str) -> Result<()> {
        if !(self.start.is_finite() && self.start >= 0.0) {
            return Err(Error::config(
                format!("{field}.start"),
                "a finite time >= 0 (s)",
                self.start,
            ));
        }
        if !(self.end.is_finite() && self.end >= self.start) {
            return Err(Error::config(
                format!("{field}.end"),
                "a finite time >= its start (s)",
                self.end,
            ));
        }
        if !(self.from > 0.0 && self.from <= 1.0) {
            return Err(Error::config(
                format!("{field}.share"),
                "a number in (0, 1] (the gains' share until the start)",
                self.from,
            ));
        }
        Ok(())
    }
}

/// Gains of (13)/(36) and (20)–(23)/(40)–(43). Matrices symmetric positive definite (K_s may be
/// zero).
#[derive(Debug, Clone, PartialEq)]
pub struct Gains {
    /// K_p and K_v, `2m x 2m`, on pixel errors of all points stacked `[u0, v0, u1, v1, ...]`.
    pub kp: DMatrix<f64>,
    pub kv: DMatrix<f64>,
    /// alpha of (9).
    pub alpha: f64,
    /// L_d (p x p), L_k (n_k x n_k), L_z (n_z x n_z), SPD; L_z also diagonal (see
    /// [`check_l_z_diagonal`]: the projection argument of (30)–(31)/(49)–(50) needs it).
    pub l_d: DMatrix<f64>,
    pub l_k: DMatrix<f64>,
    pub l_z: DMatrix<f64>,
    /// Joint damping K_s (n x n): zero (the paper) or SPD; adds `-s'K_s s` to Vdot.
    pub k_s: DMatrix<f64>,
    /// The schedule of L_k and L_z ([`Ramp::NONE`]: constant, the paper's).
    pub ramp: Ramp,
    /// The image velocity in the depth law's regressor `Y_z(q, xdot)` of (23)/(43)-(44):
    /// false, the measured one (the paper's); true, the desired one `xd_d` (desired
    /// compensation, in the spirit of Sadegh and Horowitz): exact and noise-free behind a
    /// camera, whose measured velocity is a delayed, filtered difference of frames. Then (30)
    /// keeps the term `(z~_i / zhat_i) dxd_i' e_i` per point, and with `K_v = k_v I`,
    /// `K_p = beta alpha K_v`,
    /// `Vdot <= -k_v [(1 - eps) |dxd|^2 - eps beta alpha |dxd| |dx| + beta alpha^2 |dx|^2]`
    /// (eps the largest `|zhat_i - z_i| / zhat_i`), negative definite
    /// while `eps < 2 (sqrt(1 + beta) - 1) / beta` (0.83 for the designed `beta = 1`): the
    /// guarantee holds while the projection's box keeps the depth estimates that close.
    pub depth_desired: bool,
    /// In the sampled-data loop behind a camera: whether the image measurement is predicted to
    /// the control instant from the encoders ([`crate::control::predict::ImagePredictor`]: the
    /// held frame carried forward by `Zhat^-1 Jhat` times the joints' motion since its
    /// exposure, the image velocity `Zhat^-1 Jhat qd`), the compensation of the camera's
    /// latency. Read by [`crate::control::sampled::AdaptiveSampled`]; the tracker itself
    /// evaluates whatever measurement it is given.
    pub predict_image: bool,
    /// The composite adaptation's frame weight `Gamma` (1/px^2; 0: off, the paper's gradient
    /// laws), read by [`crate::control::sampled::AdaptiveSampled`] in the sampled-data loop
    /// behind a camera ([`crate::control::composite`]): theta_k and theta_z also learn from the
    /// prediction error of each pair of frames (a pair exposed at `t_b` weighted
    /// `rho(t_b) Gamma`, the schedule [`Ramp`]), and the laws (22)-(23)/(42)-(43) run with the
    /// gain matrix `rho(t) P`, `P` that least-squares estimate's, in place of
    /// `rho(t) diag(L_k, L_z)`.
    pub composite: f64,
}

/// Checks that `m` is a symmetric positive definite `n x n` matrix.
pub fn check_spd(field: &str, m: &DMatrix<f64>, n: usize) -> Result<()> {
    if m.nrows() != n || m.ncols() != n {
        return Err(Error::config(
            field,
            format!("a {n}x{n} symmetric positive definite matrix"),
            format!("a {}x{} matrix", m.nrows(), m.ncols()),
        ));
    }
    if m.iter().any(|v| !v.is_finite()) {
        return Err(Error::config(
            field,
            format!("a symmetric positive definite {n}x{n} matrix of finite numbers"),
            "a non-finite entry",
        ));
    }
    let scale = m.amax().max(f64::MIN_POSITIVE);
    if (m - m.transpose()).amax() > 1e-12 * scale {
        return Err(Error::config(
            field,
            format!("a symmetric positive definite {n}x{n} matrix"),
            "a matrix that is not symmetric",
        ));
    }
    if m.clone().cholesky().is_none() {
        return Err(Error::config(
            field,
            format!("a symmetric positive definite {n}x{n} matrix"),
            "a matrix that is not positive definite",
        ));
    }
    Ok(())
}

impl Gains {
    /// Checks every gain for `m` points, `p` dynamic parameters, `n_k`, `n_z` and `n` joints;
    /// fields are named `{prefix}.kp`, ...
    pub fn validate(&self, prefix: &str, dims: DynSizes) -> Result<()> {
        let DynSizes { n, m, p, nk, nz } = dims;
        check_spd(&format!("{prefix}.kp"), &self.kp, 2 * m)?;
        check_spd(&format!("{prefix}.kv"), &self.kv, 2 * m)?;
        if !(self.alpha.is_finite() && self.alpha > 0.0) {
            return Err(Error::config(
                format!("{prefix}.alpha"),
                "a finite number > 0",
                self.alpha,
            ));
        }
        check_spd(&format!("{prefix}.l_d"), &self.l_d, p)?;
        check_spd(&format!("{prefix}.l_k"), &self.l_k, nk)?;
        check_spd(&format!("{prefix}.l_z"), &self.l_z, nz)?;
        if self.k_s.nrows() != n || self.k_s.ncols() != n {
            return Err(Error::config(
                format!("{prefix}.k_s"),
                format!("a {n}x{n} matrix (zero or SPD)"),
                format!("{}x{}", self.k_s.nrows(), self.k_s.ncols()),
            ));
        }
        if self.k_s.iter().any(|v| *v != 0.0) {
            check_spd(&format!("{prefix}.k_s"), &self.k_s, n)?;
        }
        if !(self.composite.is_finite() && self.composite >= 0.0) {
            return Err(Error::config(
                format!("{prefix}.composite"),
                "a finite number >= 0 (the composite adaptation's frame weight, 1/px^2; 0: off)",
                self.composite,
            ));
        }
        self.ramp.validate(&format!("{prefix}.ramp"))
    }
}

/// Refuses a non-diagonal L_z (field `field`).
///
/// Decision: with the rate (23)/(43) `-Phi L_z Y_z' Zhat^-1 e`, the theta_z term of Vdot is
/// `dth_z' L_z^-1 Phi L_z Y_z' Zhat^-1 e`, and (30)/(49) follows only if `L_z^-1 Phi L_z = Phi`,
/// i.e. L_z commutes with every 0/1 diagonal Phi, i.e. L_z is diagonal. Then each entry of the
/// left-over term `-dth_z' (I - Phi) Y_z' Zhat^-1 e` is <= 0 (a component is frozen only on a
/// bound, with the raw rate pointing out of a box that holds the truth), which gives (31)/(50).
/// With off-diagonal entries a frozen component still moves V through the others and V can
/// rise. Every box is finite ([`Bounds::validate`]), so a bound can always become active: a
/// full L_z is refused outright rather than accepted with a guarantee that holds only while no
/// bound is active.
pub fn check_l_z_diagonal(field: &str, l_z: &DMatrix<f64>) -> Result<()> {
    if !is_diagonal(l_z) {
        return Err(Error::config(
            field,
            "a diagonal matrix (scalar or diagonal entries): the projection (24) keeps V (26)/(46) non-increasing only if L_z commutes with Phi, see (30)/(49)",
            "a matrix with off-diagonal entries",
        ));
    }
    Ok(())
}

/// The box `[theta_min, theta_max]` of the projection (24) on theta_z.
#[derive(Debug, Clone, PartialEq)]
pub struct Bounds {
    pub min: DVector<f64>,
    pub max: DVector<f64>,
}

impl Bounds {
    /// Checks `n_z` finite entries with `min < max` each; `name(i)` names entry i.
    pub fn validate(&self, field: &str, nz: usize, name: &dyn Fn(usize) -> String) -> Result<()> {
        if self.min.len() != nz || self.max.len() != nz {
            return Err(Error::config(
                field,
                format!("min and max of {nz} entries (one per theta_z)"),
                format!("{} and {}", self.min.len(), self.max.len()),
            ));
        }
        for i in 0..nz {
            let (lo, hi) = (self.min[i], self.max[i]);
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(Error::config(
                    field,
                    "finite min < max for every theta_z",
                    format!("{} in [{lo}, {hi}]", name(i)),
                ));
            }
        }
        Ok(())
    }

    /// Projection operator (24) applied to a raw rate in place: component i is zeroed when
    /// theta_i sits on (or beyond) a bound and the rate pushes it further out.
    #[inline(always)]
    pub fn project(&self, theta: &[f64], rate: &mut [f64]) {
        for i in 0..rate.len() {
            if (theta[i] >= self.max[i] && rate[i] >= 0.0)
                || (theta[i] <= self.min[i] && rate[i] <= 0.0)
            {
                rate[i] = 0.0;
            }
        }
    }

    /// [`Self::project`] out of line (an optional box, off the hot path when absent: kept out
    /// of the inlined vector field).
    #[cold]
    #[inline(never)]
    pub fn project_out_of_line(&self, theta: &[f64], rate: &mut [f64]) {
        self.project(theta, rate);
    }

    /// [`Self::clip`] out of line (see [`Self::project_out_of_line`]).
    #[cold]
    #[inline(never)]
    pub fn clip_out_of_line(&self, theta: &mut [f64]) {
        self.clip(theta);
    }

    /// Clips theta into the box.
    #[inline]
    pub fn clip(&self, theta: &mut [f64]) {
        for (i, th) in theta.iter_mut().enumerate() {
            *th = th.clamp(self.min[i], self.max[i]);
        }
    }

    /// Whether theta lies in the box.
    pub fn contains(&self, theta: &[f64]) -> bool {
        theta
            .iter()
            .enumerate()
            .all(|(i, v)| *v >= self.min[i] && *v <= self.max[i])
    }
}

/// The null-space objective psi of (13)/(36): `psi = -gain * grad H(q)` for a cost H.
/// With as many image coordinates as joints (`2m = n`) there is no null space: psi cancels
/// exactly and is not evaluated (a callback is then never called).
#[derive(Debug, Clone, PartialEq)]
pub enum Redundancy {
    /// psi = 0 (the paper's simulation).
    None,
    /// Rest posture: `H = 1/2 sum_i (q_i - q_rest_i)^2`, `psi = -gain (q - q_rest)`.
    RestPosture { gain: f64, q_rest: Vec<f64> },
    /// Joint-limit avoidance (Liegeois): `H = 1/(2n) sum_i ((q_i - mid_i) / range_i)^2` over
    /// the joints with finite limits of the controller's nominal model.
    JointLimits { gain: f64 },
    /// Manipulability of a point, `w = sqrt(det(J J'))` with J its 3 x n translational
    /// Jacobian on the nominal model: `psi = +gain grad w`. Its time derivative is a central
    /// difference of the analytic gradient along qd (step 1e-6 / |qd|), the one non-exact term
    /// of qdd_r when this objective is chosen.
    Manipulability {
        gain: f64,
        link: usize,
        offset: Vector3<f64>,
    },
}

/// A user-supplied psi(q) (e.g. a Python callable): fills `psi`, and `jac` = d psi / dq when it
/// can (returning `Ok(true)`); otherwise the tracker differentiates it along qd numerically.
pub trait NullSpaceFn: Send + Sync {
    fn eval(
        &self,
        q: &[f64],
        psi: &mut [f64],
        jac: &mut DMatrix<f64>,
    ) -> std::result::Result<bool, Cause>;
}
