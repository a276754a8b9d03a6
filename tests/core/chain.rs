//! Generic serial chains (rust/chain): the recursive dynamics against independent references
//! (finite differences of M, the Christoffel symbols, a textbook world-frame Newton–Euler
//! pass, the paper arm's closed forms), the regressor, the base parameters and the DH
//! builders.

use crate::common::numeric::{d8, Rng};

use avservo::models::robot::arm3::{dynamics_regressor, Arm3};
use avservo::models::robot::chain::base::BaseParameters;
use avservo::models::robot::chain::dynamics::Dynamics;
use avservo::models::robot::chain::presets::{paper_arm, paper_arm_from, puma560, ur5};
use avservo::models::robot::chain::{Inertial, Joint, Kinematics, SerialChain};
use avservo::Error;
use nalgebra::{
    DMatrix, DVector, Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3,
};

/// A random physical inertial: mass in [0.5, 5], centre of mass within 0.3 m, principal
/// moments obeying the triangle inequality, random principal axes.
fn random_inertial(rng: &mut Rng) -> Inertial {
    let m = rng.range(0.5, 5.0);
    let c = rng.vec3(-0.3, 0.3);
    // principal moments from a random positive mass distribution: I = tr(S) 1 - S, S > 0
    let s = rng.vec3(0.01, 0.2) * m;
    let d = Vector3::new(s.y + s.z, s.x + s.z, s.x + s.y);
    let r = Rotation3::new(rng.vec3(-3.0, 3.0)).into_inner();
    Inertial::from_com(m, c, r * Matrix3::from_diagonal(&d) * r.transpose())
}

/// A random chain of `n` revolute joints with random origins, axes, inertials, armature and
/// friction, and a random gravity direction.
fn random_chain(rng: &mut Rng, n: usize) -> SerialChain {
    let joints = (0..n)
        .map(|i| Joint {
            name: format!("j{i}"),
            origin: Isometry3::from_parts(
                Translation3::from(rng.vec3(-0.4, 0.4)),
                UnitQuaternion::from_scaled_axis(rng.vec3(-2.0, 2.0)),
            ),
            axis: rng.vec3(-1.0, 1.0).normalize(),
            lower: f64::NEG_INFINITY,
            upper: f64::INFINITY,
            armature: rng.range(0.0, 0.5),
            friction: rng.range(0.0, 1.0),
        })
        .collect();
    let links = (0..n).map(|_| random_inertial(rng)).collect();
    SerialChain {
        joints,
        links,
        gravity: rng.vec3(-1.0, 1.0).normalize() * 9.81,
    }
}

/// The chains under test: the three presets and a random 7-joint chain.
fn chains() -> Vec<(&'static str, SerialChain)> {
    let mut rng = Rng::new(7);
    vec![
        ("puma560", puma560().0),
        ("ur5", ur5().0),
        ("paper_arm", paper_arm().0),
        ("random7", random_chain(&mut rng, 7)),
    ]
}

struct State {
    q: Vec<f64>,
    qd: Vec<f64>,
    v: Vec<f64>,
    a: Vec<f64>,
}

fn random_state(rng: &mut Rng, n: usize) -> State {
    let mut f = |lo: f64, hi: f64| (0..n).map(|_| rng.range(lo, hi)).collect::<Vec<_>>();
    State {
        q: f(-3.0, 3.0),
        qd: f(-2.0, 2.0),
        v: f(-2.0, 2.0),
        a: f(-5.0, 5.0),
    }
}

fn dv(x: &[f64]) -> DVector<f64> {
    DVector::from_column_slice(x)
}

fn add_scaled(x: &[f64], d: &[f64], t: f64) -> Vec<f64> {
    x.iter().zip(d).map(|(a, b)| a + t * b).collect()
}

fn without_gravity(c: &SerialChain) -> SerialChain {
    let mut c = c.clone();
    c.gravity = Vector3::zeros();
    c
}

fn without_friction(c: &SerialChain) -> SerialChain {
    let mut c = c.clone();
    for j in &mut c.joints {
        j.friction = 0.0;
    }
    c
}

fn rel_err_mat(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    (a - b).amax() / b.amax().max(1e-300)
}

fn rel_err_vec(a: &DVector<f64>, b: &DVector<f64>) -> f64 {
    (a - b).amax() / b.amax().max(1e-300)
}

/// Textbook Newton–Euler (Luh, Walker, Paul) in base-frame coordinates about the centres of
/// mass: `M qdd + c(q, qd) + g(q)` without armature and friction. Independent of the spatial
/// algebra in rust/models/robot/chain/dynamics/.
fn textbook_rnea(chain: &SerialChain, q: &[f64], qd: &[f64], qdd: &[f64]) -> DVector<f64> {
    let n = chain.dof();
    let mut kin = Kinematics::new(chain);
    kin.update(q);
    let mut omega = Vector3::zeros();
    let mut omega_dot = Vector3::zeros();
    let mut acc = -chain.gravity; // acceleration of the previous link's origin
    let mut o_prev = Vector3::zeros();
    let mut forces = Vec::with_capacity(n);
    for i in 0..n {
        let z = kin.axis[i];
        let o = kin.pos[i];
        let d = o - o_prev;
        // origin of link i is fixed on link i-1
        acc += omega_dot.cross(&d) + omega.cross(&omega.cross(&d));
        let omega_new = omega + z * qd[i];
        omega_dot += z * qdd[i] + omega.cross(&(z * qd[i]));
        omega = omega_new;
        let link = &chain.links[i];
        let r = kin.rot[i];
        let c = r * link.com();
        let a_c = acc + omega_dot.cross(&c) + omega.cross(&omega.cross(&c));
        let i_c = r * link.inertia_com() * r.transpose();
        let f = link.mass() * a_c;
        let nn = i_c * omega_dot + omega.cross(&(i_c * omega));
        forces.push((c, f, nn));
        o_prev = o;
    }
    let mut tau = DVector::zeros(n);
    let (mut f_next, mut n_next) = (Vector3::zeros(), Vector3::zeros());
    for i in (0..n).rev() {
        let (c, f, nn) = forces[i];
        let o = kin.pos[i];
        let d_next = if i + 1 < n {
            kin.pos[i + 1] - o
        } else {
            Vector3::zeros()
        };
        let n_i = nn + c.cross(&f) + n_next + d_next.cross(&f_next);
        let f_i = f + f_next;
        tau[i] = kin.axis[i].dot(&n_i);
        f_next = f_i;
        n_next = n_i;
    }
    tau
}

