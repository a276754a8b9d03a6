//! The sampled-data loop: convergence to the continuous-time loop as the period shrinks (and
//! its order), seeded noise reproducing bit for bit, actuator limits respected at every update,
//! the camera's latency and hold, encoder quantisation.

use avservo::algebra::filter::DifferenceFilter;
use avservo::control::sampled::{Adaptation, AdaptiveSampled};
use avservo::loops::sampled::{SampledSim, Sampling};
use avservo::loops::sensors::{
    Actuators, CameraModel, CameraState, EncoderModel, Encoders, RealCamera, Rng,
};
use avservo::plants::plant::Plant;
use avservo::Scenario;
use nalgebra::{Vector2, Vector3};

use crate::common::sampled::{chain_loop, ideal, Hold};

fn plant(sc: &Scenario) -> Plant {
    Plant {
        robot: sc.robot.clone(),
        camera: sc.camera.clone(),
    }
}

fn sim(sc: &Scenario, s: Sampling, duration: f64) -> avservo::Result<SampledSim<Plant>> {
    SampledSim::build(
        plant(sc),
        s,
        sc.q0.as_slice(),
        sc.qd0.as_slice(),
        duration,
        None,
    )
}

/// The paper's sampled simulation with V (26).
fn sim_with_v(sc: &Scenario, s: Sampling, duration: f64) -> SampledSim<Plant> {
    let lyap = avservo::loops::sim::paper_lyapunov(&sc.tracker().unwrap(), plant(sc).truth());
    SampledSim::build(
        plant(sc),
        s,
        sc.q0.as_slice(),
        sc.qd0.as_slice(),
        duration,
        Some(lyap),
    )
    .unwrap()
}

fn controller(
    sc: &Scenario,
) -> AdaptiveSampled<
    avservo::models::robot::arm3::Arm3Model,
    avservo::models::camera::paper::PaperCamera,
    avservo::control::tracker::PaperSizes,
> {
    let e = sc.estimate;
    AdaptiveSampled::build(
        sc.tracker().unwrap(),
        e.theta_d.as_slice(),
        e.theta_k.as_slice(),
        e.theta_z.as_slice(),
        Adaptation::ALL,
    )
    .unwrap()
}

fn run(sc: &Scenario, s: Sampling, duration: f64) -> avservo::loops::sampled::SampledOutcome {
    sim(sc, s, duration).unwrap().run(&mut controller(sc))
}

