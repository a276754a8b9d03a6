//! IBVS on a chain: the image-space velocity command and the joint-space inner loop that
//! tracks it.

use nalgebra::DMatrix;

use super::checks::{check_model, check_paths, check_update};
use super::dls::{gram, mat_vec, symmetric_eigen_extremes, tr_mul, RelativeDls};
use super::jacobian::ImageJacobian;
use crate::algebra::error::{Cause, Error, Result};
use crate::algebra::filter::DifferenceFilter;
use crate::algebra::pinv::{cholesky_in_place, cholesky_solve};
use crate::algebra::trajectory::{Trajectory, TrigMemo};
use crate::control::sampled::{Command, Controller};
use crate::control::tracker::{check_spd, MultiMeasurement};
use crate::models::camera::vision::{FeaturePoint, PinholeCamera};
use crate::models::robot::chain::dynamics::Dynamics;
use crate::models::robot::chain::{Kinematics, SerialChain};

/// The depths IBVS puts into its interaction matrices `L_i(x_i)/z_i`.
#[derive(Debug, Clone, PartialEq)]
pub enum ChainDepth {
    /// The depths of a given model at the measured q; with the plant's own chain, camera and
    /// points ([`ChainDepth::true_of`]) the **true depths** (an oracle: a depth sensor or a
    /// perfectly known scene).
    Given {
        chain: SerialChain,
        camera: PinholeCamera,
        points: Vec<FeaturePoint>,
    },
    /// The nominal model's depths at the measured q (**estimated**).
    Nominal,
    /// Constant depths (m), one per point.
    Fixed(Vec<f64>),
    /// The nominal depths at the first measured configuration, latched (the **default fixed
    /// depth**, as on the paper's arm). [`ChainIbvs::reset`] unlatches them.
    FixedInitial,
}

/// The joint-space inner loop of [`ChainIbvs`], tracking `qd_cmd`.
#[derive(Debug, Clone, PartialEq)]
pub enum ChainInnerLoop {
    /// Computed torque on the nominal chain,
    /// `u = M_n(q) (qdd_ff + K_d (qd_cmd - qd)) + C_n(q, qd) qd + g_n(q) + F_n qd`
    /// (`F_n` its viscous friction), `K_d` (n x n, 1/s).
    ComputedTorque {
        kd: DMatrix<f64>,
        /// The acceleration feed-forward: the difference of successive `qd_cmd` over the time
        /// between their measurements, low-passed by this filter; `None` for `qdd_ff = 0`.
        feedforward: Option<DifferenceFilter>,
    },
    /// PD plus gravity on velocity: `u = K_d (qd_cmd - qd) + g_n(q)`, `K_d` (n x n, N m s/rad).
    PdGravity { kd: DMatrix<f64> },
}

impl ChainInnerLoop {
    /// Computed torque with `K_d = 50 I` (1/s) and the raw difference feed-forward (as on the
    /// paper's arm: a 20 ms velocity loop, `K_d T = 0.05` at 1 kHz).
    pub fn computed_torque_default(n: usize) -> Self {
        ChainInnerLoop::ComputedTorque {
            kd: DMatrix::identity(n, n) * 50.0,
            feedforward: Some(DifferenceFilter {
                cutoff_hz: f64::INFINITY,
            }),
        }
    }

    /// PD plus gravity with `K_d = 50 diag(M_n(q0))` (N m s/rad): a velocity loop of about
    /// 50 1/s on every joint at the initial configuration, whatever the arm's inertias (a fixed
    /// number does not fit both a 10 kg m^2 shoulder and a 0.1 kg m^2 wrist: at 1 kHz the
    /// zero-order hold needs `K_d T / M_ii < 2`).
    pub fn pd_gravity_default(chain: &SerialChain, q0: &[f64]) -> Result<Self> {
        let n = chain.dof();
        if q0.len() != n || q0.iter().any(|v| !v.is_finite()) {
            return Err(Error::config(
                "q0",
                format!("{n} finite numbers"),
                format!("{q0:?}"),
            ));
        }
        let m = Dynamics::new(chain).mass_matrix(chain, q0).clone();
        Ok(ChainInnerLoop::PdGravity {
            kd: DMatrix::from_diagonal(&m.diagonal()) * 50.0,
        })
    }

