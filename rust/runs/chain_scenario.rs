//! A complete description of a Section IV run on a generic chain ([`ChainScenario`]): the true
//! plant, the controller's nominal model and what it treats as uncertain, gains, projection
//! bounds, desired paths, null-space objective, initial state and integration; and the presets
//! (the paper's arm as a chain, PUMA 560, UR5, and the multi-point scenarios).

use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

use nalgebra::{DMatrix, DVector, Matrix3, Vector2, Vector3};

use crate::algebra::error::{Error, Result};
use crate::algebra::trajectory::{Circle, Trajectory};
use crate::control::multi::{Bounds, DynParams, MultiGains, MultiTracker, NullSpaceFn, Redundancy};
use crate::loops::multisim::MultiSim;
use crate::models::camera::vision::{FeaturePoint, PinholeCamera, Quantity, VisionModel};
use crate::models::robot::chain::base::BaseParameters;
use crate::models::robot::chain::{presets, Kinematics, SerialChain};
use crate::plants::chain::ChainPlant;

/// A gain given as `s I`, a diagonal, or a full matrix.
#[derive(Debug, Clone, PartialEq)]
pub enum GainSpec {
    Scalar(f64),
    Diagonal(Vec<f64>),
    Full(DMatrix<f64>),
}

impl GainSpec {
    /// The `n x n` matrix.
    pub fn matrix(&self, n: usize, field: &str) -> Result<DMatrix<f64>> {
        match self {
            GainSpec::Scalar(s) => Ok(DMatrix::identity(n, n) * *s),
            GainSpec::Diagonal(d) => {
                if d.len() != n {
                    return Err(Error::config(
                        field,
                        format!("a scalar, {n} diagonal entries or a {n}x{n} matrix"),
                        format!("{} entries", d.len()),
                    ));
                }
                Ok(DMatrix::from_diagonal(&DVector::from_column_slice(d)))
            }
            GainSpec::Full(m) => {
                if m.nrows() != n || m.ncols() != n {
                    return Err(Error::config(
                        field,
                        format!("a scalar, {n} diagonal entries or a {n}x{n} matrix"),
                        format!("a {}x{} matrix", m.nrows(), m.ncols()),
                    ));
                }
                Ok(m.clone())
            }
        }
    }
}

/// Gains of a chain scenario. L_k and L_z may be scaled per parameter by the square of the
/// parameter's initial estimate (`scale_by_estimate`), so that a scalar gain adapts every
/// parameter at the same *relative* rate whatever its units (px m, m, px); entries whose
/// estimate is below `1e-3` in size use `1e-3`.
#[derive(Debug, Clone, PartialEq)]
pub struct ChainGains {
    pub kp: GainSpec,
    pub kv: GainSpec,
    pub alpha: f64,
    pub l_d: GainSpec,
    pub l_k: GainSpec,
    pub l_z: GainSpec,
    pub k_s: GainSpec,
    pub scale_by_estimate: bool,
    /// The schedule of L_k and L_z (see [`crate::control::tracker::Ramp`]).
    pub ramp: crate::control::tracker::Ramp,
    /// The depth law's regressor velocity (see [`crate::control::tracker::Gains::depth_desired`]).
    pub depth_desired: bool,
}

/// Projection bounds of theta_z: explicit, or `theta_z(0) +- max(relative |theta_z(0)|, absolute)`.
#[derive(Debug, Clone, PartialEq)]
pub enum BoundsSpec {
    Explicit { min: Vec<f64>, max: Vec<f64> },
    Relative { relative: f64, absolute: f64 },
}

/// Initial dynamic estimate.
#[derive(Debug, Clone, PartialEq)]
pub enum ThetaDInit {
    /// Zero (nothing known about the dynamics).
    Zero,
    /// The nominal chain's inertials.
    Nominal,
    /// Given values (standard or base, matching `dynamics`).
    Values(Vec<f64>),
}