#[test]
fn regressor_times_parameters_is_the_slotine_li_torque() {
    let mut rng = Rng::new(1);
    for (name, chain) in chains() {
        let n = chain.dof();
        let mut dynws = Dynamics::new(&chain);
        let theta = dv(&chain.parameters());
        let mut worst: f64 = 0.0;
        for _ in 0..50 {
            let s = random_state(&mut rng, n);
            let y = dynws.regressor(&chain, &s.q, &s.qd, &s.v, &s.a).clone();
            assert_eq!(y.shape(), (n, 12 * n));
            let tau = dynws.slotine_li(&chain, &s.q, &s.qd, &s.v, &s.a).clone();
            worst = worst.max(rel_err_vec(&(&y * &theta), &tau));
        }
        assert!(
            worst < 1e-12,
            "{name}: Y theta vs slotine_li relative error {worst:.2e}"
        );
    }
}

#[test]
fn slotine_li_with_v_equal_qd_is_the_textbook_newton_euler() {
    let mut rng = Rng::new(2);
    for (name, chain) in chains() {
        let n = chain.dof();
        let mut dynws = Dynamics::new(&chain);
        let plain = without_friction(&chain);
        for _ in 0..30 {
            let s = random_state(&mut rng, n);
            let mut tau = dynws.slotine_li(&plain, &s.q, &s.qd, &s.qd, &s.a).clone();
            for i in 0..n {
                tau[i] -= plain.joints[i].armature * s.a[i];
            }
            let reference = textbook_rnea(&chain, &s.q, &s.qd, &s.a);
            let e = rel_err_vec(&tau, &reference);
            assert!(e < 1e-12, "{name}: RNEA relative error {e:.2e}");
        }
    }
}

#[test]
fn mass_matrix_is_symmetric_positive_definite_and_matches_the_regressor() {
    let mut rng = Rng::new(3);
    for (name, chain) in chains() {
        let n = chain.dof();
        let mut dynws = Dynamics::new(&chain);
        let flat = without_gravity(&chain);
        let theta = dv(&chain.parameters());
        let zero = vec![0.0; n];
        for _ in 0..20 {
            let s = random_state(&mut rng, n);
            let m = dynws.mass_matrix(&chain, &s.q).clone();
            assert!(
                (&m - m.transpose()).amax() <= 1e-14 * m.amax(),
                "{name}: M not symmetric"
            );
            let e = m.symmetric_eigenvalues();
            assert!(e.min() > 0.0, "{name}: M not positive definite: {e}");
            // column j of M = Y(q, 0, 0, e_j) theta without gravity = slotine_li(q, 0, 0, e_j)
            let mut from_y = DMatrix::zeros(n, n);
            let mut from_sl = DMatrix::zeros(n, n);
            for j in 0..n {
                let mut ej = vec![0.0; n];
                ej[j] = 1.0;
                let y = dynws.regressor(&flat, &s.q, &zero, &zero, &ej).clone();
                from_y.set_column(j, &(&y * &theta));
                let t = dynws.slotine_li(&flat, &s.q, &zero, &zero, &ej).clone();
                from_sl.set_column(j, &t);
            }
            let e1 = rel_err_mat(&from_y, &m);
            let e2 = rel_err_mat(&from_sl, &m);
            assert!(
                e1 < 1e-13 && e2 < 1e-13,
                "{name}: M vs Y: {e1:.2e}, vs RNEA: {e2:.2e}"
            );
            // and the textbook Newton–Euler, column by column
            let mut tb = DMatrix::zeros(n, n);
            for j in 0..n {
                let mut ej = vec![0.0; n];
                ej[j] = 1.0;
                let mut col = textbook_rnea(&flat, &s.q, &zero, &ej);
                col[j] += chain.joints[j].armature;
                tb.set_column(j, &col);
            }
            let e3 = rel_err_mat(&tb, &m);
            assert!(e3 < 1e-13, "{name}: M vs textbook RNEA: {e3:.2e}");
        }
    }
}

#[test]
fn mdot_minus_two_c_is_skew_symmetric() {
    let mut rng = Rng::new(4);
    for (name, chain) in chains() {
        let n = chain.dof();
        let mut dynws = Dynamics::new(&chain);
        for _ in 0..10 {
            let s = random_state(&mut rng, n);
            let mdot = d8(
                |t| {
                    let mut w = Dynamics::new(&chain);
                    w.mass_matrix(&chain, &add_scaled(&s.q, &s.qd, t)).clone()
                },
                1e-3,
            );
            let c = dynws.coriolis_matrix(&chain, &s.q, &s.qd).clone();
            let n_mat = &mdot - 2.0 * &c;
            let skew_err = (&n_mat + n_mat.transpose()).amax() / mdot.amax().max(c.amax());
            assert!(
                skew_err < 1e-9,
                "{name}: Mdot - 2C not skew: {skew_err:.2e}"
            );
            // and Mdot = C + C^T exactly (the same identity, no difference quotient)
            assert!(rel_err_mat(&(&c + c.transpose()), &mdot) < 1e-9, "{name}");
        }
    }
}

#[test]
fn coriolis_matrix_is_the_christoffel_matrix() {
    let mut rng = Rng::new(5);
    for (name, chain) in chains() {
        let n = chain.dof();
        let mut dynws = Dynamics::new(&chain);
        for _ in 0..5 {
            let s = random_state(&mut rng, n);
            let dm: Vec<DMatrix<f64>> = (0..n)
                .map(|i| {
                    let mut ei = vec![0.0; n];
                    ei[i] = 1.0;
                    d8(
                        |t| {
                            let mut w = Dynamics::new(&chain);
                            w.mass_matrix(&chain, &add_scaled(&s.q, &ei, t)).clone()
                        },
                        1e-3,
                    )
                })
                .collect();
            let mut reference = DMatrix::zeros(n, n);
            for k in 0..n {
                for j in 0..n {
                    let mut acc = 0.0;
                    for i in 0..n {
                        acc += (dm[i][(k, j)] + dm[j][(k, i)] - dm[k][(i, j)]) * s.qd[i];
                    }
                    reference[(k, j)] = 0.5 * acc;
                }
            }
            let c = dynws.coriolis_matrix(&chain, &s.q, &s.qd).clone();
            let e = rel_err_mat(&c, &reference);
            assert!(e < 1e-9, "{name}: C vs Christoffel relative error {e:.2e}");
        }
    }
}

