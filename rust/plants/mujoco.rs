//! MuJoCo as the plant of the sampled loop, through MuJoCo's C API: no per-period Python.
//!
//! [`MjPlant`] is a [`SteppedPlant`] that drives a compiled `mjModel` and its `mjData` (made
//! by the `mujoco` Python package, which also ships the shared library `libmujoco`): each
//! control period the loop observes the feature points (`mj_forward`, or `mj_step1` for a
//! model not on RK4, whose `mj_step2` then takes the period's first step; the bodies' poses
//! `xpos`/`xmat` and `mj_jac`, projected through the scenario's true pinhole camera), reads
//! M(q) (`mj_mulM` on unit vectors, for V (26)/(46)), and steps MuJoCo (`mj_step`, the model's
//! own integrator, limits, friction and contacts) under the held torque, applied to the
//! chain's degrees of freedom through `qfrc_applied`.
//!
//! The library is opened at run time ([`MjApi::open`], `libloading`): the crate builds and
//! tests without MuJoCo. Nothing here unwinds into MuJoCo or out of it: every failure is a
//! [`Cause`] or an [`Error`]. A step after which MuJoCo counts an unstable-simulation warning
//! (`mjWARN_BADQACC`, ...: MuJoCo would reset the state and carry on) or whose state is not
//! finite is a [`Cause::Mujoco`] (the run's divergence at that control instant).

use std::ffi::{c_int, c_void};

use nalgebra::Vector3;

use crate::algebra::error::{Cause, Error, Result};
use crate::models::camera::vision::PinholeCamera;
use crate::plants::plant::SteppedPlant;

type StepFn = unsafe extern "C" fn(*const c_void, *mut c_void);
type MulMFn = unsafe extern "C" fn(*const c_void, *const c_void, *mut f64, *const f64);
type JacFn =
    unsafe extern "C" fn(*const c_void, *const c_void, *mut f64, *mut f64, *const f64, c_int);
type VersionFn = unsafe extern "C" fn() -> c_int;

/// The MuJoCo functions the plant calls, from a `libmujoco` opened at run time.
pub struct MjApi {
    step: StepFn,
    step1: StepFn,
    step2: StepFn,
    forward: StepFn,
    mul_m: MulMFn,
    jac: JacFn,
    /// `mj_version()`: 100 * major + 10 * minor + patch (e.g. 401 for 4.0.1).
    pub version: i32,
    // keeps the functions above loaded (dropped last)
    _lib: libloading::Library,
}

impl MjApi {
    /// Opens the MuJoCo shared library at `path` (the one the `mujoco` package ships, already
    /// loaded by it: the same library instance) and resolves the functions the plant needs.
    pub fn open(path: &str) -> Result<MjApi> {
        let bad = |why: String| Error::config("plant", "the MuJoCo shared library", why);
        // SAFETY: loading MuJoCo runs no initialisation code with preconditions on us.
        let lib = unsafe { libloading::Library::new(path) }
            .map_err(|e| bad(format!("{path:?} could not be opened: {e}")))?;
        // SAFETY: the symbols are MuJoCo's C API with these signatures (mujoco.h, MuJoCo >= 2.1).
        unsafe {
            let sym = |name: &[u8]| -> Result<*const c_void> {
                lib.get::<*const c_void>(name).map(|s| *s).map_err(|e| {
                    bad(format!(
                        "{path:?} has no {}: {e}",
                        String::from_utf8_lossy(name)
                    ))
                })
            };
            let version: VersionFn = std::mem::transmute(sym(b"mj_version\0")?);
            let api = MjApi {
                step: std::mem::transmute::<*const c_void, StepFn>(sym(b"mj_step\0")?),
                step1: std::mem::transmute::<*const c_void, StepFn>(sym(b"mj_step1\0")?),
                step2: std::mem::transmute::<*const c_void, StepFn>(sym(b"mj_step2\0")?),
                forward: std::mem::transmute::<*const c_void, StepFn>(sym(b"mj_forward\0")?),
                mul_m: std::mem::transmute::<*const c_void, MulMFn>(sym(b"mj_mulM\0")?),
                jac: std::mem::transmute::<*const c_void, JacFn>(sym(b"mj_jac\0")?),
                version: version(),
                _lib: lib,
            };
            Ok(api)
        }
    }
}