    fn validate(&self, prefix: &str, n: usize) -> Result<()> {
        match self {
            ChainInnerLoop::ComputedTorque { kd, feedforward } => {
                check_spd(&format!("{prefix}.kd"), kd, n)?;
                if let Some(f) = feedforward {
                    if f.cutoff_hz.is_nan() || f.cutoff_hz <= 0.0 {
                        return Err(Error::config(
                            format!("{prefix}.feedforward_cutoff_hz"),
                            "a cut-off frequency > 0 Hz (inf for the raw difference)",
                            f.cutoff_hz,
                        ));
                    }
                }
                Ok(())
            }
            ChainInnerLoop::PdGravity { kd } => check_spd(&format!("{prefix}.kd"), kd, n),
        }
    }
}

/// The settings of [`ChainIbvs`].
#[derive(Debug, Clone, PartialEq)]
pub struct ChainIbvsConfig {
    /// The nominal chain (kinematics for `J_p,i` and the nominal depths, dynamics for the inner
    /// loop), camera (for `L_i`) and points.
    pub chain: SerialChain,
    pub camera: PinholeCamera,
    pub points: Vec<FeaturePoint>,
    pub depth: ChainDepth,
    /// Lambda per image coordinate (1/s, 2m, `[u0, v0, u1, ...]`).
    pub lambda: Vec<f64>,
    pub inner: ChainInnerLoop,
    pub dls: RelativeDls,
    /// One desired path per point.
    pub trajectory: Vec<Trajectory>,
}

impl ChainIbvsConfig {
    /// The recommended settings (as on the paper's arm): `lambda = 10` (1/s) on every
    /// coordinate, the computed-torque inner loop of [`ChainInnerLoop::computed_torque_default`]
    /// and the default [`RelativeDls`].
    pub fn new(
        chain: SerialChain,
        camera: PinholeCamera,
        points: Vec<FeaturePoint>,
        depth: ChainDepth,
        trajectory: Vec<Trajectory>,
    ) -> Self {
        let (n, m) = (chain.dof(), points.len());
        ChainIbvsConfig {
            chain,
            camera,
            points,
            depth,
            lambda: vec![10.0; 2 * m],
            inner: ChainInnerLoop::computed_torque_default(n),
            dls: RelativeDls::default(),
            trajectory,
        }
    }

    /// Checks every field; errors name `baseline.<field>`.
    pub fn validate(&self) -> Result<()> {
        let (n, m) = (self.chain.dof(), self.points.len());
        check_model(&self.chain, &self.camera, &self.points, "baseline.nominal")?;
        match &self.depth {
            ChainDepth::Given {
                chain,
                camera,
                points,
            } => {
                check_model(chain, camera, points, "baseline.depth")?;
                if chain.dof() != n || points.len() != m {
                    return Err(Error::config(
                        "baseline.depth",
                        format!("a model of {n} joints and {m} points like the nominal one"),
                        format!("{} joints, {} points", chain.dof(), points.len()),
                    ));
                }
            }
            ChainDepth::Fixed(z) => {
                if z.len() != m || z.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
                    return Err(Error::config(
                        "baseline.fixed_depth",
                        format!("{m} finite depths > 0 (m), one per point"),
                        format!("{z:?}"),
                    ));
                }
            }
            ChainDepth::Nominal | ChainDepth::FixedInitial => {}
        }
        if self.lambda.len() != 2 * m || self.lambda.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
            return Err(Error::config(
                "baseline.lam",
                format!("a scalar or {} finite numbers > 0 (1/s)", 2 * m),
                format!("{:?}", self.lambda),
            ));
        }
        self.inner.validate("baseline", n)?;
        self.dls.validate("baseline.dls")?;
        check_paths(&self.trajectory, m)
    }
}

/// What one IBVS evaluation used (for inspection).
#[derive(Debug, Clone, PartialEq)]
pub struct ChainIbvsTerms {
    /// The depths in `L_i/z_i` (m).
    pub z: Vec<f64>,
    /// Commanded image velocity `xd_d - Lambda (x - x_d)` (px/s, 2m).
    pub xdot_cmd: Vec<f64>,
    /// Commanded joint velocity `J_img^# xdot_cmd` (rad/s, n).
    pub qd_cmd: Vec<f64>,
    /// `sigma_min / sigma_max` of `J_img`.
    pub ratio: f64,
    /// The damping mu of the least-squares inverse (px/rad; 0: exact pseudoinverse).
    pub damping: f64,
}