#[test]
fn coriolis_times_qd_and_gravity_match_newton_euler() {
    let mut rng = Rng::new(6);
    for (name, chain) in chains() {
        let n = chain.dof();
        let mut dynws = Dynamics::new(&chain);
        let zero = vec![0.0; n];
        for _ in 0..20 {
            let s = random_state(&mut rng, n);
            let c = dynws.coriolis_matrix(&chain, &s.q, &s.qd).clone();
            let reference = textbook_rnea(&without_gravity(&chain), &s.q, &s.qd, &zero);
            let e = rel_err_vec(&(&c * dv(&s.qd)), &reference);
            assert!(e < 1e-12, "{name}: C qd vs RNEA: {e:.2e}");
            let g = dynws.gravity(&chain, &s.q).clone();
            let g_ref = textbook_rnea(&chain, &s.q, &zero, &zero);
            let e = rel_err_vec(&g, &g_ref);
            assert!(e < 1e-12, "{name}: g vs RNEA: {e:.2e}");
            // and the decomposition of the Slotine–Li torque
            let m = dynws.mass_matrix(&chain, &s.q).clone();
            let f = DVector::from_iterator(n, chain.joints.iter().map(|j| j.friction));
            let expected = &m * dv(&s.a) + &c * dv(&s.v) + &g + f.component_mul(&dv(&s.v));
            let tau = dynws.slotine_li(&chain, &s.q, &s.qd, &s.v, &s.a).clone();
            let e = rel_err_vec(&tau, &expected);
            assert!(
                e < 1e-12,
                "{name}: slotine_li vs M a + C v + g + F v: {e:.2e}"
            );
        }
    }
}

#[test]
fn regressor_ignores_the_inertials() {
    let mut rng = Rng::new(8);
    for (name, chain) in chains() {
        let n = chain.dof();
        let mut other = chain.clone();
        for (l, j) in other.links.iter_mut().zip(other.joints.iter_mut()) {
            *l = random_inertial(&mut rng);
            j.armature = rng.range(0.0, 3.0);
            j.friction = rng.range(0.0, 3.0);
        }
        assert_ne!(other.parameters(), chain.parameters());
        let (mut w1, mut w2) = (Dynamics::new(&chain), Dynamics::new(&other));
        for _ in 0..10 {
            let s = random_state(&mut rng, n);
            let y1 = w1.regressor(&chain, &s.q, &s.qd, &s.v, &s.a).clone();
            let y2 = w2.regressor(&other, &s.q, &s.qd, &s.v, &s.a).clone();
            assert_eq!(y1, y2, "{name}");
            // ... while the torques differ
            let t1 = w1.slotine_li(&chain, &s.q, &s.qd, &s.v, &s.a).clone();
            let t2 = w2.slotine_li(&other, &s.q, &s.qd, &s.v, &s.a).clone();
            assert!((t1 - t2).amax() > 1e-6, "{name}");
        }
    }
}

#[test]
fn forward_dynamics_inverts_slotine_li() {
    let mut rng = Rng::new(9);
    for (name, chain) in chains() {
        let n = chain.dof();
        let mut dynws = Dynamics::new(&chain);
        for _ in 0..30 {
            let s = random_state(&mut rng, n);
            let u: Vec<f64> = (0..n).map(|_| rng.range(-50.0, 50.0)).collect();
            let qdd = dynws
                .forward_dynamics(&chain, &s.q, &s.qd, &u)
                .unwrap()
                .clone();
            let back = dynws
                .slotine_li(&chain, &s.q, &s.qd, &s.qd, qdd.as_slice())
                .clone();
            let e = rel_err_vec(&back, &dv(&u));
            assert!(e < 1e-11, "{name}: u -> qdd -> u relative error {e:.2e}");
        }
    }
    // a singular inertia (a link-2-and-3 arm stretched along joint 1's axis, with no axial
    // inertia and no armature: nothing resists joint 1) is reported, not propagated
    let mut arm = Arm3::paper();
    arm.link1_inertia = 0.0;
    arm.inertia_axial = [0.0; 2];
    arm.armature[0] = 0.0;
    let (chain, _) = paper_arm_from(&arm);
    let up = [0.0, std::f64::consts::FRAC_PI_2, 0.0];
    let mut dynws = Dynamics::new(&chain);
    let r = dynws.forward_dynamics(&chain, &up, &[0.0; 3], &[1.0; 3]);
    assert_eq!(r.err(), Some(avservo::Cause::InertiaNotPositive));
    assert!(dynws
        .forward_dynamics(&chain, &[0.0; 3], &[0.0; 3], &[1.0; 3])
        .is_ok());
    let mut dead = chain.clone();
    dead.links[1] = Inertial([0.0; 10]);
    dead.links[2] = Inertial([0.0; 10]);
    assert!(matches!(dead.validate("robot"), Err(Error::Config { .. })));
}

#[test]
fn regressor_mul_is_the_regressor_times_any_parameter_vector() {
    let mut rng = Rng::new(21);
    for (name, chain) in chains() {
        let n = chain.dof();
        let mut dynws = Dynamics::new(&chain);
        let mut worst: f64 = 0.0;
        for k in 0..50 {
            let s = random_state(&mut rng, n);
            // arbitrary (non-physical) parameters; every tenth one the true ones
            let theta: Vec<f64> = if k % 10 == 0 {
                chain.parameters()
            } else {
                (0..12 * n).map(|_| rng.range(-3.0, 3.0)).collect()
            };
            let y = dynws.regressor(&chain, &s.q, &s.qd, &s.v, &s.a).clone();
            let fast = dynws
                .regressor_mul(&chain, &s.q, &s.qd, &s.v, &s.a, &theta)
                .clone();
            worst = worst.max(rel_err_vec(&fast, &(&y * dv(&theta))));
        }
        assert!(
            worst < 1e-12,
            "{name}: regressor_mul vs Y theta relative error {worst:.2e}"
        );
        // with the true parameters it is the Slotine–Li torque
        let s = random_state(&mut rng, n);
        let tau = dynws.slotine_li(&chain, &s.q, &s.qd, &s.v, &s.a).clone();
        let fast = dynws
            .regressor_mul(&chain, &s.q, &s.qd, &s.v, &s.a, &chain.parameters())
            .clone();
        let e = rel_err_vec(&fast, &tau);
        assert!(e < 1e-12, "{name}: regressor_mul vs slotine_li {e:.2e}");
    }
}