/// The controller's side: nominal model, initial values of the uncertain quantities.
#[derive(Debug, Clone, PartialEq)]
pub struct ChainEstimate {
    /// Nominal chain: its joint structure is the controller's (kinematics and Y_d); its known
    /// translations fold into the regressors; its inertials may seed theta_d.
    pub robot: SerialChain,
    pub camera: PinholeCamera,
    pub points: Vec<FeaturePoint>,
    /// Initial values of uncertain quantities, by name (default: the nominal values).
    pub initial: Vec<(String, f64)>,
    pub theta_d: ThetaDInit,
}

/// A Section IV run.
#[derive(Debug, Clone, PartialEq)]
pub struct ChainScenario {
    pub name: String,
    pub robot: SerialChain,
    pub camera: PinholeCamera,
    pub points: Vec<FeaturePoint>,
    pub estimate: ChainEstimate,
    pub uncertain: Vec<String>,
    /// Base (identifiable) dynamic parameters instead of the 12 n standard ones.
    pub base_parameters: bool,
    pub gains: ChainGains,
    pub bounds: BoundsSpec,
    pub trajectory: Vec<Circle>,
    pub redundancy: Redundancy,
    /// The null-space speed limit (rad/s) of the controller
    /// ([`crate::control::tracker::Tracker::with_max_null_speed`]); None: no limit.
    pub max_null_speed: Option<f64>,
    pub q0: Vec<f64>,
    pub qd0: Vec<f64>,
    pub dt: f64,
    pub duration: f64,
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * (1.0 + a.abs().max(b.abs()))
}

/// In simulation, the controller's model must equal the plant wherever the controller treats it
/// as known, or V (46) is not a Lyapunov function of the run: the joint structure (axes and
/// origins, translations included, since Y_d is built on them; see `ChainEstimate`), the points'
/// links, and every camera or offset quantity not declared uncertain.
fn model_matches_plant(sc: &ChainScenario, unc: &[Quantity]) -> Result<()> {
    let (p, e) = (&sc.robot, &sc.estimate.robot);
    for (j, (a, b)) in p.joints.iter().zip(e.joints.iter()).enumerate() {
        let (ra, rb) = (
            a.origin.rotation.to_rotation_matrix(),
            b.origin.rotation.to_rotation_matrix(),
        );
        let same = (ra.matrix() - rb.matrix()).amax() <= 1e-12
            && (a.axis - b.axis).amax() <= 1e-12
            && (0..3).all(|k| {
                close(
                    a.origin.translation.vector[k],
                    b.origin.translation.vector[k],
                )
            });
        if !same {
            return Err(Error::config(
                format!("estimate.robot.joints[{j}]"),
                "the plant's joint origin and axis: the dynamic regressor Y_d is built on the nominal joint transforms, which must be exact (link translations are uncertain in the camera model only: give their initial estimates in estimate.initial)",
                format!("a different origin or axis (joint '{}')", b.name),
            ));
        }
    }
    let known = |q: Quantity| !unc.contains(&q);
    let pc = &sc.camera;
    let mut bad: Option<String> = None;
    let mut check = |is_known: bool, a: f64, b: f64, name: String| {
        if bad.is_none() && is_known && !close(a, b) {
            bad = Some(format!("{name}: plant {a}, estimate {b}"));
        }
    };
    let cam = &sc.estimate.camera;
    for r in 0..3 {
        check(
            known(Quantity::CameraPosition(r)),
            pc.position[r],
            cam.position[r],
            format!("camera.position[{r}]"),
        );
        for c in 0..3 {
            check(
                known(Quantity::CameraRotation(r, c)),
                pc.rotation[(r, c)],
                cam.rotation[(r, c)],
                format!("camera.rotation[{r}][{c}]"),
            );
        }
    }
    check(
        known(Quantity::AlphaX),
        pc.alpha_x,
        cam.alpha_x,
        "camera.alpha_x".into(),
    );
    check(
        known(Quantity::AlphaY),
        pc.alpha_y,
        cam.alpha_y,
        "camera.alpha_y".into(),
    );
    check(known(Quantity::U0), pc.u0, cam.u0, "camera.u0".into());
    check(known(Quantity::V0), pc.v0, cam.v0, "camera.v0".into());
    for (i, (a, b)) in sc.points.iter().zip(sc.estimate.points.iter()).enumerate() {
        if a.link != b.link {
            check(
                true,
                a.link as f64,
                b.link as f64,
                format!("points[{i}].link"),
            );
        }
        for k in 0..3 {
            check(
                known(Quantity::Offset { point: i, axis: k }),
                a.offset[k],
                b.offset[k],
                format!("points[{i}].offset[{k}]"),
            );
        }
    }
    match bad {
        None => Ok(()),
        Some(what) => Err(Error::config(
            "estimate",
            "a nominal model equal to the plant in every quantity not declared uncertain (else V (46) is no Lyapunov function of the run); declare it in `uncertain` to adapt it",
            what,
        )),
    }
}

