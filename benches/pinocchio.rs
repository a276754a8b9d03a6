//! avservo's chain dynamics kernels against Pinocchio's, in one process on one CPU: CRBA (the
//! mass matrix), ABA (forward dynamics), RNEA (`M a + C qd + g`; avservo's Slotine–Li pass
//! with `v = qd`) and the joint-torque regressor, on the UR5 and the PUMA 560.
//!
//! Pinocchio's kernels come from `benches/pinocchio/kernels.cpp`, a small C interface over
//! the header-only Pinocchio of the `pin` wheel, built by `benches/pinocchio/build.sh` into
//! `target/pinocchio/libavs_pin.so` (or the library named by `AVSERVO_PINOCCHIO_LIB`) and
//! loaded here with `dlopen`. Without it the bench says how to build it and stops.
//!
//! Each round times `ITERS` calls of a kernel on each side, alternating two configurations
//! (so every call computes its sines); the table shows the medians over the rounds of the time
//! per call and of the round's ratio avservo / Pinocchio (below 1: avservo is faster; a round
//! times both sides back to back, so a load that comes and goes moves both). Before timing, the
//! two sides' results are compared (the largest difference is printed), so both compute the
//! same thing.

use std::ffi::{c_char, c_int, c_void, CString};

use avservo::models::robot::chain::dynamics::Dynamics;
use avservo::models::robot::chain::presets::{puma560, ur5};
use avservo::models::robot::chain::SerialChain;

extern "C" {
    fn dlopen(filename: *const c_char, flag: c_int) -> *mut c_void;
    fn dlsym(handle: *mut c_void, symbol: *const c_char) -> *mut c_void;
}

type NewFn = unsafe extern "C" fn(
    c_int,
    *const f64,
    *const f64,
    *const f64,
    *const f64,
    *const f64,
) -> *mut c_void;
type TimeFn = unsafe extern "C" fn(
    *mut c_void,
    c_int,
    *const f64,
    *const f64,
    *const f64,
    *const f64,
    i64,
    *mut f64,
) -> f64;
type FreeFn = unsafe extern "C" fn(*mut c_void);

/// Rounds and calls per round, unless given as the bench's two numeric arguments
/// (`cargo bench --bench pinocchio -- 3 1000`, e.g. under a profiler).
const ROUNDS: usize = 21;
const ITERS: usize = 20_000;

/// Pinocchio's side: the loaded library and a model of one chain.
struct Pin {
    model: *mut c_void,
    time: TimeFn,
    free: FreeFn,
    n: usize,
}

impl Pin {
    fn new(lib: *mut c_void, chain: &SerialChain) -> Pin {
        let sym = |name: &str| {
            let c = CString::new(name).expect("a symbol name");
            // SAFETY: `lib` is a handle from dlopen; the name is NUL-terminated
            let p = unsafe { dlsym(lib, c.as_ptr()) };
            assert!(!p.is_null(), "{name} not found in the Pinocchio library");
            p
        };
        // SAFETY: the symbols are the C functions of kernels.cpp with these signatures
        let (new, time, free): (NewFn, TimeFn, FreeFn) = unsafe {
            (
                std::mem::transmute::<*mut c_void, NewFn>(sym("avs_pin_new")),
                std::mem::transmute::<*mut c_void, TimeFn>(sym("avs_pin_time")),
                std::mem::transmute::<*mut c_void, FreeFn>(sym("avs_pin_free")),
            )
        };
        let n = chain.dof();
        let (mut origins, mut axes, mut params, mut arm) = (vec![], vec![], vec![], vec![]);
        for (j, l) in chain.joints.iter().zip(&chain.links) {
            let r = j.origin.rotation.to_rotation_matrix().into_inner();
            for i in 0..3 {
                for k in 0..3 {
                    origins.push(r[(i, k)]);
                }
            }
            origins.extend(j.origin.translation.vector.iter());
            axes.extend(j.axis.iter());
            params.extend(l.0.iter());
            arm.push(j.armature);
        }
        // SAFETY: the arrays hold n joints' data in the layout kernels.cpp reads
        let model = unsafe {
            new(
                n as c_int,
                origins.as_ptr(),
                axes.as_ptr(),
                params.as_ptr(),
                arm.as_ptr(),
                chain.gravity.as_ptr(),
            )
        };
        Pin {
            model,
            time,
            free,
            n,
        }
    }

    /// Kernel `k` (0 CRBA, 1 ABA, 2 RNEA, 3 regressor): ns per call and the last result.
    fn run(
        &self,
        k: i32,
        q: &[Vec<f64>; 2],
        v: &[f64],
        x: &[f64],
        iters: usize,
    ) -> (f64, Vec<f64>) {
        let n = self.n;
        let mut out = vec![0.0; 10 * n * n];
        // SAFETY: every array has the n (or 10 n^2) entries kernels.cpp reads or writes
        let ns = unsafe {
            (self.time)(
                self.model,
                k,
                q[0].as_ptr(),
                q[1].as_ptr(),
                v.as_ptr(),
                x.as_ptr(),
                iters as i64,
                out.as_mut_ptr(),
            )
        };
        (ns, out)
    }
}

impl Drop for Pin {
    fn drop(&mut self) {
        // SAFETY: the model came from avs_pin_new and is freed once
        unsafe { (self.free)(self.model) }
    }
}