/// Classical IBVS for m points on any chain (see the module docs).
#[derive(Debug, Clone)]
pub struct ChainIbvs {
    pub(super) config: ChainIbvsConfig,
    pub(super) image: ImageJacobian,
    /// Kinematics of the depth model of [`ChainDepth::Given`].
    pub(super) depth_kin: Option<Kinematics>,
    pub(super) dynamics: Dynamics,
    pub(super) latched: bool,
    pub(super) z: Vec<f64>,
    pub(super) xdot_cmd: Vec<f64>,
    pub(super) qd_cmd: Vec<f64>,
    pub(super) qd_prev: Vec<f64>,
    pub(super) t_prev: Option<f64>,
    pub(super) qdd_ff: Vec<f64>,
    pub(super) e: Vec<f64>,
    pub(super) a: Vec<f64>,
    pub(super) g: Vec<f64>,
    pub(super) y: Vec<f64>,
    pub(super) ratio: f64,
    pub(super) damping: f64,
}

impl ChainIbvs {
    /// Validates the settings and builds the controller (every buffer).
    pub fn new(config: ChainIbvsConfig) -> Result<Self> {
        config.validate()?;
        let (n, m) = (config.chain.dof(), config.points.len());
        let image = ImageJacobian::new(
            config.chain.clone(),
            config.camera.clone(),
            config.points.clone(),
            "baseline.nominal",
        )?;
        let depth_kin = match &config.depth {
            ChainDepth::Given { chain, .. } => Some(Kinematics::new(chain)),
            _ => None,
        };
        Ok(ChainIbvs {
            dynamics: Dynamics::new(&config.chain),
            image,
            depth_kin,
            latched: false,
            z: vec![0.0; m],
            xdot_cmd: vec![0.0; 2 * m],
            qd_cmd: vec![0.0; n],
            qd_prev: vec![0.0; n],
            t_prev: None,
            qdd_ff: vec![0.0; n],
            e: vec![0.0; n],
            a: vec![0.0; n],
            g: vec![0.0; 4 * m * m],
            y: vec![0.0; 2 * m],
            ratio: f64::NAN,
            damping: 0.0,
            config,
        })
    }

    /// The settings.
    pub fn config(&self) -> &ChainIbvsConfig {
        &self.config
    }

    /// Forgets the feed-forward history and the latched depths (for a new run).
    pub fn reset(&mut self) {
        self.t_prev = None;
        self.qdd_ff.fill(0.0);
        self.latched = false;
    }

    /// The depths latched by [`ChainDepth::FixedInitial`], once latched.
    pub fn latched_depths(&self) -> Option<&[f64]> {
        self.latched.then_some(&self.z[..])
    }

    /// The outer loop of the last update.
    pub fn terms(&self) -> ChainIbvsTerms {
        ChainIbvsTerms {
            z: self.z.clone(),
            xdot_cmd: self.xdot_cmd.clone(),
            qd_cmd: self.qd_cmd.clone(),
            ratio: self.ratio,
            damping: self.damping,
        }
    }

