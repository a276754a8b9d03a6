//! Experiments with the baselines on the paper scenario (ideal sensors): steady-state image
//! errors at several control rates and gains. `cargo run --release --example baselines_probe`
use avservo::algebra::filter::DifferenceFilter;
use avservo::control::baselines::*;
use avservo::control::sampled::*;
use avservo::loops::sampled::*;
use avservo::loops::sensors::*;
use avservo::plants::plant::Plant;
use avservo::Scenario;
use nalgebra::Matrix3;

struct Stats {
    div: Option<String>,
    settle: f64,
    late_max: f64,
    late_rms: f64,
    peak_u: f64,
    zh: (f64, f64),
}

fn camera_model() -> CameraModel {
    match std::env::var("PROBE_CAMERA").ok().as_deref() {
        Some("real") => CameraModel::Real(RealCamera {
            rate_hz: 60.0,
            latency: 1.0 / 60.0,
            noise_px: 0.3,
            quantization_px: 0.0,
            velocity: DifferenceFilter { cutoff_hz: 10.0 },
        }),
        Some("fast") => CameraModel::Real(RealCamera {
            rate_hz: 250.0,
            latency: 0.0,
            noise_px: 0.0,
            quantization_px: 0.0,
            velocity: DifferenceFilter {
                cutoff_hz: f64::INFINITY,
            },
        }),
        _ => CameraModel::Ideal,
    }
}

fn run<C: Controller>(rate: f64, ctl: &mut C, duration: f64) -> Stats {
    let sc = Scenario::paper();
    let plant = Plant {
        robot: sc.robot.clone(),
        camera: sc.camera.clone(),
    };
    let sampling = Sampling {
        period: 1.0 / rate,
        substeps: 2,
        camera: camera_model(),
        encoders: EncoderModel::Ideal,
        actuators: Actuators::unlimited(),
        seed: 1,
    };
    let sim = SampledSim::build(
        plant,
        sampling,
        sc.q0.as_slice(),
        sc.qd0.as_slice(),
        duration,
        None,
    )
    .unwrap();
    let out = sim.run(ctl);
    let r = &out.record;
    let (mut late_max, mut ss, mut n, mut settle, mut peak_u) = (0.0f64, 0.0, 0, 0.0, 0.0f64);
    let mut zh = (f64::INFINITY, -f64::INFINITY);
    for k in 0..r.rows {
        let e = ((r.x[2 * k] - r.x_d[2 * k]).powi(2) + (r.x[2 * k + 1] - r.x_d[2 * k + 1]).powi(2))
            .sqrt();
        if e >= 1.0 {
            settle = r.t[k];
        }
        for i in 0..3 {
            peak_u = peak_u.max(r.u[3 * k + i].abs());
        }
        if r.t[k] >= 5.0f64.max(r.t[r.rows - 1] - 15.0) {
            late_max = late_max.max(e);
            ss += e * e;
            n += 1;
            zh = (zh.0.min(r.z_hat[k]), zh.1.max(r.z_hat[k]));
        }
    }
    Stats {
        div: out.divergence.map(|e| e.to_string()),
        settle,
        late_max,
        late_rms: (ss / n.max(1) as f64).sqrt(),
        peak_u,
        zh,
    }
}

fn show(label: &str, s: Stats) {
    println!(
        "{label:60} settle(<1px) {:6.3}s  max[5,20] {:10.3e}  rms {:10.3e}  peak|u| {:8.1}  z_used [{:.3},{:.3}] {}",
        s.settle,
        s.late_max,
        s.late_rms,
        s.peak_u,
        s.zh.0,
        s.zh.1,
        s.div.unwrap_or_default()
    );
}

