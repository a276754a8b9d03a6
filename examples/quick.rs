fn main() {
    let sc = avservo::Scenario::paper();
    let sim = sc.simulation().unwrap();
    let t0 = std::time::Instant::now();
    let out = sim.run();
    let el = t0.elapsed();
    let r = &out.record;
    println!("rows {} div {:?} time {:?}", r.rows, out.divergence, el);
    let mut maxerr_after = 0.0f64;
    let mut vinc = 0.0f64;
    for k in 0..r.rows {
        let e = ((r.x[2 * k] - r.x_d[2 * k]).powi(2) + (r.x[2 * k + 1] - r.x_d[2 * k + 1]).powi(2))
            .sqrt();
        if r.t[k] >= 0.5 {
            maxerr_after = maxerr_after.max(e);
        }
        if k > 0 {
            vinc = vinc.max(r.lyapunov[k] - r.lyapunov[k - 1]);
        }
        if k % 2000 == 0 {
            println!(
                "t {:.1} err {:.4} V {:.6e} u {:?} zhat {:.3} z {:.3}",
                r.t[k],
                e,
                r.lyapunov[k],
                &r.u[3 * k..3 * k + 3],
                r.z_hat[k],
                r.z[k]
            );
        }
    }
    println!(
        "x0 {:?} maxerr after 0.5: {maxerr_after}, max V increase {vinc:e}",
        &r.x[0..2]
    );
    let umax = r.u.iter().fold(0.0f64, |a, &b| a.max(b.abs()));
    println!("peak torque {umax}");
}