#[test]
fn regressor_tr_mul_is_the_transposed_regressor_times_a_vector() {
    let mut rng = Rng::new(22);
    for (name, chain) in chains() {
        let n = chain.dof();
        let mut dynws = Dynamics::new(&chain);
        let mut worst: f64 = 0.0;
        for _ in 0..50 {
            let s = random_state(&mut rng, n);
            let sv: Vec<f64> = (0..n).map(|_| rng.range(-2.0, 2.0)).collect();
            let y = dynws.regressor(&chain, &s.q, &s.qd, &s.v, &s.a).clone();
            let fast = dynws
                .regressor_tr_mul(&chain, &s.q, &s.qd, &s.v, &s.a, &sv)
                .clone();
            assert_eq!(fast.len(), 12 * n);
            worst = worst.max(rel_err_vec(&fast, &(y.transpose() * dv(&sv))));
        }
        assert!(
            worst < 1e-12,
            "{name}: regressor_tr_mul vs Y^T s relative error {worst:.2e}"
        );
    }
}

/// Every `Dynamics` method refuses (panics, as documented) a state vector or a chain of other
/// joints than its workspace, rather than reading a prefix of a longer vector.
#[test]
fn dynamics_refuses_vectors_and_chains_of_other_sizes() {
    use std::panic::{catch_unwind, AssertUnwindSafe};
    let (chain, _) = ur5();
    let n = chain.dof();
    let (puma, _) = puma560();
    let short = SerialChain {
        joints: puma.joints[..4].to_vec(),
        links: puma.links[..4].to_vec(),
        gravity: puma.gravity,
    };
    let ok = vec![0.1; n];
    let long = vec![0.1; n + 1];
    let theta = chain.parameters();
    let message = |f: &mut dyn FnMut(&mut Dynamics)| -> String {
        let mut d = Dynamics::new(&chain);
        let e = catch_unwind(AssertUnwindSafe(|| f(&mut d))).expect_err("accepted");
        e.downcast_ref::<String>().cloned().unwrap_or_default()
    };
    let want = format!("state vector of length {} for {n} joints", n + 1);
    for k in 0..5 {
        let vs: Vec<&[f64]> = (0..5)
            .map(|i| if i == k { &long[..] } else { &ok[..] })
            .collect();
        let m = message(&mut |d| {
            d.regressor_mul_and_tr_mul(&chain, vs[0], vs[1], vs[2], vs[3], &theta, vs[4]);
        });
        assert!(m.contains(&want), "vector {k}: {m}");
    }
    let m = message(&mut |d| {
        d.regressor_tr_mul(&chain, &ok, &ok, &ok, &ok, &long);
    });
    assert!(m.contains(&want), "{m}");
    let m = message(&mut |d| {
        d.slotine_li(&short, &ok[..4], &ok[..4], &ok[..4], &ok[..4]);
    });
    assert!(
        m.contains(&format!("chain has 4 joints, workspace {n}")),
        "{m}"
    );
    let m = message(&mut |d| {
        d.regressor_mul(&chain, &ok, &ok, &ok, &ok, &theta[1..]);
    });
    assert!(
        m.contains(&format!(
            "parameter vector of length {} for {n} joints",
            12 * n - 1
        )),
        "{m}"
    );
}

#[test]
fn the_shared_pass_gives_both_products_exactly() {
    let mut rng = Rng::new(23);
    for (name, chain) in chains() {
        let n = chain.dof();
        let mut dynws = Dynamics::new(&chain);
        for _ in 0..20 {
            let s = random_state(&mut rng, n);
            let th: Vec<f64> = (0..12 * n).map(|_| rng.range(-1.0, 1.0)).collect();
            let sv: Vec<f64> = (0..n).map(|_| rng.range(-2.0, 2.0)).collect();
            let mul = dynws
                .regressor_mul(&chain, &s.q, &s.qd, &s.v, &s.a, &th)
                .clone();
            let tr = dynws
                .regressor_tr_mul(&chain, &s.q, &s.qd, &s.v, &s.a, &sv)
                .clone();
            let (m2, t2) =
                dynws.regressor_mul_and_tr_mul(&chain, &s.q, &s.qd, &s.v, &s.a, &th, &sv);
            assert_eq!(&mul, m2, "{name}: Y theta");
            assert_eq!(&tr, t2, "{name}: Y' s");
        }
    }
}

/// The largest relative difference between the ABA's and CRBA's qdd over 50 random states and
/// torques.
fn worst_aba_vs_crba(rng: &mut Rng, chain: &SerialChain) -> f64 {
    let n = chain.dof();
    let mut dynws = Dynamics::new(chain);
    let mut worst: f64 = 0.0;
    for _ in 0..50 {
        let s = random_state(rng, n);
        let u: Vec<f64> = (0..n).map(|_| rng.range(-50.0, 50.0)).collect();
        let aba = dynws
            .forward_dynamics(chain, &s.q, &s.qd, &u)
            .unwrap()
            .clone();
        let crba = dynws.forward_dynamics_crba(chain, &s.q, &s.qd, &u).unwrap();
        worst = worst.max(rel_err_vec(&aba, crba));
    }
    worst
}

#[test]
fn articulated_body_forward_dynamics_matches_crba_and_cholesky() {
    let mut rng = Rng::new(23);
    for (name, chain) in chains() {
        let worst = worst_aba_vs_crba(&mut rng, &chain);
        assert!(
            worst < 1e-10,
            "{name}: ABA vs CRBA qdd relative error {worst:.2e}"
        );
    }
    // both report the same singular inertias: the stretched paper arm without axial
    // inertia, and massless links
    let mut arm = Arm3::paper();
    arm.link1_inertia = 0.0;
    arm.inertia_axial = [0.0; 2];
    arm.armature[0] = 0.0;
    let (chain, _) = paper_arm_from(&arm);
    let up = [0.0, std::f64::consts::FRAC_PI_2, 0.0];
    let mut dynws = Dynamics::new(&chain);
    for q in [up, [0.0; 3]] {
        let aba = dynws
            .forward_dynamics(&chain, &q, &[0.3; 3], &[1.0; 3])
            .is_ok();
        let crba = dynws
            .forward_dynamics_crba(&chain, &q, &[0.3; 3], &[1.0; 3])
            .is_ok();
        assert_eq!(aba, crba, "{q:?}");
    }
    let mut dead = chain.clone();
    for l in &mut dead.links {
        *l = Inertial([0.0; 10]);
    }
    assert_eq!(
        dynws
            .forward_dynamics(&dead, &[0.1; 3], &[0.0; 3], &[1.0; 3])
            .err(),
        Some(avservo::Cause::InertiaNotPositive)
    );
    let mut nan = paper_arm().0;
    nan.links[2].0[0] = f64::NAN;
    assert_eq!(
        dynws
            .forward_dynamics(&nan, &[0.1; 3], &[0.0; 3], &[1.0; 3])
            .err(),
        Some(avservo::Cause::InertiaNotPositive)
    );
}

