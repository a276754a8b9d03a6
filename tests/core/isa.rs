//! The hot loop's two instruction-set copies and its shared intermediate results never change
//! a bit of the result:
//! - every preset (and a manipulability objective, which evaluates psi) runs to the same bits
//!   on the portable baseline and on x86-64-v3 (when this CPU has it);
//! - the controller's evaluation inside the closed loop (which takes over the plant's poses
//!   and sines) equals a stand-alone evaluation in a fresh workspace;
//! - the plant's image velocity (from one link twist per link) is the derivative of its image
//!   point along qd.

use avservo::algebra::isa::Isa;
use avservo::control::multi::{MultiMeasurement, Redundancy};
use avservo::loops::multisim::MultiSim;
use avservo::runs::chain_scenario::{preset, PRESETS};

fn cases() -> Vec<(String, MultiSim)> {
    let mut scs: Vec<_> = PRESETS.iter().map(|n| preset(n).unwrap()).collect();
    let mut manip = preset("puma560-two-points").unwrap();
    manip.redundancy = Redundancy::Manipulability {
        gain: 10.0,
        link: 5,
        offset: manip.points[0].offset,
    };
    manip.name = "puma560-two-points+manipulability".into();
    scs.push(manip);
    scs.into_iter()
        .map(|sc| {
            let name = sc.name.clone();
            (name, sc.build(None).unwrap().0)
        })
        .collect()
}

fn run_bits(sim: &MultiSim, steps: usize) -> Vec<u64> {
    let mut ws = sim.work();
    let mut x = sim.x0.clone();
    let mut bits = Vec::new();
    for k in 0..steps {
        let t = k as f64 * sim.dt;
        sim.derivative(t, &x, &mut ws, 0).unwrap();
        sim.advance(t, &mut x, &mut ws).unwrap();
        bits.extend(x.iter().map(|v| v.to_bits()));
        bits.extend(ws.ctl.u().iter().map(|v| v.to_bits()));
    }
    bits
}

#[test]
fn both_instruction_sets_give_the_same_bits() {
    assert!(Isa::Baseline.supported());
    if !Isa::X86_64V3.supported() {
        eprintln!("this CPU has no x86-64-v3: only the baseline copy is exercised");
    }
    for (name, mut sim) in cases() {
        sim.set_isa(Isa::Baseline).unwrap();
        assert_eq!(sim.isa(), Isa::Baseline);
        let base = run_bits(&sim, 300);
        if Isa::X86_64V3.supported() {
            sim.set_isa(Isa::X86_64V3).unwrap();
            assert_eq!(sim.isa(), Isa::X86_64V3);
            let v3 = run_bits(&sim, 300);
            assert!(
                base == v3,
                "{name}: the x86-64-v3 copy differs from the baseline"
            );
        } else {
            let err = sim.set_isa(Isa::X86_64V3).unwrap_err().to_string();
            assert!(err.contains("isa"), "{err}");
        }
    }
}

#[test]
fn shared_poses_and_sines_never_change_the_controller() {
    for (name, sim) in cases() {
        let l = sim.layout;
        let mut ws = sim.work();
        let mut x = sim.x0.clone();
        for k in 0..200 {
            let t = k as f64 * sim.dt;
            sim.derivative(t, &x, &mut ws, 0).unwrap();
            if k % 40 == 39 {
                // ws.ctl now holds the evaluation at (t, x), made with the plant's poses
                let xs = x.as_slice();
                let (q, qd) = (&xs[0..l.n], &xs[l.n..2 * l.n]);
                let mut pw = sim.plant.workspace();
                sim.plant.observe(q, qd, &mut pw);
                let mut cw = sim.tracker.workspace();
                let meas = MultiMeasurement {
                    t,
                    q,
                    qd,
                    x: pw.x.as_slice(),
                    xdot: pw.xdot.as_slice(),
                };
                let est = l.estimates(xs);
                sim.tracker.evaluate(&meas, &est, &mut cw).unwrap();
                for (what, a, b) in [
                    ("u", ws.ctl.u(), cw.u()),
                    ("rate_d", ws.ctl.rate_d(), cw.rate_d()),
                    ("rate_k", ws.ctl.rate_k(), cw.rate_k()),
                    ("rate_z", ws.ctl.rate_z(), cw.rate_z()),
                    ("s", ws.ctl.s(), cw.s()),
                ] {
                    let same = a
                        .iter()
                        .zip(b.iter())
                        .all(|(p, q)| p.to_bits() == q.to_bits());
                    assert!(
                        same,
                        "{name}, step {k}: {what} differs from a fresh evaluation"
                    );
                }
            }
            sim.advance(t, &mut x, &mut ws).unwrap();
        }
    }
}

#[test]
fn image_velocity_is_the_derivative_of_the_image_point() {
    for (name, sim) in cases() {
        let n = sim.layout.n;
        let q: Vec<f64> = sim.x0.as_slice()[0..n].to_vec();
        let qd: Vec<f64> = (0..n).map(|j| 0.3 - 0.11 * j as f64).collect();
        let mut pw = sim.plant.workspace();
        sim.plant.observe(&q, &qd, &mut pw);
        let xdot = pw.xdot.clone();
        let h = 1e-6;
        let at = |sign: f64, pw: &mut avservo::plants::chain::PlantWorkspace| {
            let qs: Vec<f64> = q.iter().zip(&qd).map(|(a, b)| a + sign * h * b).collect();
            sim.plant.observe(&qs, &qd, pw);
            pw.x.clone()
        };
        let xp = at(1.0, &mut pw);
        let xm = at(-1.0, &mut pw);
        for k in 0..xdot.len() {
            let fd = (xp[k] - xm[k]) / (2.0 * h);
            let tol = 1e-6 * (1.0 + xdot[k].abs());
            assert!(
                (fd - xdot[k]).abs() < tol,
                "{name}: xdot[{k}] = {} but the difference quotient is {fd}",
                xdot[k]
            );
        }
    }
}
