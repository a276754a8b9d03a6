//! Evaluating the parameterisation at one instant: Y_z (6)/(44), Y_k (7), Jhat (8)/(34) and
//! their time derivatives, and the true theta_k, theta_z of a model.

use nalgebra::{DMatrix, DVector, Vector2, Vector3};

use super::pinhole::{FeaturePoint, PinholeCamera};
use super::quantity::Quantity;
use super::terms::Mono;
use super::{PointModel, VisionEval, VisionModel};
use crate::models::robot::chain::{Kinematics, SerialChain};

impl VisionModel {
    /// Number of joints.
    pub fn dof(&self) -> usize {
        self.n
    }
    /// Number of feature points m.
    pub fn n_points(&self) -> usize {
        self.points.len()
    }
    /// Number of depth parameters.
    pub fn n_theta_z(&self) -> usize {
        self.mono_z.len()
    }
    /// Number of kinematic parameters.
    pub fn n_theta_k(&self) -> usize {
        self.mono_k.len()
    }
    /// Names of theta_z (products of uncertain quantities, `*`-joined).
    pub fn theta_z_names(&self) -> &[String] {
        &self.names_z
    }
    /// Names of theta_k.
    pub fn theta_k_names(&self) -> &[String] {
        &self.names_k
    }
    /// The uncertain quantities and their names.
    pub fn quantities(&self) -> &[Quantity] {
        &self.quantities
    }
    pub fn quantity_names(&self) -> &[String] {
        &self.quantity_names
    }

    /// `(theta_z, theta_k)` of a model with the same structure (same uncertain quantities): the
    /// initial estimates from the nominal model, the truth from the plant.
    pub fn values(
        &self,
        chain: &SerialChain,
        cam: &PinholeCamera,
        points: &[FeaturePoint],
    ) -> (DVector<f64>, DVector<f64>) {
        let qv: Vec<f64> = self
            .quantities
            .iter()
            .map(|q| q.value(chain, cam, points))
            .collect();
        let eval = |m: &Mono| m.iter().map(|&k| qv[k as usize]).product::<f64>();
        (
            DVector::from_iterator(self.mono_z.len(), self.mono_z.iter().map(eval)),
            DVector::from_iterator(self.mono_k.len(), self.mono_k.iter().map(eval)),
        )
    }

    /// A preallocated evaluation buffer.
    pub fn workspace(&self) -> VisionEval {
        let m = self.points.len();
        let nr = self.robs.len();
        // the largest of two per-point counts over the points
        let most =
            |f: fn(&PointModel) -> [usize; 2]| self.points.iter().flat_map(f).max().unwrap_or(0);
        let n_cam = most(|p| [p.cam[1].len(), p.cam[2].len()]);
        let n_sets = most(|p| [p.z_sets.ranges.len(), p.k_sets.ranges.len()]);
        let n_classes = most(|p| [p.k_classes[0].len(), p.k_classes[1].len()]);
        VisionEval {
            z_hat: DVector::zeros(m),
            z_hat_dot: DVector::zeros(m),
            y_z: DMatrix::zeros(m, self.mono_z.len()),
            y_z0: DVector::zeros(m),
            y_k: DMatrix::zeros(2 * m, self.mono_k.len()),
            y_k0: DVector::zeros(2 * m),
            jhat: DMatrix::zeros(2 * m, self.n),
            jhat_dot: DMatrix::zeros(2 * m, self.n),
            rho: vec![Vector3::zeros(); nr],
            rho_dot: vec![Vector3::zeros(); nr],
            omega: vec![Vector3::zeros(); self.n],
            axis_dot: vec![Vector3::zeros(); self.n],
            gf: vec![Vector3::zeros(); 2 * self.n],
            gdf: vec![Vector3::zeros(); 2 * self.n],
            th_ext: vec![0.0; self.mono_k.len() + 1],
            thr_ext: vec![0.0; self.mono_k.len() + 1],
            cam_e: vec![Vector3::zeros(); 2 * n_cam],
            cam_ed: vec![Vector3::zeros(); 2 * n_cam],
            set_sum: vec![Vector3::zeros(); n_sets],
            set_sum_dot: vec![Vector3::zeros(); n_sets],
            l_eff: vec![Vector3::zeros(); 2 * n_classes],
            l_eff_dot: vec![Vector3::zeros(); 2 * n_classes],
        }
    }