/// A random variant of the paper's arm (every parameter different).
fn random_arm3(rng: &mut Rng) -> Arm3 {
    Arm3 {
        link_lengths: [
            rng.range(0.1, 0.8),
            rng.range(0.2, 0.8),
            rng.range(0.2, 0.8),
        ],
        link1_inertia: rng.range(0.1, 1.0),
        masses: [rng.range(1.0, 10.0), rng.range(1.0, 10.0)],
        com: [rng.range(0.05, 0.4), rng.range(0.05, 0.4)],
        inertia_transverse: [rng.range(0.05, 0.5), rng.range(0.05, 0.5)],
        inertia_axial: [rng.range(0.001, 0.05), rng.range(0.001, 0.05)],
        armature: [
            rng.range(0.0, 5.0),
            rng.range(0.0, 5.0),
            rng.range(0.0, 5.0),
        ],
        gravity: 9.81,
    }
}

#[test]
fn paper_arm_agrees_with_arm3_in_every_quantity() {
    let mut rng = Rng::new(10);
    let mut arms = vec![Arm3::paper()];
    arms.extend((0..5).map(|_| random_arm3(&mut rng)));
    assert_eq!(paper_arm_from(&Arm3::paper()), paper_arm());
    for arm in arms {
        let (chain, flange) = paper_arm_from(&arm);
        chain.validate("robot").unwrap();
        let mut kin = Kinematics::new(&chain);
        let mut dynws = Dynamics::new(&chain);
        let theta = dv(&chain.parameters());
        let theta_d = arm.base_parameters();
        let tip = flange.translation.vector;
        let close = |a: f64, scale: f64| a <= 1e-12 * scale.max(1.0);
        for _ in 0..50 {
            let s = random_state(&mut rng, 3);
            let q3 = Vector3::from_column_slice(&s.q);
            let qd3 = Vector3::from_column_slice(&s.qd);
            let v3 = Vector3::from_column_slice(&s.v);
            let a3 = Vector3::from_column_slice(&s.a);
            kin.update(&s.q);
            let r = kin.point(2, &tip);
            let r_ref = arm.forward_kinematics(&q3);
            assert!(close((r - r_ref).amax(), r_ref.amax()), "FK");
            let mut jac = [0.0; 9];
            kin.point_jacobian(2, &tip, &mut jac);
            let j = Matrix3::from_column_slice(&jac);
            let j_ref = arm.jacobian(&q3);
            assert!(close((j - j_ref).amax(), j_ref.amax()), "Jacobian");
            let m = dynws.mass_matrix(&chain, &s.q).clone();
            let m_ref = arm.inertia(&q3);
            assert!(
                close((m.fixed_view::<3, 3>(0, 0) - m_ref).amax(), m_ref.amax()),
                "M"
            );
            let c = dynws.coriolis_matrix(&chain, &s.q, &s.qd).clone();
            let c_ref = arm.coriolis(&q3, &qd3);
            assert!(
                close((c.fixed_view::<3, 3>(0, 0) - c_ref).amax(), c_ref.amax()),
                "C"
            );
            let g = dynws.gravity(&chain, &s.q).clone();
            let g_ref = arm.gravity_torque(&q3);
            assert!(
                close((g.fixed_view::<3, 1>(0, 0) - g_ref).amax(), g_ref.amax()),
                "g"
            );
            let y = dynws.regressor(&chain, &s.q, &s.qd, &s.v, &s.a).clone();
            let tau = &y * &theta;
            let tau_ref = dynamics_regressor(&q3, &qd3, &v3, &a3, arm.gravity) * theta_d;
            let tau_ref2 = m_ref * a3 + c_ref * v3 + g_ref;
            assert!(close(
                (tau.fixed_view::<3, 1>(0, 0) - tau_ref).amax(),
                tau_ref.amax()
            ));
            assert!(close(
                (tau.fixed_view::<3, 1>(0, 0) - tau_ref2).amax(),
                tau_ref.amax()
            ));
        }
    }
}

/// Stacked regressors at `k` fresh states.
fn stacked(chain: &SerialChain, rng: &mut Rng, k: usize) -> DMatrix<f64> {
    let n = chain.dof();
    let mut dynws = Dynamics::new(chain);
    let mut out = DMatrix::zeros(k * n, chain.n_params());
    for s in 0..k {
        let st = random_state(rng, n);
        let y = dynws.regressor(chain, &st.q, &st.qd, &st.v, &st.a);
        out.view_mut((s * n, 0), (n, chain.n_params())).copy_from(y);
    }
    out
}

/// Numerical rank by singular values (independent of the pivoted QR of BaseParameters).
fn svd_rank(a: &DMatrix<f64>, tol: f64) -> usize {
    let sv = a.clone().svd(false, false).singular_values;
    let top = sv.max();
    sv.iter().filter(|&&s| s > tol * top).count()
}

#[test]
fn base_parameters_reproduce_the_full_regressor() {
    let mut rng = Rng::new(11);
    for (name, chain) in chains() {
        let n = chain.dof();
        let base = BaseParameters::new(&chain, 200, 0, 1e-10).unwrap();
        let pb = base.independent.len();
        assert_eq!(base.k.shape(), (pb, chain.n_params()));
        assert_eq!(base.names.len(), pb);
        assert!(base.independent.windows(2).all(|w| w[0] < w[1]));
        // K restricted to the independent columns is the identity
        for (r, &c) in base.independent.iter().enumerate() {
            for (r2, _) in base.independent.iter().enumerate() {
                let k = base.k[(r2, c)];
                assert_eq!(k, if r == r2 { 1.0 } else { 0.0 });
            }
        }
        // the count is the rank of the regressor on fresh states
        let fresh = stacked(&chain, &mut rng, 100);
        assert_eq!(
            pb,
            svd_rank(&fresh, 1e-10),
            "{name}: base count vs SVD rank"
        );
        // Y_b K theta == Y theta for the chain's own and random parameter vectors
        let mut dynws = Dynamics::new(&chain);
        let mut yb = DMatrix::zeros(n, pb);
        let mut thetas = vec![dv(&chain.parameters())];
        thetas.extend(
            (0..3).map(|_| DVector::from_fn(chain.n_params(), |_, _| rng.range(-1.0, 1.0))),
        );
        for theta in &thetas {
            let tb = base.project(theta.as_slice());
            for _ in 0..20 {
                let s = random_state(&mut rng, n);
                let y = dynws.regressor(&chain, &s.q, &s.qd, &s.v, &s.a).clone();
                base.reduce(&y, &mut yb);
                let full = &y * theta;
                let e = (&yb * &tb - &full).amax() / full.amax().max(1.0);
                assert!(e < 1e-9, "{name}: Y_b K theta vs Y theta: {e:.2e}");
            }
        }
        // deterministic
        assert_eq!(base, BaseParameters::new(&chain, 200, 0, 1e-10).unwrap());
        println!("{name}: {pb} base parameters");
        for s in &base.names {
            println!("  {s}");
        }
    }
}

