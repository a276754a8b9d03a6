//! Stopping long runs when asked (Ctrl-C): every loop looks at the stop flag ([`requested`])
//! every [`CHECK_EVERY`] steps and stops with [`crate::Error::Interrupted`]; a batch looks at
//! it before each run too, so that a batch of short runs stops as quickly as one long run.
//!
//! The request comes from [`request`], which any thread can call: the Python bindings run every
//! loop on a worker thread while the calling thread checks Python's signal flag (only the main
//! thread can) every [`POLL_INTERVAL`] and requests the stop on Ctrl-C ([`run_polled`]).
//! [`clear`] withdraws a request before a new top-level call.
//!
//! The same look records how far a run has come: [`Watch::tick`] stores the simulated time
//! it is given, and [`progress`] reads it, with the number of [`run_polled`] calls so far,
//! from any thread (a progress bar polls it while the run goes on).

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

/// How often the calling thread of [`run_polled`] checks for a stop (Python's signal flag).
pub const POLL_INTERVAL: Duration = Duration::from_millis(10);

/// A loop looks at the stop flag once every this many steps. The flag is one relaxed atomic
/// load, so this costs nothing measurable, and 16 steps of any built-in plant take well under
/// a millisecond: a run stops within [`POLL_INTERVAL`] of Ctrl-C plus a few steps.
pub const CHECK_EVERY: u32 = 16;

static CANCEL: AtomicBool = AtomicBool::new(false);

/// The simulated time (s, as `f64` bits) a loop last reported to [`Watch::tick`]; 0 before any.
static PROGRESS: AtomicU64 = AtomicU64::new(0);

/// How many times [`run_polled`] has started a body.
static RUNS: AtomicU64 = AtomicU64::new(0);

/// Asks every running loop to stop.
pub fn request() {
    CANCEL.store(true, Ordering::Relaxed);
}

/// Withdraws a request (before a new run starts).
pub fn clear() {
    CANCEL.store(false, Ordering::Relaxed);
    PROGRESS.store(0, Ordering::Relaxed);
}

/// How many runs [`run_polled`] has started, and the simulated time (s) the latest loop has
/// reached, to within [`CHECK_EVERY`] steps (0 from [`clear`] until a loop reports). With
/// several loops at once (a batch) the time is the latest report of any of them.
pub fn progress() -> (u64, f64) {
    (
        RUNS.load(Ordering::Relaxed),
        f64::from_bits(PROGRESS.load(Ordering::Relaxed)),
    )
}

/// Whether a stop was requested.
#[inline]
pub fn requested() -> bool {
    CANCEL.load(Ordering::Relaxed)
}

/// Runs `body` on a worker thread while this thread calls `poll` every [`POLL_INTERVAL`]; a
/// `true` from `poll` requests the stop (the body's loops then end within [`CHECK_EVERY`]
/// steps). The worker wakes this thread as it ends, so a call returns when its body does, not
/// at the next poll (waiting for the poll had put a floor of [`POLL_INTERVAL`] under every
/// call). A panic of the body is resumed here.
pub fn run_polled<T: Send>(poll: impl Fn() -> bool, body: impl FnOnce() -> T + Send) -> T {
    clear();
    RUNS.fetch_add(1, Ordering::Relaxed);
    let done = AtomicBool::new(false);
    let wake = Wake {
        done: &done,
        caller: std::thread::current(),
    };
    std::thread::scope(|s| {
        let h = s.spawn(move || {
            let _wake = wake; // dropped when the body returns or unwinds
            body()
        });
        while !done.load(Ordering::Acquire) {
            std::thread::park_timeout(POLL_INTERVAL);
            if !done.load(Ordering::Acquire) && !requested() && poll() {
                request();
            }
        }
        let out = h.join();
        // the wake-up of a body that ended before this thread parked is still pending: taken
        // here, it cannot cut the next call's first wait short
        std::thread::park_timeout(Duration::ZERO);
        match out {
            Ok(v) => v,
            Err(e) => std::panic::resume_unwind(e),
        }
    })
}

/// Marks the body of [`run_polled`] done and wakes its caller, when dropped.
struct Wake<'a> {
    done: &'a AtomicBool,
    caller: std::thread::Thread,
}

impl Drop for Wake<'_> {
    fn drop(&mut self) {
        self.done.store(true, Ordering::Release);
        self.caller.unpark();
    }
}

/// A loop's check for a stop: cheap to tick at every step, it looks at [`requested`] every
/// [`CHECK_EVERY`] ticks (and then records the step's time for [`progress`]).
#[derive(Debug, Default)]
pub struct Watch {
    ticks: u32,
}

impl Watch {
    pub fn new() -> Self {
        Watch { ticks: 0 }
    }

    /// One step of the loop, at simulated time `t` (s): whether it should stop.
    #[inline]
    pub fn tick(&mut self, t: f64) -> bool {
        self.ticks = self.ticks.wrapping_add(1);
        if self.ticks % CHECK_EVERY != 0 {
            return false;
        }
        PROGRESS.store(t.to_bits(), Ordering::Relaxed);
        requested()
    }
}
