//! The closed loop of Section IV on a generic chain: the true plant (chain dynamics, camera,
//! feature points), the [`MultiTracker`], fixed-step RK4 with the controller evaluated at every
//! stage, divergence detection, the recorder and the Lyapunov function (46).

use nalgebra::{DMatrix, DVector, Vector3};

use crate::chain::dynamics::Dynamics;
use crate::chain::{Kinematics, SerialChain};
use crate::error::{Cause, Error, Result};
use crate::isa::Isa;
use crate::multi::{DynParams, MultiEstimates, MultiMeasurement, MultiTracker, MultiWorkspace};
use crate::sim::{MAX_STEPS, MAX_TOTAL_STEPS};
use crate::vision::{FeaturePoint, PinholeCamera};

/// The true plant: chain (with its true inertials, armature, friction), camera and points.
#[derive(Debug, Clone, PartialEq)]
pub struct ChainPlant {
    pub chain: SerialChain,
    pub camera: PinholeCamera,
    pub points: Vec<FeaturePoint>,
}

impl ChainPlant {
    /// Checks the plant.
    pub fn validate(&self) -> Result<()> {
        self.chain.validate("robot")?;
        self.camera.validate("camera")?;
        crate::vision::validate_points(&self.points, self.chain.dof())?;
        Ok(())
    }
}

/// Plant-side buffers: true kinematics and dynamics, and what the camera reports.
#[derive(Debug, Clone)]
pub struct PlantWorkspace {
    pub kin: Kinematics,
    pub dynamics: Dynamics,
    /// True depths (m), image points and velocities `[u0, v0, u1, v1, ...]`.
    pub z: DVector<f64>,
    pub x: DVector<f64>,
    pub xdot: DVector<f64>,
}

impl ChainPlant {
    /// A workspace.
    pub fn workspace(&self) -> PlantWorkspace {
        let m = self.points.len();
        PlantWorkspace {
            kin: Kinematics::new(&self.chain),
            dynamics: Dynamics::new(&self.chain),
            z: DVector::zeros(m),
            x: DVector::zeros(2 * m),
            xdot: DVector::zeros(2 * m),
        }
    }

    /// The camera's view of every point at (q, qd).
    #[inline(always)]
    pub fn observe(&self, q: &[f64], qd: &[f64], ws: &mut PlantWorkspace) {
        ws.kin.update(q);
        // the twist of the last link that carries a point, (omega, velocity of its origin),
        // computed once for all the points it carries
        let mut twist: Option<(usize, Vector3<f64>, Vector3<f64>)> = None;
        for (i, p) in self.points.iter().enumerate() {
            let r = ws.kin.point(p.link, &p.offset);
            let (om, vo) = match twist {
                Some((l, om, vo)) if l == p.link => (om, vo),
                _ => {
                    let o = ws.kin.pos[p.link];
                    let (mut om, mut vo) = (Vector3::zeros(), Vector3::zeros());
                    for (j, qdj) in qd.iter().enumerate().take(p.link + 1) {
                        om += ws.kin.axis[j] * *qdj;
                        vo += ws.kin.axis[j].cross(&(o - ws.kin.pos[j])) * *qdj;
                    }
                    twist = Some((p.link, om, vo));
                    (om, vo)
                }
            };
            let rdot = vo + om.cross(&(r - ws.kin.pos[p.link]));
            let (z, x, xd) = self.camera.observe(&r, &rdot);
            ws.z[i] = z;
            ws.x[2 * i] = x[0];
            ws.x[2 * i + 1] = x[1];
            ws.xdot[2 * i] = xd[0];
            ws.xdot[2 * i + 1] = xd[1];
        }
    }
}

/// Index ranges of the closed-loop state `[q, qd, theta_d, theta_k, theta_z]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Layout {
    pub n: usize,
    pub nd: usize,
    pub nk: usize,
    pub nz: usize,
}