#[test]
fn cached_base_parameters_are_those_of_the_chain_asked_for() {
    for (name, chain) in chains() {
        let fresh = BaseParameters::new(&chain, 200, 0, 1e-10).unwrap();
        assert!(
            BaseParameters::cached(&chain, 200, 0, 1e-10).unwrap() == fresh,
            "{name}"
        );
        assert!(
            BaseParameters::cached(&chain, 200, 0, 1e-10).unwrap() == fresh,
            "{name}"
        );
        // a chain of other link lengths has other base parameters, and gets its own
        let mut other = chain.clone();
        let k = other.dof() - 1;
        other.joints[k].origin.translation.vector += nalgebra::Vector3::new(0.05, 0.03, 0.02);
        other.joints[1].origin.translation.vector += nalgebra::Vector3::new(0.04, 0.0, 0.01);
        let theirs = BaseParameters::new(&other, 200, 0, 1e-10).unwrap();
        assert!(
            theirs.names != fresh.names,
            "{name}: the test needs chains that differ"
        );
        assert!(
            BaseParameters::cached(&other, 200, 0, 1e-10).unwrap() == theirs,
            "{name}"
        );
        assert!(
            BaseParameters::cached(&chain, 200, 0, 1e-10).unwrap() == fresh,
            "{name}"
        );
        assert!(
            BaseParameters::cached(&chain, 100, 0, 1e-10).unwrap()
                == BaseParameters::new(&chain, 100, 0, 1e-10).unwrap(),
            "{name}: other arguments"
        );
    }
}

/// The paper arm's base-parameter count.
///
/// With the general 10 inertial parameters per link, armature and friction, the count is 19,
/// as Khalil's grouping rules give for this R-R-R arm (joint 1 vertical, joints 2 and 3
/// parallel and perpendicular to it): link 1: 1 (I_zz with armature 1); link 2: 7
/// (I_zz - I_xx, I_xy, I_xz, I_yz, I_yy with armature 2, mc_x, mc_z; its mass and mc_y are
/// grouped away); link 3: 7 likewise, with armature 3 separate (joint 3's axis sees I_yy of
/// link 3 in M22 and M23 too): 1 + 7 + 7 + 1 = 16, plus 3 viscous friction coefficients.
///
/// Arm3's 10 parameters theta_d (Property 3) belong to its restricted family (links 2 and 3
/// symmetric about their own axis with the centre of mass on it, link 1 a lone vertical
/// inertia, no friction), and they are not all identifiable: Arm3's regressor has rank 9. In
/// M11 only theta_1 + theta_2 + theta_3, theta_4 - theta_2 and theta_5 - theta_3 appear, in M22
/// only theta_4 + theta_9 (with theta_5, theta_6), so `n = -e1 + e2 + e4 - e9` is in its null
/// space: adding an isotropic inertia delta to link 2 (delta to I_a2 and to I_t2) is the same
/// as adding delta to I1 and to armature 2. With the link lengths fixed the family moreover
/// has theta_6 = l2 theta_8, so the family's torques span 10 - 1 - 1 = 8 dimensions.
#[test]
fn paper_arm_base_parameter_count() {
    let (chain, _) = paper_arm();
    let base = BaseParameters::new(&chain, 200, 0, 1e-10).unwrap();
    assert_eq!(base.independent.len(), 19, "{:#?}", base.names);
    let friction_cols: Vec<usize> = (33..36).collect();
    assert_eq!(base.independent[16..], friction_cols[..]);
    // Arm3's own regressor: rank 9, with the null vector n above
    let mut rng = Rng::new(12);
    let mut null = nalgebra::SVector::<f64, 10>::zeros();
    null[0] = -1.0;
    null[1] = 1.0;
    null[3] = 1.0;
    null[8] = -1.0;
    let mut y_arm = DMatrix::zeros(3 * 60, 10);
    for k in 0..60 {
        let s = random_state(&mut rng, 3);
        let v3 = |x: &[f64]| Vector3::from_column_slice(x);
        let yd = dynamics_regressor(&v3(&s.q), &v3(&s.qd), &v3(&s.v), &v3(&s.a), 9.81);
        assert!((yd * null).amax() < 1e-13 * yd.amax());
        y_arm.view_mut((3 * k, 0), (3, 10)).copy_from(&yd);
    }
    assert_eq!(svd_rank(&y_arm, 1e-10), 9);
    // the chain's regressor on Arm3's family (the paper's link lengths; random masses,
    // centres of mass, inertias and armature): 8 dimensions
    let y = stacked(&chain, &mut rng, 60);
    let family: Vec<DVector<f64>> = (0..40)
        .map(|_| {
            let mut arm = random_arm3(&mut rng);
            arm.link_lengths = Arm3::paper().link_lengths;
            dv(&paper_arm_from(&arm).0.parameters())
        })
        .collect();
    let theta = DMatrix::from_columns(&family);
    assert_eq!(svd_rank(&theta, 1e-10), 12); // the family itself is 12-dimensional
    assert_eq!(svd_rank(&(&y * &theta), 1e-10), 8);
}

#[test]
fn base_parameter_names_are_readable() {
    let (chain, _) = paper_arm();
    let base = BaseParameters::new(&chain, 200, 0, 1e-10).unwrap();
    assert!(
        base.names
            .contains(&"joint2.mc_x + 0.5 joint3.m".to_string()),
        "{:#?}",
        base.names
    );
    assert!(base.names.contains(&"joint3.armature".to_string()));
    for s in &base.names {
        // at most 3 mixed-in terms, then "+ ..."
        assert!(
            s.matches(" + ").count() + s.matches(" - ").count() <= 4,
            "{s}"
        );
    }
    // bad arguments
    assert!(matches!(
        BaseParameters::new(&chain, 2, 0, 1e-10),
        Err(Error::Config { field, .. }) if field == "samples"
    ));
    assert!(matches!(
        BaseParameters::new(&chain, 200, 0, 0.0),
        Err(Error::Config { field, .. }) if field == "tol"
    ));
}

fn rz(t: f64) -> Isometry3<f64> {
    Isometry3::rotation(Vector3::z() * t)
}
fn rx(t: f64) -> Isometry3<f64> {
    Isometry3::rotation(Vector3::x() * t)
}
fn tr(x: f64, z: f64) -> Isometry3<f64> {
    Isometry3::translation(x, 0.0, z)
}

