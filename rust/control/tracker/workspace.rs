//! The buffers of one evaluation, carved out of one flat buffer, and their accessors.

use nalgebra::DMatrix;

use crate::algebra::trajectory::TrigMemo;

use super::seams::{CameraModel, RobotModel};
use super::sizes::{DynSizes, Sizes};

/// Buffers of one evaluation; after [`Tracker::run`](super::Tracker::run) they hold its results (torque, rates,
/// qd_r, qdd_r, s, x_d, errors), read through the accessors.
#[derive(Debug, Clone)]
pub struct Workspace<R: RobotModel, C: CameraModel<R>, S: Sizes> {
    pub robot: R::Ws,
    pub camera: C::Ws,
    /// d psi / dq of a callback or built-in objective (n x n; empty, and never allocated, when
    /// the tracker has no null-space objective).
    pub(super) psi_jac: DMatrix<f64>,
    pub(super) buf: S::Buf,
    pub(super) sizes: S,
    /// The composite adaptation's gain matrix P over (theta_k, theta_z) stacked
    /// (`(n_k + n_z)^2`, column-major), in place of `rho(t) diag(L_k, L_z)` in (22)-(23)/(42)-(43)
    /// (see [`crate::control::composite`]); empty, and never allocated, without it.
    pub(crate) composite_gain: Vec<f64>,
    /// The desired paths' last sines and cosines, kept from one evaluation to the next
    /// ([`TrigMemo`]: RK4's stages share their times).
    pub(super) path_trig: TrigMemo,
}

/// The vectors of one evaluation, carved out of the flat buffer.
pub(super) struct Bufs<'a> {
    pub(super) u: &'a mut [f64],
    pub(super) qd_r: &'a mut [f64],
    pub(super) qdd_r: &'a mut [f64],
    pub(super) s: &'a mut [f64],
    pub(super) psi: &'a mut [f64],
    pub(super) psi_dot: &'a mut [f64],
    pub(super) psi_tmp: &'a mut [f64],
    pub(super) q_tmp: &'a mut [f64],
    pub(super) tmp_n: &'a mut [f64],
    pub(super) tmp_n2: &'a mut [f64],
    pub(super) x_d: &'a mut [f64],
    pub(super) dx: &'a mut [f64],
    pub(super) dxd: &'a mut [f64],
    pub(super) xd_d: &'a mut [f64],
    pub(super) xr_d: &'a mut [f64],
    pub(super) xr_dd: &'a mut [f64],
    pub(super) e: &'a mut [f64],
    pub(super) w: &'a mut [f64],
    pub(super) b: &'a mut [f64],
    pub(super) bd: &'a mut [f64],
    pub(super) lam: &'a mut [f64],
    pub(super) lam_d: &'a mut [f64],
    pub(super) a: &'a mut [f64],
    pub(super) cz: &'a mut [f64],
    pub(super) rate_d: &'a mut [f64],
    pub(super) scratch_d: &'a mut [f64],
    pub(super) rate_k: &'a mut [f64],
    pub(super) scratch_k: &'a mut [f64],
    pub(super) rate_z: &'a mut [f64],
    pub(super) scratch_z: &'a mut [f64],
    /// 2m zeros (never written): xdot_r and its derivative of the null-space term alone.
    pub(super) zero: &'a mut [f64],
}

#[inline(always)]
fn take<'a>(rest: &mut &'a mut [f64], len: usize) -> &'a mut [f64] {
    let (a, b) = std::mem::take(rest).split_at_mut(len);
    *rest = b;
    a
}

/// Offsets of the results in the flat buffer (the order of [`carve`]).
#[inline(always)]
pub(super) fn offsets(dims: DynSizes) -> [usize; 12] {
    let DynSizes { n, m, p, nk, .. } = dims;
    let m2 = 2 * m;
    let u = 0;
    let qd_r = n;
    let qdd_r = 2 * n;
    let s = 3 * n;
    let x_d = 10 * n;
    let dx = x_d + m2;
    let dxd = dx + m2;
    let rate_d = 10 * n + 12 * m2 + m2 * m2 + m;
    let rate_k = rate_d + 2 * p;
    let rate_z = rate_k + 2 * nk;
    let xd_d = dxd + m2;
    [
        u, qd_r, qdd_r, s, x_d, dx, dxd, rate_d, rate_k, rate_z, 0, xd_d,
    ]
}

