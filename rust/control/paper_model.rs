//! The paper's arm and camera as the two seams of the one tracker ([`RobotModel`],
//! [`CameraModel`]): the 10 hand-derived dynamic parameters of the arm (19), and the camera's
//! 6 theta_k and 3 theta_z of Property 4 with the Jacobian (8). The serial chain's and the
//! general camera's are in [`crate::control::multi`].

use nalgebra::{Matrix2x3, Matrix3, RowVector3, Vector3};

use crate::algebra::error::{Cause, Result};
use crate::control::paper::DepthBounds;
use crate::control::tracker::{Bounds, CameraModel, RobotModel};
use crate::models::camera::paper::{
    depth_regressor, depth_regressor_rate, jhat, jhat_dot, kinematic_regressor_tr_mul, vec2,
    PaperCamera, PaperCameraWs, ThetaK, ThetaZ, N_THETA_K, N_THETA_Z, THETA_Z_NAMES,
};
use crate::models::robot::arm3::{
    dynamics_regressor_mul, dynamics_regressor_tr_mul, dynamics_regressor_trig, vec3,
    Arm3Kinematics, Arm3Model, Arm3Ws, JointTrig, ThetaD, N_THETA_D,
};

impl RobotModel for Arm3Model {
    type Ws = Arm3Ws;

    #[inline(always)]
    fn dof(&self) -> usize {
        3
    }
    #[inline(always)]
    fn n_theta_d(&self) -> usize {
        N_THETA_D
    }
    /// Zeros, overwritten by [`RobotModel::update`]
    /// (built without a single sine: a controller that builds its workspace at every call
    /// pays nothing for it).
    #[inline(always)]
    fn workspace(&self) -> Arm3Ws {
        let (v, m) = (Vector3::zeros(), Matrix3::zeros());
        Arm3Ws {
            trig: JointTrig {
                s1: 0.0,
                c1: 0.0,
                s2: 0.0,
                c2: 0.0,
                s3: 0.0,
                c3: 0.0,
                s23: 0.0,
                c23: 0.0,
            },
            kin: Arm3Kinematics {
                e2: v,
                e3: v,
                w2: m,
                w3: m,
                w2_dot: m,
                w3_dot: m,
                e2_dot: v,
                e3_dot: v,
            },
            y_theta: [0.0; 3],
            yt_s: [0.0; N_THETA_D],
        }
    }
    #[inline(always)]
    fn update(&self, ws: &mut Arm3Ws, q: &[f64], qd: &[f64]) {
        ws.set(&JointTrig::new(&vec3(q)), &vec3(qd));
    }
    #[inline(always)]
    fn products<'w>(
        &self,
        ws: &'w mut Arm3Ws,
        _q: &[f64],
        qd: &[f64],
        v: &[f64],
        a: &[f64],
        theta_d: &[f64],
        s: &[f64],
    ) -> (&'w [f64], &'w [f64]) {
        let yd = dynamics_regressor_trig(&ws.trig, &vec3(qd), &vec3(v), &vec3(a), self.gravity);
        let th = ThetaD::from_column_slice(theta_d);
        ws.y_theta = dynamics_regressor_mul(&yd, &th).into();
        ws.yt_s = dynamics_regressor_tr_mul(&yd, &vec3(s)).into();
        (&ws.y_theta, &ws.yt_s)
    }
    /// The paper's arm has no joint limits.
    fn joint_limits(&self, _i: usize) -> Option<(f64, f64)> {
        None
    }
    fn has_point_jacobians(&self) -> bool {
        false
    }
    fn manipulability_gradient(
        &self,
        _ws: &mut Arm3Ws,
        _q: &[f64],
        _link: usize,
        _offset: &Vector3<f64>,
        _gain: f64,
        out: &mut [f64],
    ) -> std::result::Result<(), Cause> {
        // refused at construction (`has_point_jacobians`)
        out.fill(0.0);
        Ok(())
    }
}

