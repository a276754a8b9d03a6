//! The controller in a fixed-rate loop against a plant running on its own thread: the shape
//! of a real robot's driver.
//!
//! ```text
//! cargo run --release --example realtime_loop -- [--duration S] [--rate HZ] [--deadline-us US] [--scenario NAME] [--lockstep]
//! ```
//!
//! The plant thread stands in for the robot and the camera: it integrates the scenario's true
//! chain (RK4, four steps per control period, paced by the wall clock) under the last torque
//! it received and publishes the joint angles and velocities and the feature points' pixels
//! and image velocities. The control thread wakes at every period of an absolute schedule
//! (`t0 + k T`, 1 kHz by default), reads the latest measurement, runs the Section IV
//! controller ([`avservo::control::sampled::AdaptiveSampled`]: the control law (40) and one
//! explicit Euler step of the adaptation laws (41)-(43)) and hands the torque to the plant. Nothing
//! is allocated in either loop.
//!
//! It reports the tracking error, the wake-up latency (how late the thread woke after its
//! release), the controller's compute time and the deadline misses: the periods whose torque
//! was handed over later than `--deadline-us` after their release (the period by default).
//! On an ordinary (not real-time) kernel the tail of the wake-up latency is the scheduler's;
//! a driver runs this loop on an isolated core with a real-time priority.
//!
//! With `--lockstep` the plant waits for each period's torque before it integrates that
//! period, and the controller for the plant's state at its period: the loop the sampled-data
//! simulation runs, whatever the scheduler does (a loaded machine that starves the control
//! thread for tens of milliseconds otherwise holds one torque that long, which a real robot's
//! driver would stop on). The wake-up latency and the deadline misses are measured the same way.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use avservo::control::sampled::{Adaptation, AdaptiveSampled, Command, Controller};
use avservo::control::tracker::MultiMeasurement;
use avservo::loops::sampled::Rk4Plant;
use avservo::plants::plant::SteppedPlant;
use avservo::runs::chain_scenario::preset;

/// What the plant publishes (the sensors) and what it reads (the torque).
struct Shared {
    q: Vec<f64>,
    qd: Vec<f64>,
    x: Vec<f64>,
    xdot: Vec<f64>,
    u: Vec<f64>,
}

/// The loop's settings.
#[derive(Debug, Clone)]
struct Options {
    scenario: String,
    duration: f64,
    rate_hz: f64,
    deadline: Duration,
    /// The plant integrates a period only once its torque is handed over, and the controller
    /// reads the state at its own period.
    lockstep: bool,
}

/// What a run measured.
#[derive(Debug)]
struct Report {
    periods: usize,
    misses: usize,
    /// Wake-up latency and compute time of every period (us), sorted.
    wake_us: Vec<f64>,
    compute_us: Vec<f64>,
    /// The image error (px, the worst point's) at the first and the last period.
    error_first: f64,
    error_last: f64,
    plant_steps: usize,
}

/// The worst point's pixel error (as `SimResult.image_error`).
fn image_error(x: &[f64], x_d: &[f64]) -> f64 {
    x.chunks(2)
        .zip(x_d.chunks(2))
        .map(|(a, b)| (a[0] - b[0]).hypot(a[1] - b[1]))
        .fold(0.0, f64::max)
}

