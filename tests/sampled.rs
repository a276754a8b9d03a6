//! The sampled-data loop: convergence to the continuous-time loop as the period shrinks (and
//! its order), seeded noise reproducing bit for bit, actuator limits respected at every update,
//! the camera's latency and hold, encoder quantisation.

use avservo::plant::Plant;
use avservo::sampled::{Adaptation, AdaptiveSampled, SampledSim, Sampling};
use avservo::sensors::{
    Actuators, CameraModel, CameraState, DifferenceFilter, EncoderModel, Encoders, RealCamera, Rng,
};
use avservo::Scenario;
use nalgebra::{Vector2, Vector3};

fn plant(sc: &Scenario) -> Plant {
    Plant {
        robot: sc.robot.clone(),
        camera: sc.camera.clone(),
    }
}

fn ideal(rate: f64, substeps: usize) -> Sampling {
    Sampling {
        period: 1.0 / rate,
        substeps,
        camera: CameraModel::Ideal,
        encoders: EncoderModel::Ideal,
        actuators: Actuators::unlimited(),
        seed: 0,
    }
}

fn run(sc: &Scenario, s: Sampling, duration: f64) -> avservo::sampled::SampledOutcome {
    let sim = SampledSim::new(plant(sc), s, sc.q0, sc.qd0, duration, None).unwrap();
    let mut ctl = AdaptiveSampled {
        state: sc.tracker_state().unwrap(),
        adaptation: Adaptation::ALL,
    };
    sim.run(&mut ctl)
}

fn q_at(rec: &avservo::sampled::SampledRecord, t: f64) -> Vector3<f64> {
    let k = rec
        .t
        .iter()
        .position(|&x| (x - t).abs() < 1e-9)
        .expect("time on the grid");
    Vector3::from_column_slice(&rec.q[3 * k..3 * k + 3])
}

#[test]
fn sampled_loop_converges_to_the_continuous_loop_at_first_order() {
    let sc = Scenario::paper();
    let t_end = 0.5;
    // continuous-time reference with a fine RK4 step
    let mut fine = sc.clone();
    fine.dt = 6.25e-5;
    fine.duration = t_end;
    let reference = fine.simulation().unwrap().run();
    assert!(reference.divergence.is_none());
    let n = reference.record.rows - 1;
    let q_ref = Vector3::from_column_slice(&reference.record.q[3 * n..3 * n + 3]);
    let mut errs = vec![];
    for rate in [4000.0, 8000.0, 16000.0] {
        // the plant step stays the reference's, so only the hold and the Euler update differ
        let sub = (16000.0f64 / rate) as usize;
        let out = run(&sc, ideal(rate, sub), t_end);
        assert!(out.divergence.is_none(), "{rate} Hz: {:?}", out.divergence);
        errs.push((q_at(&out.record, t_end) - q_ref).norm());
    }
    let orders: Vec<f64> = errs.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
    eprintln!("sampled vs continuous at t = {t_end} s: errors {errs:?}, orders {orders:?}");
    assert!(errs[0] > errs[1] && errs[1] > errs[2], "{errs:?}");
    for o in orders {
        assert!(
            (0.8..1.3).contains(&o),
            "order {o} (zero-order hold and Euler adaptation are first order)"
        );
    }
}

fn realistic(seed: u64) -> Sampling {
    Sampling {
        period: 1e-3,
        substeps: 2,
        camera: CameraModel::Real(RealCamera {
            rate_hz: 250.0,
            latency: 4e-3,
            noise_px: 0.3,
            quantization_px: 0.5,
            velocity: DifferenceFilter { cutoff_hz: 20.0 },
        }),
        encoders: EncoderModel::Real(Encoders {
            resolution: 1e-4,
            velocity: DifferenceFilter { cutoff_hz: 200.0 },
        }),
        actuators: Actuators {
            max_torque: Vector3::new(900.0, 900.0, 400.0),
            max_rate: Vector3::repeat(2e5),
        },
        seed,
    }
}

#[test]
fn seeded_noise_reproduces_bit_for_bit_and_seeds_differ() {
    let sc = Scenario::paper();
    let a = run(&sc, realistic(7), 0.3);
    let b = run(&sc, realistic(7), 0.3);
    let c = run(&sc, realistic(8), 0.3);
    // bitwise (NaN entries, e.g. the Lyapunov column without a truth, compare equal as bits)
    let bits = |r: &avservo::sampled::SampledRecord| {
        [
            &r.q,
            &r.qd,
            &r.x_meas,
            &r.xdot_meas,
            &r.q_meas,
            &r.qd_meas,
            &r.u,
            &r.theta_k,
            &r.lyapunov,
        ]
        .iter()
        .flat_map(|v| v.iter().map(|x| x.to_bits()))
        .collect::<Vec<_>>()
    };
    assert_eq!(a.divergence, b.divergence);
    assert_eq!(bits(&a.record), bits(&b.record));
    assert_ne!(bits(&a.record), bits(&c.record));
}