/// Where the plant's quantities live in a live `mjModel`/`mjData` (addresses from the `mujoco`
/// package: `MjModel._address`, `MjData._address` and its NumPy views), and how the chain maps
/// onto them.
#[derive(Debug, Clone, PartialEq)]
pub struct MjLayout {
    pub model: usize,
    pub data: usize,
    /// `d->qpos` (nq), `d->qvel` (nv), `d->qfrc_applied` (nv), `d->xpos` (nbody x 3),
    /// `d->xmat` (nbody x 9, row-major).
    pub qpos: usize,
    pub qvel: usize,
    pub qfrc_applied: usize,
    pub xpos: usize,
    pub xmat: usize,
    /// `&d->warning[0].number` and the stride (bytes) between warnings.
    pub warning_number: usize,
    pub warning_stride: usize,
    /// The indices in `d->warning` of [`UNSTABLE_WARNINGS`], in that order.
    pub unstable: [usize; 4],
    pub nq: usize,
    pub nv: usize,
    pub nbody: usize,
    /// For joint i of the chain: its `qpos` and `qvel` addresses.
    pub qpos_adr: Vec<usize>,
    pub dof_adr: Vec<usize>,
    /// Feature point k: the body it is fixed to and its offset in that body's frame.
    pub points: Vec<(usize, [f64; 3])>,
    /// The scenario's true camera.
    pub camera: PinholeCamera,
    /// Whether the model integrates with RK4 (which `mj_step1`/`mj_step2` do not support).
    pub rk4: bool,
}

/// The names of MuJoCo's unstable-simulation warnings this plant stops on.
pub const UNSTABLE_WARNINGS: [&str; 4] = [
    "mjWARN_BADQACC",
    "mjWARN_BADQVEL",
    "mjWARN_BADQPOS",
    "mjWARN_BADCTRL",
];

/// `len` numbers of MuJoCo's data at `addr`, read while no MuJoCo call runs.
///
/// # Safety
/// `addr` is a live array of at least `len` numbers (the contract of [`MjPlant::new`]).
unsafe fn f64s<'a>(addr: usize, len: usize) -> &'a [f64] {
    unsafe { std::slice::from_raw_parts(addr as *const f64, len) }
}

/// A live MuJoCo model and data as the sampled loop's plant (see the module docs).
pub struct MjPlant {
    api: MjApi,
    lay: MjLayout,
    q: Vec<f64>,
    qd: Vec<f64>,
    /// Whether `d`'s positions and velocities have been forward-computed since the last step.
    fresh: bool,
    /// Whether that was `mj_step1` (not RK4), so the next step is its `mj_step2`.
    stepping: bool,
    /// The warning counts before the run.
    warned: Vec<i32>,
    jacp: Vec<f64>,
    unit: Vec<f64>,
    column: Vec<f64>,
}

// SAFETY: the plant is driven by one thread at a time, and the model and data it points to are
// kept alive (and not used elsewhere) by its caller for the whole run.
unsafe impl Send for MjPlant {}