/// The initial estimates a scenario implies, with names.
#[derive(Debug, Clone, PartialEq)]
pub struct Initial {
    pub theta_d: DVector<f64>,
    pub theta_k: DVector<f64>,
    pub theta_z: DVector<f64>,
}

impl ChainScenario {
    /// The controller's parameterisation of the scenario.
    pub fn vision_model(&self) -> Result<VisionModel> {
        let e = &self.estimate;
        e.robot.validate("estimate.robot")?;
        e.camera.validate("estimate.camera")?;
        let q = Quantity::parse(&self.uncertain, &e.robot, &e.points, "uncertain")?;
        VisionModel::build(&e.robot, &e.camera, &e.points, &q)
    }

    /// The controller's model at its initial estimates: the estimate side's chain, camera and
    /// points with `estimate.initial` applied (by name). The baselines take it as their
    /// nominal model.
    pub fn nominal_model(&self) -> Result<(SerialChain, PinholeCamera, Vec<FeaturePoint>)> {
        if self.estimate.points.len() != self.points.len() {
            return Err(Error::config(
                "estimate.points",
                format!("{} points like the plant", self.points.len()),
                self.estimate.points.len(),
            ));
        }
        let vision = self.vision_model()?;
        self.initial_model(&vision)
    }

    /// The true plant (chain, camera, points).
    pub fn plant(&self) -> ChainPlant {
        ChainPlant {
            chain: self.robot.clone(),
            camera: self.camera.clone(),
            points: self.points.clone(),
        }
    }

    /// The desired paths, one per point.
    pub fn trajectories(&self) -> Vec<Trajectory> {
        self.trajectory
            .iter()
            .map(|c| Trajectory::Circle(*c))
            .collect()
    }

    /// The nominal values overridden by `estimate.initial`.
    fn initial_model(
        &self,
        vision: &VisionModel,
    ) -> Result<(SerialChain, PinholeCamera, Vec<FeaturePoint>)> {
        let e = &self.estimate;
        let mut cam0 = e.camera.clone();
        let mut chain0 = e.robot.clone();
        let mut pts0 = e.points.clone();
        for (name, v) in &e.initial {
            let pos = vision.quantity_names().iter().position(|x| x == name);
            let Some(k) = pos else {
                return Err(Error::config(
                    "estimate.initial",
                    format!(
                        "names of uncertain quantities ({})",
                        vision.quantity_names().join(", ")
                    ),
                    format!("'{name}'"),
                ));
            };
            if !v.is_finite() {
                return Err(Error::config(
                    format!("estimate.initial['{name}']"),
                    "a finite number",
                    v,
                ));
            }
            match vision.quantities()[k] {
                Quantity::Translation { joint, axis } => {
                    chain0.joints[joint].origin.translation.vector[axis] = *v;
                }
                Quantity::Offset { point, axis } => pts0[point].offset[axis] = *v,
                Quantity::CameraPosition(a) => cam0.position[a] = *v,
                Quantity::CameraRotation(r, c) => cam0.rotation[(r, c)] = *v,
                Quantity::AlphaX => cam0.alpha_x = *v,
                Quantity::AlphaY => cam0.alpha_y = *v,
                Quantity::U0 => cam0.u0 = *v,
                Quantity::V0 => cam0.v0 = *v,
            }
        }
        Ok((chain0, cam0, pts0))
    }