fn main() {
    let sc = Scenario::paper();
    let (est_r, est_c) = paper_estimates_model();
    let true_depth = IbvsDepth::true_of(&sc.robot, &sc.camera);
    let dur: f64 = std::env::var("PROBE_DURATION")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(20.0);
    let args: Vec<String> = std::env::args().collect();
    let sweep = args.iter().any(|a| a == "sweep");
    if args.iter().any(|a| a == "bench") {
        let p = Plant {
            robot: sc.robot.clone(),
            camera: sc.camera.clone(),
        };
        let m = p
            .observe(0.3, &sc.q0, &nalgebra::Vector3::new(0.1, -0.2, 0.3))
            .measurement;
        let n = 1_000_000;
        let mut ibvs = Ibvs::new(IbvsConfig::new(
            sc.robot.clone(),
            sc.camera.clone(),
            true_depth,
            sc.trajectory,
        ))
        .unwrap();
        let t0 = std::time::Instant::now();
        let mut acc = 0.0;
        for k in 0..n {
            let mut mk = m;
            mk.t += k as f64 * 1e-3;
            acc += std::hint::black_box(FixedController::update(
                &mut ibvs,
                std::hint::black_box(&mk),
                1e-3,
            ))
            .unwrap()
            .u[0];
        }
        println!(
            "Ibvs::update {:.1} ns ({acc:.1})",
            t0.elapsed().as_nanos() as f64 / n as f64
        );
        let mut ct = ComputedTorque::new(ComputedTorqueConfig::new(
            sc.robot.clone(),
            sc.camera.clone(),
            sc.trajectory,
        ))
        .unwrap();
        let t0 = std::time::Instant::now();
        for k in 0..n {
            let mut mk = m;
            mk.t += k as f64 * 1e-3;
            acc += std::hint::black_box(FixedController::update(
                &mut ct,
                std::hint::black_box(&mk),
                1e-3,
            ))
            .unwrap()
            .u[0];
        }
        println!(
            "ComputedTorque::update {:.1} ns ({acc:.1})",
            t0.elapsed().as_nanos() as f64 / n as f64
        );
        return;
    }
    if args.iter().any(|a| a == "decomp") {
        let (tr, tc) = (sc.robot.clone(), sc.camera.clone());
        for (label, r, c) in [
            ("est arm, est camera", est_r.clone(), est_c.clone()),
            ("true arm, est camera", tr.clone(), est_c.clone()),
            ("est arm, true camera", est_r.clone(), tc.clone()),
            (
                "true arm, alpha 800 only",
                tr.clone(),
                avservo::models::camera::paper::Camera {
                    alpha_x: 800.0,
                    alpha_y: 800.0,
                    ..tc.clone()
                },
            ),
        ] {
            for depth in [IbvsDepth::FixedInitial, IbvsDepth::Nominal, true_depth] {
                let c = IbvsConfig::new(r.clone(), c.clone(), depth, sc.trajectory);
                show(
                    &format!("{label} {depth:?}")
                        .chars()
                        .take(60)
                        .collect::<String>(),
                    run(1000.0, &mut Ibvs::new(c).unwrap(), dur),
                );
            }
        }
        return;
    }
    for rate in [1000.0, 2000.0] {
        println!("== {rate} Hz");
        let ct = ComputedTorqueConfig::new(sc.robot.clone(), sc.camera.clone(), sc.trajectory);
        show(
            "CT exact",
            run(rate, &mut ComputedTorque::new(ct).unwrap(), dur),
        );
        let cases: Vec<(&str, IbvsConfig)> = vec![
            (
                "IBVS true depth, exact, CT inner",
                IbvsConfig::new(
                    sc.robot.clone(),
                    sc.camera.clone(),
                    true_depth,
                    sc.trajectory,
                ),
            ),
            ("IBVS true depth, exact, PD+g inner", {
                let mut c = IbvsConfig::new(
                    sc.robot.clone(),
                    sc.camera.clone(),
                    true_depth,
                    sc.trajectory,
                );
                c.inner = InnerLoop::pd_gravity_default();
                c
            }),
            ("IBVS true depth, exact, CT inner, no ff", {
                let mut c = IbvsConfig::new(
                    sc.robot.clone(),
                    sc.camera.clone(),
                    true_depth,
                    sc.trajectory,
                );
                c.inner = InnerLoop::ComputedTorque {
                    kd: Matrix3::identity() * 50.0,
                    feedforward: None,
                };
                c
            }),
            (
                "IBVS fixed initial depth, exact model",
                IbvsConfig::new(
                    sc.robot.clone(),
                    sc.camera.clone(),
                    IbvsDepth::FixedInitial,
                    sc.trajectory,
                ),
            ),
            (
                "IBVS fixed initial depth, paper estimates",
                IbvsConfig::new(
                    est_r.clone(),
                    est_c.clone(),
                    IbvsDepth::FixedInitial,
                    sc.trajectory,
                ),
            ),
            (
                "IBVS nominal depth, paper estimates",
                IbvsConfig::new(
                    est_r.clone(),
                    est_c.clone(),
                    IbvsDepth::Nominal,
                    sc.trajectory,
                ),
            ),
            (
                "IBVS true depth, paper estimates",
                IbvsConfig::new(est_r.clone(), est_c.clone(), true_depth, sc.trajectory),
            ),
            ("IBVS true depth, exact, CT inner, ff 20 Hz", {
                let mut c = IbvsConfig::new(
                    sc.robot.clone(),
                    sc.camera.clone(),
                    true_depth,
                    sc.trajectory,
                );
                c.inner = InnerLoop::ComputedTorque {
                    kd: Matrix3::identity() * 50.0,
                    feedforward: Some(DifferenceFilter { cutoff_hz: 20.0 }),
                };
                c
            }),
            ("IBVS fixed initial depth, paper estimates, PD+g", {
                let mut c = IbvsConfig::new(
                    est_r.clone(),
                    est_c.clone(),
                    IbvsDepth::FixedInitial,
                    sc.trajectory,
                );
                c.inner = InnerLoop::pd_gravity_default();
                c
            }),
            ("IBVS nominal depth, paper estimates, PD+g", {
                let mut c = IbvsConfig::new(
                    est_r.clone(),
                    est_c.clone(),
                    IbvsDepth::Nominal,
                    sc.trajectory,
                );
                c.inner = InnerLoop::pd_gravity_default();
                c
            }),
        ];
        for (label, cfg) in cases {
            show(label, run(rate, &mut Ibvs::new(cfg).unwrap(), dur));
        }
        if sweep {
            for lambda in [2.0, 5.0, 10.0, 20.0, 40.0] {
                for kd in [20.0, 50.0, 100.0, 200.0] {
                    let mut c = IbvsConfig::new(
                        sc.robot.clone(),
                        sc.camera.clone(),
                        true_depth,
                        sc.trajectory,
                    );
                    c.lambda = lambda;
                    c.inner = InnerLoop::ComputedTorque {
                        kd: Matrix3::identity() * kd,
                        feedforward: Some(DifferenceFilter {
                            cutoff_hz: f64::INFINITY,
                        }),
                    };
                    show(
                        &format!("  sweep exact lambda {lambda} kd {kd}"),
                        run(rate, &mut Ibvs::new(c).unwrap(), dur),
                    );
                    let mut c = IbvsConfig::new(
                        est_r.clone(),
                        est_c.clone(),
                        IbvsDepth::FixedInitial,
                        sc.trajectory,
                    );
                    c.lambda = lambda;
                    c.inner = InnerLoop::ComputedTorque {
                        kd: Matrix3::identity() * kd,
                        feedforward: Some(DifferenceFilter {
                            cutoff_hz: f64::INFINITY,
                        }),
                    };
                    show(
                        &format!("  sweep est fixed lambda {lambda} kd {kd}"),
                        run(rate, &mut Ibvs::new(c).unwrap(), dur),
                    );
                }
            }
            for kd in [50.0, 100.0, 300.0, 1000.0, 3000.0] {
                let mut c = IbvsConfig::new(
                    sc.robot.clone(),
                    sc.camera.clone(),
                    true_depth,
                    sc.trajectory,
                );
                c.inner = InnerLoop::PdGravity {
                    kd: Matrix3::identity() * kd,
                };
                show(
                    &format!("  sweep PD+g exact kd {kd}"),
                    run(rate, &mut Ibvs::new(c).unwrap(), dur),
                );
            }
            for (kp, kv) in [(25.0, 10.0), (100.0, 20.0), (400.0, 40.0), (1600.0, 80.0)] {
                for kn in [0.0, 10.0] {
                    let mut ct = ComputedTorqueConfig::new(
                        sc.robot.clone(),
                        sc.camera.clone(),
                        sc.trajectory,
                    );
                    ct.kp = nalgebra::Matrix2::identity() * kp;
                    ct.kv = nalgebra::Matrix2::identity() * kv;
                    ct.k_null = kn;
                    show(
                        &format!("  sweep CT kp {kp} kv {kv} knull {kn}"),
                        run(rate, &mut ComputedTorque::new(ct).unwrap(), dur),
                    );
                }
            }
        }
    }
}
