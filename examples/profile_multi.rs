//! Runs RK4 steps of a chain preset (default `ur5-triangle`, 300 steps), for profilers:
//! `valgrind --tool=callgrind target/release/examples/profile_multi [NAME [STEPS]]`, or
//! `perf record -e cpu-clock target/release/examples/profile_multi ur5-triangle 100000`
//! (the run restarts from the initial state every 300 steps).

use avservo::runs::chain_scenario::preset;

fn main() {
    let name = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "ur5-triangle".into());
    let (sim, _) = preset(&name)
        .and_then(|s| s.build(None))
        .expect("a valid preset");
    let steps: usize = std::env::args()
        .nth(2)
        .map_or(300, |s| s.parse().expect("STEPS: a whole number"));
    let mut ws = sim.work();
    let mut x = sim.x0.clone();
    for i in 0..steps {
        let k = i % 300;
        if k == 0 {
            x.copy_from(&sim.x0);
        }
        let t = k as f64 * sim.dt;
        sim.derivative(t, &x, &mut ws, 0).expect("no divergence");
        sim.advance(t, &mut x, &mut ws).expect("no divergence");
    }
    println!(
        "{name}: q after 300 steps {:?}",
        &x.as_slice()[0..sim.layout.n]
    );
}