impl Layout {
    pub fn len(&self) -> usize {
        2 * self.n + self.nd + self.nk + self.nz
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    pub fn td(&self) -> std::ops::Range<usize> {
        2 * self.n..2 * self.n + self.nd
    }
    pub fn tk(&self) -> std::ops::Range<usize> {
        let a = 2 * self.n + self.nd;
        a..a + self.nk
    }
    pub fn tz(&self) -> std::ops::Range<usize> {
        let a = 2 * self.n + self.nd + self.nk;
        a..a + self.nz
    }
    /// The three estimates held in a closed-loop state `xs`.
    pub fn estimates<'a>(&self, xs: &'a [f64]) -> MultiEstimates<'a> {
        MultiEstimates {
            theta_d: &xs[self.td()],
            theta_k: &xs[self.tk()],
            theta_z: &xs[self.tz()],
        }
    }
}

/// The recorded arrays, row-major, one row per recorded step.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MultiRecord {
    pub rows: usize,
    pub t: Vec<f64>,
    pub q: Vec<f64>,
    pub qd: Vec<f64>,
    pub x: Vec<f64>,
    pub xdot: Vec<f64>,
    pub x_d: Vec<f64>,
    pub u: Vec<f64>,
    pub z: Vec<f64>,
    pub z_hat: Vec<f64>,
    pub s: Vec<f64>,
    pub theta_d: Vec<f64>,
    pub theta_k: Vec<f64>,
    pub theta_z: Vec<f64>,
    pub lyapunov: Vec<f64>,
}

/// A closed-loop run on a generic chain.
pub struct MultiSim {
    pub plant: ChainPlant,
    pub tracker: MultiTracker,
    pub x0: DVector<f64>,
    pub dt: f64,
    pub n_steps: usize,
    pub layout: Layout,
    truth: DVector<f64>,
    l_d_inv: DMatrix<f64>,
    l_k_inv: DMatrix<f64>,
    l_z_inv: DMatrix<f64>,
    kp_alpha_kv: DMatrix<f64>,
    isa: Isa,
}

/// All buffers of a run (allocated once).
pub struct SimWork {
    pub ctl: MultiWorkspace,
    pub plant: PlantWorkspace,
    k: [DVector<f64>; 4],
    tmp: DVector<f64>,
}

fn spd_inverse(m: &DMatrix<f64>) -> DMatrix<f64> {
    // gains are validated SPD before this is called
    m.clone()
        .cholesky()
        .map(|c| c.inverse())
        .unwrap_or_else(|| DMatrix::zeros(m.nrows(), m.ncols()))
}

