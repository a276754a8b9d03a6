//! Building the parameterisation: the rows of every point as products of camera and robot
//! factors, their monomials (theta_z, theta_k), and the regressors' and Jhat's forms.

use nalgebra::Vector3;

use super::pinhole::{validate_points, FeaturePoint, PinholeCamera};
use super::quantity::Quantity;
use super::terms::{
    depth_term_vanishes, grouped_terms, is_constant, mono_union, velocity_term_vanishes, CamFactor,
    Mono, Pair, Probes, RobSets, RobotVector,
};
use super::{PointModel, VisionModel};
use crate::algebra::error::Result;
use crate::models::robot::chain::{Kinematics, SerialChain};

impl VisionModel {
    /// Builds the parameterisation from the controller's nominal chain, camera and points, and
    /// the uncertain quantities (see [`Quantity::parse`]).
    pub fn build(
        chain: &SerialChain,
        cam: &PinholeCamera,
        points: &[FeaturePoint],
        uncertain: &[Quantity],
    ) -> Result<Self> {
        let n = chain.dof();
        validate_points(points, n)?;
        let probes = Probes::of(chain);
        let idx = |q: Quantity| uncertain.iter().position(|u| *u == q).map(|i| i as u16);
        let val = |q: Quantity| q.value(chain, cam, points);

        // camera factors, keyed by (ell bits, mono) per row
        let cam_rows = {
            let mut rows: [Vec<(CamFactor, Mono)>; 3] = [Vec::new(), Vec::new(), Vec::new()];
            let rot_unc =
                (0..3).any(|r| (0..3).any(|c| idx(Quantity::CameraRotation(r, c)).is_some()));
            // a column of R as a list of (ell, scale, mono)
            let column = |c: usize| -> Vec<(Vector3<f64>, Mono)> {
                if rot_unc {
                    (0..3)
                        .map(|r| {
                            let mut e = Vector3::zeros();
                            e[r] = 1.0;
                            match idx(Quantity::CameraRotation(r, c)) {
                                Some(k) => (e, vec![k]),
                                None => (e * cam.rotation[(r, c)], vec![]),
                            }
                        })
                        .collect()
                } else {
                    vec![(cam.rotation.column(c).into_owned(), vec![])]
                }
            };
            let scalar = |q: Quantity| -> (f64, Mono) {
                match idx(q) {
                    Some(k) => (1.0, vec![k]),
                    None => (val(q), vec![]),
                }
            };
            let mut push = |row: usize, ell: Vector3<f64>, c: [f64; 3], mono: Mono| {
                if ell.iter().all(|v| *v == 0.0) || c.iter().all(|v| *v == 0.0) {
                    return;
                }
                for (f, m) in rows[row].iter_mut() {
                    if *m == mono && f.ell == ell {
                        f.c0 += c[0];
                        f.cu += c[1];
                        f.cv += c[2];
                        return;
                    }
                }
                rows[row].push((
                    CamFactor {
                        ell,
                        c0: c[0],
                        cu: c[1],
                        cv: c[2],
                    },
                    mono,
                ));
            };
            for (ell, m) in column(2) {
                push(0, ell, [1.0, 0.0, 0.0], m);
            }
            for (row, axis_col, alpha, pp) in [
                (1usize, 0usize, Quantity::AlphaX, Quantity::U0),
                (2, 1, Quantity::AlphaY, Quantity::V0),
            ] {
                let (sa, ma) = scalar(alpha);
                for (ell, m) in column(axis_col) {
                    push(row, ell, [sa, 0.0, 0.0], mono_union(&ma, &m));
                }
                let (sp, mp) = scalar(pp);
                let mut cx = [0.0; 3];
                cx[row] = -1.0; // -x_u (row 1) or -x_v (row 2)
                for (ell, m) in column(2) {
                    push(row, ell, [sp, 0.0, 0.0], mono_union(&mp, &m));
                    push(row, ell, cx, m.clone());
                }
            }
            rows
        };

        let mut mono_z: Vec<Mono> = Vec::new();
        let mut mono_k: Vec<Mono> = Vec::new();
        let intern = |list: &mut Vec<Mono>, m: Mono| -> Option<usize> {
            if m.is_empty() {
                return None;
            }
            Some(match list.iter().position(|x| *x == m) {
                Some(i) => i,
                None => {
                    list.push(m);
                    list.len() - 1
                }
            })
        };

        // a constant vector is expressed in the base at q = 0
        let mut at_zero = Kinematics::new(chain);
        at_zero.update(&vec![0.0; n]);
        let mut pms = Vec::with_capacity(points.len());
        for (pi, p) in points.iter().enumerate() {
            // robot vectors: per frame, the known sum, and one unit vector per uncertain component
            let mut rob: Vec<(RobotVector, Mono)> = Vec::new();
            let add_known =
                |rob: &mut Vec<(RobotVector, Mono)>, frame: Option<usize>, v: Vector3<f64>| {
                    if v.iter().all(|x| *x == 0.0) {
                        return;
                    }
                    for (r, m) in rob.iter_mut() {
                        if m.is_empty() && r.frame == frame {
                            r.v += v;
                            return;
                        }
                    }
                    rob.push((RobotVector { frame, v }, vec![]));
                };
            for j in 0..=p.link {
                let frame = if j == 0 { None } else { Some(j - 1) };
                let t = chain.joints[j].origin.translation.vector;
                for a in 0..3 {
                    let mut e = Vector3::zeros();
                    e[a] = 1.0;
                    match idx(Quantity::Translation { joint: j, axis: a }) {
                        Some(k) => rob.push((RobotVector { frame, v: e }, vec![k])),
                        None => add_known(&mut rob, frame, e * t[a]),
                    }
                }
            }
            for a in 0..3 {
                let mut e = Vector3::zeros();
                e[a] = 1.0;
                match idx(Quantity::Offset { point: pi, axis: a }) {
                    Some(k) => rob.push((
                        RobotVector {
                            frame: Some(p.link),
                            v: e,
                        },
                        vec![k],
                    )),
                    None => add_known(&mut rob, Some(p.link), e * p.offset[a]),
                }
            }
            // a vector that no joint moves (parallel to every axis before it, like a first
            // joint's offset along its own axis) is a constant: it has no velocity terms
            for (r, _) in rob.iter_mut() {
                if let Some(f) = r.frame {
                    if is_constant(&probes, f, &r.v) {
                        *r = RobotVector {
                            frame: None,
                            v: at_zero.rot[f] * r.v,
                        };
                    }
                }
            }
            let n_moving = rob.len();
            // camera centre: -c, constant, depth row only
            let mut cpos: Vec<(RobotVector, Mono)> = Vec::new();
            for a in 0..3 {
                let mut e = Vector3::zeros();
                e[a] = -1.0;
                match idx(Quantity::CameraPosition(a)) {
                    Some(k) => cpos.push((RobotVector { frame: None, v: e }, vec![k])),
                    None => add_known(&mut cpos, None, e * cam.position[a]),
                }
            }
            rob.extend(cpos);

            // the terms, but none that is zero whatever q: a parameter would multiply nothing
            let mut z_pairs = Vec::new();
            for (ci, (fac, cm)) in cam_rows[0].iter().enumerate() {
                for (ri, (r, rm)) in rob.iter().enumerate() {
                    if depth_term_vanishes(&probes, &fac.ell, r) {
                        continue;
                    }
                    let param = intern(&mut mono_z, mono_union(cm, rm));
                    z_pairs.push(Pair {
                        cam: ci,
                        rob: ri,
                        param,
                    });
                }
            }
            let mut k_pairs: [Vec<Pair>; 2] = [Vec::new(), Vec::new()];
            for row in 0..2 {
                for (ri, (r, rm)) in rob.iter().enumerate().take(n_moving) {
                    let Some(f) = r.frame else {
                        continue; // constant: no velocity
                    };
                    for (ci, (fac, cm)) in cam_rows[row + 1].iter().enumerate() {
                        if velocity_term_vanishes(&probes, &fac.ell, f, &r.v) {
                            continue;
                        }
                        let param = intern(&mut mono_k, mono_union(cm, rm));
                        k_pairs[row].push(Pair {
                            cam: ci,
                            rob: ri,
                            param,
                        });
                    }
                }
            }
            pms.push(PointModel {
                link: p.link,
                rob: rob.iter().map(|(r, _)| *r).collect(),
                cam: [
                    cam_rows[0].iter().map(|(f, _)| f.clone()).collect(),
                    cam_rows[1].iter().map(|(f, _)| f.clone()).collect(),
                    cam_rows[2].iter().map(|(f, _)| f.clone()).collect(),
                ],
                z_pairs,
                k_pairs,
                z_terms: Vec::new(),
                z_sets: RobSets::default(),
                k_terms: [Vec::new(), Vec::new()],
                k_sets: RobSets::default(),
                k_groups: Vec::new(),
                k_classes: [Vec::new(), Vec::new()],
                k_cols: [Vec::new(), Vec::new()],
            });
        }
        let quantity_names: Vec<String> = uncertain.iter().map(|q| q.name(chain)).collect();
        let name = |m: &Mono| {
            m.iter()
                .map(|&k| quantity_names[k as usize].as_str())
                .collect::<Vec<_>>()
                .join("*")
        };
        let names_z = mono_z.iter().map(name).collect();
        let names_k = mono_k.iter().map(name).collect();
        // robot vectors that several points share (same frame and vector: the chain's known
        // translations, the camera centre, unit offsets of points on one link) are evaluated
        // once; the terms then index the shared list
        let mut robs: Vec<RobotVector> = Vec::new();
        for pm in pms.iter_mut() {
            let map: Vec<usize> = pm
                .rob
                .iter()
                .map(|r| match robs.iter().position(|s| s == r) {
                    Some(i) => i,
                    None => {
                        robs.push(*r);
                        robs.len() - 1
                    }
                })
                .collect();
            for p in pm.z_pairs.iter_mut().chain(pm.k_pairs.iter_mut().flatten()) {
                p.rob = map[p.rob];
            }
        }
        let nk = mono_k.len();
        for pm in pms.iter_mut() {
            let mut z_sets = RobSets::default();
            pm.z_terms = grouped_terms(&pm.z_pairs, &mut z_sets);
            pm.z_sets = z_sets;
            let mut k_sets = RobSets::default();
            for row in 0..2 {
                pm.k_terms[row] = grouped_terms(&pm.k_pairs[row], &mut k_sets);
            }
            pm.k_sets = k_sets;
            // Jhat: the pairs of each row come in runs of one robot vector, in the order of the
            // vectors; a vector may have terms in one row only (its run in the other is empty),
            // so both rows list the vectors of either, in the order they first appear
            let mut moving: Vec<usize> = Vec::new();
            for p in pm.k_pairs.iter().flatten() {
                if !moving.contains(&p.rob) {
                    moving.push(p.rob);
                }
            }
            let mut runs: [Vec<(usize, usize)>; 2] = [Vec::new(), Vec::new()];
            for (row, run) in runs.iter_mut().enumerate() {
                let mut cols: Vec<(usize, usize)> = Vec::new();
                for &rob in &moving {
                    let list: Vec<(usize, usize)> = pm.k_pairs[row]
                        .iter()
                        .filter(|p| p.rob == rob)
                        .map(|p| (p.cam, p.param.unwrap_or(nk)))
                        .collect();
                    let class = match pm.k_classes[row]
                        .iter()
                        .position(|&(a, b)| cols[a..b] == list[..])
                    {
                        Some(c) => c,
                        None => {
                            let a = cols.len();
                            cols.extend_from_slice(&list);
                            pm.k_classes[row].push((a, cols.len()));
                            pm.k_classes[row].len() - 1
                        }
                    };
                    run.push((rob, class));
                }
                pm.k_cols[row] = cols;
            }
            pm.k_groups = runs[0]
                .iter()
                .zip(&runs[1])
                // velocity rows only hold moving vectors (frame is Some)
                .map(|(&(rob, cu), &(_, cv))| (rob, robs[rob].frame.unwrap_or(0), [cu, cv]))
                .collect();
        }
        let mut model = VisionModel {
            robs,
            n,
            quantities: uncertain.to_vec(),
            quantity_names,
            points: pms,
            mono_z,
            mono_k,
            names_z,
            names_k,
            counts: (0, 0, 0),
        };
        model.counts = model.count_buffers();
        // the evaluation indexes its buffers without bounds checks on the strength of this
        assert!(
            model.indices_in_range(),
            "the vision model's structure has an index out of range"
        );
        Ok(model)
    }
}
