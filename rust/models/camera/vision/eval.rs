//! Evaluating the parameterisation at one instant: Y_z (6)/(44), Y_k (7), Jhat (8)/(34) and
//! their time derivatives, and the true theta_k, theta_z of a model.

use nalgebra::{DMatrix, DVector, Vector2, Vector3};

use super::pinhole::{FeaturePoint, PinholeCamera};
use super::quantity::Quantity;
use super::terms::Mono;
use super::{PointModel, RobSets, VisionEval, VisionModel};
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

    /// The per-point buffer counts of [`Self::workspace`]: the most camera factors of a u or v
    /// row, robot vector sets, and Jhat classes of a row, over the points (kept in the model
    /// when it is built).
    pub(super) fn count_buffers(&self) -> (usize, usize, usize) {
        // the largest of two per-point counts over the points
        let most =
            |f: fn(&PointModel) -> [usize; 2]| self.points.iter().flat_map(f).max().unwrap_or(0);
        (
            most(|p| [p.cam[1].len(), p.cam[2].len()]),
            most(|p| [p.z_sets.ranges.len(), p.k_sets.ranges.len()]),
            most(|p| [p.k_classes[0].len(), p.k_classes[1].len()]),
        )
    }

    /// A preallocated evaluation buffer.
    pub fn workspace(&self) -> VisionEval {
        let m = self.points.len();
        let nr = self.robs.len();
        let (n_cam, n_sets, n_classes) = self.counts;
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

    /// Whether `out` has the sizes of this model's [`Self::workspace`] and `kin` poses for its
    /// `n` joints: with [`Self::indices_in_range`] (checked when the model is built), every
    /// index the evaluation loops take is then in range (they read without bounds checks).
    fn fits(&self, kin: &Kinematics, out: &VisionEval) -> bool {
        let (n, m, nr) = (self.n, self.points.len(), self.robs.len());
        let (nz, nk) = (self.mono_z.len(), self.mono_k.len());
        let (n_cam, n_sets, n_classes) = self.counts;
        let shape = |a: &DMatrix<f64>, r: usize, c: usize| a.nrows() == r && a.ncols() == c;
        kin.rot.len() >= n
            && kin.axis.len() >= n
            && out.z_hat.len() == m
            && out.z_hat_dot.len() == m
            && shape(&out.y_z, m, nz)
            && out.y_z0.len() == m
            && shape(&out.y_k, 2 * m, nk)
            && out.y_k0.len() == 2 * m
            && shape(&out.jhat, 2 * m, n)
            && shape(&out.jhat_dot, 2 * m, n)
            && out.rho.len() == nr
            && out.rho_dot.len() == nr
            && out.omega.len() == n
            && out.axis_dot.len() == n
            && out.gf.len() == 2 * n
            && out.gdf.len() == 2 * n
            && out.th_ext.len() == nk + 1
            && out.thr_ext.len() == nk + 1
            && out.cam_e.len() == 2 * n_cam
            && out.cam_ed.len() == 2 * n_cam
            && out.set_sum.len() == n_sets
            && out.set_sum_dot.len() == n_sets
            && out.l_eff.len() == 2 * n_classes
            && out.l_eff_dot.len() == 2 * n_classes
    }

    /// Whether every index the structure holds is in range of the model's own sizes (robot
    /// vectors, frames, camera factors, sets, parameters, classes; a point's moving vectors on
    /// frames up to its link). True of every model [`Self::build`] makes (asserted there): the
    /// evaluation relies on it to index without bounds checks.
    pub(super) fn indices_in_range(&self) -> bool {
        let (n, nr) = (self.n, self.robs.len());
        let (nz, nk) = (self.mono_z.len(), self.mono_k.len());
        let sets_ok = |s: &RobSets| {
            s.ranges.iter().all(|&(a, b)| a <= b && b <= s.robs.len())
                && s.robs.iter().all(|&k| k < nr)
        };
        self.robs.iter().all(|r| r.frame.is_none_or(|f| f < n))
            && self.points.iter().all(|pm| {
                let link_ok = pm.link < n;
                let z_ok = sets_ok(&pm.z_sets)
                    && pm.z_terms.iter().all(|t| {
                        t.cam < pm.cam[0].len()
                            && t.set < pm.z_sets.ranges.len()
                            && t.param.is_none_or(|p| p < nz)
                    });
                let k_ok = sets_ok(&pm.k_sets)
                    && (0..2).all(|row| {
                        pm.k_terms[row].iter().all(|t| {
                            t.cam < pm.cam[row + 1].len()
                                && t.set < pm.k_sets.ranges.len()
                                && t.param.is_none_or(|p| p < nk)
                        }) && pm.k_classes[row]
                            .iter()
                            .all(|&(a, b)| a <= b && b <= pm.k_cols[row].len())
                            && pm.k_cols[row]
                                .iter()
                                .all(|&(cam, col)| cam < pm.cam[row + 1].len() && col <= nk)
                    });
                let groups_ok = pm.k_groups.iter().all(|&(rob, f, cls)| {
                    rob < nr
                        && f <= pm.link
                        && cls[0] < pm.k_classes[0].len()
                        && cls[1] < pm.k_classes[1].len()
                });
                link_ok && z_ok && k_ok && groups_ok
            })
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
    ///
    /// # Panics
    /// If `out` is not this model's [`Self::workspace`], `kin` has fewer than n joints, or `qd`,
    /// `x`, `theta_z` are shorter than n, 2m, n_z.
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
        assert!(
            self.fits(kin, out)
                && qd.len() >= n
                && x.len() >= m2
                && theta_z.len() >= self.mono_z.len(),
            "the vision model's workspace, kinematics or inputs are not of its sizes"
        );
        // SAFETY (every `at`, `at_mut` below): the sizes were just checked (`fits` and the
        // inputs' lengths), and the structure's indices are in range of them
        // (`indices_in_range`, asserted when the model was built; the model is immutable)
        let mut w = Vector3::zeros();
        for j in 0..n {
            unsafe {
                let a = at(&kin.axis, j);
                *at_mut(&mut out.axis_dot, j) = w.cross(a);
                w += a * *at(qd, j);
                *at_mut(&mut out.omega, j) = w;
            }
        }
        // (slice fills: nalgebra's own fill of a dynamic matrix writes entry by entry)
        out.y_z.as_mut_slice().fill(0.0);
        out.y_k.as_mut_slice().fill(0.0);
        for (k, r) in self.robs.iter().enumerate() {
            let (rho, rho_dot) = match r.frame {
                Some(f) => unsafe {
                    let rho = at(&kin.rot, f) * r.v;
                    (rho, at(&out.omega, f).cross(&rho))
                },
                None => (r.v, Vector3::zeros()),
            };
            unsafe {
                *at_mut(&mut out.rho, k) = rho;
                *at_mut(&mut out.rho_dot, k) = rho_dot;
            }
        }
        let (y_z, y_k) = (out.y_z.as_mut_slice(), out.y_k.as_mut_slice());
        for (i, pm) in self.points.iter().enumerate() {
            let (rho, rho_dot) = (&out.rho[..], &out.rho_dot[..]);
            for (s, &(a, b)) in pm.z_sets.ranges.iter().enumerate() {
                let (mut r, mut rd) = (Vector3::zeros(), Vector3::zeros());
                for &k in unsafe { pm.z_sets.robs.get_unchecked(a..b) } {
                    unsafe {
                        r += at(rho, k);
                        rd += at(rho_dot, k);
                    }
                }
                unsafe {
                    *at_mut(&mut out.set_sum, s) = r;
                    *at_mut(&mut out.set_sum_dot, s) = rd;
                }
            }
            let (mut z0, mut z0d, mut zh, mut zhd) = (0.0, 0.0, 0.0, 0.0);
            for t in &pm.z_terms {
                let (c, ss, ssd) = unsafe {
                    (
                        at(&pm.cam[0], t.cam),
                        at(&out.set_sum, t.set),
                        at(&out.set_sum_dot, t.set),
                    )
                };
                let y = c.c0 * c.ell.dot(ss);
                let yd = c.c0 * c.ell.dot(ssd);
                match t.param {
                    Some(p) => unsafe {
                        *at_mut(y_z, p * m + i) += y;
                        let th = *at(theta_z, p);
                        zh += y * th;
                        zhd += yd * th;
                    },
                    None => {
                        z0 += y;
                        z0d += yd;
                    }
                }
            }
            unsafe {
                *at_mut(out.y_z0.as_mut_slice(), i) = z0;
                *at_mut(out.z_hat.as_mut_slice(), i) = z0 + zh;
                *at_mut(out.z_hat_dot.as_mut_slice(), i) = z0d + zhd;
            }
            for (s, &(a, b)) in pm.k_sets.ranges.iter().enumerate() {
                let mut rd = Vector3::zeros();
                for &k in unsafe { pm.k_sets.robs.get_unchecked(a..b) } {
                    rd += unsafe { at(rho_dot, k) };
                }
                unsafe { *at_mut(&mut out.set_sum_dot, s) = rd };
            }
            let xi = unsafe { Vector2::new(*at(x, 2 * i), *at(x, 2 * i + 1)) };
            for row in 0..2 {
                let r_out = 2 * i + row;
                let cams = &pm.cam[row + 1];
                let mut y0 = 0.0;
                for t in &pm.k_terms[row] {
                    let (c, ssd) = unsafe { (at(cams, t.cam), at(&out.set_sum_dot, t.set)) };
                    let y = c.coef(&xi) * c.ell.dot(ssd);
                    match t.param {
                        Some(p) => unsafe { *at_mut(y_k, p * m2 + r_out) += y },
                        None => y0 += y,
                    }
                }
                unsafe { *at_mut(out.y_k0.as_mut_slice(), r_out) = y0 };
            }
        }
    }

    /// After [`Self::regressors`]: Jhat (34) and its total time derivative (along qd, xdot and
    /// the estimates' rates), and the rate terms of z_hat_dot. Allocation-free.
    ///
    /// # Panics
    /// As [`Self::regressors`], and if `x`, `xdot` are shorter than 2m or `theta_k`,
    /// `theta_k_rate` than n_k.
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
        assert!(
            self.fits(kin, out) && x.len() >= m2 && xdot.len() >= m2,
            "the vision model's workspace, kinematics or inputs are not of its sizes"
        );
        // SAFETY (every `at`, `at_mut` below): as in `regressors`
        out.th_ext[..nk].copy_from_slice(&theta_k[..nk]);
        out.th_ext[nk] = 1.0;
        out.thr_ext[..nk].copy_from_slice(&theta_k_rate[..nk]);
        out.thr_ext[nk] = 0.0;
        let (off, offc) = (out.cam_e.len() / 2, out.l_eff.len() / 2);
        for (i, pm) in self.points.iter().enumerate() {
            let mut zr = 0.0;
            let y_z = out.y_z.as_slice();
            for (p, r) in theta_z_rate.iter().enumerate().take(self.mono_z.len()) {
                zr += unsafe { at(y_z, p * m + i) } * r;
            }
            unsafe { *at_mut(out.z_hat_dot.as_mut_slice(), i) += zr };
            let (xi, xdi) = unsafe {
                (
                    Vector2::new(*at(x, 2 * i), *at(x, 2 * i + 1)),
                    Vector2::new(*at(xdot, 2 * i), *at(xdot, 2 * i + 1)),
                )
            };
            let link = pm.link;
            // each camera factor of the u and v rows at x and xdot
            for row in 0..2 {
                for (k, c) in pm.cam[row + 1].iter().enumerate() {
                    unsafe {
                        *at_mut(&mut out.cam_e, row * off + k) = c.ell * c.coef(&xi);
                        *at_mut(&mut out.cam_ed, row * off + k) = c.ell * c.coef_dot(&xdi);
                    }
                }
            }
            // the effective camera vector of each class, and its rate
            for row in 0..2 {
                for (cl, &(a, b)) in pm.k_classes[row].iter().enumerate() {
                    let mut l_eff = Vector3::zeros();
                    let mut l_eff_dot = Vector3::zeros();
                    for &(cam, col) in unsafe { pm.k_cols[row].get_unchecked(a..b) } {
                        unsafe {
                            let (e, ed) = (
                                at(&out.cam_e, row * off + cam),
                                at(&out.cam_ed, row * off + cam),
                            );
                            let t = *at(&out.th_ext, col);
                            l_eff += e * t;
                            l_eff_dot += ed * t + e * *at(&out.thr_ext, col);
                        }
                    }
                    unsafe {
                        *at_mut(&mut out.l_eff, row * offc + cl) = l_eff;
                        *at_mut(&mut out.l_eff_dot, row * offc + cl) = l_eff_dot;
                    }
                }
            }
            let gf = &mut out.gf[..2 * (link + 1)];
            let gdf = &mut out.gdf[..2 * (link + 1)];
            gf.fill(Vector3::zeros());
            gdf.fill(Vector3::zeros());
            // the u and v rows hold the same robot vectors in the same order: one pass
            for &(rob, f, cls) in &pm.k_groups {
                let (rho, rho_dot) = unsafe { (*at(&out.rho, rob), *at(&out.rho_dot, rob)) };
                for (row, cl) in cls.into_iter().enumerate() {
                    unsafe {
                        let l_eff = at(&out.l_eff, row * offc + cl);
                        let l_eff_dot = at(&out.l_eff_dot, row * offc + cl);
                        // Jhat[r, j] += axis_j . (rho x L_eff) for j <= f: accumulate per frame
                        *at_mut(gf, 2 * f + row) += rho.cross(l_eff);
                        *at_mut(gdf, 2 * f + row) += rho_dot.cross(l_eff) + rho.cross(l_eff_dot);
                    }
                }
            }
            // suffix sums over the frames: joint j moves every vector of frames f >= j;
            // the joints after the point's link do not move it
            let (mut au, mut av) = (Vector3::zeros(), Vector3::zeros());
            let (mut adu, mut adv) = (Vector3::zeros(), Vector3::zeros());
            let (jh, jd) = (out.jhat.as_mut_slice(), out.jhat_dot.as_mut_slice());
            let (ru, rv) = (2 * i, 2 * i + 1);
            for j in (0..=link).rev() {
                unsafe {
                    au += at(gf, 2 * j);
                    av += at(gf, 2 * j + 1);
                    adu += at(gdf, 2 * j);
                    adv += at(gdf, 2 * j + 1);
                    let (a, ad) = (at(&kin.axis, j), at(&out.axis_dot, j));
                    *at_mut(jh, j * m2 + ru) = a.dot(&au);
                    *at_mut(jh, j * m2 + rv) = a.dot(&av);
                    *at_mut(jd, j * m2 + ru) = ad.dot(&au) + a.dot(&adu);
                    *at_mut(jd, j * m2 + rv) = ad.dot(&av) + a.dot(&adv);
                }
            }
            for j in link + 1..n {
                unsafe {
                    *at_mut(jh, j * m2 + ru) = 0.0;
                    *at_mut(jh, j * m2 + rv) = 0.0;
                    *at_mut(jd, j * m2 + ru) = 0.0;
                    *at_mut(jd, j * m2 + rv) = 0.0;
                }
            }
        }
    }
}

/// `s[i]` without a bounds check.
///
/// # Safety
/// `i < s.len()` (checked in debug builds).
#[inline(always)]
unsafe fn at<T>(s: &[T], i: usize) -> &T {
    debug_assert!(i < s.len());
    // SAFETY: the caller's
    unsafe { s.get_unchecked(i) }
}

/// `&mut s[i]` without a bounds check.
///
/// # Safety
/// `i < s.len()` (checked in debug builds).
#[inline(always)]
unsafe fn at_mut<T>(s: &mut [T], i: usize) -> &mut T {
    debug_assert!(i < s.len());
    // SAFETY: the caller's
    unsafe { s.get_unchecked_mut(i) }
}
