//! The true plant of Section IV: a serial chain (its true inertials, armature, friction), a
//! pinhole camera and m feature points; its state derivative and what the camera reports.

use nalgebra::{DVector, Vector3};

use crate::algebra::error::{Cause, Result};
use crate::algebra::trajectory::Trajectory;
use crate::control::baselines::chain::{ChainComputedTorqueConfig, ChainDepth};
use crate::control::multi::ChainModel;
use crate::models::camera::vision::{FeaturePoint, PinholeCamera};
use crate::models::robot::chain::dynamics::Dynamics;
use crate::models::robot::chain::{Kinematics, SerialChain};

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
        crate::models::camera::vision::validate_points(&self.points, self.chain.dof())?;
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

/// A failed forward dynamics at a non-finite (or overflowing) state or torque is the state's
/// or the torque's fault, not the inertia's: M(q) of a validated chain is positive definite.
fn blame_state(c: Cause, q: &[f64], qd: &[f64], u: &[f64]) -> Cause {
    let ok = |v: &[f64]| v.iter().all(|x| x.is_finite());
    match c {
        Cause::InertiaNotPositive if !(ok(q) && ok(qd)) => Cause::NonFiniteState("q, qd"),
        Cause::InertiaNotPositive if qd.iter().any(|v| v.abs() > 1e100) => {
            Cause::NotFinite("the plant's dynamics at the blown-up joint velocities qd")
        }
        Cause::InertiaNotPositive if !ok(u) => Cause::NotFinite("the torque u"),
        other => other,
    }
}

impl crate::plants::plant::PlantModel for ChainPlant {
    type Ws = PlantWorkspace;
    fn dof(&self) -> usize {
        self.chain.dof()
    }
    fn n_points(&self) -> usize {
        self.points.len()
    }
    fn validate(&self) -> Result<()> {
        ChainPlant::validate(self)
    }
    fn workspace(&self) -> PlantWorkspace {
        ChainPlant::workspace(self)
    }
    // always inlined (as the rest of the vector field), so that `Loop::field` compiles them in
    // its copy for the CPU's instruction set (`crate::algebra::isa`)
    #[inline(always)]
    fn observe(
        &self,
        ws: &mut PlantWorkspace,
        q: &[f64],
        qd: &[f64],
        z: &mut [f64],
        x: &mut [f64],
        xdot: &mut [f64],
    ) {
        ChainPlant::observe(self, q, qd, ws);
        z.copy_from_slice(ws.z.as_slice());
        x.copy_from_slice(ws.x.as_slice());
        xdot.copy_from_slice(ws.xdot.as_slice());
    }
    #[inline(always)]
    fn acceleration(
        &self,
        ws: &mut PlantWorkspace,
        q: &[f64],
        qd: &[f64],
        u: &[f64],
        qdd: &mut [f64],
    ) -> std::result::Result<(), Cause> {
        let a = ws
            .dynamics
            .forward_dynamics(&self.chain, q, qd, u)
            .map_err(|c| blame_state(c, q, qd, u))?;
        qdd.copy_from_slice(a.as_slice());
        Ok(())
    }
    fn mass_matrix(&self, ws: &mut PlantWorkspace, q: &[f64], out: &mut [f64]) {
        out.copy_from_slice(ws.dynamics.mass_matrix(&self.chain, q).as_slice());
    }
}

/// The chain plant hands the controller its link poses when the controller's nominal joint
/// geometry is the plant's bit for bit (the same numbers it would compute), else its joint
/// trigonometry; the plant's dynamics reuse its kinematics' joint rotations. None of this
/// changes a bit of the result (tested).
impl crate::plants::plant::Coupled<ChainModel> for ChainPlant {
    fn adopt(&self, pws: &PlantWorkspace, rws: &mut crate::control::multi::ChainWs) {
        // one geometry object when the nominal joint geometry is the plant's
        rws.kin.adopt_geometry(&pws.kin);
    }
    #[inline(always)]
    fn share(
        &self,
        pws: &mut PlantWorkspace,
        rws: &mut crate::control::multi::ChainWs,
        _q: &[f64],
        _qd: &[f64],
    ) -> bool {
        rws.kin.share_poses(&pws.kin);
        pws.dynamics.share_joints(&pws.kin);
        false
    }
}

/// The baselines given the plant's own model (what a controller that knew the plant would use;
/// the comparisons' upper bound).
impl ChainDepth {
    /// The true depths of a plant.
    pub fn true_of(plant: &ChainPlant) -> Self {
        ChainDepth::Given {
            chain: plant.chain.clone(),
            camera: plant.camera.clone(),
            points: plant.points.clone(),
        }
    }
}

impl ChainComputedTorqueConfig {
    /// The exact model of a plant.
    pub fn exact(plant: &ChainPlant, trajectory: Vec<Trajectory>) -> Self {
        Self::new(
            plant.chain.clone(),
            plant.camera.clone(),
            plant.points.clone(),
            trajectory,
        )
    }
}
