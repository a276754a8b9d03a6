//! Runs chain presets from Rust and prints the image error, the Lyapunov function (46) and the
//! estimated depths over time:
//! `cargo run --release --example chain_presets -- ur5-triangle puma560`. Gains, duration and
//! step can be overridden for tuning with the environment variables ALPHA, KP, KV, LK, LZ, LD,
//! KS (scalars times I), DUR and DT.

use avservo::runs::chain_scenario::preset;
fn main() {
    let names: Vec<String> = std::env::args().skip(1).collect();
    for name in names {
        let mut sc = preset(&name).unwrap();
        use avservo::runs::chain_scenario::GainSpec;
        let env = |k: &str| std::env::var(k).ok().and_then(|v| v.parse::<f64>().ok());
        if let Some(v) = env("ALPHA") {
            sc.gains.alpha = v;
        }
        if let Some(v) = env("KP") {
            sc.gains.kp = GainSpec::Scalar(v);
        }
        if let Some(v) = env("KV") {
            sc.gains.kv = GainSpec::Scalar(v);
        }
        if let Some(v) = env("LK") {
            sc.gains.l_k = GainSpec::Scalar(v);
        }
        if let Some(v) = env("LZ") {
            sc.gains.l_z = GainSpec::Scalar(v);
        }
        if let Some(v) = env("LD") {
            sc.gains.l_d = GainSpec::Scalar(v);
        }
        if let Some(v) = env("KS") {
            sc.gains.k_s = GainSpec::Scalar(v);
        }
        if let Some(v) = env("DUR") {
            sc.duration = v;
        }
        if let Some(v) = env("DT") {
            sc.dt = v;
        }
        let t0 = std::time::Instant::now();
        let (sim, init) = match sc.build(None) {
            Ok(v) => v,
            Err(e) => {
                println!("{name}: build error {e}");
                continue;
            }
        };
        println!(
            "{name}: nd {} nk {} nz {}",
            init.theta_d.len(),
            init.theta_k.len(),
            init.theta_z.len()
        );
        let (rec, err) = sim.run(10);
        let m = sc.points.len();
        let el = t0.elapsed();
        let mut vmax_inc: f64 = 0.0;
        for w in rec.lyapunov.windows(2) {
            vmax_inc = vmax_inc.max(w[1] - w[0]);
        }
        let errs: Vec<f64> = (0..rec.rows)
            .map(|k| {
                (0..m)
                    .map(|i| {
                        let a = rec.x[k * 2 * m + 2 * i] - rec.x_d[k * 2 * m + 2 * i];
                        let b = rec.x[k * 2 * m + 2 * i + 1] - rec.x_d[k * 2 * m + 2 * i + 1];
                        (a * a + b * b).sqrt()
                    })
                    .fold(0.0, f64::max)
            })
            .collect();
        let umax = rec.u.iter().fold(0.0f64, |a, b| a.max(b.abs()));
        for frac in [0.0, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0] {
            let k = ((rec.rows - 1) as f64 * frac) as usize;
            println!(
                "  t {:7.3} err {:9.3} V {:12.5e} zhat {:?}",
                rec.t[k],
                errs[k],
                rec.lyapunov[k],
                &rec.z_hat[k * m..k * m + m]
            );
        }
        println!(
            "  V max increase {vmax_inc:.3e}, umax {umax:.1}, err {:?}, {:?}",
            err, el
        );
    }
}