impl MjPlant {
    /// The plant of `lay`, driven through `api`. Checks the layout's sizes, then
    /// forward-computes the data and reads q, qd.
    ///
    /// # Safety
    /// `lay`'s addresses must be those of a live `mjModel` and `mjData` of that model (and of
    /// its arrays, of the sizes given), valid and used by nothing else while the plant lives.
    pub unsafe fn new(api: MjApi, lay: MjLayout) -> Result<MjPlant> {
        let n = lay.qpos_adr.len();
        let inside = |v: &[usize], len: usize| v.iter().all(|&i| i < len);
        if lay.dof_adr.len() != n
            || !inside(&lay.qpos_adr, lay.nq)
            || !inside(&lay.dof_adr, lay.nv)
            || !lay.points.iter().all(|(b, _)| *b < lay.nbody)
            || lay.unstable.iter().any(|&i| i >= 64)
            || lay.model == 0
            || lay.data == 0
        {
            return Err(Error::config(
                "plant",
                "a MuJoCo layout within the model's sizes",
                format!("{lay:?}"),
            ));
        }
        let warned = lay
            .unstable
            .iter()
            .map(|&i| unsafe { Self::warning_count(&lay, i) })
            .collect();
        let mut p = MjPlant {
            q: vec![0.0; n],
            qd: vec![0.0; n],
            fresh: false,
            stepping: false,
            warned,
            jacp: vec![0.0; 3 * lay.nv],
            unit: vec![0.0; lay.nv],
            column: vec![0.0; lay.nv],
            api,
            lay,
        };
        // SAFETY: the contract above.
        unsafe { (p.api.forward)(p.lay.model as *const c_void, p.lay.data as *mut c_void) };
        p.fresh = true;
        p.read_state();
        Ok(p)
    }

    unsafe fn warning_count(lay: &MjLayout, i: usize) -> i32 {
        unsafe { *((lay.warning_number + i * lay.warning_stride) as *const i32) }
    }

    /// The positions and velocities computed at the current state: `mj_forward`, or for a
    /// model not on RK4 `mj_step1` (the first half of the next step, which `step` completes
    /// with `mj_step2` once the torque is set: MuJoCo's own pattern for control, one forward
    /// pass fewer per period).
    fn forward(&mut self) -> std::result::Result<(), Cause> {
        if !self.fresh {
            let (m, d) = (
                self.lay.model as *const c_void,
                self.lay.data as *mut c_void,
            );
            let f = if self.lay.rk4 {
                self.api.forward
            } else {
                self.api.step1
            };
            // SAFETY: `new`'s contract.
            unsafe { f(m, d) };
            self.fresh = true;
            self.stepping = !self.lay.rk4;
            // mj_step1 checks the state (and would reset a bad one)
            if let Some(name) = self.unstable() {
                return Err(Cause::Mujoco(name));
            }
        }
        Ok(())
    }

    fn read_state(&mut self) {
        let (nq, nv) = (self.lay.nq, self.lay.nv);
        let (qpos, qvel) = unsafe { (f64s(self.lay.qpos, nq), f64s(self.lay.qvel, nv)) };
        for (i, (&a, &d)) in self.lay.qpos_adr.iter().zip(&self.lay.dof_adr).enumerate() {
            self.q[i] = qpos[a];
            self.qd[i] = qvel[d];
        }
    }

    /// The first unstable-simulation warning MuJoCo counted since the run started.
    fn unstable(&self) -> Option<&'static str> {
        let counts = self.lay.unstable.iter().zip(&self.warned);
        UNSTABLE_WARNINGS
            .iter()
            .zip(counts)
            // SAFETY: `new`'s contract.
            .find(|(_, (&i, &before))| unsafe { Self::warning_count(&self.lay, i) } > before)
            .map(|(&name, _)| name)
    }
}

impl SteppedPlant for MjPlant {
    fn q(&self) -> &[f64] {
        &self.q
    }
    fn qd(&self) -> &[f64] {
        &self.qd
    }