#[test]
fn actuator_limits_hold_at_every_update() {
    let sc = Scenario::paper();
    let s = realistic(3);
    let (umax, rmax, period) = (s.actuators.max_torque, s.actuators.max_rate, s.period);
    let out = run(&sc, s, 0.3);
    let r = &out.record;
    assert!(r.rows > 10);
    let mut clipped = [0usize; 3];
    for k in 0..r.rows {
        for i in 0..3 {
            let u = r.u[3 * k + i];
            assert!(u.abs() <= umax[i] + 1e-9, "joint {i} at row {k}: {u}");
            if k > 0 {
                let du = (u - r.u[3 * (k - 1) + i]).abs();
                assert!(
                    du <= rmax[i] * period * (1.0 + 1e-12) + 1e-9,
                    "rate at row {k}: {du}"
                );
            }
            if u != r.u_cmd[3 * k + i] {
                clipped[i] += 1;
            }
        }
    }
    assert_eq!(
        clipped, r.saturated,
        "the saturation counts are the clipped updates"
    );
    assert!(
        r.saturated.iter().any(|&c| c > 0),
        "the paper's 7.8e3 N m peak must saturate"
    );
}

#[test]
fn camera_delivers_frames_late_and_holds_them() {
    let model = RealCamera {
        rate_hz: 100.0,
        latency: 0.02,
        noise_px: 0.0,
        quantization_px: 0.0,
        velocity: DifferenceFilter {
            cutoff_hz: f64::INFINITY,
        },
    };
    let mut cam = CameraState::new(model).unwrap();
    let mut rng = Rng::new(1);
    let x0 = Vector2::new(10.0, 20.0);
    cam.prime(&x0, &mut rng);
    assert_eq!(cam.reading(), Some((x0, Vector2::zeros())));
    // the image moves at 100 px/s along u from t = 0
    let mut t = 0.0;
    while t < 0.2 {
        while cam.next_exposure() <= t + 1e-12 {
            let te = cam.next_exposure();
            cam.expose(&(x0 + Vector2::new(100.0 * te, 0.0)), &mut rng);
        }
        cam.deliver(t);
        let (x, v) = cam.reading().unwrap();
        // held frame: exposed at the last frame time <= t - latency
        let te = ((t - 0.02 + 1e-12) * 100.0).floor().max(-1.0) / 100.0;
        let expected = x0[0] + 100.0 * te.max(0.0);
        assert!(
            (x[0] - expected).abs() < 1e-9,
            "t = {t}: {} vs {expected}",
            x[0]
        );
        if te >= 0.01 {
            assert!(
                (v[0] - 100.0).abs() < 1e-6,
                "velocity from frame differences at t = {t}: {}",
                v[0]
            );
        }
        t += 1e-3;
    }
}

#[test]
fn gaussian_draws_have_the_right_moments() {
    let mut rng = Rng::new(42);
    let n = 200_000;
    let (mut s, mut s2) = (0.0, 0.0);
    for _ in 0..n {
        let x = rng.normal();
        s += x;
        s2 += x * x;
    }
    let mean = s / n as f64;
    let var = s2 / n as f64 - mean * mean;
    assert!(mean.abs() < 0.01, "{mean}");
    assert!((var - 1.0).abs() < 0.01, "{var}");
}

#[test]
fn encoders_quantise_and_estimate_velocity() {
    let mut e = avservo::sensors::EncoderState::new(Encoders {
        resolution: 0.01,
        velocity: DifferenceFilter {
            cutoff_hz: f64::INFINITY,
        },
    })
    .unwrap();
    let (q, _) = e.read(&Vector3::new(0.1234, -0.5678, 0.0049), 1e-3);
    assert!((q - Vector3::new(0.12, -0.57, 0.0)).norm() < 1e-12);
    let (_, v) = e.read(&Vector3::new(0.1334, -0.5678, 0.0049), 1e-3);
    assert!((v[0] - 10.0).abs() < 1e-9 && v[1].abs() < 1e-12);
}

#[test]
fn bad_sampling_settings_are_config_errors() {
    let sc = Scenario::paper();
    let mut s = ideal(1000.0, 0);
    let field = |s: Sampling| match SampledSim::new(plant(&sc), s, sc.q0, sc.qd0, 1.0, None) {
        Err(avservo::Error::Config { field, .. }) => field,
        other => panic!("expected a config error, got {other:?}"),
    };
    assert_eq!(field(s.clone()), "sampling.substeps");
    s.substeps = 1;
    s.actuators.max_torque[1] = 0.0;
    assert_eq!(field(s.clone()), "actuators.max_torque");
    let mut s = realistic(0);
    if let CameraModel::Real(c) = &mut s.camera {
        c.rate_hz = -1.0;
    }
    assert_eq!(field(s), "sensors.camera.rate_hz");
}