impl MultiSim {
    /// Validates and builds a run. `theta_d0`, `theta_k0`, `theta_z0` are the initial estimates.
    ///
    /// Besides each part on its own, what V (46) needs of plant and controller together to be
    /// non-increasing along the run (49)–(50), each a `ConfigError` naming the field:
    /// - the nominal chain's gravity equals the plant's (`estimate.robot.gravity_acceleration`,
    ///   relative 1e-12 of its size): Y_d carries it as a known constant, so with another value
    ///   no theta_d makes `Y_d theta_d` the plant's torque (gravity is never an adapted
    ///   quantity; with (0, 0, -5) against -9.81 V rises by 1e-2 in one step of `paper-chain`);
    /// - the true theta_z lies in the projection box (`bounds`), the premise of (24);
    /// - every z_hat_i > 0 over the whole box at q0, and the controller defined at q0;
    /// - L_z diagonal ([`crate::tracker::check_l_z_diagonal`], at the tracker's construction).
    ///
    /// The rest of the nominal model (joint structure, points' links, every camera or offset
    /// quantity not declared uncertain) is compared with the plant by
    /// [`crate::chain_scenario::ChainScenario::build`].
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        plant: ChainPlant,
        tracker: MultiTracker,
        q0: &[f64],
        qd0: &[f64],
        theta_d0: &[f64],
        theta_k0: &[f64],
        theta_z0: &[f64],
        dt: f64,
        duration: f64,
    ) -> Result<Self> {
        plant.validate()?;
        let n = plant.chain.dof();
        if tracker.chain().dof() != n {
            return Err(Error::config(
                "estimate.robot",
                format!("a {n}-joint chain like the plant"),
                tracker.chain().dof(),
            ));
        }
        if tracker.camera.n_points() != plant.points.len() {
            return Err(Error::config(
                "estimate.points",
                format!("{} points like the plant", plant.points.len()),
                tracker.camera.n_points(),
            ));
        }
        let (g_plant, g_est) = (plant.chain.gravity, tracker.chain().gravity);
        if (g_plant - g_est).amax() > 1e-12 * g_plant.amax().max(g_est.amax()) {
            let v = |g: &Vector3<f64>| format!("[{}, {}, {}]", g[0], g[1], g[2]);
            return Err(Error::config(
                "estimate.robot.gravity_acceleration",
                format!(
                    "the plant's gravity (robot.gravity_acceleration = {} m/s^2): the dynamic regressor Y_d carries it as a known constant, else V (46) is no Lyapunov function of the run",
                    v(&g_plant)
                ),
                format!("{} m/s^2", v(&g_est)),
            ));
        }
        let layout = Layout {
            n,
            nd: tracker.n_theta_d(),
            nk: tracker.camera.n_theta_k(),
            nz: tracker.camera.n_theta_z(),
        };
        for (field, v, len) in [
            ("q0", q0, n),
            ("qd0", qd0, n),
            ("estimate.theta_d", theta_d0, layout.nd),
            ("estimate.theta_k", theta_k0, layout.nk),
            ("estimate.theta_z", theta_z0, layout.nz),
        ] {
            if v.len() != len {
                return Err(Error::config(
                    field,
                    format!("{len} numbers"),
                    format!("{} numbers", v.len()),
                ));
            }
            if v.iter().any(|x| !x.is_finite()) {
                return Err(Error::config(field, "finite numbers", "a non-finite entry"));
            }
        }
        if !(dt.is_finite() && dt > 0.0) {
            return Err(Error::config("dt", "a finite step > 0 (s)", dt));
        }
        if !(duration.is_finite() && duration >= dt) {
            return Err(Error::config(
                "duration",
                format!("a finite length >= dt = {dt} s"),
                duration,
            ));
        }
        let steps = (duration / dt).round();
        if steps > MAX_TOTAL_STEPS as f64 {
            return Err(Error::config(
                "duration",
                format!("at most {MAX_TOTAL_STEPS} steps"),
                steps,
            ));
        }
        for (i, th) in theta_z0.iter().enumerate() {
            let (lo, hi) = (tracker.bounds.min[i], tracker.bounds.max[i]);
            if !(*th >= lo && *th <= hi) {
                return Err(Error::config(
                    "estimate.theta_z",
                    "initial depth estimates inside the projection bounds",
                    format!(
                        "{} = {th} outside [{lo}, {hi}]",
                        tracker.camera.theta_z_names()[i]
                    ),
                ));
            }
        }
        let mut x0 = DVector::zeros(layout.len());
        x0.rows_mut(0, n).copy_from_slice(q0);
        x0.rows_mut(n, n).copy_from_slice(qd0);
        x0.rows_mut(layout.td().start, layout.nd)
            .copy_from_slice(theta_d0);
        x0.rows_mut(layout.tk().start, layout.nk)
            .copy_from_slice(theta_k0);
        x0.rows_mut(layout.tz().start, layout.nz)
            .copy_from_slice(theta_z0);
        // z_hat > 0 over the whole box at q0 (the linear function's minimum over a box)
        {
            let mut kin = Kinematics::new(tracker.chain());
            kin.update(q0);
            let mut ev = tracker.camera.workspace();
            let mut pw = plant.workspace();
            plant.observe(q0, qd0, &mut pw);
            for (i, z) in pw.z.iter().enumerate() {
                if z.is_nan() || *z <= 0.0 {
                    return Err(Error::config(
                        format!("points[{i}]"),
                        "a point in front of the camera at q0 (depth > 0)",
                        format!("depth {z:.4} m"),
                    ));
                }
            }
            tracker
                .camera
                .regressors(&kin, qd0, pw.x.as_slice(), theta_z0, &mut ev);
            for i in 0..plant.points.len() {
                let mut zmin = ev.y_z0[i];
                for p in 0..layout.nz {
                    let y = ev.y_z[(i, p)];
                    zmin += (y * tracker.bounds.min[p]).min(y * tracker.bounds.max[p]);
                }
                if zmin <= 0.0 {
                    return Err(Error::config(
                        "bounds",
                        "theta_z bounds under which every z_hat_i > 0 (checked at q0 over the whole box)",
                        format!("z_hat of point {i} can reach {zmin:.4} m at q0"),
                    ));
                }
            }
        }
        // the controller must be defined at the start: full-rank Jhat, positive depths
        {
            let mut ctl = tracker.workspace();
            let mut pw = plant.workspace();
            plant.observe(q0, qd0, &mut pw);
            let meas = MultiMeasurement {
                t: 0.0,
                q: q0,
                qd: qd0,
                x: pw.x.as_slice(),
                xdot: pw.xdot.as_slice(),
            };
            let est = MultiEstimates {
                theta_d: theta_d0,
                theta_k: theta_k0,
                theta_z: theta_z0,
            };
            match tracker.evaluate(&meas, &est, &mut ctl) {
                Ok(()) => {}
                Err(Cause::JacobianRankLost(r)) => {
                    return Err(Error::config(
                        "points",
                        "points whose stacked 2m x n Jhat has full row rank at q0 (distinct points, a non-singular pose)",
                        format!("Jhat Jhat' singular at q0 (relative pivot {r:.2e})"),
                    ))
                }
                Err(c) => {
                    return Err(Error::config("q0, estimate", "a state where the controller is defined", c.describe()))
                }
            }
        }
        // the truth (simulation only, for V)
        let (tz, tk) = tracker
            .camera
            .values(&plant.chain, &plant.camera, &plant.points);
        for (i, v) in tz.iter().enumerate() {
            let (lo, hi) = (tracker.bounds.min[i], tracker.bounds.max[i]);
            if !(*v >= lo && *v <= hi) {
                return Err(Error::config(
                    "bounds",
                    "a projection box that contains the true theta_z (the premise of (24))",
                    format!(
                        "the true {} = {v:.6} outside [{lo}, {hi}]",
                        tracker.camera.theta_z_names()[i]
                    ),
                ));
            }
        }
        let theta_std = DVector::from_vec(plant.chain.parameters());
        let td = match &tracker.robot.dyn_params {
            DynParams::Standard => theta_std,
            DynParams::Base(b) => b.project(theta_std.as_slice()),
        };
        let mut truth = DVector::zeros(layout.nd + layout.nk + layout.nz);
        truth.rows_mut(0, layout.nd).copy_from(&td);
        truth.rows_mut(layout.nd, layout.nk).copy_from(&tk);
        truth
            .rows_mut(layout.nd + layout.nk, layout.nz)
            .copy_from(&tz);
        let g = &tracker.gains;
        let kp_alpha_kv = &g.kp + &g.kv * g.alpha;
        Ok(MultiSim {
            l_d_inv: spd_inverse(&g.l_d),
            l_k_inv: spd_inverse(&g.l_k),
            l_z_inv: spd_inverse(&g.l_z),
            kp_alpha_kv,
            truth,
            plant,
            tracker,
            x0,
            dt,
            n_steps: steps as usize,
            layout,
            isa: crate::isa::preferred(),
        })
    }

    /// The true (theta_d, theta_k, theta_z) in the controller's parameterisation.
    pub fn truth(&self) -> (DVector<f64>, DVector<f64>, DVector<f64>) {
        let l = &self.layout;
        (
            self.truth.rows(0, l.nd).into_owned(),
            self.truth.rows(l.nd, l.nk).into_owned(),
            self.truth.rows(l.nd + l.nk, l.nz).into_owned(),
        )
    }

    /// Buffers for [`Self::derivative`] and [`Self::run`].
    pub fn work(&self) -> SimWork {
        let len = self.layout.len();
        let mut ctl = self.tracker.workspace();
        let plant = self.plant.workspace();
        // one geometry object when the nominal joint geometry is the plant's (see
        // `derivative_inline`)
        ctl.robot.kin.adopt_geometry(&plant.kin);
        SimWork {
            ctl,
            plant,
            k: [
                DVector::zeros(len),
                DVector::zeros(len),
                DVector::zeros(len),
                DVector::zeros(len),
            ],
            tmp: DVector::zeros(len),
        }
    }

    /// The closed-loop vector field at `(t, x)` into `ws.k[which]`: the plant reports the
    /// image, the controller returns u and the rates, the plant's dynamics give qdd.
    /// Allocation-free.
    pub fn derivative(
        &self,
        t: f64,
        x: &DVector<f64>,
        ws: &mut SimWork,
        which: usize,
    ) -> std::result::Result<(), Cause> {
        let SimWork { ctl, plant, k, .. } = ws;
        self.derivative_into(t, x.as_slice(), ctl, plant, k[which].as_mut_slice())
    }

    /// The instruction set the vector field runs with ([`crate::isa`]; the default is
    /// [`crate::isa::preferred`]).
    pub fn isa(&self) -> Isa {
        self.isa
    }

    /// Chooses the instruction set of the vector field (results are bit-identical; this only
    /// changes the speed). `Err` naming `isa` if this CPU cannot run it.
    pub fn set_isa(&mut self, isa: Isa) -> Result<()> {
        if !isa.supported() {
            return Err(Error::config(
                "isa",
                "an instruction set this CPU supports",
                isa.name(),
            ));
        }
        self.isa = isa;
        Ok(())
    }

    fn derivative_into(
        &self,
        t: f64,
        xs: &[f64],
        ctl: &mut MultiWorkspace,
        pw: &mut PlantWorkspace,
        out: &mut [f64],
    ) -> std::result::Result<(), Cause> {
        #[cfg(target_arch = "x86_64")]
        if self.isa == Isa::X86_64V3 {
            // SAFETY: `isa` is x86-64-v3 only on a CPU that supports it (`new`, `set_isa`)
            return unsafe { self.derivative_v3(t, xs, ctl, pw, out) };
        }
        self.derivative_inline(t, xs, ctl, pw, out)
    }

    crate::isa::v3_fn! {
        /// [`Self::derivative_inline`] compiled for x86-64-v3.
        unsafe fn derivative_v3(
            &self,
            t: f64,
            xs: &[f64],
            ctl: &mut MultiWorkspace,
            pw: &mut PlantWorkspace,
            out: &mut [f64],
        ) -> std::result::Result<(), Cause> {
            self.derivative_inline(t, xs, ctl, pw, out)
        }
    }

    /// [`Self::derivative_into`]'s body: everything it calls is inlined, so it is compiled once
    /// per instruction set.
    #[inline(always)]
    fn derivative_inline(
        &self,
        t: f64,
        xs: &[f64],
        ctl: &mut MultiWorkspace,
        pw: &mut PlantWorkspace,
        out: &mut [f64],
    ) -> std::result::Result<(), Cause> {
        let l = self.layout;
        let n = l.n;
        let (q, qd) = (&xs[0..n], &xs[n..2 * n]);
        self.plant.observe(q, qd, pw);
        // sin q and cos q are functions of the measured q alone: the controller reuses them.
        // Its nominal link poses are functions of q and its nominal joint geometry: when that
        // geometry is the plant's bit for bit, the plant's poses are the very numbers it would
        // compute, and it takes them over (else it computes its own). Likewise the plant's
        // dynamics reuse the plant kinematics' joint rotations. None of this changes a bit of
        // the result (tested).
        ctl.robot.kin.share_poses(&pw.kin);
        pw.dynamics.share_joints(&pw.kin);
        let meas = MultiMeasurement {
            t,
            q,
            qd,
            x: pw.x.as_slice(),
            xdot: pw.xdot.as_slice(),
        };
        let est = l.estimates(xs);
        self.tracker.evaluate_inline(&meas, &est, ctl)?;
        let qdd = pw
            .dynamics
            .forward_dynamics(&self.plant.chain, q, qd, ctl.u())?;
        out[0..n].copy_from_slice(qd);
        out[n..2 * n].copy_from_slice(qdd.as_slice());
        out[l.td()].copy_from_slice(ctl.rate_d());
        out[l.tk()].copy_from_slice(ctl.rate_k());
        out[l.tz()].copy_from_slice(ctl.rate_z());
        Ok(())
    }

    /// One RK4 step from `(t, x)`, assuming `ws.k[0]` already holds the derivative at `(t, x)`;
    /// clips theta_z into its bounds afterwards. Allocation-free.
    pub fn advance(
        &self,
        t: f64,
        x: &mut DVector<f64>,
        ws: &mut SimWork,
    ) -> std::result::Result<(), Cause> {
        let h = self.dt;
        let SimWork {
            ctl, plant, k, tmp, ..
        } = ws;
        for (stage, (c, tc)) in [(0.5 * h, 0.5 * h), (0.5 * h, 0.5 * h), (h, h)]
            .iter()
            .enumerate()
        {
            // (slices: nalgebra's copy and axpy of dynamic vectors go entry by entry)
            for ((t, xi), ki) in tmp
                .as_mut_slice()
                .iter_mut()
                .zip(x.as_slice())
                .zip(k[stage].as_slice())
            {
                *t = xi + c * ki;
            }
            self.derivative_into(
                t + tc,
                tmp.as_slice(),
                ctl,
                plant,
                k[stage + 1].as_mut_slice(),
            )?;
        }
        let xs = x.as_mut_slice();
        let (k0, k1, k2, k3) = (
            k[0].as_slice(),
            k[1].as_slice(),
            k[2].as_slice(),
            k[3].as_slice(),
        );
        for i in 0..xs.len() {
            xs[i] += h / 6.0 * (k0[i] + 2.0 * k1[i] + 2.0 * k2[i] + k3[i]);
        }
        let l = self.layout;
        self.tracker.bounds.clip(&mut xs[l.tz()]);
        if !xs[0..2 * l.n].iter().all(|v| v.is_finite()) {
            return Err(Cause::NonFiniteState("q, qd"));
        }
        if !xs[2 * l.n..].iter().all(|v| v.is_finite()) {
            return Err(Cause::NonFiniteState("the estimates"));
        }
        Ok(())
    }

    /// The Lyapunov function (46) at state `x`, after `derivative(t, x, ws, _)` (which left s in
    /// `ws.ctl.s()` and the image error in `ws.ctl.dx()`):
    /// `V = 1/2 s'Ms + 1/2 dth_d'L_d^-1 dth_d + 1/2 dth_k'L_k^-1 dth_k + 1/2 dth_z'L_z^-1 dth_z
    ///      + 1/2 dx'(K_p + alpha K_v)dx`.
    pub fn lyapunov(&self, x: &DVector<f64>, ws: &mut SimWork) -> f64 {
        let l = self.layout;
        let n = l.n;
        let q = &x.as_slice()[0..n];
        let mq = ws.plant.dynamics.mass_matrix(&self.plant.chain, q);
        let quad = |mat: &DMatrix<f64>, f: &dyn Fn(usize) -> f64, dim: usize| -> f64 {
            let mut acc = 0.0;
            for i in 0..dim {
                let fi = f(i);
                if fi == 0.0 {
                    continue;
                }
                for j in 0..dim {
                    acc += fi * mat[(i, j)] * f(j);
                }
            }
            acc
        };
        let s = &ws.ctl.s();
        let mut v = quad(mq, &|i| s[i], n);
        let xs = x.as_slice();
        let (td, tk, tz) = (l.td(), l.tk(), l.tz());
        v += quad(&self.l_d_inv, &|i| self.truth[i] - xs[td.start + i], l.nd);
        v += quad(
            &self.l_k_inv,
            &|i| self.truth[l.nd + i] - xs[tk.start + i],
            l.nk,
        );
        v += quad(
            &self.l_z_inv,
            &|i| self.truth[l.nd + l.nk + i] - xs[tz.start + i],
            l.nz,
        );
        let dx = &ws.ctl.dx();
        v += quad(&self.kp_alpha_kv, &|i| dx[i], dx.len());
        0.5 * v
    }

    /// Runs the loop, recording every `every`-th step (and the last). On divergence the record
    /// holds every row up to the failure and the error says when and why: its `t` is the start
    /// t_k = k dt of the integration step that failed (whether its first RK4 stage, a later
    /// stage or the updated state failed), as in [`crate::sim::Simulation::run_observed`].
    pub fn run(&self, every: usize) -> (MultiRecord, Option<Error>) {
        let mut rec = MultiRecord::default();
        if every == 0 {
            return (
                rec,
                Some(Error::config("record_every", "an integer >= 1", 0)),
            );
        }
        let rows = self.n_steps / every + 2;
        if rows > MAX_STEPS {
            return (
                rec,
                Some(Error::config(
                    "record_every",
                    format!("at most {MAX_STEPS} recorded rows"),
                    rows,
                )),
            );
        }
        let l = self.layout;
        let (n, m) = (l.n, self.plant.points.len());
        let reserve = |v: &mut Vec<f64>, w: usize| v.reserve(rows * w);
        reserve(&mut rec.t, 1);
        reserve(&mut rec.q, n);
        reserve(&mut rec.qd, n);
        reserve(&mut rec.x, 2 * m);
        reserve(&mut rec.xdot, 2 * m);
        reserve(&mut rec.x_d, 2 * m);
        reserve(&mut rec.u, n);
        reserve(&mut rec.z, m);
        reserve(&mut rec.z_hat, m);
        reserve(&mut rec.s, n);
        reserve(&mut rec.theta_d, l.nd);
        reserve(&mut rec.theta_k, l.nk);
        reserve(&mut rec.theta_z, l.nz);
        reserve(&mut rec.lyapunov, 1);
        let mut ws = self.work();
        let mut x = self.x0.clone();
        for k in 0..=self.n_steps {
            let t = k as f64 * self.dt;
            if let Err(c) = self.derivative(t, &x, &mut ws, 0) {
                return (rec, Some(c.at(t)));
            }
            if k % every == 0 || k == self.n_steps {
                let v = self.lyapunov(&x, &mut ws);
                let xs = x.as_slice();
                rec.rows += 1;
                rec.t.push(t);
                rec.q.extend_from_slice(&xs[0..n]);
                rec.qd.extend_from_slice(&xs[n..2 * n]);
                rec.x.extend_from_slice(ws.plant.x.as_slice());
                rec.xdot.extend_from_slice(ws.plant.xdot.as_slice());
                rec.x_d.extend_from_slice(ws.ctl.x_d());
                rec.u.extend_from_slice(ws.ctl.u());
                rec.z.extend_from_slice(ws.plant.z.as_slice());
                rec.z_hat.extend_from_slice(ws.ctl.camera.z_hat.as_slice());
                rec.s.extend_from_slice(ws.ctl.s());
                rec.theta_d.extend_from_slice(&xs[l.td()]);
                rec.theta_k.extend_from_slice(&xs[l.tk()]);
                rec.theta_z.extend_from_slice(&xs[l.tz()]);
                rec.lyapunov.push(v);
            }
            if k == self.n_steps {
                break;
            }
            if let Err(c) = self.advance(t, &mut x, &mut ws) {
                return (rec, Some(c.at(t)));
            }
        }
        (rec, None)
    }
}
