//! The prediction of one pair of frames and its regressor: what the composite adaptation
//! ([`crate::control::composite`]) learns theta_k and theta_z from.

use super::seams::{CameraModel, RobotModel};
use super::sizes::{DynSizes, Sizes};
use super::workspace::{carve, Workspace};
use super::{MultiEstimates, Tracker};
use crate::algebra::error::Cause;

impl<R: RobotModel, C: CameraModel<R>, S: Sizes> Tracker<R, C, S> {
    /// The image motion that the estimates predict between two frames, and its derivative in
    /// the estimates. With the joints `q_m` and the image `x_m` half way between the frames and
    /// the joints' motion `dq` from one exposure to the other, (8)/(32) integrated over the
    /// interval gives, to second order in the motion,
    ///
    /// ```text
    /// dx_hat_i = Jhat_i(q_m, x_m) dq / zhat_i(q_m)                       (point i, 2 rows)
    /// d dx_hat_i / d theta = [Y_k,i(q_m, dq, x_m), -dx_hat_i Y_z,i(q_m)] / zhat_i,
    /// ```
    ///
    /// `Y_k` of (7)/(42) and `Y_z` of (6)/(44) (Jhat dq and zhat are affine in theta_k and
    /// theta_z). Into `dxh` (2m) and `w` (`2m x (n_k + n_z)`, column-major). `ws` is a workspace
    /// of its own (not the control law's: it is left holding no whole evaluation). Fails on a
    /// non-finite input or a `zhat_i <= 0`.
    #[allow(clippy::too_many_arguments)]
    pub fn frame_prediction(
        &self,
        q_m: &[f64],
        dq: &[f64],
        x_m: &[f64],
        est: &MultiEstimates,
        ws: &mut Workspace<R, C, S>,
        dxh: &mut [f64],
        w: &mut [f64],
    ) -> std::result::Result<(), Cause> {
        let dims = self.dims();
        let DynSizes { n, m, nk, nz, .. } = dims;
        let m2 = 2 * m;
        let ok = |v: &[f64]| v.iter().all(|x| x.is_finite());
        if !(ok(q_m) && ok(dq)) {
            return Err(Cause::NonFiniteInput("the joint measurement (t, q, qd)"));
        }
        if !ok(x_m) {
            return Err(Cause::NonFiniteInput("the image measurement (x, xdot)"));
        }
        let Workspace {
            robot: rws,
            camera: cws,
            buf,
            ..
        } = ws;
        let b = carve(buf.as_mut(), dims);
        self.robot.update(rws, q_m, dq);
        self.camera.regressors(rws, dq, x_m, est.theta_z, cws);
        for &z in self.camera.z_hat(cws) {
            if !(z > 0.0 && z.is_finite()) {
                return Err(Cause::DepthNotPositive(z));
            }
        }
        // Jhat alone: its time derivative is not needed (zero rates and image velocity)
        b.rate_k.fill(0.0);
        b.rate_z.fill(0.0);
        self.camera.jacobians(
            rws,
            x_m,
            b.zero,
            est.theta_k,
            est.theta_z,
            b.rate_z,
            b.rate_k,
            cws,
        );
        let (jh, z_hat) = (self.camera.jhat(cws), self.camera.z_hat(cws));
        for (r, d) in dxh.iter_mut().enumerate().take(m2) {
            let mut acc = 0.0;
            for (j, v) in dq.iter().enumerate().take(n) {
                acc += jh[j * m2 + r] * v;
            }
            *d = acc / z_hat[r / 2];
        }
        // row r of Y_k as Y_k' e_r; Y_z,i as Y_z' e_i
        let k = nk + nz;
        for r in 0..m2 {
            b.w.fill(0.0);
            b.w[r] = 1.0;
            self.camera.y_k_tr_mul(rws, cws, x_m, b.w, b.scratch_k);
            let zi = 1.0 / z_hat[r / 2];
            for j in 0..nk {
                w[j * m2 + r] = b.scratch_k[j] * zi;
            }
        }
        for (i, &z) in z_hat.iter().enumerate().take(m) {
            b.cz.fill(0.0);
            b.cz[i] = 1.0;
            self.camera.y_z_tr_mul(cws, b.cz, b.scratch_z);
            let zi = 1.0 / z;
            for r in [2 * i, 2 * i + 1] {
                for j in 0..nz {
                    w[(nk + j) * m2 + r] = -dxh[r] * b.scratch_z[j] * zi;
                }
            }
        }
        debug_assert_eq!(w.len(), m2 * k);
        Ok(())
    }
}