    /// Builds the tracker and the run (optionally with a user null-space function).
    pub fn build(&self, custom: Option<Box<dyn NullSpaceFn>>) -> Result<(MultiSim, Initial)> {
        let e = &self.estimate;
        if e.points.len() != self.points.len() {
            return Err(Error::config(
                "estimate.points",
                format!("{} points like the plant", self.points.len()),
                e.points.len(),
            ));
        }
        let vision = self.vision_model()?;
        if self.robot.dof() != e.robot.dof() {
            return Err(Error::config(
                "estimate.robot",
                format!("a {}-joint chain like the plant", self.robot.dof()),
                e.robot.dof(),
            ));
        }
        model_matches_plant(self, vision.quantities())?;
        let (chain0, cam0, pts0) = self.initial_model(&vision)?;
        let (tz0, tk0) = vision.values(&chain0, &cam0, &pts0);
        let dyn_params = if self.base_parameters {
            DynParams::Base(BaseParameters::cached(&e.robot, 200, 0, 1e-10)?)
        } else {
            DynParams::Standard
        };
        let nd = match &dyn_params {
            DynParams::Standard => e.robot.n_params(),
            DynParams::Base(b) => b.independent.len(),
        };
        let td0 = match &e.theta_d {
            ThetaDInit::Zero => DVector::zeros(nd),
            ThetaDInit::Nominal => {
                let th = DVector::from_vec(e.robot.parameters());
                match &dyn_params {
                    DynParams::Standard => th,
                    DynParams::Base(b) => b.project(th.as_slice()),
                }
            }
            ThetaDInit::Values(v) => {
                if v.len() != nd {
                    return Err(Error::config(
                        "estimate.theta_d",
                        format!(
                            "{nd} numbers (the {} dynamic parameters)",
                            if self.base_parameters {
                                "base"
                            } else {
                                "standard"
                            }
                        ),
                        v.len(),
                    ));
                }
                DVector::from_column_slice(v)
            }
        };
        let n = e.robot.dof();
        let m = self.points.len();
        let g = &self.gains;
        let scale = |mut l: DMatrix<f64>, th: &DVector<f64>| {
            if g.scale_by_estimate {
                for i in 0..th.len() {
                    let s = th[i].abs().max(1e-3);
                    for j in 0..th.len() {
                        let sj = th[j].abs().max(1e-3);
                        l[(i, j)] *= s * sj;
                    }
                }
            }
            l
        };
        let gains = MultiGains {
            kp: g.kp.matrix(2 * m, "gains.kp")?,
            kv: g.kv.matrix(2 * m, "gains.kv")?,
            alpha: g.alpha,
            l_d: g.l_d.matrix(nd, "gains.l_d")?,
            l_k: scale(g.l_k.matrix(vision.n_theta_k(), "gains.l_k")?, &tk0),
            l_z: scale(g.l_z.matrix(vision.n_theta_z(), "gains.l_z")?, &tz0),
            k_s: g.k_s.matrix(n, "gains.k_s")?,
            ramp: g.ramp,
            depth_desired: g.depth_desired,
        };
        let bounds = match &self.bounds {
            BoundsSpec::Explicit { min, max } => Bounds {
                min: DVector::from_column_slice(min),
                max: DVector::from_column_slice(max),
            },
            BoundsSpec::Relative { relative, absolute } => {
                if !(relative.is_finite()
                    && *relative >= 0.0
                    && absolute.is_finite()
                    && *absolute >= 0.0
                    && relative + absolute > 0.0)
                {
                    return Err(Error::config(
                        "bounds",
                        "relative >= 0 and absolute >= 0, not both zero",
                        format!("relative {relative}, absolute {absolute}"),
                    ));
                }
                let w = tz0.map(|v| (relative * v.abs()).max(*absolute));
                Bounds {
                    min: &tz0 - &w,
                    max: &tz0 + &w,
                }
            }
        };
        let trajectories = self
            .trajectory
            .iter()
            .map(|c| Trajectory::Circle(*c))
            .collect();
        let tracker = MultiTracker::for_chain(
            e.robot.clone(),
            vision,
            gains,
            bounds,
            trajectories,
            self.redundancy.clone(),
            custom,
            dyn_params,
        )?
        .with_max_null_speed(self.max_null_speed.unwrap_or(f64::INFINITY))?;
        let plant = ChainPlant {
            chain: self.robot.clone(),
            camera: self.camera.clone(),
            points: self.points.clone(),
        };
        let init = Initial {
            theta_d: td0,
            theta_k: tk0,
            theta_z: tz0,
        };
        let sim = MultiSim::new(
            plant,
            tracker,
            &self.q0,
            &self.qd0,
            init.theta_d.as_slice(),
            init.theta_k.as_slice(),
            init.theta_z.as_slice(),
            self.dt,
            self.duration,
        )?;
        Ok((sim, init))
    }
}