fn pose(kin: &Kinematics, i: usize) -> Isometry3<f64> {
    let r = Rotation3::from_matrix_unchecked(kin.rot[i]);
    Isometry3::from_parts(
        Translation3::from(kin.pos[i]),
        UnitQuaternion::from_rotation_matrix(&r),
    )
}

#[test]
fn standard_and_modified_dh_of_the_same_arm_agree() {
    let mut rng = Rng::new(13);
    for trial in 0..4 {
        let n = 5;
        let rows: Vec<[f64; 4]> = if trial == 0 {
            // the PUMA 560's first five rows
            vec![
                [0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2],
                [0.0, 0.0, 0.4318, 0.0],
                [0.0, 0.15005, 0.0203, -std::f64::consts::FRAC_PI_2],
                [0.0, 0.4318, 0.0, std::f64::consts::FRAC_PI_2],
                [0.0, 0.0, 0.0, -std::f64::consts::FRAC_PI_2],
            ]
        } else {
            (0..n)
                .map(|_| {
                    [
                        rng.range(-3.0, 3.0),
                        rng.range(-0.5, 0.5),
                        rng.range(-0.5, 0.5),
                        rng.range(-3.0, 3.0),
                    ]
                })
                .collect()
        };
        let inertials: Vec<Inertial> = (0..n).map(|_| random_inertial(&mut rng)).collect();
        let armature: Vec<f64> = (0..n).map(|_| rng.range(0.0, 1.0)).collect();
        let friction: Vec<f64> = (0..n).map(|_| rng.range(0.0, 1.0)).collect();
        let gravity = Vector3::new(0.0, 0.0, -9.81);
        let (std_chain, std_flange) =
            SerialChain::from_dh(&rows, false, &inertials, &armature, &friction, gravity).unwrap();
        // modified rows (theta_i, d_i, a_{i-1}, alpha_{i-1}); inertials in the modified frames
        // (standard frame i = modified frame i * Tx(a_i) Rx(alpha_i))
        let mod_rows: Vec<[f64; 4]> = (0..n)
            .map(|i| {
                let (ap, alp) = if i == 0 {
                    (0.0, 0.0)
                } else {
                    (rows[i - 1][2], rows[i - 1][3])
                };
                [rows[i][0], rows[i][1], ap, alp]
            })
            .collect();
        let tail = |i: usize| tr(rows[i][2], 0.0) * rx(rows[i][3]);
        let mod_inertials: Vec<Inertial> = (0..n)
            .map(|i| inertials[i].transformed(&tail(i).inverse()))
            .collect();
        let (mod_chain, mod_flange) = SerialChain::from_dh(
            &mod_rows,
            true,
            &mod_inertials,
            &armature,
            &friction,
            gravity,
        )
        .unwrap();
        assert_eq!(mod_flange, Isometry3::identity());
        std_chain.validate("std").unwrap();
        mod_chain.validate("mod").unwrap();
        let (mut ks, mut km) = (Kinematics::new(&std_chain), Kinematics::new(&mod_chain));
        let (mut ds, mut dm) = (Dynamics::new(&std_chain), Dynamics::new(&mod_chain));
        for _ in 0..20 {
            let s = random_state(&mut rng, n);
            ks.update(&s.q);
            km.update(&s.q);
            // every DH frame: standard link i * Tz(d_i) Tx(a_i) Rx(alpha_i) = modified link i * tail
            for i in 0..n {
                let a = pose(&ks, i) * tr(0.0, rows[i][1]) * tail(i);
                let b = pose(&km, i) * tail(i);
                assert!(
                    (a.to_homogeneous() - b.to_homogeneous()).amax() < 1e-12,
                    "frame {i}"
                );
                // the DH frame by the textbook product
                let mut t = Isometry3::identity();
                for (k, r) in rows.iter().enumerate().take(i + 1) {
                    t = t * rz(r[0] + s.q[k]) * tr(0.0, r[1]) * tr(r[2], 0.0) * rx(r[3]);
                }
                assert!(
                    (a.to_homogeneous() - t.to_homogeneous()).amax() < 1e-12,
                    "frame {i}"
                );
            }
            let fl = pose(&ks, n - 1) * std_flange;
            let fl_m = pose(&km, n - 1) * mod_flange * tail(n - 1);
            assert!((fl.to_homogeneous() - fl_m.to_homogeneous()).amax() < 1e-12);
            let m1 = ds.mass_matrix(&std_chain, &s.q).clone();
            let m2 = dm.mass_matrix(&mod_chain, &s.q).clone();
            assert!(rel_err_mat(&m1, &m2) < 1e-12, "M");
            let g1 = ds.gravity(&std_chain, &s.q).clone();
            let g2 = dm.gravity(&mod_chain, &s.q).clone();
            assert!((g1 - &g2).amax() < 1e-12 * g2.amax().max(1.0), "g");
            let t1 = ds.slotine_li(&std_chain, &s.q, &s.qd, &s.v, &s.a).clone();
            let t2 = dm.slotine_li(&mod_chain, &s.q, &s.qd, &s.v, &s.a).clone();
            assert!(rel_err_vec(&t1, &t2) < 1e-12, "slotine_li");
        }
    }
}

#[test]
fn from_dh_rejects_malformed_tables() {
    let row = [0.0, 0.1, 0.2, 0.3];
    let inertial = Inertial::from_com(1.0, Vector3::zeros(), Matrix3::identity() * 0.01);
    let g = Vector3::new(0.0, 0.0, -9.81);
    let field = |r: avservo::Result<(SerialChain, Isometry3<f64>)>| match r {
        Err(Error::Config { field, .. }) => field,
        other => panic!("expected a config error, got {other:?}"),
    };
    assert_eq!(
        field(SerialChain::from_dh(&[], false, &[], &[], &[], g)),
        "dh"
    );
    assert_eq!(
        field(SerialChain::from_dh(
            &[row, row],
            false,
            &[inertial],
            &[0.0; 2],
            &[0.0; 2],
            g
        )),
        "dh.inertials"
    );
    assert_eq!(
        field(SerialChain::from_dh(
            &[row],
            true,
            &[inertial],
            &[0.0; 2],
            &[0.0],
            g
        )),
        "dh.armature"
    );
    assert_eq!(
        field(SerialChain::from_dh(
            &[row],
            true,
            &[inertial],
            &[0.0],
            &[],
            g
        )),
        "dh.friction"
    );
    let bad = [0.0, f64::NAN, 0.2, 0.3];
    assert_eq!(
        field(SerialChain::from_dh(
            &[row, bad],
            false,
            &[inertial; 2],
            &[0.0; 2],
            &[0.0; 2],
            g
        )),
        "dh.rows[1]"
    );
    // a well-formed table builds and validates
    let (chain, _) =
        SerialChain::from_dh(&[row, row], false, &[inertial; 2], &[0.0; 2], &[0.0; 2], g).unwrap();
    chain.validate("robot").unwrap();
}

