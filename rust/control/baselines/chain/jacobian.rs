//! The image Jacobian of m points on a chain (the interaction matrix times the point
//! Jacobians), as the baselines compute it from their model.

use nalgebra::{DMatrix, Matrix2x3, Vector2, Vector3};

use super::checks::check_model;
use crate::algebra::error::{Cause, Result};
use crate::models::camera::vision::{FeaturePoint, PinholeCamera};
use crate::models::robot::chain::{Kinematics, SerialChain};

/// The point-velocity interaction matrix of a pinhole camera at image point `(u, v)`,
/// `L(x) = [[alpha_x, 0, -(u - u0)], [0, alpha_y, -(v - v0)]] R'` (2x3, acting on base-frame
/// velocities), so that a point at depth z moving at `rdot` has `xdot = L(x) rdot / z`.
#[inline]
pub fn interaction_matrix(camera: &PinholeCamera, u: f64, v: f64) -> Matrix2x3<f64> {
    let r = &camera.rotation;
    let (du, dv) = (u - camera.u0, v - camera.v0);
    let (ax, ay) = (camera.alpha_x, camera.alpha_y);
    Matrix2x3::from_fn(|i, k| {
        if i == 0 {
            ax * r[(k, 0)] - du * r[(k, 2)]
        } else {
            ay * r[(k, 1)] - dv * r[(k, 2)]
        }
    })
}

/// The stacked image Jacobian of m feature points of a model (chain, camera, points) in joint
/// space, `J_img` (2m x n, rows `[u0, v0, u1, v1, ...]`) with block i `L_i(x_i)/z_i J_p,i(q)`,
/// and optionally the velocity-product term `Jdot_img qd` of `xdd = J_img qdd + Jdot_img qd`.
/// `L_i` is taken at the given (measured) image points, `z_i` is the model's depth at q unless
/// the caller gives others, `J_p,i` is the model's point Jacobian. Buffers are made once.
#[derive(Debug, Clone)]
pub struct ImageJacobian {
    pub chain: SerialChain,
    pub camera: PinholeCamera,
    pub points: Vec<FeaturePoint>,
    pub(super) kin: Kinematics,
    /// Point Jacobian scratch (3 x n, column-major).
    pub(super) jp: Vec<f64>,
    /// The model's depths at the last q (m).
    pub(super) z_model: Vec<f64>,
    /// The depths used (m).
    pub(super) z: Vec<f64>,
    /// `J_img` (2m x n, column-major).
    pub(super) j: Vec<f64>,
    /// `Jdot_img qd` (2m).
    pub(super) jdot_qd: Vec<f64>,
}

impl ImageJacobian {
    /// For a model; checks it (errors name `{prefix}.robot`, `{prefix}.camera`,
    /// `{prefix}.points`).
    pub fn new(
        chain: SerialChain,
        camera: PinholeCamera,
        points: Vec<FeaturePoint>,
        prefix: &str,
    ) -> Result<Self> {
        check_model(&chain, &camera, &points, prefix)?;
        let (n, m) = (chain.dof(), points.len());
        Ok(ImageJacobian {
            kin: Kinematics::new(&chain),
            jp: vec![0.0; 3 * n],
            z_model: vec![0.0; m],
            z: vec![0.0; m],
            j: vec![0.0; 2 * m * n],
            jdot_qd: vec![0.0; 2 * m],
            chain,
            camera,
            points,
        })
    }

    /// Number of joints n and of points m.
    pub fn dims(&self) -> (usize, usize) {
        (self.chain.dof(), self.points.len())
    }

    /// The model's depths at q (m), after [`Self::depths`] or [`Self::evaluate`].
    pub fn model_depths(&self) -> &[f64] {
        &self.z_model
    }

    /// The depths used in the last [`Self::evaluate`] (m).
    pub fn used_depths(&self) -> &[f64] {
        &self.z
    }

    /// `J_img` of the last evaluation (2m x n, column-major).
    pub fn jacobian(&self) -> &[f64] {
        &self.j
    }

    /// `J_img` as a matrix (allocates: for tests and inspection).
    pub fn jacobian_matrix(&self) -> DMatrix<f64> {
        let (n, m) = self.dims();
        DMatrix::from_column_slice(2 * m, n, &self.j)
    }