fn run(opt: &Options) -> Result<Report, Box<dyn std::error::Error>> {
    let sc = preset(&opt.scenario)?;
    let (sim, init) = sc.build(None)?;
    let plant = sim.plant;
    let mut ctl = AdaptiveSampled::build(
        sim.tracker,
        init.theta_d.as_slice(),
        init.theta_k.as_slice(),
        init.theta_z.as_slice(),
        Adaptation::ALL,
    )?;
    let (n, m) = (sc.q0.len(), sc.points.len());
    let period = 1.0 / opt.rate_hz;
    let substeps = 4;
    let h = period / substeps as f64;
    let periods = (opt.duration * opt.rate_hz).round() as usize;

    let mut rk4 = Rk4Plant::new(&plant, &sc.q0, &sc.qd0);
    let mut z = vec![0.0; m];
    let (mut x, mut xdot) = (vec![0.0; 2 * m], vec![0.0; 2 * m]);
    rk4.observe(&mut z, &mut x, &mut xdot)
        .map_err(|c| format!("{c:?}"))?;
    let shared = Mutex::new(Shared {
        q: sc.q0.clone(),
        qd: sc.qd0.clone(),
        x: x.clone(),
        xdot: xdot.clone(),
        u: vec![0.0; n],
    });
    let stop = AtomicBool::new(false);
    // lockstep: the periods whose torque was handed over, and those the plant integrated
    let (sent_periods, stepped_periods) = (AtomicUsize::new(0), AtomicUsize::new(0));
    let wait_for = |count: &AtomicUsize, k: usize| {
        while opt.lockstep && count.load(Ordering::Acquire) < k && !stop.load(Ordering::Relaxed) {
            std::thread::yield_now();
        }
    };

    // every buffer of both loops, allocated before they start
    let mut cmd = Command::new(n, m, ctl.n_estimates());
    let (mut q, mut qd) = (vec![0.0; n], vec![0.0; n]);
    let mut wake_us = vec![0.0; periods];
    let mut compute_us = vec![0.0; periods];
    let (mut misses, mut error_first, mut error_last) = (0, f64::NAN, f64::NAN);
    let t0 = Instant::now() + Duration::from_millis(5);
    let at = |k: usize, dt: f64| t0 + Duration::from_secs_f64(k as f64 * dt);

    let plant_steps = std::thread::scope(|s| -> Result<usize, Box<dyn std::error::Error>> {
        let plant_thread = s.spawn(|| -> Result<usize, String> {
            let mut u = vec![0.0; n];
            let mut k = 0;
            let mut plant = || -> Result<(), String> {
                while !stop.load(Ordering::Relaxed) {
                    if let Some(wait) = at(k, h).checked_duration_since(Instant::now()) {
                        std::thread::sleep(wait);
                    }
                    wait_for(&sent_periods, k / substeps + 1);
                    if stop.load(Ordering::Relaxed) {
                        break;
                    }
                    u.copy_from_slice(&shared.lock().map_err(|e| e.to_string())?.u);
                    let plant_err = |c| format!("the plant stopped at step {k}: {c:?}");
                    rk4.step(&u, h).map_err(plant_err)?;
                    rk4.observe(&mut z, &mut x, &mut xdot).map_err(plant_err)?;
                    let mut sh = shared.lock().map_err(|e| e.to_string())?;
                    sh.q.copy_from_slice(rk4.q());
                    sh.qd.copy_from_slice(rk4.qd());
                    sh.x.copy_from_slice(&x);
                    sh.xdot.copy_from_slice(&xdot);
                    drop(sh);
                    k += 1;
                    if k % substeps == 0 {
                        stepped_periods.store(k / substeps, Ordering::Release);
                    }
                }
                Ok(())
            };
            let r = plant();
            stop.store(true, Ordering::Relaxed); // the control loop stops waiting for it too
            r.map(|()| k)
        });
        let mut xm = vec![0.0; 2 * m];
        let mut xdm = vec![0.0; 2 * m];
        let mut control = || -> Result<(), String> {
            for k in 0..periods {
                let release = at(k, period);
                if let Some(wait) = release.checked_duration_since(Instant::now()) {
                    std::thread::sleep(wait);
                }
                let woke = Instant::now();
                wait_for(&stepped_periods, k);
                if stop.load(Ordering::Relaxed) {
                    return Err("the plant thread stopped".into());
                }
                {
                    let sh = shared.lock().map_err(|e| e.to_string())?;
                    q.copy_from_slice(&sh.q);
                    qd.copy_from_slice(&sh.qd);
                    xm.copy_from_slice(&sh.x);
                    xdm.copy_from_slice(&sh.xdot);
                }
                let meas = MultiMeasurement {
                    t: k as f64 * period,
                    q: &q,
                    qd: &qd,
                    x: &xm,
                    xdot: &xdm,
                };
                ctl.update(&meas, period, &mut cmd)
                    .map_err(|c| format!("the controller stopped at t = {}: {c:?}", meas.t))?;
                let computed = Instant::now();
                shared
                    .lock()
                    .map_err(|e| e.to_string())?
                    .u
                    .copy_from_slice(&cmd.u);
                sent_periods.store(k + 1, Ordering::Release);
                let sent = Instant::now();
                wake_us[k] = (woke - release).as_secs_f64() * 1e6;
                compute_us[k] = (computed - woke).as_secs_f64() * 1e6;
                if sent - release > opt.deadline {
                    misses += 1;
                }
                error_last = image_error(&xm, &cmd.x_d);
                if k == 0 {
                    error_first = error_last;
                }
            }
            Ok(())
        };
        let result = control();
        // the plant thread stops on every way out of the control loop
        stop.store(true, Ordering::Relaxed);
        let steps = plant_thread
            .join()
            .map_err(|_| "the plant thread panicked")??;
        result?;
        Ok(steps)
    })?;
    wake_us.sort_by(f64::total_cmp);
    compute_us.sort_by(f64::total_cmp);
    Ok(Report {
        periods,
        misses,
        wake_us,
        compute_us,
        error_first,
        error_last,
        plant_steps,
    })
}

