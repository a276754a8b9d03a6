//! One evaluation: reference velocity (13)/(36) with psi, its derivative (14), control law
//! (20)/(40), adaptation laws (21)–(23)/(41)–(43).

use nalgebra::DMatrix;

use super::kernels::{all_finite, mat_vec, saturate_null_space};
use super::seams::{CameraModel, RobotModel};
use super::settings::Redundancy;
use super::sizes::{DynSizes, Sizes};
use super::workspace::{carve, Bufs, Workspace};
use super::{MultiEstimates, MultiMeasurement, Tracker};
use crate::algebra::error::Cause;
use crate::algebra::pinv;
use crate::algebra::trajectory::TrigMemo;

impl<R: RobotModel, C: CameraModel<R>, S: Sizes> Tracker<R, C, S> {
    /// One evaluation of (13)/(36), its derivative (14), the control law (20)/(40) and the
    /// adaptation laws (21)–(23)/(41)–(43) with the projection (24). Results are left in `ws`.
    /// Allocation-free with the built-in objectives (a user callback may allocate).
    ///
    /// Fails when an input is not finite, a z_hat_i <= 0, or `Jhat Jhat'` loses rank.
    #[inline(always)]
    pub fn run(
        &self,
        meas: &MultiMeasurement,
        est: &MultiEstimates,
        ws: &mut Workspace<R, C, S>,
    ) -> std::result::Result<(), Cause> {
        self.check_inputs(meas, est)?;
        self.robot.update(&mut ws.robot, meas.q, meas.qd);
        self.run_updated(meas, est, ws)
    }

    /// Length and finiteness of the inputs.
    #[inline(always)]
    pub(super) fn check_inputs(
        &self,
        meas: &MultiMeasurement,
        est: &MultiEstimates,
    ) -> std::result::Result<(), Cause> {
        let DynSizes { n, m, p, nk, nz } = self.dims();
        let lengths_ok = meas.q.len() == n
            && meas.qd.len() == n
            && meas.x.len() == 2 * m
            && meas.xdot.len() == 2 * m
            && est.theta_d.len() == p
            && est.theta_k.len() == nk
            && est.theta_z.len() == nz;
        if !lengths_ok {
            return Err(Cause::WrongLength(
                "a measurement or an estimate (not of this tracker's sizes)",
            ));
        }
        if !(meas.t.is_finite() && all_finite(meas.q) && all_finite(meas.qd)) {
            return Err(Cause::NonFiniteInput("the joint measurement (t, q, qd)"));
        }
        if !(all_finite(meas.x) && all_finite(meas.xdot)) {
            return Err(Cause::NonFiniteInput("the image measurement (x, xdot)"));
        }
        if !(all_finite(est.theta_d) && all_finite(est.theta_k) && all_finite(est.theta_z)) {
            return Err(Cause::NonFiniteInput("an estimate"));
        }
        Ok(())
    }

    /// [`Self::run`] with the robot side already updated at (q, qd) by the caller (a
    /// simulator that shares the joint trigonometry of the measured q with its plant); the
    /// inputs are still checked.
    #[inline(always)]
    pub fn run_shared(
        &self,
        meas: &MultiMeasurement,
        est: &MultiEstimates,
        ws: &mut Workspace<R, C, S>,
    ) -> std::result::Result<(), Cause> {
        self.check_inputs(meas, est)?;
        self.run_updated(meas, est, ws)
    }