impl PinholeCamera {
    /// A camera at `eye` looking at `target`, image v axis pointing away from `up` (image u to
    /// the right), with the given intrinsics.
    pub fn look_at(
        eye: Vector3<f64>,
        target: Vector3<f64>,
        up: Vector3<f64>,
        alpha: [f64; 2],
        principal: [f64; 2],
    ) -> Result<Self> {
        let z = target - eye;
        if z.norm() < 1e-9 {
            return Err(Error::config(
                "camera.target",
                "a point distinct from the eye",
                "the eye itself",
            ));
        }
        let z = z.normalize();
        let x = z.cross(&up);
        if x.norm() < 1e-9 {
            return Err(Error::config(
                "camera.up",
                "a direction not parallel to the optical axis",
                "a parallel one",
            ));
        }
        let x = x.normalize();
        let y = z.cross(&x);
        Ok(PinholeCamera {
            rotation: Matrix3::from_columns(&[x, y, z]),
            position: eye,
            alpha_x: alpha[0],
            alpha_y: alpha[1],
            u0: principal[0],
            v0: principal[1],
        })
    }
}

/// Names of the chain presets.
pub const PRESETS: [&str; 5] = [
    "paper-chain",
    "puma560",
    "ur5",
    "ur5-triangle",
    "puma560-two-points",
];

fn point_at(chain: &SerialChain, q: &[f64], p: &FeaturePoint) -> Vector3<f64> {
    let mut k = Kinematics::new(chain);
    k.update(q);
    k.point(p.link, &p.offset)
}

/// One of [`PRESETS`].
pub fn preset(name: &str) -> Result<ChainScenario> {
    match name {
        "paper-chain" => Ok(paper_chain()),
        "puma560" => Ok(six_joint(Six::Puma, 1)),
        "ur5" => Ok(six_joint(Six::Ur5, 1)),
        "ur5-triangle" => Ok(six_joint(Six::Ur5, 3)),
        "puma560-two-points" => Ok(six_joint(Six::Puma, 2)),
        other => Err(Error::config(
            "name",
            format!("one of {}", PRESETS.join(", ")),
            format!("'{other}'"),
        )),
    }
}