#[test]
fn presets_are_valid_and_as_published() {
    for (name, (chain, _)) in [
        ("puma560", puma560()),
        ("ur5", ur5()),
        ("paper_arm", paper_arm()),
    ] {
        chain.validate(name).unwrap();
        assert_eq!(chain.parameters().len(), chain.n_params());
        assert_eq!(chain.parameter_names().len(), chain.n_params());
    }
    let (p, fl) = puma560();
    assert_eq!(p.dof(), 6);
    assert_eq!(p.joints[0].name, "joint1");
    assert_eq!(fl, Isometry3::identity()); // the last DH row is the identity transform
    let masses: Vec<f64> = p.links.iter().map(|l| l.mass()).collect();
    assert_eq!(masses, vec![0.0, 17.4, 4.8, 0.82, 0.34, 0.09]);
    assert!((p.joints[0].armature - 200e-6 * 62.6111f64.powi(2)).abs() < 1e-15);
    assert!((p.joints[1].lower + 45f64.to_radians()).abs() < 1e-15);
    // PUMA at q = 0: the flange of the standard DH model at x = a2 - ..., the textbook pose
    let mut kin = Kinematics::new(&p);
    kin.update(&[0.0; 6]);
    let tip = kin.point(5, &fl.translation.vector);
    assert!(
        (tip - Vector3::new(0.4521, -0.15005, 0.4318)).amax() < 1e-12,
        "{tip}"
    );
    let (u, fl) = ur5();
    let names: Vec<&str> = u.joints.iter().map(|j| j.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "shoulder_pan",
            "shoulder_lift",
            "elbow",
            "wrist_1",
            "wrist_2",
            "wrist_3"
        ]
    );
    let masses: Vec<f64> = u.links.iter().map(|l| l.mass()).collect();
    assert_eq!(masses, vec![3.7, 8.393, 2.33, 1.219, 1.219, 0.1879]);
    let mut kin = Kinematics::new(&u);
    kin.update(&[0.0; 6]);
    let tip = kin.point(5, &fl.translation.vector);
    // UR5 at zero: x = a2 + a3, y = -(d4 + d6), z = d1 - d5
    assert!(
        (tip - Vector3::new(-0.81725, -0.19145, -0.005491)).amax() < 1e-12,
        "{tip}"
    );
}

/// A workspace used with one chain and then with another whose joint origins rotate or whose
/// axes point differently (the cached per-joint rotation constants must be refreshed) gives,
/// bit for bit, what a fresh workspace gives.
#[test]
fn a_workspace_reused_with_another_joint_geometry_equals_a_fresh_one() {
    let (chain, _) = ur5();
    let mut turned = chain.clone();
    turned.joints[3].origin.rotation =
        UnitQuaternion::from_euler_angles(0.1, 0.0, 0.0) * turned.joints[3].origin.rotation;
    let mut tilted = chain.clone();
    tilted.joints[5].axis = Vector3::new(0.0, 0.6, 0.8);
    let mut rng = Rng::new(31);
    let s = random_state(&mut rng, 6);
    let u: Vec<f64> = (0..6).map(|_| rng.range(-20.0, 20.0)).collect();
    let theta: Vec<f64> = (0..72).map(|_| rng.range(-1.0, 1.0)).collect();
    let mut reused = Dynamics::new(&chain);
    for c in [&chain, &turned, &chain, &tilted, &chain, &tilted] {
        let mut fresh = Dynamics::new(c);
        assert_eq!(
            reused.forward_dynamics(c, &s.q, &s.qd, &u).unwrap(),
            fresh.forward_dynamics(c, &s.q, &s.qd, &u).unwrap()
        );
        let (a, b) = reused.regressor_mul_and_tr_mul(c, &s.q, &s.qd, &s.v, &s.a, &theta, &u);
        let (a, b) = (a.clone(), b.clone());
        let (fa, fb) = fresh.regressor_mul_and_tr_mul(c, &s.q, &s.qd, &s.v, &s.a, &theta, &u);
        assert_eq!((&a, &b), (fa, fb));
    }
}

/// Where the arm stands in the base frame (a URDF that puts the robot's placement into the
/// first joint's origin) does not cost the articulated-body algorithm accuracy: it works in
/// body frames, about each link's origin.
#[test]
fn forward_dynamics_is_as_accurate_with_the_base_far_away() {
    let mut rng = Rng::new(3);
    for (name, chain) in [("ur5", ur5().0), ("puma560", puma560().0)] {
        for d in [0.0, 10.0, 1000.0] {
            let mut c = chain.clone();
            c.joints[0].origin.translation.vector += Vector3::new(d, 0.3 * d, 0.5 * d);
            let worst = worst_aba_vs_crba(&mut rng, &c);
            assert!(
                worst < 1e-13,
                "{name}, base moved {d} m: ABA vs CRBA qdd relative error {worst:.2e}"
            );
        }
    }
}

/// The base parameters do not hang on the last bits of the arithmetic: columns equal in exact
/// arithmetic (the UR5's parallel shoulder, elbow and wrist axes, the PUMA's grouped masses)
/// are taken in their order, so a joint origin moved by one ulp, which moves every sampled
/// regressor by round-off, keeps the same independent columns and the same names.
#[test]
fn base_parameters_are_the_same_for_a_chain_one_ulp_away() {
    for (name, (chain, _)) in [("ur5", ur5()), ("puma560", puma560())] {
        let base = BaseParameters::new(&chain, 200, 0, 1e-10).unwrap();
        for j in 0..chain.dof() {
            for c in 0..3 {
                let mut moved = chain.clone();
                let v = &mut moved.joints[j].origin.translation.vector[c];
                if *v == 0.0 {
                    continue;
                }
                *v = f64::from_bits(v.to_bits() + 1);
                let b = BaseParameters::new(&moved, 200, 0, 1e-10).unwrap();
                assert_eq!(
                    b.independent, base.independent,
                    "{name}: joint {j} axis {c}"
                );
                assert_eq!(b.names, base.names, "{name}: joint {j} axis {c}");
            }
        }
    }
}