/// avservo's kernel `k` on `q` (the others as [`Pin::run`]): its result, column-major.
fn avservo_kernel<'d>(
    d: &'d mut Dynamics,
    c: &SerialChain,
    k: i32,
    q: &[f64],
    v: &[f64],
    x: &[f64],
) -> &'d [f64] {
    match k {
        0 => d.mass_matrix(c, q).as_slice(),
        1 => d
            .forward_dynamics(c, q, v, x)
            .expect("a valid chain")
            .as_slice(),
        2 => d.slotine_li(c, q, v, v, x).as_slice(),
        _ => d.regressor(c, q, v, v, x).as_slice(),
    }
}

/// [`avservo_kernel`]'s result as Pinocchio's has it (the regressor's first 10 n columns:
/// Pinocchio's has no armature or friction columns).
fn avservo_result(
    d: &mut Dynamics,
    c: &SerialChain,
    k: i32,
    q: &[f64],
    v: &[f64],
    x: &[f64],
) -> Vec<f64> {
    let n = c.dof();
    let r = avservo_kernel(d, c, k, q, v, x);
    r[..r.len().min(10 * n * n)].to_vec()
}

/// ns per call of `iters` calls of avservo's kernel `k`, alternating the configurations.
fn time_avservo(
    d: &mut Dynamics,
    c: &SerialChain,
    k: i32,
    q: &[Vec<f64>; 2],
    v: &[f64],
    x: &[f64],
    iters: usize,
) -> f64 {
    let mut sink = 0.0;
    let t0 = std::time::Instant::now();
    for it in 0..iters {
        let qi = std::hint::black_box(&q[(it + 1) & 1]);
        sink += avservo_kernel(d, c, k, qi, v, x)[0];
    }
    let el = t0.elapsed();
    std::hint::black_box(sink);
    el.as_secs_f64() * 1e9 / iters as f64
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn compare(lib: *mut c_void, name: &str, chain: &SerialChain, rounds: usize, iters: usize) {
    // Pinocchio models no viscous friction: both sides run the chain without it
    let mut chain = chain.clone();
    chain.joints.iter_mut().for_each(|j| j.friction = 0.0);
    let n = chain.dof();
    let f = |k: f64| -> Vec<f64> {
        (0..n)
            .map(|i| (0.37 * (i as f64 + 1.0) * k).sin())
            .collect()
    };
    let q0 = f(1.0);
    let q = [q0.clone(), q0.iter().map(|x| x + 1e-3).collect()];
    let (v, a, u) = (f(2.0), f(4.0), f(5.0));
    let pin = Pin::new(lib, &chain);
    let mut d = Dynamics::new(&chain);
    let kernels = [
        (0, "CRBA (mass matrix)", &a),
        (1, "ABA (forward dynamics)", &u),
        (2, "RNEA (M a + C qd + g)", &a),
        (3, "joint-torque regressor", &a),
    ];
    println!("\n{name} ({n} joints), median of {rounds} rounds of {iters} calls");
    println!("| kernel | avservo | Pinocchio | avservo / Pinocchio | largest difference |");
    println!("|---|---:|---:|---:|---:|");
    for (k, what, x) in kernels {
        // one call runs at q[1]
        let (_, pin_out) = pin.run(k, &q, &v, x, 1);
        let ours = avservo_result(&mut d, &chain, k, &q[1], &v, x);
        let diff = ours
            .iter()
            .zip(&pin_out)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        let scale = pin_out.iter().fold(1.0f64, |m, b| m.max(b.abs()));
        assert!(
            diff <= 1e-9 * scale,
            "{name} {what}: avservo and Pinocchio differ by {diff:e}"
        );
        let (mut ta, mut tp, mut ratio) = (vec![], vec![], vec![]);
        for _ in 0..rounds {
            let a = time_avservo(&mut d, &chain, k, &q, &v, x, iters);
            let p = pin.run(k, &q, &v, x, iters).0;
            ta.push(a);
            tp.push(p);
            ratio.push(a / p);
        }
        println!(
            "| {what} | {:.3} us | {:.3} us | {:.2} | {diff:.1e} |",
            median(ta) / 1e3,
            median(tp) / 1e3,
            median(ratio)
        );
    }
}

fn main() {
    let path = std::env::var("AVSERVO_PINOCCHIO_LIB").unwrap_or_else(|_| {
        concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/target/pinocchio/libavs_pin.so"
        )
        .into()
    });
    if !std::path::Path::new(&path).exists() {
        println!(
            "{path} not found: build it with `bash benches/pinocchio/build.sh` (needs the `pin` \
             package and Eigen 3.4 headers), or name it in AVSERVO_PINOCCHIO_LIB"
        );
        return;
    }
    let c = CString::new(path.clone()).expect("a path");
    // SAFETY: a NUL-terminated path; RTLD_NOW = 2
    let lib = unsafe { dlopen(c.as_ptr(), 2) };
    assert!(!lib.is_null(), "dlopen({path}) failed");
    let nums: Vec<usize> = std::env::args().filter_map(|a| a.parse().ok()).collect();
    let (rounds, iters) = match nums[..] {
        [r, i, ..] => (r.max(1), i.max(1)),
        _ => (ROUNDS, ITERS),
    };
    compare(lib, "UR5", &ur5().0, rounds, iters);
    compare(lib, "PUMA 560", &puma560().0, rounds, iters);
}