fn quantile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

fn parse(args: &[String]) -> Result<Options, String> {
    let mut opt = Options {
        scenario: "ur5-triangle".into(),
        duration: 2.0,
        rate_hz: 1000.0,
        deadline: Duration::ZERO,
        lockstep: false,
    };
    let mut deadline_us = None;
    let mut it = args.iter();
    while let Some(a) = it.next() {
        let mut value = |what: &str| -> Result<String, String> {
            it.next().cloned().ok_or(format!("{a} needs {what}"))
        };
        let number = |v: String| v.parse::<f64>().map_err(|e| format!("{a}: {e}"));
        match a.as_str() {
            "--duration" => opt.duration = number(value("seconds")?)?,
            "--rate" => opt.rate_hz = number(value("Hz")?)?,
            "--deadline-us" => deadline_us = Some(number(value("microseconds")?)?),
            "--scenario" => opt.scenario = value("a chain preset's name")?,
            "--lockstep" => opt.lockstep = true,
            other => return Err(format!("unknown argument {other}")),
        }
    }
    if !(opt.duration > 0.0 && opt.duration.is_finite()) {
        return Err("--duration: a finite number of seconds > 0".into());
    }
    if !(opt.rate_hz > 0.0 && opt.rate_hz <= 1e5) {
        return Err("--rate: a rate in (0, 100000] Hz".into());
    }
    let us = deadline_us.unwrap_or(1e6 / opt.rate_hz);
    if !(us > 0.0 && us.is_finite()) {
        return Err("--deadline-us: a finite number > 0".into());
    }
    opt.deadline = Duration::from_secs_f64(us * 1e-6);
    Ok(opt)
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let opt = match parse(&args) {
        Ok(o) => o,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(2);
        }
    };
    match run(&opt) {
        Ok(r) => {
            println!(
                "{} at {} Hz for {} s: {} periods, {} plant steps",
                opt.scenario, opt.rate_hz, opt.duration, r.periods, r.plant_steps
            );
            println!(
                "image error {:.1} px at t = 0, {:.2} px at the end",
                r.error_first, r.error_last
            );
            for (what, v) in [
                ("wake-up latency", &r.wake_us),
                ("controller", &r.compute_us),
            ] {
                println!(
                    "{what:16} median {:7.1} us, p99 {:7.1} us, p99.9 {:7.1} us, max {:7.1} us",
                    quantile(v, 0.5),
                    quantile(v, 0.99),
                    quantile(v, 0.999),
                    quantile(v, 1.0)
                );
            }
            println!(
                "deadline misses (torque later than {:.0} us after the release): {} of {}",
                opt.deadline.as_secs_f64() * 1e6,
                r.misses,
                r.periods
            );
        }
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(1);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A fifth of a second of the loop (CI runs it), in lockstep so that a loaded machine's
    /// scheduler cannot hold one torque for many periods: every period ran, the controller
    /// never stopped and the plant integrated every period. Timing is reported, never asserted.
    #[test]
    fn the_loop_runs_briefly() {
        let args = ["--duration", "0.2", "--lockstep"].map(String::from);
        let r = run(&parse(&args).unwrap()).unwrap();
        assert_eq!(r.periods, 200);
        assert_eq!(r.wake_us.len(), 200);
        assert!(r.plant_steps >= 4 * 199);
        assert!(r.error_first.is_finite() && r.error_last.is_finite());
        assert!(r.misses <= r.periods);
    }

    #[test]
    fn bad_arguments_are_refused() {
        for args in [
            vec!["--duration", "0"],
            vec!["--rate", "nan"],
            vec!["--deadline-us", "-1"],
            vec!["--what"],
            vec!["--duration"],
        ] {
            let args: Vec<String> = args.into_iter().map(String::from).collect();
            assert!(parse(&args).is_err(), "{args:?}");
        }
    }
}
