//! A small driver for profiling and for checking that optimisations keep the results.
//!
//! - `profile_step [N]`: N steps (default 2000) of the paper scenario with `Simulation::step`,
//!   then a checksum of the state (for `valgrind --tool=callgrind`).
//! - `profile_step --dump FILE`: the whole paper run, every recorded array written to FILE as
//!   little-endian f64.
//! - `profile_step --compare FILE`: the whole paper run, compared array by array with a dump;
//!   prints the largest absolute and relative differences.
//! - `profile_step --summary [RUNS]`: RUNS whole runs keeping only their summary, as the batch
//!   runs them.

use avservo::loops::sim::Record;
use avservo::Scenario;

fn arrays(r: &Record) -> [(&'static str, &Vec<f64>); 14] {
    [
        ("t", &r.t),
        ("q", &r.q),
        ("qd", &r.qd),
        ("x", &r.x),
        ("xdot", &r.xdot),
        ("x_d", &r.x_d),
        ("xd_d", &r.xd_d),
        ("u", &r.u),
        ("theta_d", &r.theta_d),
        ("theta_k", &r.theta_k),
        ("theta_z", &r.theta_z),
        ("z", &r.z),
        ("z_hat", &r.z_hat),
        ("lyapunov", &r.lyapunov),
    ]
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let sim = Scenario::paper().simulation().expect("valid");
    match args.first().map(String::as_str) {
        Some("--summary") => {
            let runs: usize = args.get(1).map_or(1, |s| s.parse().expect("a run count"));
            let t0 = std::time::Instant::now();
            let mut last = None;
            for _ in 0..runs {
                last = Some(sim.run_summary(0.5));
            }
            let el = t0.elapsed();
            let s = last.expect("at least one run");
            println!(
                "{runs} summary runs of {} steps, {:.3} us/step, final error {:.17e} px",
                s.steps,
                el.as_secs_f64() * 1e6 / (runs * s.steps) as f64,
                s.final_error
            );
        }
        Some("--dump") | Some("--compare") => {
            let out = sim.run();
            assert!(out.divergence.is_none(), "{:?}", out.divergence);
            let r = &out.record;
            let path = &args[1];
            if args[0] == "--dump" {
                let mut bytes = Vec::new();
                for (_, a) in arrays(r) {
                    for v in a.iter() {
                        bytes.extend_from_slice(&v.to_le_bytes());
                    }
                }
                std::fs::write(path, bytes).expect("write");
                println!("wrote {} rows to {path}", r.rows);
            } else {
                let bytes = std::fs::read(path).expect("read");
                let old: Vec<f64> = bytes
                    .chunks_exact(8)
                    .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
                    .collect();
                let mut off = 0;
                let mut identical = true;
                for (name, a) in arrays(r) {
                    let b = &old[off..off + a.len()];
                    off += a.len();
                    let scale = b.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-300);
                    let (mut dmax, mut nd) = (0.0f64, 0usize);
                    for (x, y) in a.iter().zip(b) {
                        if x.to_bits() != y.to_bits() {
                            nd += 1;
                            dmax = dmax.max((x - y).abs());
                        }
                    }
                    identical &= nd == 0;
                    println!(
                        "{name:>9}: {nd:>7} of {:>7} differ, max |diff| {dmax:.3e}, relative to max |value| {:.3e}",
                        a.len(),
                        dmax / scale
                    );
                }
                assert_eq!(off, old.len(), "the dump has a different length");
                println!(
                    "{}",
                    if identical {
                        "bit-identical"
                    } else {
                        "differs"
                    }
                );
            }
        }
        n => {
            let n: usize = n.map(|s| s.parse().expect("a step count")).unwrap_or(2000);
            let mut x = sim.state0();
            let mut ws = sim.work();
            let t0 = std::time::Instant::now();
            for k in 0..n {
                sim.step_in(k as f64 * sim.dt, &mut x, &mut ws)
                    .expect("no divergence");
            }
            let el = t0.elapsed();
            println!(
                "{n} steps, {:.3} us/step, checksum {:.17e}",
                el.as_secs_f64() * 1e6 / n as f64,
                x.iter().sum::<f64>()
            );
        }
    }
}
