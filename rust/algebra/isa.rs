//! Run-time choice of the instruction set for the hot loop.
//!
//! The crate is compiled for the portable x86-64 baseline (SSE2), so a wheel runs on any
//! x86-64 CPU. On CPUs of the x86-64-v3 level (AVX2, BMI1/2, FMA, F16C, LZCNT, MOVBE: Intel
//! Haswell and AMD Excavator/Zen onwards) the closed-loop vector field of
//! [`crate::loops::multisim::MultiSim`] and the Section IV evaluation
//! [`crate::control::multi::MultiTracker::evaluate`] run a second copy of the same code compiled
//! for that level (about 8 % faster for the 6-joint, 3-point step; see docs/performance.md).
//!
//! Both copies give **bit-identical** results: Rust never contracts `a * b + c` into a fused
//! multiply-add (only an explicit `mul_add` would, and the loop has none), and LLVM keeps the
//! order of floating-point operations when it vectorises, so the wider instructions change
//! the speed and never the arithmetic (tested on every preset, `tests/core/isa.rs`).
//!
//! The choice is made once per process from the CPU's features; the environment variable
//! `AVSERVO_ISA=baseline` forces the portable copy (for comparison or debugging).

use std::sync::OnceLock;

/// An instruction-set level the hot loop is compiled for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Isa {
    /// The portable x86-64 (or other target's) baseline.
    Baseline,
    /// x86-64-v3 (AVX2, BMI1/2, FMA, F16C, LZCNT, MOVBE).
    X86_64V3,
}

impl Isa {
    /// Whether this CPU can run code compiled for `self`.
    pub fn supported(self) -> bool {
        match self {
            Isa::Baseline => true,
            Isa::X86_64V3 => v3_supported(),
        }
    }

    /// Its name: `"baseline"` or `"x86-64-v3"`.
    pub fn name(self) -> &'static str {
        match self {
            Isa::Baseline => "baseline",
            Isa::X86_64V3 => "x86-64-v3",
        }
    }
}

#[cfg(target_arch = "x86_64")]
fn v3_supported() -> bool {
    static V3: OnceLock<bool> = OnceLock::new();
    *V3.get_or_init(detect_v3)
}

#[cfg(target_arch = "x86_64")]
fn detect_v3() -> bool {
    std::arch::is_x86_feature_detected!("avx")
        && std::arch::is_x86_feature_detected!("avx2")
        && std::arch::is_x86_feature_detected!("bmi1")
        && std::arch::is_x86_feature_detected!("bmi2")
        && std::arch::is_x86_feature_detected!("fma")
        && std::arch::is_x86_feature_detected!("f16c")
        && std::arch::is_x86_feature_detected!("lzcnt")
        && std::arch::is_x86_feature_detected!("movbe")
}

#[cfg(not(target_arch = "x86_64"))]
fn v3_supported() -> bool {
    false
}

/// The level the hot loop uses in this process: x86-64-v3 when the CPU has it, unless
/// `AVSERVO_ISA=baseline` is set (read once).
pub fn preferred() -> Isa {
    static CHOICE: OnceLock<Isa> = OnceLock::new();
    *CHOICE.get_or_init(|| {
        let forced = std::env::var("AVSERVO_ISA").is_ok_and(|v| v == "baseline");
        if !forced && Isa::X86_64V3.supported() {
            Isa::X86_64V3
        } else {
            Isa::Baseline
        }
    })
}

/// Defines an `unsafe fn` compiled with the x86-64-v3 target features (on x86-64 only). Its
/// body should call an `#[inline(always)]` function whose callees are `#[inline(always)]` too:
/// the whole computation is then compiled a second time for that level (a call that is not
/// inlined runs the callee's baseline copy). The caller must check [`Isa::supported`] first
/// (the [`Isa`] values that [`preferred`] and the `set_isa` methods hand out are).
macro_rules! v3_fn {
    ($(#[$m:meta])* $vis:vis unsafe fn $name:ident $args:tt -> $ret:ty $body:block) => {
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx,avx2,bmi1,bmi2,fma,f16c,lzcnt,movbe")]
        $(#[$m])*
        $vis unsafe fn $name $args -> $ret $body
    };
}
pub(crate) use v3_fn;