    /// Everything at once: [`Self::regressors`] then [`Self::jacobians`].
    #[allow(clippy::too_many_arguments)]
    pub fn evaluate(
        &self,
        kin: &Kinematics,
        qd: &[f64],
        x: &[f64],
        xdot: &[f64],
        theta_z: &[f64],
        theta_k: &[f64],
        theta_z_rate: &[f64],
        theta_k_rate: &[f64],
        out: &mut VisionEval,
    ) {
        self.regressors(kin, qd, x, theta_z, out);
        self.jacobians(kin, x, xdot, theta_k, theta_z_rate, theta_k_rate, out);
    }

    /// The regressors at `(q, qd)` (`kin` already updated at q with the controller's nominal
    /// chain) and measured image points `x` (2m, `[u0, v0, u1, v1, ...]`): Y_z, y_z0, z_hat,
    /// Y_k, y_k0, and the part of z_hat_dot that does not depend on the estimates' rates.
    /// Allocation-free.
    #[inline(always)]
    pub fn regressors(
        &self,
        kin: &Kinematics,
        qd: &[f64],
        x: &[f64],
        theta_z: &[f64],
        out: &mut VisionEval,
    ) {
        let n = self.n;
        let (m, m2) = (self.points.len(), 2 * self.points.len());
        let mut w = Vector3::zeros();
        for (j, qdj) in qd.iter().enumerate().take(n) {
            out.axis_dot[j] = w.cross(&kin.axis[j]);
            w += kin.axis[j] * *qdj;
            out.omega[j] = w;
        }
        // (slice fills: nalgebra's own fill of a dynamic matrix writes entry by entry)
        out.y_z.as_mut_slice().fill(0.0);
        out.y_k.as_mut_slice().fill(0.0);
        for (k, r) in self.robs.iter().enumerate() {
            let (rho, rho_dot) = match r.frame {
                Some(f) => {
                    let rho = kin.rot[f] * r.v;
                    (rho, out.omega[f].cross(&rho))
                }
                None => (r.v, Vector3::zeros()),
            };
            out.rho[k] = rho;
            out.rho_dot[k] = rho_dot;
        }
        for (i, pm) in self.points.iter().enumerate() {
            let (rho, rho_dot) = (&out.rho[..], &out.rho_dot[..]);
            for (s, &(a, b)) in pm.z_sets.ranges.iter().enumerate() {
                let (mut r, mut rd) = (Vector3::zeros(), Vector3::zeros());
                for &k in &pm.z_sets.robs[a..b] {
                    r += rho[k];
                    rd += rho_dot[k];
                }
                out.set_sum[s] = r;
                out.set_sum_dot[s] = rd;
            }
            let (mut z0, mut z0d, mut zh, mut zhd) = (0.0, 0.0, 0.0, 0.0);
            for t in &pm.z_terms {
                let c = &pm.cam[0][t.cam];
                let y = c.c0 * c.ell.dot(&out.set_sum[t.set]);
                let yd = c.c0 * c.ell.dot(&out.set_sum_dot[t.set]);
                match t.param {
                    Some(p) => {
                        out.y_z.as_mut_slice()[p * m + i] += y;
                        zh += y * theta_z[p];
                        zhd += yd * theta_z[p];
                    }
                    None => {
                        z0 += y;
                        z0d += yd;
                    }
                }
            }
            out.y_z0[i] = z0;
            out.z_hat[i] = z0 + zh;
            out.z_hat_dot[i] = z0d + zhd;
            for (s, &(a, b)) in pm.k_sets.ranges.iter().enumerate() {
                let mut rd = Vector3::zeros();
                for &k in &pm.k_sets.robs[a..b] {
                    rd += rho_dot[k];
                }
                out.set_sum_dot[s] = rd;
            }
            let xi = Vector2::new(x[2 * i], x[2 * i + 1]);
            for row in 0..2 {
                let r_out = 2 * i + row;
                let cams = &pm.cam[row + 1];
                let mut y0 = 0.0;
                for t in &pm.k_terms[row] {
                    let c = &cams[t.cam];
                    let y = c.coef(&xi) * c.ell.dot(&out.set_sum_dot[t.set]);
                    match t.param {
                        Some(p) => out.y_k.as_mut_slice()[p * m2 + r_out] += y,
                        None => y0 += y,
                    }
                }
                out.y_k0[r_out] = y0;
            }
        }
    }

