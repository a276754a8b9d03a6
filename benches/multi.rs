//! Criterion benchmarks of the Section IV loop on a generic chain: the controller evaluation
//! (36)–(43) and one 1 ms RK4 step of the closed loop for the 6-joint, 3-point preset
//! `ur5-triangle`, and their parts (camera regressors and Jhat, each alone and together; plant
//! forward dynamics); the evaluation of `puma560-two-points` also with its null-space speed
//! limited (`ChainScenario::max_null_speed`: one more evaluation of (36) for N psi). The parts
//! run at one fixed state, so the joint sines the workspaces remember are reused there; the
//! step changes q at every stage and computes them.

use std::hint::black_box;

use avservo::control::multi::MultiMeasurement;
use avservo::loops::multisim::MultiSim;
use avservo::models::camera::vision::VisionEval;
use avservo::runs::chain_scenario::preset;
use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::DVector;

/// The preset's run and its state after `n` steps (a representative mid-run state), with the
/// null-space speed limited to `max_null_speed` (rad/s) if given.
fn mid_run(name: &str, n: usize, max_null_speed: Option<f64>) -> (MultiSim, f64, DVector<f64>) {
    let (sim, _) = preset(name)
        .and_then(|mut s| {
            s.max_null_speed = max_null_speed;
            s.build(None)
        })
        .expect("a valid preset");
    let mut ws = sim.work();
    let mut x = sim.x0.clone();
    for k in 0..n {
        let t = k as f64 * sim.dt;
        sim.derivative(t, &x, &mut ws, 0).expect("no divergence");
        sim.advance(t, &mut x, &mut ws).expect("no divergence");
    }
    (sim, n as f64 * 1e-3, x)
}

fn bench(c: &mut Criterion) {
    {
        // the null-space speed limit's cost: the evaluation with the limit binding
        let (sim, t, x) = mid_run("puma560-two-points", 1000, Some(1e-3));
        let l = sim.layout;
        let xs = x.as_slice();
        let (q, qd) = (&xs[0..l.n], &xs[l.n..2 * l.n]);
        let mut pw = sim.plant.workspace();
        sim.plant.observe(q, qd, &mut pw);
        let meas = MultiMeasurement {
            t,
            q,
            qd,
            x: pw.x.as_slice(),
            xdot: pw.xdot.as_slice(),
        };
        let est = l.estimates(xs);
        let mut cw = sim.tracker.workspace();
        c.bench_function(
            "puma560-two-points: MultiTracker::evaluate, null-space speed limited",
            |b| {
                b.iter(|| {
                    sim.tracker
                        .evaluate(black_box(&meas), black_box(&est), &mut cw)
                })
            },
        );
    }
    for name in ["ur5-triangle", "puma560-two-points"] {
        let (sim, t, x) = mid_run(name, 1000, None);
        let mut ws = sim.work();
        let l = sim.layout;
        let xs = x.as_slice();
        let (q, qd) = (&xs[0..l.n], &xs[l.n..2 * l.n]);
        let mut pw = sim.plant.workspace();
        sim.plant.observe(q, qd, &mut pw);
        let (xi, xdi) = (pw.x.clone(), pw.xdot.clone());
        let meas = MultiMeasurement {
            t,
            q,
            qd,
            x: xi.as_slice(),
            xdot: xdi.as_slice(),
        };
        let est = l.estimates(xs);
        let mut cw = sim.tracker.workspace();
        c.bench_function(&format!("{name}: MultiTracker::evaluate"), |b| {
            b.iter(|| {
                sim.tracker
                    .evaluate(black_box(&meas), black_box(&est), &mut cw)
            })
        });
        let vis = &sim.tracker.camera;
        let mut kin = avservo::models::robot::chain::Kinematics::new(sim.tracker.chain());
        kin.update(q);
        let mut ev = vis.workspace();
        let regressors = |ev: &mut VisionEval| {
            vis.regressors(&kin, qd, xi.as_slice(), est.theta_z, ev);
            ev.y_k[(0, 0)]
        };
        let jacobians = |ev: &mut VisionEval| {
            vis.jacobians(
                &kin,
                xi.as_slice(),
                xdi.as_slice(),
                est.theta_k,
                est.theta_z,
                &xs[l.tk()],
                ev,
            );
            ev.jhat[(0, 0)]
        };
        c.bench_function(
            &format!("{name}: camera regressors + Jhat, Jhat_dot"),
            |b| b.iter(|| black_box(regressors(&mut ev) + jacobians(&mut ev))),
        );
        c.bench_function(&format!("{name}: camera regressors only"), |b| {
            b.iter(|| black_box(regressors(&mut ev)))
        });
        c.bench_function(&format!("{name}: Jhat, Jhat_dot only"), |b| {
            b.iter(|| black_box(jacobians(&mut ev)))
        });
        let u = cw.u().to_vec();
        let mut dynw = avservo::models::robot::chain::dynamics::Dynamics::new(&sim.plant.chain);
        c.bench_function(&format!("{name}: plant forward dynamics"), |b| {
            b.iter(|| {
                black_box(
                    dynw.forward_dynamics(&sim.plant.chain, q, qd, u.as_slice())
                        .map(|v| v[0]),
                )
            })
        });
        // (the state is reset by a copy into a preallocated vector, so the loop times the step
        // and no heap allocation)
        let mut y = x.clone();
        c.bench_function(&format!("{name}: MultiSim step (1 ms RK4)"), |b| {
            b.iter(|| {
                y.as_mut_slice().copy_from_slice(x.as_slice());
                sim.derivative(t, &y, &mut ws, 0).expect("ok");
                sim.advance(t, &mut y, &mut ws).expect("ok");
                black_box(y[0])
            })
        });
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