    /// The true depths, image points and velocities of the feature points now: each point
    /// `p = xpos[b] + xmat[b] o` on its body b, its velocity `mj_jac(p, b) qvel`, through the
    /// scenario's camera ([`PinholeCamera::observe`], the projection (2) and its derivative).
    fn observe(
        &mut self,
        z: &mut [f64],
        x: &mut [f64],
        xdot: &mut [f64],
    ) -> std::result::Result<(), Cause> {
        self.forward()?;
        let lay = &self.lay;
        let nv = lay.nv;
        let cam = &lay.camera;
        // SAFETY: `new`'s contract (mj_jac below writes only jacp).
        let (xpos, xmat, qvel) = unsafe {
            (
                f64s(lay.xpos, 3 * lay.nbody),
                f64s(lay.xmat, 9 * lay.nbody),
                f64s(lay.qvel, nv),
            )
        };
        for (k, &(b, o)) in lay.points.iter().enumerate() {
            let r = &xmat[9 * b..9 * b + 9];
            let mut p = [0.0; 3];
            for (i, pi) in p.iter_mut().enumerate() {
                *pi = xpos[3 * b + i] + r[3 * i] * o[0] + r[3 * i + 1] * o[1] + r[3 * i + 2] * o[2];
            }
            // SAFETY: `new`'s contract; jacp holds 3 nv numbers, p 3, b < nbody.
            unsafe {
                (self.api.jac)(
                    lay.model as *const c_void,
                    lay.data as *const c_void,
                    self.jacp.as_mut_ptr(),
                    std::ptr::null_mut(),
                    p.as_ptr(),
                    b as c_int,
                )
            };
            let mut v = [0.0; 3];
            for (i, vi) in v.iter_mut().enumerate() {
                let row = &self.jacp[i * nv..(i + 1) * nv];
                *vi = row.iter().zip(qvel).map(|(a, b)| a * b).sum();
            }
            let (zk, xk, xdk) = cam.observe(&Vector3::from(p), &Vector3::from(v));
            z[k] = zk;
            x[2 * k..2 * k + 2].copy_from_slice(xk.as_slice());
            xdot[2 * k..2 * k + 2].copy_from_slice(xdk.as_slice());
        }
        Ok(())
    }

    /// M(q) of the chain's joints: column j is `mj_mulM(e_j)` (MuJoCo's inertia, armature
    /// included), read at the chain's degrees of freedom.
    fn mass_matrix(&mut self, out: &mut [f64]) -> std::result::Result<(), Cause> {
        self.forward()?;
        let n = self.q.len();
        for (j, &dj) in self.lay.dof_adr.iter().enumerate() {
            self.unit[dj] = 1.0;
            // SAFETY: `new`'s contract; unit and column hold nv numbers.
            unsafe {
                (self.api.mul_m)(
                    self.lay.model as *const c_void,
                    self.lay.data as *const c_void,
                    self.column.as_mut_ptr(),
                    self.unit.as_ptr(),
                )
            };
            self.unit[dj] = 0.0;
            for (i, &di) in self.lay.dof_adr.iter().enumerate() {
                out[j * n + i] = self.column[di];
            }
        }
        Ok(())
    }

    /// One MuJoCo step (of the model's timestep, which the caller set to `h`) under u, applied
    /// to the chain's degrees of freedom through `qfrc_applied`: `mj_step`, or `mj_step2`
    /// after the observation's `mj_step1`.
    fn step(&mut self, u: &[f64], _h: f64) -> std::result::Result<(), Cause> {
        let lay = &self.lay;
        // SAFETY: `new`'s contract: qfrc_applied holds nv numbers, used by nothing else.
        let applied =
            unsafe { std::slice::from_raw_parts_mut(lay.qfrc_applied as *mut f64, lay.nv) };
        for (&d, &ui) in lay.dof_adr.iter().zip(u) {
            applied[d] = ui;
        }
        let f = if self.stepping {
            self.api.step2
        } else {
            self.api.step
        };
        // SAFETY: `new`'s contract.
        unsafe { f(lay.model as *const c_void, lay.data as *mut c_void) };
        self.fresh = false;
        self.stepping = false;
        if let Some(name) = self.unstable() {
            return Err(Cause::Mujoco(name));
        }
        self.read_state();
        if self.q.iter().chain(&self.qd).all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err(Cause::NonFiniteState("q, qd"))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_library_is_a_config_error_naming_the_plant() {
        let err = MjApi::open("/nonexistent/libmujoco.so").err().unwrap();
        match err {
            Error::Config { field, got, .. } => {
                assert_eq!(field, "plant");
                assert!(got.contains("could not be opened"), "{got}");
            }
            other => panic!("{other:?}"),
        }
    }
}