    /// After [`Self::regressors`]: Jhat (34) and its total time derivative (along qd, xdot and
    /// the estimates' rates), and the rate terms of z_hat_dot. Allocation-free.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    pub fn jacobians(
        &self,
        kin: &Kinematics,
        x: &[f64],
        xdot: &[f64],
        theta_k: &[f64],
        theta_z_rate: &[f64],
        theta_k_rate: &[f64],
        out: &mut VisionEval,
    ) {
        let (n, nk) = (self.n, self.mono_k.len());
        let (m, m2) = (self.points.len(), 2 * self.points.len());
        out.th_ext[..nk].copy_from_slice(&theta_k[..nk]);
        out.th_ext[nk] = 1.0;
        out.thr_ext[..nk].copy_from_slice(&theta_k_rate[..nk]);
        out.thr_ext[nk] = 0.0;
        for (i, pm) in self.points.iter().enumerate() {
            let mut zr = 0.0;
            for (p, r) in theta_z_rate.iter().enumerate().take(self.mono_z.len()) {
                zr += out.y_z.as_slice()[p * m + i] * r;
            }
            out.z_hat_dot[i] += zr;
            let xi = Vector2::new(x[2 * i], x[2 * i + 1]);
            let xdi = Vector2::new(xdot[2 * i], xdot[2 * i + 1]);
            let link = pm.link;
            // each camera factor of the u and v rows at x and xdot
            let off = out.cam_e.len() / 2;
            for row in 0..2 {
                for (k, c) in pm.cam[row + 1].iter().enumerate() {
                    out.cam_e[row * off + k] = c.ell * c.coef(&xi);
                    out.cam_ed[row * off + k] = c.ell * c.coef_dot(&xdi);
                }
            }
            // the effective camera vector of each class, and its rate
            let offc = out.l_eff.len() / 2;
            for row in 0..2 {
                for (cl, &(a, b)) in pm.k_classes[row].iter().enumerate() {
                    let mut l_eff = Vector3::zeros();
                    let mut l_eff_dot = Vector3::zeros();
                    for &(cam, col) in &pm.k_cols[row][a..b] {
                        let (e, ed) = (&out.cam_e[row * off + cam], &out.cam_ed[row * off + cam]);
                        let t = out.th_ext[col];
                        l_eff += e * t;
                        l_eff_dot += ed * t + e * out.thr_ext[col];
                    }
                    out.l_eff[row * offc + cl] = l_eff;
                    out.l_eff_dot[row * offc + cl] = l_eff_dot;
                }
            }
            let gf = &mut out.gf[..2 * (link + 1)];
            let gdf = &mut out.gdf[..2 * (link + 1)];
            gf.fill(Vector3::zeros());
            gdf.fill(Vector3::zeros());
            // the u and v rows hold the same robot vectors in the same order: one pass
            for &(rob, f, cls) in &pm.k_groups {
                let rho = out.rho[rob];
                let rho_dot = out.rho_dot[rob];
                for (row, cl) in cls.into_iter().enumerate() {
                    let l_eff = &out.l_eff[row * offc + cl];
                    let l_eff_dot = &out.l_eff_dot[row * offc + cl];
                    // Jhat[r, j] += axis_j . (rho x L_eff) for j <= f: accumulate per frame
                    gf[2 * f + row] += rho.cross(l_eff);
                    gdf[2 * f + row] += rho_dot.cross(l_eff) + rho.cross(l_eff_dot);
                }
            }
            // suffix sums over the frames: joint j moves every vector of frames f >= j;
            // the joints after the point's link do not move it
            let (mut au, mut av) = (Vector3::zeros(), Vector3::zeros());
            let (mut adu, mut adv) = (Vector3::zeros(), Vector3::zeros());
            let (jh, jd) = (out.jhat.as_mut_slice(), out.jhat_dot.as_mut_slice());
            let (ru, rv) = (2 * i, 2 * i + 1);
            for j in (0..=link).rev() {
                au += gf[2 * j];
                av += gf[2 * j + 1];
                adu += gdf[2 * j];
                adv += gdf[2 * j + 1];
                let (a, ad) = (&kin.axis[j], &out.axis_dot[j]);
                jh[j * m2 + ru] = a.dot(&au);
                jh[j * m2 + rv] = a.dot(&av);
                jd[j * m2 + ru] = ad.dot(&au) + a.dot(&adu);
                jd[j * m2 + rv] = ad.dot(&av) + a.dot(&adv);
            }
            for j in link + 1..n {
                jh[j * m2 + ru] = 0.0;
                jh[j * m2 + rv] = 0.0;
                jd[j * m2 + ru] = 0.0;
                jd[j * m2 + rv] = 0.0;
            }
        }
    }
}
