//! The memory a run or a batch records, checked before anything is allocated, and the
//! recorders' allocations made fallible.
//!
//! A recorded run holds `rows x columns` numbers of 8 bytes ([`record_bytes`]); a batch holds
//! the records of all its runs at once. [`check`] refuses an estimate above the limit with a
//! [`Error::Config`] that names the estimate, the limit and the knob that shrinks it. The limit
//! is, by default, [`DEFAULT_FRACTION`] of the memory available now (`MemAvailable` of
//! `/proc/meminfo` on Linux, [`FALLBACK_AVAILABLE`] elsewhere), or what [`set_limit`] gave.
//!
//! Every large buffer of a recorder is reserved with `try_reserve_exact` ([`reserve`]), so an
//! allocation the system refuses is an [`Error::Memory`] (Python's `MemoryError`), never an
//! abort.

use std::sync::atomic::{AtomicU64, Ordering};

use crate::algebra::error::{Error, Result};

/// The default limit: this fraction of the memory available when a run starts.
pub const DEFAULT_FRACTION: f64 = 0.5;

/// The available memory assumed where `/proc/meminfo` cannot be read (4 GiB).
pub const FALLBACK_AVAILABLE: f64 = 4.0 * 1024.0 * 1024.0 * 1024.0;

/// The limit set by [`set_limit`], as `f64` bits; NaN: the default.
static LIMIT: AtomicU64 = AtomicU64::new(0x7ff8_0000_0000_0000);

/// Sets the limit in bytes (`Some(b)`, `b > 0`; `f64::INFINITY` turns the check off), or goes
/// back to the default ([`DEFAULT_FRACTION`] of the available memory) with `None`.
pub fn set_limit(bytes: Option<f64>) -> Result<()> {
    let v = match bytes {
        None => f64::NAN,
        Some(b) if b > 0.0 && !b.is_nan() => b,
        Some(b) => {
            return Err(Error::config(
                "memory_limit",
                "a number of bytes > 0 (inf: no limit), or None for the default",
                b,
            ))
        }
    };
    LIMIT.store(v.to_bits(), Ordering::Relaxed);
    Ok(())
}

/// The memory available now (bytes): `MemAvailable` of `/proc/meminfo`, or
/// [`FALLBACK_AVAILABLE`] where it cannot be read.
pub fn available() -> f64 {
    std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("MemAvailable:"))
                .and_then(|v| v.trim().strip_suffix("kB"))
                .and_then(|v| v.trim().parse::<f64>().ok())
        })
        .map(|kb| kb * 1024.0)
        .unwrap_or(FALLBACK_AVAILABLE)
}

/// The limit in force (bytes) and where it comes from.
pub fn limit() -> (f64, &'static str) {
    let v = f64::from_bits(LIMIT.load(Ordering::Relaxed));
    if v.is_nan() {
        (
            DEFAULT_FRACTION * available(),
            "50 % of the available memory (avservo.set_memory_limit changes it)",
        )
    } else {
        (v, "set by avservo.set_memory_limit")
    }
}

/// The bytes of a record of `rows` rows of `columns` numbers (8 bytes each), as `f64` so that
/// no product overflows.
pub fn record_bytes(rows: f64, columns: usize) -> f64 {
    rows * columns as f64 * 8.0
}

/// A byte count for a message (MB or GB).
pub fn human(bytes: f64) -> String {
    if bytes >= 1e9 {
        format!("{:.2} GB", bytes / 1e9)
    } else {
        format!("{:.1} MB", bytes / 1e6)
    }
}

/// Refuses an estimate above the limit, with a [`Error::Config`] naming `field` (the knob the
/// user turns), the estimate and the limit; `how` says how to shrink it.
pub fn check(bytes: f64, field: &str, what: &str, how: &str) -> Result<()> {
    let (lim, source) = limit();
    if bytes.is_finite() && bytes <= lim {
        return Ok(());
    }
    Err(Error::config(
        field,
        format!(
            "a record within the memory limit of {} ({source}); {how}",
            human(lim)
        ),
        format!("{what}: an estimated {}", human(bytes)),
    ))
}

/// Reserves room for `additional` more numbers in `v` (`try_reserve_exact`): the system's
/// refusal is an [`Error::Memory`] naming `what`, never an abort.
pub fn reserve<T>(v: &mut Vec<T>, additional: usize, what: &str) -> Result<()> {
    v.try_reserve_exact(additional).map_err(|_| Error::Memory {
        what: what.to_string(),
        bytes: additional as f64 * std::mem::size_of::<T>() as f64,
    })
}

/// [`reserve`] for `rows` rows of `width` numbers (the product checked for overflow).
pub fn reserve_rows<T>(v: &mut Vec<T>, rows: usize, width: usize, what: &str) -> Result<()> {
    match rows.checked_mul(width) {
        Some(k) => reserve(v, k, what),
        None => Err(Error::Memory {
            what: what.to_string(),
            bytes: rows as f64 * width as f64 * std::mem::size_of::<T>() as f64,
        }),
    }
}

#[cfg(test)]
mod tests;