    #[inline(always)]
    pub(super) fn run_updated(
        &self,
        meas: &MultiMeasurement,
        est: &MultiEstimates,
        ws: &mut Workspace<R, C, S>,
    ) -> std::result::Result<(), Cause> {
        let dims = self.dims();
        let DynSizes { n, m, .. } = dims;
        let m2 = 2 * m;
        let Workspace {
            robot: rws,
            camera: cws,
            psi_jac,
            buf,
            composite_gain,
            path_trig,
            ..
        } = ws;
        let mut b = carve(buf.as_mut(), dims);
        self.errors_and_rates(meas, est, rws, cws, composite_gain, path_trig, &mut b)?;
        let g = &self.gains;

        self.camera.jacobians(
            rws,
            meas.x,
            meas.xdot,
            est.theta_k,
            est.theta_z,
            b.rate_z,
            b.rate_k,
            cws,
        );

        if m2 == n {
            // Jhat is square: (I - Jhat^+ Jhat) = 0, so psi cancels from qd_r and qdd_r exactly
            // (Jhat' A^-1 Jhat = I) and is not evaluated
            b.psi.fill(0.0);
            b.psi_dot.fill(0.0);
        } else {
            self.null_space(meas, rws, b.psi, b.psi_dot, b.psi_tmp, b.q_tmp, psi_jac)?;
            if self.max_null_speed.is_finite() && self.has_objective() {
                // N psi and its time derivative (into qd_r and qdd_r, overwritten below); then
                // psi scaled so that N psi saturates
                self.reference(cws, &mut b, meas.qd, true)?;
                saturate_null_space(self.max_null_speed, b.qd_r, b.qdd_r, b.psi, b.psi_dot);
            }
        }

        // qd_r (13)/(36), its derivative qdd_r (14) and s, through A = Jhat Jhat'
        self.reference(cws, &mut b, meas.qd, false)?;

        // Y_d(q, qd, qd_r, qdd_r) theta_d and Y_d' s (19)/(39) on the nominal robot model
        let (y_theta, yt_s) =
            self.robot
                .products(rws, meas.q, meas.qd, b.qd_r, b.qdd_r, est.theta_d, b.s);
        // u = -Jhat' Z_hat^-1 e + Y_d theta_d - K_s s (20)/(40)
        pinv::with_dims(
            n,
            m2,
            pinv::Torque {
                y_theta,
                jh: self.camera.jhat(cws),
                w: b.w,
                k_s: g.k_s.as_slice(),
                s: b.s,
                u: b.u,
            },
        );
        // (21)/(41): rate_d = -L_d Y_d' s
        for (o, v) in b.scratch_d.iter_mut().zip(yt_s) {
            *o = -v;
        }
        mat_vec(&g.l_d, b.scratch_d, b.rate_d, self.diag_of(0));
        if let Some(box_d) = &self.bounds_d {
            box_d.project_out_of_line(est.theta_d, b.rate_d); // (24) on theta_d
        }
        if !all_finite(b.u) {
            return Err(Cause::NotFinite("the controller's torque u"));
        }
        Ok(())
    }