    /// `Jdot_img qd` of the last evaluation with a rate (2m).
    pub fn jdot_qd(&self) -> &[f64] {
        &self.jdot_qd
    }

    /// Updates the model's kinematics at q and its depths ([`Self::model_depths`]).
    #[inline]
    pub fn depths(&mut self, q: &[f64]) -> &[f64] {
        self.kin.update(q);
        for (i, p) in self.points.iter().enumerate() {
            self.z_model[i] = self.camera.depth(&self.kin.point(p.link, &p.offset));
        }
        &self.z_model
    }

    /// `J_img` at q with `L_i` at the image points `x` (2m) and the depths `z` (m; `None`: the
    /// model's). With `rate = Some((qd, xdot))` also `Jdot_img qd`, the measured `xdot` in
    /// `Ldot` and the model's `J_img qd` in the rate of `1/z`. Fails on a depth that is not
    /// positive. Call after [`Self::depths`] at the same q.
    #[inline]
    pub fn evaluate(
        &mut self,
        x: &[f64],
        z: Option<&[f64]>,
        rate: Option<(&[f64], &[f64])>,
    ) -> std::result::Result<(), Cause> {
        let (n, m) = self.dims();
        let rows = 2 * m;
        match z {
            Some(z) => self.z.copy_from_slice(z),
            None => self.z.copy_from_slice(&self.z_model),
        }
        for i in 0..m {
            let zi = self.z[i];
            if !(zi > 0.0 && zi.is_finite()) {
                return Err(Cause::DepthNotPositive(zi));
            }
            let p = self.points[i];
            self.kin.point_jacobian(p.link, &p.offset, &mut self.jp);
            let l = interaction_matrix(&self.camera, x[2 * i], x[2 * i + 1]) / zi;
            for c in 0..n {
                let col = Vector3::new(self.jp[3 * c], self.jp[3 * c + 1], self.jp[3 * c + 2]);
                let v = l * col;
                self.j[c * rows + 2 * i] = v[0];
                self.j[c * rows + 2 * i + 1] = v[1];
            }
            if let Some((qd, xdot)) = rate {
                let (rdot, acc) = self.point_rates(p, qd);
                let zdot = self.camera.rotation.column(2).dot(&rdot);
                let xdot_model = l * rdot;
                let xdot_meas = Vector2::new(xdot[2 * i], xdot[2 * i + 1]);
                let jd = l * acc - (xdot_meas + xdot_model) * (zdot / zi);
                self.jdot_qd[2 * i] = jd[0];
                self.jdot_qd[2 * i + 1] = jd[1];
            }
        }
        Ok(())
    }

    /// The point's velocity `J_p qd` and velocity-product acceleration `Jdot_p qd` (the
    /// acceleration at qdd = 0) from the joint axes and origins of the last update:
    /// `Jdot_p qd = sum_j qd_j [(omega_{j-1} x a_j) x (r - p_j) + a_j x (rdot - pdot_j)]`,
    /// with `omega_{j-1}` the angular velocity of link j-1 (which carries joint j's axis `a_j`
    /// and origin `p_j`) and `pdot_j = pdot_{j-1} + omega_{j-1} x (p_j - p_{j-1})`.
    #[inline]
    fn point_rates(&self, p: FeaturePoint, qd: &[f64]) -> (Vector3<f64>, Vector3<f64>) {
        let k = &self.kin;
        let r = k.point(p.link, &p.offset);
        let mut rdot = Vector3::zeros();
        for (j, qdj) in qd.iter().enumerate().take(p.link + 1) {
            rdot += k.axis[j].cross(&(r - k.pos[j])) * *qdj;
        }
        let (mut om, mut pdot) = (Vector3::zeros(), Vector3::zeros());
        let mut acc = Vector3::zeros();
        for (j, qdj) in qd.iter().enumerate().take(p.link + 1) {
            if j > 0 {
                pdot += om.cross(&(k.pos[j] - k.pos[j - 1]));
            }
            let a = k.axis[j];
            let adot = om.cross(&a);
            acc += (adot.cross(&(r - k.pos[j])) + a.cross(&(rdot - pdot))) * *qdj;
            om += a * *qdj;
        }
        (rdot, acc)
    }
}