    /// The outer loop: depths, `xdot_cmd`, `J_img`, `qd_cmd`; writes x_d and xd_d into `x_d`,
    /// `xd_d`.
    #[inline]
    fn outer(
        &mut self,
        m: &MultiMeasurement,
        x_d: &mut [f64],
        xd_d: &mut [f64],
    ) -> std::result::Result<(), Cause> {
        let c = &self.config;
        let (n, pts) = self.image.dims();
        let rows = 2 * pts;
        self.image.depths(m.q);
        match &c.depth {
            ChainDepth::Given { camera, points, .. } => {
                if let Some(k) = self.depth_kin.as_mut() {
                    k.update(m.q);
                    for (i, p) in points.iter().enumerate() {
                        self.z[i] = camera.depth(&k.point(p.link, &p.offset));
                    }
                }
            }
            ChainDepth::Nominal => self.z.copy_from_slice(self.image.model_depths()),
            ChainDepth::Fixed(z) => self.z.copy_from_slice(z),
            ChainDepth::FixedInitial => {
                if !self.latched {
                    self.z.copy_from_slice(self.image.model_depths());
                }
            }
        }
        self.image.evaluate(m.x, Some(&self.z), None)?;
        if matches!(c.depth, ChainDepth::FixedInitial) {
            self.latched = true;
        }
        let mut cache = TrigMemo::default();
        for (i, path) in c.trajectory.iter().enumerate() {
            let d = path.eval_cached(m.t, &mut cache);
            for k in 0..2 {
                let r = 2 * i + k;
                x_d[r] = d.x[k];
                xd_d[r] = d.xd[k];
                self.xdot_cmd[r] = d.xd[k] - c.lambda[r] * (m.x[r] - d.x[k]);
            }
        }
        // qd_cmd = J' (J J' + mu^2 I)^-1 xdot_cmd
        let j = self.image.jacobian();
        gram(j, rows, n, &mut self.g);
        let (lo, hi) = symmetric_eigen_extremes(&mut self.g, rows);
        if !(hi > 0.0 && hi.is_finite()) {
            return Err(Cause::NonFiniteInput("the image Jacobian J_img"));
        }
        self.ratio = (lo.max(0.0) / hi).sqrt();
        let dls = c.dls;
        let r = (self.ratio / dls.threshold).min(1.0);
        let mut mu2 = (1.0 - r * r) * dls.max_damping * dls.max_damping * hi;
        gram(j, rows, n, &mut self.g);
        let mut tries = 0;
        loop {
            for d in 0..rows {
                self.g[d * rows + d] += mu2;
            }
            match cholesky_in_place(&mut self.g, rows) {
                Ok(()) => break,
                Err(_) if tries < 2 => {
                    // numerically singular without damping (at the threshold): damp a little
                    tries += 1;
                    gram(j, rows, n, &mut self.g);
                    mu2 = mu2.max(1e-12 * dls.max_damping * dls.max_damping * hi) * 1e3;
                }
                Err(rc) => return Err(Cause::JacobianRankLost(rc)),
            }
        }
        self.damping = mu2.sqrt();
        self.y.copy_from_slice(&self.xdot_cmd);
        cholesky_solve(&self.g, &mut self.y, rows);
        tr_mul(j, rows, &self.y, &mut self.qd_cmd);
        Ok(())
    }
}

impl Controller for ChainIbvs {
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
        check_update(m, cmd, n, pts)?;
        self.outer(m, &mut cmd.x_d, &mut cmd.xd_d)?;
        for i in 0..n {
            self.e[i] = self.qd_cmd[i] - m.qd[i];
        }
        let chain = &self.config.chain;
        match &self.config.inner {
            ChainInnerLoop::ComputedTorque { kd, feedforward } => {
                if let Some(f) = feedforward {
                    if let Some(t0) = self.t_prev {
                        if m.t > t0 {
                            let h = m.t - t0;
                            let a = f.factor(h);
                            for i in 0..n {
                                let d = (self.qd_cmd[i] - self.qd_prev[i]) / h;
                                self.qdd_ff[i] += (d - self.qdd_ff[i]) * a;
                            }
                        }
                    }
                    self.t_prev = Some(m.t);
                    self.qd_prev.copy_from_slice(&self.qd_cmd);
                }
                mat_vec(kd.as_slice(), &self.e, &mut self.a);
                for i in 0..n {
                    self.a[i] += self.qdd_ff[i];
                }
                let u = self.dynamics.slotine_li(chain, m.q, m.qd, m.qd, &self.a);
                cmd.u.copy_from_slice(u.as_slice());
            }
            ChainInnerLoop::PdGravity { kd } => {
                mat_vec(kd.as_slice(), &self.e, &mut cmd.u);
                let g = self.dynamics.gravity(chain, m.q);
                for (u, gi) in cmd.u.iter_mut().zip(g.iter()) {
                    *u += gi;
                }
            }
        }
        if !cmd.u.iter().all(|v| v.is_finite()) {
            return Err(Cause::NonFiniteState("the baseline's torque command"));
        }
        cmd.z_hat.copy_from_slice(&self.z);
        cmd.has_estimates = false;
        cmd.has_s = false;
        Ok(())
    }
}
