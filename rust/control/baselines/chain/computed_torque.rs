//! Image-space computed torque on a chain, with a damped self-motion.

use nalgebra::DMatrix;

use super::checks::{check_model, check_paths, check_update};
use super::dls::{gram, mat_vec, tr_mul};
use super::jacobian::ImageJacobian;
use crate::algebra::error::{Cause, Error, Result};
use crate::algebra::pinv::{cholesky_in_place, cholesky_solve};
use crate::algebra::trajectory::{Trajectory, TrigMemo};
use crate::control::sampled::{Command, Controller};
use crate::control::tracker::{check_spd, MultiMeasurement};
use crate::models::camera::vision::{FeaturePoint, PinholeCamera};
use crate::models::robot::chain::dynamics::Dynamics;
use crate::models::robot::chain::SerialChain;

/// The settings of [`ChainComputedTorque`].
#[derive(Debug, Clone, PartialEq)]
pub struct ChainComputedTorqueConfig {
    /// The model (the plant's own for the upper bound).
    pub chain: SerialChain,
    pub camera: PinholeCamera,
    pub points: Vec<FeaturePoint>,
    /// K_p (1/s^2) and K_v (1/s) on the 2m image coordinates (2m x 2m SPD).
    pub kp: DMatrix<f64>,
    pub kv: DMatrix<f64>,
    /// Damping of the self-motion (1/s), `>= 0` (no effect when 2m = n).
    pub k_null: f64,
    pub trajectory: Vec<Trajectory>,
}

impl ChainComputedTorqueConfig {
    /// The recommended gains (as on the paper's arm): `K_p = 100 I`, `K_v = 20 I` (critically
    /// damped, 10 rad/s) and `k_null = 10` (1/s).
    pub fn new(
        chain: SerialChain,
        camera: PinholeCamera,
        points: Vec<FeaturePoint>,
        trajectory: Vec<Trajectory>,
    ) -> Self {
        let r = 2 * points.len();
        ChainComputedTorqueConfig {
            chain,
            camera,
            points,
            kp: DMatrix::identity(r, r) * 100.0,
            kv: DMatrix::identity(r, r) * 20.0,
            k_null: 10.0,
            trajectory,
        }
    }

    /// Checks every field; errors name `baseline.<field>`.
    pub fn validate(&self) -> Result<()> {
        let m = self.points.len();
        check_model(&self.chain, &self.camera, &self.points, "baseline.model")?;
        check_spd("baseline.kp", &self.kp, 2 * m)?;
        check_spd("baseline.kv", &self.kv, 2 * m)?;
        if !(self.k_null.is_finite() && self.k_null >= 0.0) {
            return Err(Error::config(
                "baseline.k_null",
                "a finite number >= 0 (1/s)",
                self.k_null,
            ));
        }
        check_paths(&self.trajectory, m)
    }
}

/// Image-space computed torque for m points on any chain with a model (the exact one for the
/// upper bound), see the module docs. `J^+ = J' (J J')^-1` (minimum norm); with 2m < n the
/// null-space term damps the self-motion without touching the image dynamics. With the exact
/// model each image coordinate obeys `e'' + K_v e' + K_p e = 0` up to the zero-order hold.
#[derive(Debug, Clone)]
pub struct ChainComputedTorque {
    pub(super) config: ChainComputedTorqueConfig,
    pub(super) image: ImageJacobian,
    pub(super) dynamics: Dynamics,
    pub(super) b: Vec<f64>,
    pub(super) ev: Vec<f64>,
    pub(super) ep: Vec<f64>,
    pub(super) tmp: Vec<f64>,
    pub(super) g: Vec<f64>,
    pub(super) qdd: Vec<f64>,
}

impl ChainComputedTorque {
    /// Validates the settings and builds the controller (every buffer).
    pub fn new(config: ChainComputedTorqueConfig) -> Result<Self> {
        config.validate()?;
        let (n, m) = (config.chain.dof(), config.points.len());
        let image = ImageJacobian::new(
            config.chain.clone(),
            config.camera.clone(),
            config.points.clone(),
            "baseline.model",
        )?;
        Ok(ChainComputedTorque {
            dynamics: Dynamics::new(&config.chain),
            image,
            b: vec![0.0; 2 * m],
            ev: vec![0.0; 2 * m],
            ep: vec![0.0; 2 * m],
            tmp: vec![0.0; 2 * m],
            g: vec![0.0; 4 * m * m],
            qdd: vec![0.0; n],
            config,
        })
    }

    /// The settings.
    pub fn config(&self) -> &ChainComputedTorqueConfig {
        &self.config
    }
}

impl Controller for ChainComputedTorque {
    fn n_estimates(&self) -> (usize, usize, usize) {
        (0, 0, 0)
    }

    #[inline]
    fn update(
        &mut self,
        m: &MultiMeasurement,
        _period: f64,
        cmd: &mut Command,
    ) -> std::result::Result<(), Cause> {
        let (n, pts) = self.image.dims();
        let rows = 2 * pts;
        check_update(m, cmd, n, pts)?;
        let c = &self.config;
        self.image.depths(m.q);
        self.image.evaluate(m.x, None, Some((m.qd, m.xdot)))?;
        let mut cache = TrigMemo::default();
        for (i, path) in c.trajectory.iter().enumerate() {
            let d = path.eval_cached(m.t, &mut cache);
            for k in 0..2 {
                let r = 2 * i + k;
                cmd.x_d[r] = d.x[k];
                cmd.xd_d[r] = d.xd[k];
                self.ev[r] = m.xdot[r] - d.xd[k];
                self.ep[r] = m.x[r] - d.x[k];
                self.b[r] = d.xdd[k];
            }
        }
        // b = xdd_cmd - Jdot qd + k_null J qd
        mat_vec(c.kv.as_slice(), &self.ev, &mut self.tmp);
        for r in 0..rows {
            self.b[r] -= self.tmp[r];
        }
        mat_vec(c.kp.as_slice(), &self.ep, &mut self.tmp);
        let j = self.image.jacobian();
        let jdot_qd = self.image.jdot_qd();
        for r in 0..rows {
            let mut jq = 0.0;
            for col in 0..n {
                jq += j[col * rows + r] * m.qd[col];
            }
            self.b[r] += -self.tmp[r] - jdot_qd[r] + c.k_null * jq;
        }
        // qdd = J' (J J')^-1 b - k_null qd
        gram(j, rows, n, &mut self.g);
        cholesky_in_place(&mut self.g, rows).map_err(Cause::JacobianRankLost)?;
        cholesky_solve(&self.g, &mut self.b, rows);
        tr_mul(j, rows, &self.b, &mut self.qdd);
        for i in 0..n {
            self.qdd[i] -= c.k_null * m.qd[i];
        }
        let u = self
            .dynamics
            .slotine_li(&c.chain, m.q, m.qd, m.qd, &self.qdd);
        cmd.u.copy_from_slice(u.as_slice());
        if !cmd.u.iter().all(|v| v.is_finite()) {
            return Err(Cause::NonFiniteState("the baseline's torque command"));
        }
        cmd.z_hat.copy_from_slice(self.image.used_depths());
        cmd.has_estimates = false;
        cmd.has_s = false;
        Ok(())
    }
}