#[inline(always)]
pub(super) fn carve(buf: &mut [f64], dims: DynSizes) -> Bufs<'_> {
    let DynSizes { n, m, p, nk, nz } = dims;
    let m2 = 2 * m;
    let mut r = buf;
    Bufs {
        u: take(&mut r, n),
        qd_r: take(&mut r, n),
        qdd_r: take(&mut r, n),
        s: take(&mut r, n),
        psi: take(&mut r, n),
        psi_dot: take(&mut r, n),
        psi_tmp: take(&mut r, n),
        q_tmp: take(&mut r, n),
        tmp_n: take(&mut r, n),
        tmp_n2: take(&mut r, n),
        x_d: take(&mut r, m2),
        dx: take(&mut r, m2),
        dxd: take(&mut r, m2),
        xd_d: take(&mut r, m2),
        xr_d: take(&mut r, m2),
        xr_dd: take(&mut r, m2),
        e: take(&mut r, m2),
        w: take(&mut r, m2),
        b: take(&mut r, m2),
        bd: take(&mut r, m2),
        lam: take(&mut r, m2),
        lam_d: take(&mut r, m2),
        a: take(&mut r, m2 * m2),
        cz: take(&mut r, m),
        rate_d: take(&mut r, p),
        scratch_d: take(&mut r, p),
        rate_k: take(&mut r, nk),
        scratch_k: take(&mut r, nk),
        rate_z: take(&mut r, nz),
        scratch_z: take(&mut r, nz),
        zero: take(&mut r, m2),
    }
}

impl<R: RobotModel, C: CameraModel<R>, S: Sizes> Workspace<R, C, S> {
    #[inline(always)]
    pub(super) fn slice(&self, which: usize, len: usize) -> &[f64] {
        let o = offsets(self.sizes.dims())[which];
        &self.buf.as_ref()[o..o + len]
    }
    /// The torque u of (20)/(40).
    #[inline(always)]
    pub fn u(&self) -> &[f64] {
        self.slice(0, self.sizes.dims().n)
    }
    /// qd_r of (13)/(36), its derivative qdd_r of (14), and s = qd - qd_r of (15)/(37).
    #[inline(always)]
    pub fn qd_r(&self) -> &[f64] {
        self.slice(1, self.sizes.dims().n)
    }
    #[inline(always)]
    pub fn qdd_r(&self) -> &[f64] {
        self.slice(2, self.sizes.dims().n)
    }
    #[inline(always)]
    pub fn s(&self) -> &[f64] {
        self.slice(3, self.sizes.dims().n)
    }
    /// Desired image points x_d, image errors x - x_d, velocity errors xdot - xd_d (2m).
    #[inline(always)]
    pub fn x_d(&self) -> &[f64] {
        self.slice(4, 2 * self.sizes.dims().m)
    }
    #[inline(always)]
    pub fn dx(&self) -> &[f64] {
        self.slice(5, 2 * self.sizes.dims().m)
    }
    /// Desired image velocities xd_d (2m).
    #[inline(always)]
    pub fn xd_d(&self) -> &[f64] {
        self.slice(11, 2 * self.sizes.dims().m)
    }
    #[inline(always)]
    pub fn dxd(&self) -> &[f64] {
        self.slice(6, 2 * self.sizes.dims().m)
    }
    /// Rates of the estimates: (21)/(41), (22)/(42), and (23)/(43) after the projection (24).
    #[inline(always)]
    pub fn rate_d(&self) -> &[f64] {
        self.slice(7, self.sizes.dims().p)
    }
    #[inline(always)]
    pub fn rate_k(&self) -> &[f64] {
        self.slice(8, self.sizes.dims().nk)
    }
    #[inline(always)]
    pub fn rate_z(&self) -> &[f64] {
        self.slice(9, self.sizes.dims().nz)
    }
}
