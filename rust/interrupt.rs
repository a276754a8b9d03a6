//! Stopping long runs when asked (Ctrl-C): every loop polls [`requested`] between steps, at
//! most every [`POLL_INTERVAL`] of wall time, and stops with [`crate::Error::Interrupted`].
//!
//! The request comes from [`request`], which any thread can call: the Python bindings run every
//! loop on a worker thread while the calling thread checks Python's signal flag (only the main
//! thread can) and requests the stop on Ctrl-C ([`run_polled`]). [`clear`] withdraws a request
//! before a new top-level call.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// The longest wall time between two polls of a running loop.
pub const POLL_INTERVAL: Duration = Duration::from_millis(20);

static CANCEL: AtomicBool = AtomicBool::new(false);

/// Asks every running loop to stop.
pub fn request() {
    CANCEL.store(true, Ordering::Relaxed);
}

/// Withdraws a request (before a new run starts).
pub fn clear() {
    CANCEL.store(false, Ordering::Relaxed);
}

/// Whether a stop was requested.
#[inline]
pub fn requested() -> bool {
    CANCEL.load(Ordering::Relaxed)
}

/// Runs `body` on a worker thread while this thread calls `poll` every 10 ms; a `true` from
/// `poll` requests the stop (the body's loops then end within [`POLL_INTERVAL`] plus one
/// step). A panic of the body is resumed here.
pub fn run_polled<T: Send>(poll: impl Fn() -> bool, body: impl FnOnce() -> T + Send) -> T {
    clear();
    std::thread::scope(|s| {
        let h = s.spawn(body);
        while !h.is_finished() {
            std::thread::park_timeout(Duration::from_millis(10));
            if !requested() && poll() {
                request();
            }
        }
        match h.join() {
            Ok(v) => v,
            Err(e) => std::panic::resume_unwind(e),
        }
    })
}

/// A loop's clock for polling: cheap to tick at every step, it polls [`requested`] once
/// [`POLL_INTERVAL`] has passed since the last poll (and every 64 ticks it looks at the clock).
#[derive(Debug)]
pub struct Watch {
    ticks: u32,
    last: Instant,
}

impl Default for Watch {
    fn default() -> Self {
        Self::new()
    }
}

impl Watch {
    pub fn new() -> Self {
        Watch {
            ticks: 0,
            last: Instant::now(),
        }
    }

    /// One step of the loop: whether it should stop.
    #[inline]
    pub fn tick(&mut self) -> bool {
        self.ticks = self.ticks.wrapping_add(1);
        if self.ticks % 64 != 0 {
            return false;
        }
        let now = Instant::now();
        if now.duration_since(self.last) < POLL_INTERVAL {
            return false;
        }
        self.last = now;
        requested()
    }
}