/// The paper's scenario on the paper's arm built as a chain: same camera, path, initial state,
/// gains and estimates of l3 (the feature point's offset), d, alpha_x and alpha_y. One
/// difference: l2 is known. It is a joint translation, which the chain's dynamic regressor Y_d
/// needs exactly (the paper's hand-derived 10 parameters lump it into theta_d instead); so
/// theta_z = [l3, d] with a known part, and theta_k = [alpha_x, alpha_x l3, l3, alpha_y,
/// alpha_y l3]. The dynamics use the chain's base parameters.
pub fn paper_chain() -> ChainScenario {
    let (chain, flange) = presets::paper_arm();
    let point = FeaturePoint {
        link: 2,
        offset: flange.translation.vector,
    };
    let camera = PinholeCamera {
        rotation: Matrix3::from_columns(&[Vector3::y(), -Vector3::z(), -Vector3::x()]),
        position: Vector3::new(2.0, 0.0, 0.5),
        alpha_x: 1000.0,
        alpha_y: 1000.0,
        u0: 0.0,
        v0: 0.0,
    };
    let initial = vec![
        ("point0.x".to_string(), 0.4),
        ("camera.x".to_string(), 1.5),
        ("alpha_x".to_string(), 800.0),
        ("alpha_y".to_string(), 800.0),
    ];
    ChainScenario {
        name: "paper-chain".into(),
        robot: chain.clone(),
        camera: camera.clone(),
        points: vec![point],
        estimate: ChainEstimate {
            robot: chain,
            camera,
            points: vec![point],
            initial,
            theta_d: ThetaDInit::Zero,
        },
        uncertain: ["point0.x", "camera.x", "alpha_x", "alpha_y"]
            .iter()
            .map(|s| s.to_string())
            .collect(),
        base_parameters: true,
        gains: ChainGains {
            kp: GainSpec::Scalar(0.3),
            kv: GainSpec::Scalar(0.03),
            alpha: 0.1,
            l_d: GainSpec::Scalar(10.0),
            l_k: GainSpec::Scalar(1e-4),
            // 10x faster depth adaptation drives z_hat through zero inside an RK4 stage
            l_z: GainSpec::Scalar(1e-3),
            k_s: GainSpec::Scalar(0.0),
            scale_by_estimate: true,
            ramp: crate::control::tracker::Ramp::NONE,
            depth_desired: false,
        },
        // the spec's box for [l3, d] (theta_z is ordered [point0.x, camera.x])
        bounds: BoundsSpec::Explicit {
            min: vec![0.25, 1.3],
            max: vec![0.6, 3.0],
        },
        trajectory: vec![Circle {
            center: Vector2::new(250.0, 250.0),
            radius: 30.0,
            omega: 1.0,
            phase: FRAC_PI_2,
            harmonics: crate::algebra::trajectory::Harmonics::NONE,
        }],
        redundancy: Redundancy::None,
        max_null_speed: None,
        q0: vec![0.3, -0.6, 0.6],
        qd0: vec![0.0; 3],
        dt: 1e-3,
        duration: 20.0,
    }
}

#[derive(Clone, Copy)]
enum Six {
    Puma,
    Ur5,
}