    /// The desired paths, the image errors, the reference image velocity (9)-(10), e, the
    /// depth regressors and z_hat, and the kinematic and depth laws (22)-(24)/(42)-(43) into
    /// `b`, after the robot side's update: the first part of [`Self::run`], all that
    /// [`Self::adaptation_rates`] needs. A non-empty `composite_gain` (the composite
    /// adaptation's P, [`crate::control::composite`]) takes the place of
    /// `rho(t) diag(L_k, L_z)`, and the projection (24) is left to the composite adaptation's
    /// own (in P's metric, after the step).
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn errors_and_rates(
        &self,
        meas: &MultiMeasurement,
        est: &MultiEstimates,
        rws: &R::Ws,
        cws: &mut C::Ws,
        composite_gain: &[f64],
        path_trig: &mut TrigMemo,
        b: &mut Bufs<'_>,
    ) -> std::result::Result<(), Cause> {
        let dims = self.dims();
        let DynSizes { n, m, .. } = dims;
        let m2 = 2 * m;
        let g = &self.gains;
        // desired paths, errors and the reference image velocity (9)-(10)
        for (i, tr) in self.trajectories.iter().enumerate() {
            let d = tr.eval_cached(meas.t, path_trig);
            for r in 0..2 {
                let k = 2 * i + r;
                b.x_d[k] = d.x[r];
                b.xd_d[k] = d.xd[r];
                b.dx[k] = meas.x[k] - d.x[r];
                b.dxd[k] = meas.xdot[k] - d.xd[r];
                b.xr_d[k] = d.xd[r] - g.alpha * b.dx[k];
                b.xr_dd[k] = d.xdd[r] - g.alpha * b.dxd[k];
            }
        }
        // e = K_v dxd + K_p dx
        pinv::with_dims(
            n,
            m2,
            pinv::ImageError {
                kv: g.kv.as_slice(),
                kp: g.kp.as_slice(),
                dxd: b.dxd,
                dx: b.dx,
                e: b.e,
            },
        );

        self.camera
            .regressors(rws, meas.qd, meas.x, est.theta_z, cws);
        let z_hat = self.camera.z_hat(cws);
        for (i, &z) in z_hat.iter().enumerate().take(m) {
            if !(z > 0.0 && z.is_finite()) {
                return Err(Cause::DepthNotPositive(z));
            }
            // w = Z_hat^-1 e
            let zi = 1.0 / z;
            b.w[2 * i] = b.e[2 * i] * zi;
            b.w[2 * i + 1] = b.e[2 * i + 1] * zi;
        }
        // the gradients of (22)/(42) and (23)/(43): Y_k' Z_hat^-1 e and -Y_z(q, xdot)' Z_hat^-1 e,
        // row block i of Y_z(q, xdot) being xdot_i Y_z,i (44)
        self.camera.y_k_tr_mul(rws, cws, meas.x, b.w, b.scratch_k);
        let v = if g.depth_desired { &*b.xd_d } else { meas.xdot };
        for i in 0..m {
            b.cz[i] = -(v[2 * i] * b.w[2 * i] + v[2 * i + 1] * b.w[2 * i + 1]);
        }
        self.camera.y_z_tr_mul(cws, b.cz, b.scratch_z);
        // rho: the gains' schedule (Ramp), on both laws
        let rho = g.ramp.at(meas.t);
        if !composite_gain.is_empty() {
            // the composite adaptation's gain matrix: (rate_k, rate_z) = rho(t) P (gradients),
            // its own projection after the step in place of (24)
            let (nk, nz) = (b.rate_k.len(), b.rate_z.len());
            let k = nk + nz;
            b.rate_k.fill(0.0);
            b.rate_z.fill(0.0);
            // column by column (contiguous): each rate sums its terms in the order of j
            let grads = b.scratch_k[..nk].iter().chain(&b.scratch_z[..nz]);
            for (col, &gj) in composite_gain.chunks_exact(k.max(1)).zip(grads) {
                let (ck, cz) = col.split_at(nk);
                for (r, p) in b.rate_k.iter_mut().zip(ck) {
                    *r += p * gj;
                }
                for (r, p) in b.rate_z.iter_mut().zip(cz) {
                    *r += p * gj;
                }
            }
            b.rate_k.iter_mut().for_each(|r| *r *= rho);
            b.rate_z.iter_mut().for_each(|r| *r *= rho);
            return Ok(());
        }
        // (22)/(42): rate_k = rho(t) L_k Y_k' Z_hat^-1 e; (23)/(43): rate_z = -Phi rho(t) L_z
        // Y_z(q, xdot)' Z_hat^-1 e
        mat_vec(&g.l_k, b.scratch_k, b.rate_k, self.diag_of(1));
        mat_vec(&g.l_z, b.scratch_z, b.rate_z, self.diag_of(2));
        if rho != 1.0 {
            b.rate_k.iter_mut().for_each(|r| *r *= rho);
            b.rate_z.iter_mut().for_each(|r| *r *= rho);
        }
        // (24)
        self.bounds.project(est.theta_z, b.rate_z);
        Ok(())
    }

    /// The kinematic and depth laws (22)-(24)/(42)-(43) alone at a measurement, into `ws`
    /// (`ws.rate_k()`, `ws.rate_z()`; the rest of `ws` is not a whole evaluation): what the
    /// latency compensation's second measurement needs ([`crate::control::predict`]: the
    /// predicted image with the camera's velocity). The inputs are checked as by [`Self::run`].
    #[inline(always)]
    pub fn adaptation_rates(
        &self,
        meas: &MultiMeasurement,
        est: &MultiEstimates,
        ws: &mut Workspace<R, C, S>,
    ) -> std::result::Result<(), Cause> {
        self.check_inputs(meas, est)?;
        self.robot.update(&mut ws.robot, meas.q, meas.qd);
        let dims = self.dims();
        let Workspace {
            robot: rws,
            camera: cws,
            buf,
            composite_gain,
            path_trig,
            ..
        } = ws;
        let mut b = carve(buf.as_mut(), dims);
        self.errors_and_rates(meas, est, rws, cws, composite_gain, path_trig, &mut b)
    }

    /// qd_r (13)/(36), its derivative qdd_r (14) and s, through A = Jhat Jhat', into `b`; with
    /// `null_only` at xdot_r = 0 (and its derivative 0): the null-space term `N psi` alone and
    /// its time derivative.
    #[inline(always)]
    pub(super) fn reference(
        &self,
        cws: &C::Ws,
        b: &mut Bufs<'_>,
        qd: &[f64],
        null_only: bool,
    ) -> std::result::Result<(), Cause> {
        let DynSizes { n, m, .. } = self.dims();
        let (xr_d, xr_dd): (&[f64], &[f64]) = if null_only {
            (b.zero, b.zero)
        } else {
            (b.xr_d, b.xr_dd)
        };
        pinv::with_dims(
            n,
            2 * m,
            pinv::Reference {
                jh: self.camera.jhat(cws),
                jd: self.camera.jhat_dot(cws),
                psi: b.psi,
                psi_dot: b.psi_dot,
                z_hat: self.camera.z_hat(cws),
                z_hat_dot: self.camera.z_hat_dot(cws),
                xr_d,
                xr_dd,
                qd,
                a: b.a,
                b: b.b,
                bd: b.bd,
                lam: b.lam,
                lam_d: b.lam_d,
                tmp_n: b.tmp_n,
                tmp_n2: b.tmp_n2,
                qd_r: b.qd_r,
                qdd_r: b.qdd_r,
                s: b.s,
            },
        )
        .map_err(|ratio| Cause::JacobianRankLost(ratio.max(0.0)))
    }

