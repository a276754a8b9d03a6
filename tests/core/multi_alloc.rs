//! The Section IV hot path allocates nothing: `MultiSim::derivative` + `MultiSim::advance` (one
//! RK4 step: four controller evaluations, the camera regressors, Y_d and the plant's forward
//! dynamics) and `MultiTracker::evaluate`, for every preset and built-in null-space objective,
//! with and without the null-space speed limit, counted by a global allocator.

use std::hint::black_box;

use crate::common::alloc::allocations_in;

use avservo::control::multi::{MultiMeasurement, Redundancy};
use avservo::runs::chain_scenario::{preset, PRESETS};

#[test]
fn rk4_steps_and_evaluations_allocate_nothing() {
    let mut cases: Vec<_> = PRESETS.iter().map(|n| preset(n).unwrap()).collect();
    let mut manip = preset("puma560-two-points").unwrap();
    manip.redundancy = Redundancy::Manipulability {
        gain: 10.0,
        link: 5,
        offset: manip.points[0].offset,
    };
    let mut limited = manip.clone();
    limited.max_null_speed = Some(0.01);
    cases.push(manip);
    cases.push(limited);
    for sc in cases {
        let (sim, _) = sc.build(None).unwrap();
        let mut ws = sim.work();
        let mut x = sim.x0.clone();
        for k in 0..5 {
            let t = k as f64 * sim.dt;
            sim.derivative(t, &x, &mut ws, 0).unwrap();
            sim.advance(t, &mut x, &mut ws).unwrap();
        }
        let (n, ok) = allocations_in(|| {
            let mut ok = true;
            for k in 5..105 {
                let t = k as f64 * sim.dt;
                ok &= black_box(sim.derivative(t, &x, &mut ws, 0)).is_ok();
                ok &= black_box(sim.advance(t, &mut x, &mut ws)).is_ok();
            }
            ok
        });
        assert!(ok, "{}: the run failed", sc.name);
        assert_eq!(n, 0, "{}: 100 RK4 steps allocated {n} times", sc.name);
        // the controller alone, at the current state
        let l = sim.layout;
        let xs = x.as_slice();
        let mut pw = sim.plant.workspace();
        sim.plant.observe(&xs[0..l.n], &xs[l.n..2 * l.n], &mut pw);
        let mut cw = sim.tracker.workspace();
        let (n, r) = allocations_in(|| {
            let meas = MultiMeasurement {
                t: 0.2,
                q: &xs[0..l.n],
                qd: &xs[l.n..2 * l.n],
                x: pw.x.as_slice(),
                xdot: pw.xdot.as_slice(),
            };
            let est = l.estimates(xs);
            black_box(sim.tracker.evaluate(&meas, &est, &mut cw))
        });
        assert!(r.is_ok());
        assert_eq!(
            n, 0,
            "{}: MultiTracker::evaluate allocated {n} times",
            sc.name
        );
    }
}