/// PUMA 560 or UR5 with `m` points near the flange, a camera looking at them, a circle (one
/// point), a translating triangle (three) or a pair (two, with joint-limit avoidance in the null
/// space). Uncertain: every point offset (markers at unknown places on the tool), the camera
/// position and the intrinsics (initial estimates 20 % short, camera 5 cm off, alpha 12 % low,
/// principal point 20 px off), and the dynamics (theta_d(0) = 0, base parameters). The joint
/// transforms are the CAD model's, exact: Y_d is built on them.
fn six_joint(which: Six, m: usize) -> ChainScenario {
    let (mut chain, flange) = match which {
        Six::Puma => presets::puma560(),
        Six::Ur5 => presets::ur5(),
    };
    let (name, q0): (&str, Vec<f64>) = match (which, m) {
        (Six::Puma, 1) => ("puma560", vec![0.0, FRAC_PI_4, PI, 0.0, FRAC_PI_4, 0.0]),
        (Six::Puma, _) => (
            "puma560-two-points",
            vec![0.0, FRAC_PI_4, PI, 0.0, FRAC_PI_4, 0.0],
        ),
        (Six::Ur5, 1) => ("ur5", vec![0.0, -1.2, 1.4, -1.8, -FRAC_PI_2, 0.0]),
        (Six::Ur5, _) => ("ur5-triangle", vec![0.0, -1.2, 1.4, -1.8, -FRAC_PI_2, 0.0]),
    };
    if let Six::Ur5 = which {
        // reflected rotor inertia of a 100:1 harmonic drive (the published model has none)
        let arm = [0.4, 0.4, 0.4, 0.1, 0.1, 0.1];
        for (j, a) in chain.joints.iter_mut().zip(arm) {
            j.armature = a;
        }
    }
    let tip = flange.translation.vector;
    let rot = flange.rotation.to_rotation_matrix().into_inner();
    // points on the last link: the flange centre, then 6 cm along the flange's x and y axes
    let offsets = [
        Vector3::zeros(),
        Vector3::new(0.06, 0.0, 0.0),
        Vector3::new(0.0, 0.06, 0.0),
    ];
    let points: Vec<FeaturePoint> = offsets[..m]
        .iter()
        .map(|o| FeaturePoint {
            link: 5,
            offset: tip + rot * (o + Vector3::new(0.0, 0.0, 0.03)),
        })
        .collect();
    let centre = points
        .iter()
        .map(|p| point_at(&chain, &q0, p))
        .sum::<Vector3<f64>>()
        / m as f64;
    let eye = centre + Vector3::new(1.4, 0.5, 0.6);
    let camera = PinholeCamera::look_at(eye, centre, Vector3::z(), [800.0, 800.0], [320.0, 240.0])
        .expect("preset camera");
    // desired: the initial image pattern shifted by (25, -20) px, moving on a 20 px circle
    let mut x0 = Vec::with_capacity(m);
    for p in &points {
        let r = point_at(&chain, &q0, p);
        let (_, x, _) = camera.observe(&r, &Vector3::zeros());
        x0.push(x);
    }
    let trajectory = x0
        .iter()
        .map(|x| Circle {
            center: x + Vector2::new(25.0, -20.0),
            radius: 20.0,
            omega: 0.5,
            phase: 0.0,
            harmonics: crate::algebra::trajectory::Harmonics::NONE,
        })
        .collect();
    let uncertain: Vec<String> = ["point_offsets", "camera_position", "intrinsics"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    let mut initial = Vec::new();
    let qs = Quantity::parse(&uncertain, &chain, &points, "uncertain").expect("preset names");
    for q in &qs {
        let v = q.value(&chain, &camera, &points);
        let guess = match q {
            Quantity::Translation { .. } | Quantity::Offset { .. } => 0.8 * v,
            Quantity::CameraPosition(_) => v + 0.05,
            Quantity::AlphaX | Quantity::AlphaY => 0.88 * v,
            Quantity::U0 => v - 20.0,
            Quantity::V0 => v + 20.0,
            Quantity::CameraRotation(..) => v,
        };
        initial.push((q.name(&chain), guess));
    }
    let redundancy = match m {
        2 => Redundancy::JointLimits { gain: 5.0 },
        _ => Redundancy::RestPosture {
            gain: 2.0,
            q_rest: q0.clone(),
        },
    };
    ChainScenario {
        name: name.into(),
        robot: chain.clone(),
        camera: camera.clone(),
        points: points.clone(),
        estimate: ChainEstimate {
            robot: chain,
            camera,
            points,
            initial,
            theta_d: ThetaDInit::Zero,
        },
        uncertain,
        base_parameters: true,
        gains: ChainGains {
            kp: GainSpec::Scalar(0.1),
            kv: GainSpec::Scalar(0.002),
            alpha: 10.0,
            l_d: GainSpec::Scalar(1.0),
            // relative rates (scale_by_estimate); ten times faster L_k drives a depth estimate
            // through zero inside an RK4 stage of ur5-triangle
            l_k: GainSpec::Scalar(0.01),
            l_z: GainSpec::Scalar(0.01),
            k_s: GainSpec::Scalar(5.0),
            scale_by_estimate: true,
            ramp: crate::control::tracker::Ramp::NONE,
            depth_desired: false,
        },
        bounds: BoundsSpec::Relative {
            relative: 0.3,
            absolute: 0.1,
        },
        trajectory,
        redundancy,
        max_null_speed: None,
        q0,
        qd0: vec![0.0; 6],
        dt: 1e-3,
        duration: 20.0,
    }
}