    /// Whether the tracker has a null-space objective (a built-in one or a callback).
    #[inline(always)]
    pub(super) fn has_objective(&self) -> bool {
        !matches!(self.redundancy, Redundancy::None) || self.custom.is_some()
    }

    /// psi(q) of (36) and its time derivative along qd, into `psi`, `psi_dot`.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    pub(super) fn null_space(
        &self,
        meas: &MultiMeasurement,
        rws: &mut R::Ws,
        psi: &mut [f64],
        psi_dot: &mut [f64],
        psi_tmp: &mut [f64],
        q_tmp: &mut [f64],
        jac: &mut DMatrix<f64>,
    ) -> std::result::Result<(), Cause> {
        let n = meas.q.len();
        if !self.has_objective() {
            psi.fill(0.0);
            psi_dot.fill(0.0);
            return Ok(());
        }
        let analytic = match &self.custom {
            Some(f) => {
                let ok = f.eval(meas.q, psi, jac)?;
                if !all_finite(psi) {
                    return Err(Cause::NonFiniteInput("the null-space term psi"));
                }
                ok
            }
            None => self.psi_at(meas.q, rws, psi, jac)?,
        };
        if analytic {
            mat_vec(jac, meas.qd, psi_dot, None);
            return Ok(());
        }
        // central difference along qd
        let speed = meas.qd.iter().map(|v| v * v).sum::<f64>().sqrt();
        if speed == 0.0 {
            psi_dot.fill(0.0);
            return Ok(());
        }
        let h = 1e-6 / speed;
        for sign in [1.0, -1.0] {
            for ((t, q), qd) in q_tmp.iter_mut().zip(meas.q).zip(meas.qd).take(n) {
                *t = q + sign * h * qd;
            }
            let target: &mut [f64] = if sign > 0.0 { psi_tmp } else { psi_dot };
            match &self.custom {
                Some(f) => {
                    f.eval(q_tmp, target, jac)?;
                }
                None => {
                    self.psi_at(q_tmp, rws, target, jac)?;
                }
            }
        }
        for j in 0..n {
            psi_dot[j] = (psi_tmp[j] - psi_dot[j]) / (2.0 * h);
        }
        Ok(())
    }

    /// psi(q) into `out` (built-ins only; `jac` gets d psi/dq when analytic). Returns whether
    /// `jac` was filled.
    pub(super) fn psi_at(
        &self,
        q: &[f64],
        rws: &mut R::Ws,
        out: &mut [f64],
        jac: &mut DMatrix<f64>,
    ) -> std::result::Result<bool, Cause> {
        let n = q.len();
        match &self.redundancy {
            Redundancy::None => {
                out.fill(0.0);
                jac.as_mut_slice().fill(0.0);
                Ok(true)
            }
            Redundancy::RestPosture { gain, q_rest } => {
                jac.as_mut_slice().fill(0.0);
                for i in 0..n {
                    out[i] = -gain * (q[i] - q_rest[i]);
                    jac[(i, i)] = -gain;
                }
                Ok(true)
            }
            Redundancy::JointLimits { gain } => {
                jac.as_mut_slice().fill(0.0);
                for i in 0..n {
                    match self.robot.joint_limits(i) {
                        Some((lo, hi)) if hi > lo => {
                            let mid = 0.5 * (lo + hi);
                            let r = hi - lo;
                            let c = gain / (n as f64 * r * r);
                            out[i] = -c * (q[i] - mid);
                            jac[(i, i)] = -c;
                        }
                        _ => out[i] = 0.0,
                    }
                }
                Ok(true)
            }
            Redundancy::Manipulability { gain, link, offset } => {
                self.robot
                    .manipulability_gradient(rws, q, *link, offset, *gain, out)?;
                Ok(false)
            }
        }
    }
}
