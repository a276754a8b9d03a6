//! From a description to a run: the checks of the controller's model against the plant, the
//! vision model, the initial estimates, the tracker and the loop.

use nalgebra::{DMatrix, DVector};

use super::spec::{BoundsSpec, ChainScenario, Initial, ThetaDInit};
use crate::algebra::error::{Error, Result};
use crate::algebra::trajectory::Trajectory;
use crate::control::multi::{Bounds, DynParams, MultiGains, MultiTracker, NullSpaceFn};
use crate::loops::multisim::MultiSim;
use crate::models::camera::vision::{FeaturePoint, PinholeCamera, Quantity, VisionModel};
use crate::models::robot::chain::base::BaseParameters;
use crate::models::robot::chain::{SerialChain, N_LINK_PARAMS};
use crate::plants::chain::ChainPlant;

pub(super) fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * (1.0 + a.abs().max(b.abs()))
}

/// In simulation, the controller's model must equal the plant wherever the controller treats it
/// as known, or V (46) is not a Lyapunov function of the run: the joint structure (axes and
/// origins, translations included, since Y_d is built on them; see `ChainEstimate`), the points'
/// links, and every camera or offset quantity not declared uncertain.
pub(super) fn model_matches_plant(sc: &ChainScenario, unc: &[Quantity]) -> Result<()> {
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
            // (the offsets compared are in the point's link frame, where a frame name resolves)
            check(
                known(Quantity::Offset { point: i, axis: k }),
                a.offset[k],
                b.offset[k],
                format!(
                    "point{i}.{} (points[{i}]'s offset along axis {k} of link {}'s frame)",
                    ["x", "y", "z"][k],
                    b.link
                ),
            );
        }
    }
    match bad {
        None => Ok(()),
        Some(what) => Err(Error::config(
            "estimate",
            "a nominal model equal to the plant in every quantity not declared uncertain (else V (46) is no Lyapunov function of the run); declare it in `uncertain` by name to adapt it (a group such as 'point_offsets' covers only the components the nominal model gives a nonzero value)",
            what,
        )),
    }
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
            predict_image: g.predict_image,
            composite: g.composite,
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
        let box_d = match self.theta_d_bounds {
            None => None,
            Some(rho) => {
                let b = theta_d_box(&e.robot, &dyn_params, rho)?;
                if !b.contains(td0.as_slice()) {
                    return Err(Error::config(
                        "theta_d_bounds",
                        "a relative width whose box holds the initial estimate theta_d(0) (rho >= 1 holds theta_d = 0)",
                        rho,
                    ));
                }
                Some(b)
            }
        };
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
        let tracker = match box_d {
            None => tracker,
            Some(b) => tracker.with_theta_d_bounds(b, "theta_d_bounds")?,
        };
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

/// The box of [`ChainScenario::theta_d_bounds`]: around the nominal chain's dynamic parameters
/// (`theta_b = K theta`, or the standard ones `theta`), half-widths `rho |K| s`, with `s` the
/// size of each standard parameter from its own link: the mass `m`, a first moment `m L` (`L`
/// the link's reach: its centre of mass's distance from the joint plus the next joint's), an
/// entry of the inertia about the joint `J = max(I_xx, I_yy, I_zz, m L^2)`, the armature and
/// friction as given. Every parameter of the nominal lies within its size (an inertia's
/// products are at most its largest moment), so rho >= 1 holds theta_d = 0; one the nominal
/// chain gives no size (a half-width at most 1e-12 of the largest: zero but for the base map's
/// round-off, e.g. a joint without friction) is unbounded.
fn theta_d_box(robot: &SerialChain, dyn_params: &DynParams, rho: f64) -> Result<Bounds> {
    if !(rho.is_finite() && rho > 0.0) {
        return Err(Error::config(
            "theta_d_bounds",
            "None or a relative width > 0 (1: every inertial parameter within its link's size)",
            rho,
        ));
    }
    let th = robot.parameters();
    let n = robot.dof();
    let mut size = vec![0.0; th.len()];
    for (i, l) in robot.links.iter().enumerate() {
        let p = &l.0;
        let m = p[0].abs();
        let c = if m > 0.0 {
            (p[1] * p[1] + p[2] * p[2] + p[3] * p[3]).sqrt() / m
        } else {
            0.0
        };
        let next = robot
            .joints
            .get(i + 1)
            .map_or(0.0, |j| j.origin.translation.vector.norm());
        let reach = c + next;
        let j = p[4]
            .abs()
            .max(p[6].abs())
            .max(p[9].abs())
            .max(m * reach * reach);
        let s = &mut size[N_LINK_PARAMS * i..N_LINK_PARAMS * (i + 1)];
        s[0] = m;
        s[1..4].fill(m * reach);
        s[4..10].fill(j);
    }
    for (i, jt) in robot.joints.iter().enumerate() {
        size[N_LINK_PARAMS * n + i] = jt.armature.abs();
        size[(N_LINK_PARAMS + 1) * n + i] = jt.friction.abs();
    }
    let (centre, half): (Vec<f64>, Vec<f64>) = match dyn_params {
        DynParams::Standard => (th.clone(), size.iter().map(|v| rho * v).collect()),
        DynParams::Base(b) => {
            let centre = b.project(&th);
            let half = (0..b.k.nrows())
                .map(|i| {
                    rho * (0..b.k.ncols())
                        .map(|j| (b.k[(i, j)] * size[j]).abs())
                        .sum::<f64>()
                })
                .collect();
            (centre.as_slice().to_vec(), half)
        }
    };
    // a half-width at the base map's round-off (a parameter the model gives no size: the
    // armature or friction of a joint without any) is no size
    let floor = 1e-12 * half.iter().fold(0.0f64, |a, h| a.max(*h));
    let wide = |c: f64, h: f64, side: f64| {
        if h > floor {
            c + side * h
        } else {
            side * f64::INFINITY
        }
    };
    Ok(Bounds {
        min: DVector::from_iterator(
            centre.len(),
            centre.iter().zip(&half).map(|(c, h)| wide(*c, *h, -1.0)),
        ),
        max: DVector::from_iterator(
            centre.len(),
            centre.iter().zip(&half).map(|(c, h)| wide(*c, *h, 1.0)),
        ),
    })
}