fn q_at(rec: &avservo::loops::sampled::SampledRecord, t: f64) -> Vector3<f64> {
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
            max_torque: vec![900.0, 900.0, 400.0],
            max_rate: vec![2e5],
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
    let bits = |r: &avservo::loops::sampled::SampledRecord| {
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
    let (umax, rmax, period) = (
        s.actuators.max_torque.clone(),
        s.actuators.max_rate[0],
        s.period,
    );
    let out = run(&sc, s, 0.3);
    let r = &out.record;
    assert!(r.rows > 10);
    let mut clipped = vec![0usize; 3];
    for k in 0..r.rows {
        for i in 0..3 {
            let u = r.u[3 * k + i];
            assert!(u.abs() <= umax[i] + 1e-9, "joint {i} at row {k}: {u}");
            if k > 0 {
                let du = (u - r.u[3 * (k - 1) + i]).abs();
                assert!(
                    du <= rmax * period * (1.0 + 1e-12) + 1e-9,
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
    let mut cam = CameraState::new(model, 1).unwrap();
    let mut rng = Rng::new(1);
    let x0 = Vector2::new(10.0, 20.0);
    cam.prime(x0.as_slice(), &mut rng);
    assert_eq!(cam.reading(), Some((x0.as_slice(), &[0.0, 0.0][..])));
    // the image moves at 100 px/s along u from t = 0
    let mut t = 0.0;
    while t < 0.2 {
        while cam.next_exposure() <= t + 1e-12 {
            let te = cam.next_exposure();
            cam.expose(
                te,
                (x0 + Vector2::new(100.0 * te, 0.0)).as_slice(),
                &mut rng,
            );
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
    let mut e = avservo::loops::sensors::EncoderState::new(
        Encoders {
            resolution: 0.01,
            velocity: DifferenceFilter {
                cutoff_hz: f64::INFINITY,
            },
        },
        3,
    )
    .unwrap();
    let (mut q, mut v) = ([0.0; 3], [0.0; 3]);
    e.read(&[0.1234, -0.5678, 0.0049], 1e-3, &mut q, &mut v);
    assert!((Vector3::from(q) - Vector3::new(0.12, -0.57, 0.0)).norm() < 1e-12);
    e.read(&[0.1334, -0.5678, 0.0049], 1e-3, &mut q, &mut v);
    assert!((v[0] - 10.0).abs() < 1e-9 && v[1].abs() < 1e-12);
}

#[test]
fn bad_sampling_settings_are_config_errors() {
    let sc = Scenario::paper();
    let mut s = ideal(1000.0, 0);
    let field = |s: Sampling| match sim(&sc, s, 1.0) {
        Err(avservo::Error::Config { field, .. }) => field,
        other => panic!("expected a config error, got {other:?}"),
    };
    assert_eq!(field(s.clone()), "sampling.substeps");
    s.substeps = 1;
    s.actuators.max_torque = vec![1.0, 0.0, 1.0];
    assert_eq!(field(s.clone()), "sampling.actuators.max_torque");
    s.actuators.max_torque = vec![1.0, 1.0];
    assert_eq!(field(s.clone()), "sampling.actuators.max_torque");
    s.actuators.max_torque = vec![1.0];
    let mut s = realistic(0);
    if let CameraModel::Real(c) = &mut s.camera {
        c.rate_hz = -1.0;
    }
    assert_eq!(field(s.clone()), "sampling.camera.rate_hz");
    // a camera faster than the plant's integration grid (1 kHz x 2 substeps here) cannot
    // place its frames on it
    if let CameraModel::Real(c) = &mut s.camera {
        c.rate_hz = 8000.0;
    }
    s.period = 1e-3;
    s.substeps = 2;
    assert_eq!(field(s.clone()), "sampling.camera.rate_hz");
    if let CameraModel::Real(c) = &mut s.camera {
        c.rate_hz = 1e12;
    }
    assert_eq!(field(s.clone()), "sampling.camera.rate_hz");
    // the grid rule at its edge: 1.5 kHz frames fit a 1 kHz x 2 substeps grid (2 kHz)
    if let CameraModel::Real(c) = &mut s.camera {
        c.rate_hz = 1500.0;
    }
    assert!(sim(&sc, s.clone(), 0.01).is_ok());
    // the control period: finite and > 0, reported as the rate the user gave
    for period in [0.0, -1e-3, f64::NAN, f64::INFINITY] {
        let bad = Sampling {
            period,
            ..ideal(1000.0, 2)
        };
        match sim(&sc, bad, 1.0) {
            Err(avservo::Error::Config { field, got, .. }) => {
                assert_eq!(field, "sampling.control_rate_hz");
                assert_eq!(got, (1.0 / period).to_string());
            }
            other => panic!("period {period}: expected a config error, got {other:?}"),
        }
    }
    // substeps: 1..=10000
    assert!(sim(&sc, ideal(1000.0, 10_000), 0.01).is_ok());
    assert_eq!(field(ideal(1000.0, 10_001)), "sampling.substeps");
    // a run of too many plant steps in all is refused before it starts
    let mut s = ideal(1000.0, 10_000);
    s.substeps = 10_000;
    assert!(matches!(
        sim(&sc, s, 999.0),
        Err(avservo::Error::Config { field, .. }) if field == "sampling.substeps"
    ));
}

/// A camera whose frame period is not a multiple of the integration step exposes its frames at
/// the grid points nearest their nominal times; the image velocity divides by the time between
/// the actual exposures, so a steady image motion is estimated exactly.
#[test]
fn camera_velocity_uses_the_actual_time_between_exposures() {
    let model = RealCamera {
        rate_hz: 300.0,
        latency: 0.0,
        noise_px: 0.0,
        quantization_px: 0.0,
        velocity: DifferenceFilter {
            cutoff_hz: f64::INFINITY,
        },
    };
    let h = 1.0 / 1000.0; // frames every 3.33 ms on a 1 ms grid: 3 or 4 steps apart
    let mut cam = CameraState::new(model, 2).unwrap();
    let mut rng = Rng::new(1);
    let x = |t: f64| [50.0 * t, 1.0, -20.0 * t, 2.0];
    cam.prime(&x(0.0), &mut rng);
    for k in 0..200 {
        let ts = k as f64 * h;
        while cam.next_exposure() <= ts + 0.5 * h {
            cam.expose(ts, &x(ts), &mut rng);
        }
        cam.deliver(ts);
        let (_, v) = cam.reading().unwrap();
        if ts > 0.01 {
            for (i, want) in [50.0, 0.0, -20.0, 0.0].into_iter().enumerate() {
                assert!((v[i] - want).abs() < 1e-9, "t = {ts}: v[{i}] = {}", v[i]);
            }
        }
    }
}

/// A chain with three points runs in the same sampled loop: with ideal sensors at a high rate it
/// follows the continuous-time run of the same scenario.
#[test]
fn a_chain_with_three_points_runs_in_the_sampled_loop() {
    let mut cs = avservo::runs::chain_scenario::preset("ur5-triangle").unwrap();
    cs.duration = 0.3;
    let (msim, _) = cs.build(None).unwrap();
    let cont = msim.run(1);
    assert!(cont.1.is_none());
    let n = msim.layout.n;
    let mut l = chain_loop(&cs);
    let s = SampledSim::build(
        l.plant,
        ideal(8000.0, 1),
        &l.q0,
        &l.qd0,
        0.3,
        Some(l.lyapunov),
    )
    .unwrap();
    let out = s.run(&mut l.controller);
    assert!(out.divergence.is_none(), "{:?}", out.divergence);
    let r = &out.record;
    assert_eq!(r.x.len(), 6 * r.rows);
    assert_eq!(r.z_hat.len(), 3 * r.rows);
    let last = r.rows - 1;
    let k = cont.0.rows - 1;
    let dq = (0..n)
        .map(|i| (r.q[n * last + i] - cont.0.q[n * k + i]).abs())
        .fold(0.0, f64::max);
    assert!(dq < 1e-3, "sampled vs continuous at 0.3 s: {dq}");
    assert!(r.lyapunov.iter().all(|v| v.is_finite()));
}

/// A frame source that shifts the exact projection by a fixed offset and fails at a given
/// exposure: it records the times and angles it was called with.
struct Shifted {
    offset: f64,
    fail_at: usize,
    calls: Vec<(f64, f64)>,
}

impl avservo::loops::sensors::FrameSource for Shifted {
    fn frame(
        &mut self,
        t: f64,
        q: &[f64],
        _qd: &[f64],
        x: &[f64],
        out: &mut [f64],
    ) -> Result<(), avservo::Cause> {
        self.calls.push((t, q[0]));
        if self.calls.len() > self.fail_at {
            return Err(avservo::Cause::FrameSource);
        }
        for (o, v) in out.iter_mut().zip(x) {
            *o = v + self.offset;
        }
        Ok(())
    }
}

#[test]
fn the_frame_source_gives_the_cameras_pixels_at_each_exposure_and_its_failure_stops_the_run() {
    let sc = Scenario::paper();
    let mut s = realistic(3);
    if let CameraModel::Real(c) = &mut s.camera {
        c.noise_px = 0.0;
        c.quantization_px = 0.0;
    }
    let sim = sim(&sc, s, 0.1).unwrap();
    // the default source is the exact projection: the same run bit for bit
    let plain = sim.run(&mut controller(&sc));
    let exact = sim.run_with_frames(
        &mut controller(&sc),
        &mut avservo::loops::sensors::ExactFrames,
    );
    // (bitwise: V is NaN without a Lyapunov function, and NaN != NaN)
    assert!(
        format!("{plain:?}") == format!("{exact:?}"),
        "the exact source changed the run"
    );
    // a shifted source shifts every measured pixel (the primed frames too)
    let mut src = Shifted {
        offset: 7.0,
        fail_at: usize::MAX,
        calls: vec![],
    };
    let shifted = sim.run_with_frames(&mut controller(&sc), &mut src);
    assert!(shifted.divergence.is_none());
    let (rec, ref0) = (&shifted.record, &plain.record);
    assert!((rec.x_meas[0] - (ref0.x_meas[0] + 7.0)).abs() < 1e-12);
    assert!((rec.x_meas[1] - (ref0.x_meas[1] + 7.0)).abs() < 1e-12);
    // one call to prime at t = 0, then one per frame at 250 Hz over [0, 0.1)
    assert_eq!(src.calls.len(), 1 + 25);
    assert_eq!(src.calls[0], (0.0, sc.q0[0]));
    assert!((src.calls[2].0 - 4e-3).abs() < 1e-12, "{:?}", src.calls[2]);
    // a failing source ends the run at that exposure, with the rows before
    let mut bad = Shifted {
        offset: 0.0,
        fail_at: 5,
        calls: vec![],
    };
    let out = sim.run_with_frames(&mut controller(&sc), &mut bad);
    match out.divergence {
        Some(avservo::Error::Divergence { t, cause }) => {
            assert!((t - 0.016).abs() < 1e-12, "t = {t}");
            assert!(cause.contains("frame source"), "{cause}");
        }
        other => panic!("expected a divergence, got {other:?}"),
    }
    assert_eq!(out.record.rows, 17);
    // frames between control instants are exposed at their own times on the plant's grid (a
    // 400 Hz camera on a 1 kHz x 2 substeps grid: every 2.5 ms, half of them mid-period)
    let mut s = realistic(3);
    if let CameraModel::Real(c) = &mut s.camera {
        c.rate_hz = 400.0;
    }
    let mut src = Shifted {
        offset: 0.0,
        fail_at: usize::MAX,
        calls: vec![],
    };
    let sim400 = self::sim(&sc, s, 0.01).unwrap();
    assert!(sim400
        .run_with_frames(&mut controller(&sc), &mut src)
        .divergence
        .is_none());
    let times: Vec<f64> = src.calls.iter().map(|c| c.0).collect();
    assert_eq!(times.len(), 5, "{times:?}");
    for (got, want) in times.iter().zip([0.0, 0.0, 2.5e-3, 5e-3, 7.5e-3]) {
        assert!((got - want).abs() < 1e-12, "{times:?}");
    }
}

/// An external plant (the seam `SteppedPlant`): here avservo's own RK4 plant behind the trait,
/// counting its steps, failing at step `fail_at` if given, and with `spoil = Some((at, what))`
/// its view of the points bad from step `at` on (`what` 0 NaN in x, 1 NaN in xdot, 2 NaN in z,
/// 3 a point behind the camera).
struct External<'a> {
    inner: avservo::loops::sampled::Rk4Plant<'a, Plant>,
    steps: usize,
    fail_at: Option<usize>,
    spoil: Option<(usize, usize)>,
}

impl<'a> External<'a> {
    fn new(plant: &'a Plant, q0: &[f64], qd0: &[f64]) -> Self {
        External {
            inner: avservo::loops::sampled::Rk4Plant::new(plant, q0, qd0),
            steps: 0,
            fail_at: None,
            spoil: None,
        }
    }
}

impl avservo::plants::plant::SteppedPlant for External<'_> {
    fn q(&self) -> &[f64] {
        self.inner.q()
    }
    fn qd(&self) -> &[f64] {
        self.inner.qd()
    }
    fn observe(
        &mut self,
        z: &mut [f64],
        x: &mut [f64],
        xdot: &mut [f64],
    ) -> Result<(), avservo::algebra::error::Cause> {
        self.inner.observe(z, x, xdot)?;
        match self.spoil {
            Some((at, what)) if self.steps >= at => match what {
                0 => x[1] = f64::NAN,
                1 => xdot[0] = f64::NAN,
                2 => z[0] = f64::NAN,
                _ => z[0] = -0.5,
            },
            _ => {}
        }
        Ok(())
    }
    fn mass_matrix(&mut self, out: &mut [f64]) -> Result<(), avservo::algebra::error::Cause> {
        self.inner.mass_matrix(out)
    }
    fn step(&mut self, u: &[f64], h: f64) -> Result<(), avservo::algebra::error::Cause> {
        self.steps += 1;
        if Some(self.steps) == self.fail_at {
            return Err(avservo::algebra::error::Cause::ExternalPlant);
        }
        self.inner.step(u, h)
    }
}

#[test]
fn an_external_plant_runs_the_same_loop_and_its_failure_stops_the_run_at_the_period_start() {
    use avservo::plants::plant::SteppedPlant;
    let sc = Scenario::paper();
    let (rate, substeps) = (2000.0, 3);
    let s = realistic(4);
    let s = Sampling {
        period: 1.0 / rate,
        substeps,
        ..s
    };
    let sim = sim_with_v(&sc, s, 0.05);
    let own = sim.run(&mut controller(&sc));
    assert!(own.divergence.is_none());
    let mut ext = External::new(&sim.plant, sc.q0.as_slice(), sc.qd0.as_slice());
    let theirs = sim.run_on(
        &mut ext,
        &mut controller(&sc),
        &mut avservo::loops::sensors::ExactFrames,
    );
    // the same loop: the same record bit for bit (sensors, V and all), substeps steps a period
    assert_eq!(theirs, own);
    assert_eq!(ext.steps, (own.record.rows - 1) * substeps);
    // each row's V (26) is V at that row's state: the plant's M(q), the recorded s, the
    // estimates used and the image error (one consistent state)
    {
        use avservo::plants::plant::PlantModel;
        let r = &own.record;
        let lyap = sim.lyapunov.as_ref().unwrap();
        let mut ws = sim.plant.workspace();
        let mut mq = vec![0.0; 9];
        for k in 0..r.rows {
            sim.plant
                .mass_matrix(&mut ws, &r.q[3 * k..3 * k + 3], &mut mq);
            let dx: Vec<f64> = (0..2).map(|i| r.x[2 * k + i] - r.x_d[2 * k + i]).collect();
            let est = avservo::control::multi::MultiEstimates {
                theta_d: &r.theta_d[10 * k..10 * k + 10],
                theta_k: &r.theta_k[6 * k..6 * k + 6],
                theta_z: &r.theta_z[3 * k..3 * k + 3],
            };
            let want = lyap.value(r.t[k], &mq, &r.s[3 * k..3 * k + 3], &est, &dx);
            assert!(
                want > 0.0 && (r.lyapunov[k] - want).abs() <= 1e-12 * want,
                "row {k}"
            );
        }
    }

    // a failing step ends the run at the start of its control period, with the rows up to it
    let k = 7 * substeps + 2; // the second plant step of period 7, [7 T, 8 T)
    let mut ext = External {
        fail_at: Some(k),
        ..External::new(&sim.plant, sc.q0.as_slice(), sc.qd0.as_slice())
    };
    let out = sim.run_on(
        &mut ext,
        &mut controller(&sc),
        &mut avservo::loops::sensors::ExactFrames,
    );
    match out.divergence {
        Some(avservo::Error::Divergence { t, ref cause }) => {
            assert_eq!(t, 7.0 / rate);
            assert!(cause.contains("external plant"), "{cause}");
        }
        ref other => panic!("expected a divergence, got {other:?}"),
    }
    assert_eq!(out.record.rows, 8);
    assert_eq!(out.record.t, own.record.t[..8].to_vec());

    // a plant that does not start at q0 is refused, naming the plant
    let mut q1 = sc.q0;
    q1[1] += 1e-3;
    let mut ext = External::new(&sim.plant, q1.as_slice(), sc.qd0.as_slice());
    let out = sim.run_on(
        &mut ext,
        &mut controller(&sc),
        &mut avservo::loops::sensors::ExactFrames,
    );
    match out.divergence {
        Some(avservo::Error::Config { ref field, .. }) => assert_eq!(field, "plant"),
        ref other => panic!("expected a config error, got {other:?}"),
    }
    // an empty record of the plant's joints
    assert_eq!(
        (out.record.rows, &out.record.saturated[..]),
        (0, &[0, 0, 0][..])
    );
    assert_eq!(ext.steps, 0);
    assert!(ext.q() == q1.as_slice());
}

/// The paper's controller whose command turns bad at update `at`: `what` 0 NaN in u, 1 in
/// x_d, 2 in s, 3 in theta_k, 4 an estimate so large (finite) that V (26) overflows.
struct Poisoned<C> {
    inner: C,
    updates: usize,
    at: usize,
    what: usize,
}

impl<C: avservo::control::sampled::Controller> avservo::control::sampled::Controller
    for Poisoned<C>
{
    fn n_estimates(&self) -> (usize, usize, usize) {
        self.inner.n_estimates()
    }
    fn update(
        &mut self,
        m: &avservo::control::multi::MultiMeasurement,
        period: f64,
        cmd: &mut avservo::control::sampled::Command,
    ) -> Result<(), avservo::algebra::error::Cause> {
        self.inner.update(m, period, cmd)?;
        if self.updates == self.at {
            match self.what {
                0 => cmd.u[2] = f64::NAN,
                1 => cmd.x_d[0] = f64::INFINITY,
                2 => cmd.s[1] = f64::NAN,
                3 => cmd.theta_k[3] = f64::NAN,
                _ => cmd.theta_d[0] = 1e200,
            }
        }
        self.updates += 1;
        Ok(())
    }
}

/// A row is recorded only when all of it is finite: a bad value from the plant's view (behind
/// a camera sensor, so that the controller still sees its held frame) or from the controller
/// stops the run at that instant, naming the quantity, with the rows before it. A NaN depth
/// counts as a point not in front of the camera.
#[test]
fn a_non_finite_row_stops_the_run_naming_the_quantity() {
    let sc = Scenario::paper();
    let (camera, ideal) = (
        sim_with_v(&sc, realistic(3), 0.02),
        sim_with_v(&sc, ideal(1000.0, 2), 0.02),
    );
    let at = 5;
    let expect = |out: avservo::loops::sampled::SampledOutcome, words: &str| {
        match out.divergence {
            Some(avservo::Error::Divergence { t, ref cause }) => {
                assert_eq!(t, at as f64 * 1e-3, "{cause}");
                assert!(cause.contains(words), "{cause} (expected {words})");
            }
            ref other => panic!("expected a divergence naming {words}, got {other:?}"),
        }
        assert_eq!(out.record.rows, at);
        assert!(out
            .record
            .x
            .iter()
            .chain(&out.record.lyapunov)
            .all(|v| v.is_finite()));
    };
    for (what, words) in [
        (0, "image points x"),
        (1, "image velocities xdot"),
        (2, "behind the camera"),
        (3, "behind the camera"),
    ] {
        let mut p = External {
            spoil: Some((at * 2, what)),
            ..External::new(&camera.plant, sc.q0.as_slice(), sc.qd0.as_slice())
        };
        let out = camera.run_on(
            &mut p,
            &mut controller(&sc),
            &mut avservo::loops::sensors::ExactFrames,
        );
        expect(out, words);
    }
    for (what, words) in [
        (0, "torque command u"),
        (1, "desired image points x_d"),
        (2, "sliding vector s"),
        (3, "the estimates"),
        (4, "the Lyapunov function V"),
    ] {
        let mut c = Poisoned {
            inner: controller(&sc),
            updates: 0,
            at,
            what,
        };
        expect(ideal.run(&mut c), words);
    }
}

/// Between control updates the plant is integrated by classical RK4: under a held torque the
/// state after 0.4 s converges at fourth order in the plant step (the error halves 16 times
/// per halving of the step).
#[test]
fn the_plant_is_integrated_at_fourth_order_between_updates() {
    let sc = Scenario::paper();
    let end = |substeps: usize| -> Vec<f64> {
        let out = sim(&sc, ideal(20.0, substeps), 0.4)
            .unwrap()
            .run(&mut Hold(vec![0.0, 60.0, 20.0]));
        assert!(out.divergence.is_none());
        let r = &out.record;
        let k = r.rows - 1;
        [&r.q[3 * k..3 * k + 3], &r.qd[3 * k..3 * k + 3]].concat()
    };
    let reference = end(256);
    let err = |s: usize| {
        end(s)
            .iter()
            .zip(&reference)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max)
    };
    let (e2, e4, e8) = (err(2), err(4), err(8));
    assert!(e2 > 1e-8, "the test must resolve the error: {e2}");
    for (coarse, fine) in [(e2, e4), (e4, e8)] {
        let ratio = coarse / fine;
        assert!(
            (12.0..20.0).contains(&ratio),
            "ratio {ratio} ({coarse} / {fine})"
        );
    }
}

/// The sampled simulation refuses, naming the field, an initial state of the wrong size or not
/// finite and a duration that is not finite, is shorter than one control period, or holds more
/// rows than the recorder's cap.
#[test]
fn a_bad_initial_state_or_duration_is_a_config_error() {
    let sc = Scenario::paper();
    let build = |q0: &[f64], qd0: &[f64], duration: f64| match SampledSim::build(
        plant(&sc),
        ideal(1000.0, 2),
        q0,
        qd0,
        duration,
        None,
    ) {
        Err(avservo::Error::Config {
            field, expected, ..
        }) => (field, expected),
        Ok(_) => ("ok".to_string(), String::new()),
        Err(e) => panic!("{e}"),
    };
    let (q0, qd0) = (sc.q0.as_slice(), sc.qd0.as_slice());
    assert_eq!(build(q0, qd0, 1.0).0, "ok");
    assert_eq!(build(&q0[..2], qd0, 1.0).0, "q0");
    assert_eq!(build(q0, &[0.0, f64::NAN, 0.0], 1.0).0, "qd0");
    assert_eq!(build(q0, &[0.0; 4], 1.0).0, "qd0");
    // not a length at all, then less than one period, then more rows than the recorder's cap
    for d in [0.0, -1.0, f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let (field, expected) = build(q0, qd0, d);
        assert_eq!(field, "duration", "duration {d}");
        assert_eq!(expected, "a finite length > 0 (s)", "duration {d}");
    }
    let (field, expected) = build(q0, qd0, 4e-4);
    assert_eq!(field, "duration");
    assert!(
        expected.starts_with("at least one control period"),
        "{expected}"
    );
    // one period is enough; the row cap is the recorder's
    assert_eq!(build(q0, qd0, 1e-3).0, "ok");
    let cap = avservo::loops::sim::MAX_STEPS as f64 * 1e-3;
    assert_eq!(build(q0, qd0, cap).0, "ok");
    let (field, expected) = build(q0, qd0, cap + 1.0);
    assert_eq!(field, "duration");
    assert!(expected.starts_with("at most"), "{expected}");
    // the cap on plant steps, at its edge: 10^6 periods of MAX_TOTAL_STEPS / 10^6 substeps
    let edge = avservo::loops::sim::MAX_TOTAL_STEPS / 1_000_000;
    let with_substeps = |substeps: usize| {
        SampledSim::build(plant(&sc), ideal(1000.0, substeps), q0, qd0, 1000.0, None)
    };
    assert!(with_substeps(edge).is_ok());
    match with_substeps(edge + 1) {
        Err(avservo::Error::Config { field, .. }) => assert_eq!(field, "sampling.substeps"),
        other => panic!("{:?}", other.err()),
    }
}

/// The recorder is allocated once, before the run: a sampled run's record holds exactly
/// `SampledRecord::columns` numbers per row (the memory estimate is exact), each buffer was
/// reserved for every row and never grew, and the continuous loop's `Record` likewise.
#[test]
fn the_record_is_reserved_once_and_the_memory_estimate_counts_its_numbers() {
    use avservo::loops::continuous::{Layout, Record};
    use avservo::loops::sampled::SampledRecord;
    let sc = Scenario::paper();
    let sim = sim_with_v(&sc, realistic(2), 0.05);
    let out = sim.run(&mut controller(&sc));
    assert!(out.divergence.is_none());
    let r = &out.record;
    let rows = r.rows;
    assert_eq!(rows, 51);
    let run = &r.run;
    let bufs: [&Vec<f64>; 20] = [
        &run.t,
        &run.q,
        &run.qd,
        &run.x,
        &run.xdot,
        &run.x_d,
        &run.xd_d,
        &run.u,
        &run.z,
        &run.z_hat,
        &run.s,
        &run.theta_d,
        &run.theta_k,
        &run.theta_z,
        &run.lyapunov,
        &r.x_meas,
        &r.xdot_meas,
        &r.q_meas,
        &r.qd_meas,
        &r.u_cmd,
    ];
    let total: usize = bufs.iter().map(|b| b.len()).sum();
    assert_eq!(total, rows * SampledRecord::columns(3, 1, (10, 6, 3)));
    // and for m points: the estimate is what one row of a record of 6 joints and 3 points holds
    let one = SampledRecord::with_capacity(1, 6, 3, (46, 29, 8)).unwrap();
    let run1 = &one.run;
    let held: usize = [
        &run1.t,
        &run1.q,
        &run1.qd,
        &run1.x,
        &run1.xdot,
        &run1.x_d,
        &run1.xd_d,
        &run1.u,
        &run1.z,
        &run1.z_hat,
        &run1.s,
        &run1.theta_d,
        &run1.theta_k,
        &run1.theta_z,
        &run1.lyapunov,
        &one.x_meas,
        &one.xdot_meas,
        &one.q_meas,
        &one.qd_meas,
        &one.u_cmd,
    ]
    .iter()
    .map(|b| b.capacity())
    .sum();
    assert_eq!(held, SampledRecord::columns(6, 3, (46, 29, 8)));
    // reserved for exactly the run's rows: no buffer grew while recording
    let fresh = SampledRecord::with_capacity(rows, 3, 1, (10, 6, 3)).unwrap();
    let caps = |r: &SampledRecord| {
        let run = &r.run;
        [
            run.t.capacity(),
            run.q.capacity(),
            run.x.capacity(),
            run.xd_d.capacity(),
            run.z.capacity(),
            run.theta_d.capacity(),
            run.theta_k.capacity(),
            run.theta_z.capacity(),
            run.lyapunov.capacity(),
            r.x_meas.capacity(),
            r.q_meas.capacity(),
            r.u_cmd.capacity(),
        ]
    };
    assert_eq!(caps(r), caps(&fresh));
    let need = [1, 3, 2, 2, 1, 10, 6, 3, 1, 2, 3, 3].map(|w| w * rows);
    assert!(caps(&fresh).iter().zip(need).all(|(c, n)| *c >= n));
    let l = Layout {
        n: 6,
        nd: 46,
        nk: 29,
        nz: 8,
    };
    let c = Record::with_capacity(7, l, 3).unwrap();
    let got = [
        &c.t,
        &c.q,
        &c.qd,
        &c.x,
        &c.xdot,
        &c.x_d,
        &c.xd_d,
        &c.u,
        &c.z,
        &c.z_hat,
        &c.s,
        &c.theta_d,
        &c.theta_k,
        &c.theta_z,
        &c.lyapunov,
    ]
    .map(|b| b.capacity());
    let need = [1, 6, 6, 6, 6, 6, 6, 6, 3, 3, 6, 46, 29, 8, 1].map(|w| 7 * w);
    assert!(got.iter().zip(need).all(|(c, n)| *c >= n), "{got:?}");
}

/// The controller refuses initial estimates of another size or with a non-finite entry, each
/// by its field, and depth estimates outside the projection box.
#[test]
fn the_controller_refuses_estimates_of_other_sizes_or_non_finite_ones() {
    let sc = Scenario::paper();
    let e = sc.estimate;
    let (d, k, z) = (
        e.theta_d.as_slice(),
        e.theta_k.as_slice(),
        e.theta_z.as_slice(),
    );
    let refusal = |d: &[f64], k: &[f64], z: &[f64]| match AdaptiveSampled::build(
        sc.tracker().unwrap(),
        d,
        k,
        z,
        Adaptation::ALL,
    ) {
        Err(avservo::Error::Config { field, got, .. }) => (field, got),
        Ok(_) => ("ok".to_string(), String::new()),
        Err(e) => panic!("{e}"),
    };
    assert_eq!(refusal(d, k, z).0, "ok");
    let mut nan_k = k.to_vec();
    nan_k[2] = f64::NAN;
    let mut inf_z = z.to_vec();
    inf_z[0] = f64::INFINITY;
    for (got, want) in [
        (refusal(&d[1..], k, z), ("estimate.theta_d", "9 numbers")),
        (
            refusal(d, &nan_k, z),
            ("estimate.theta_k", "a non-finite entry"),
        ),
        (
            refusal(d, k, &[z, &[1.0]].concat()),
            ("estimate.theta_z", "4 numbers"),
        ),
        (
            refusal(d, k, &inf_z),
            ("estimate.theta_z", "a non-finite entry"),
        ),
    ] {
        assert_eq!((got.0.as_str(), got.1.as_str()), want);
    }
    let mut out_z = z.to_vec();
    out_z[0] = 1e6;
    assert_eq!(refusal(d, k, &out_z).0, "bounds");
}

#[test]
fn the_image_prediction_needs_the_cameras_timing_and_runs_behind_it() {
    let mut cs = avservo::runs::chain_scenario::preset("ur5-triangle").unwrap();
    cs.duration = 0.01;
    cs.gains.predict_image = true;
    let (msim, init) = cs.build(None).unwrap();
    let n = msim.layout.n;
    let x0 = msim.x0.as_slice().to_vec();
    let avservo::loops::multisim::MultiSim { plant, tracker, .. } = msim;
    let make = || {
        AdaptiveSampled::build(
            tracker.clone(),
            init.theta_d.as_slice(),
            init.theta_k.as_slice(),
            init.theta_z.as_slice(),
            Adaptation::ALL,
        )
        .unwrap()
    };
    let camera = CameraModel::Real(RealCamera {
        rate_hz: 60.0,
        latency: 1.0 / 60.0,
        noise_px: 0.0,
        quantization_px: 0.0,
        velocity: DifferenceFilter { cutoff_hz: 15.0 },
    });
    let s = Sampling {
        period: 1e-3,
        substeps: 2,
        camera,
        encoders: EncoderModel::Ideal,
        actuators: Actuators::unlimited(),
        seed: 0,
    };
    // without a camera there is nothing to predict: refused, naming the field
    let e = make().behind(None, 1e-3).unwrap_err();
    assert!(e.to_string().contains("gains.image_prediction"), "{e}");
    let sim = SampledSim::build(plant, s.clone(), &x0[..n], &x0[n..2 * n], 0.01, None).unwrap();
    // a controller not told the camera's timing stops at its first update, saying so
    let out = sim.run(&mut make());
    let e = out.divergence.expect("refused");
    assert!(e.to_string().contains("AdaptiveSampled::behind"), "{e}");
    // told, it runs behind the camera: at t = 0 on the camera's frame (no estimate of the
    // image Jacobian yet), then on the frame carried forward by the joints' motion
    let mut ctl = make();
    ctl.behind(s.camera_timing(), s.period).unwrap();
    let out = sim.run(&mut ctl);
    assert!(out.divergence.is_none(), "{:?}", out.divergence);
    let mut raw = make();
    raw.tracker.gains.predict_image = false;
    let plain = sim.run(&mut raw);
    let (u, u0) = (&out.record.u_cmd, &plain.record.u_cmd);
    assert_eq!(u[..n], u0[..n]);
    let last = u.len() - n;
    let moved = (0..n)
        .map(|i| (u[last + i] - u0[last + i]).abs())
        .fold(0.0, f64::max);
    assert!(moved > 1e-6, "the prediction changed nothing: {moved}");
}