impl CameraModel<Arm3Model> for PaperCamera {
    type Ws = PaperCameraWs;

    #[inline(always)]
    fn n_points(&self) -> usize {
        1
    }
    #[inline(always)]
    fn n_theta_k(&self) -> usize {
        N_THETA_K
    }
    #[inline(always)]
    fn n_theta_z(&self) -> usize {
        N_THETA_Z
    }
    fn theta_z_name(&self, i: usize) -> String {
        THETA_Z_NAMES[i].to_string()
    }
    #[inline(always)]
    fn workspace(&self) -> PaperCameraWs {
        PaperCameraWs {
            yz: RowVector3::zeros(),
            z_hat: [0.0],
            z_hat_dot: [0.0],
            jhat: Matrix2x3::zeros(),
            jhat_dot: Matrix2x3::zeros(),
        }
    }
    /// The interval bound of [`DepthBounds::validate`]: z_hat > 0 for every q
    /// and every theta_z in the box.
    fn check_bounds(&self, bounds: &Bounds, field: &str) -> Result<()> {
        DepthBounds {
            min: ThetaZ::from_column_slice(bounds.min.as_slice()),
            max: ThetaZ::from_column_slice(bounds.max.as_slice()),
        }
        .validate(field)
    }
    #[inline(always)]
    fn regressors(
        &self,
        rob: &Arm3Ws,
        _qd: &[f64],
        _x: &[f64],
        theta_z: &[f64],
        ws: &mut PaperCameraWs,
    ) {
        ws.yz = depth_regressor(&rob.kin);
        ws.z_hat[0] = ws.yz[0] * theta_z[0] + ws.yz[1] * theta_z[1] + ws.yz[2] * theta_z[2];
    }
    #[inline(always)]
    fn z_hat<'w>(&self, ws: &'w PaperCameraWs) -> &'w [f64] {
        &ws.z_hat
    }
    #[inline(always)]
    fn y_k_tr_mul(&self, rob: &Arm3Ws, _ws: &PaperCameraWs, x: &[f64], w: &[f64], out: &mut [f64]) {
        let r = kinematic_regressor_tr_mul(&rob.kin, &vec2(x), &vec2(w));
        out[..N_THETA_K].copy_from_slice(r.as_slice());
    }
    #[inline(always)]
    fn y_z_tr_mul(&self, ws: &PaperCameraWs, c: &[f64], out: &mut [f64]) {
        for (o, y) in out.iter_mut().zip(ws.yz.iter()) {
            *o = y * c[0];
        }
    }
    #[inline(always)]
    fn jacobians(
        &self,
        rob: &Arm3Ws,
        x: &[f64],
        xdot: &[f64],
        theta_k: &[f64],
        theta_z: &[f64],
        rate_z: &[f64],
        rate_k: &[f64],
        ws: &mut PaperCameraWs,
    ) {
        let (x, xdot) = (vec2(x), vec2(xdot));
        let th = ThetaK::from_column_slice(theta_k);
        ws.jhat = jhat(&rob.kin, &x, &th);
        ws.jhat_dot = jhat_dot(&rob.kin, &x, &xdot, &th, &ThetaK::from_column_slice(rate_k));
        let yzr = depth_regressor_rate(&rob.kin);
        let tz = ThetaZ::from_column_slice(theta_z);
        let rz = ThetaZ::from_column_slice(rate_z);
        ws.z_hat_dot[0] = (yzr * tz)[0] + (ws.yz * rz)[0];
    }
    #[inline(always)]
    fn jhat<'w>(&self, ws: &'w PaperCameraWs) -> &'w [f64] {
        ws.jhat.as_slice()
    }
    #[inline(always)]
    fn jhat_dot<'w>(&self, ws: &'w PaperCameraWs) -> &'w [f64] {
        ws.jhat_dot.as_slice()
    }
    #[inline(always)]
    fn z_hat_dot<'w>(&self, ws: &'w PaperCameraWs) -> &'w [f64] {
        &ws.z_hat_dot
    }
}
