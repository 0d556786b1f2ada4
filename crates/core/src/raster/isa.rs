//! Which vector instructions the mapping loops run with, chosen at run time.
//!
//! The build targets x86-64-v2 (SSE4.2: `.cargo/config.toml`), which every x86 mining
//! controller of the last decade runs. The per-point cell arithmetic of
//! [`super::Occupancy`] is written lane by lane so that the compiler vectorises it; on a
//! machine with AVX2 or AVX-512 the same source is compiled a second and third time with
//! those enabled and picked when the CPU has them: 2, 4 or 8 points per instruction.
//! The occupancy layer's clearing runs the same way (scalar code, a few per cent from
//! the wider encodings).
//! The results are the same to the bit: the loops use only IEEE adds, multiplies,
//! compares and floors, which round the same at every width (Rust never fuses a
//! multiply and an add on its own).
//!
//! Written by hand rather than with a dispatch crate: it is one function per level,
//! and the crates that do this (`multiversion`, `pulp`) bring proc macros or a SIMD
//! abstraction that this one loop does not need.

use std::sync::atomic::{AtomicU8, Ordering};

/// A level of vector instructions, lowest first.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, serde::Serialize)]
pub enum Isa {
    /// The build's own target (x86-64-v2 here: SSE4.2; or any other architecture).
    Baseline,
    /// AVX2 (x86-64-v3).
    Avx2,
    /// AVX-512 F, DQ, VL and BW (x86-64-v4).
    Avx512,
}

impl Isa {
    /// The highest level this CPU runs.
    pub fn detected() -> Isa {
        #[cfg(target_arch = "x86_64")]
        {
            // Every feature the functions below enable, and those they imply
            // (avx512f brings fma and f16c along).
            if std::arch::is_x86_feature_detected!("avx512f")
                && std::arch::is_x86_feature_detected!("avx512dq")
                && std::arch::is_x86_feature_detected!("avx512vl")
                && std::arch::is_x86_feature_detected!("avx512bw")
                && std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma")
                && std::arch::is_x86_feature_detected!("f16c")
            {
                return Isa::Avx512;
            }
            if std::arch::is_x86_feature_detected!("avx2") {
                return Isa::Avx2;
            }
        }
        Isa::Baseline
    }

    /// The level the mapping loops use now: the detected one, or less after
    /// [`Isa::limit`].
    #[inline]
    pub fn current() -> Isa {
        match LEVEL.load(Ordering::Relaxed) {
            0 => Isa::Baseline,
            1 => Isa::Avx2,
            2 => Isa::Avx512,
            _ => {
                // First use: the detected level, unless `limit` got there first.
                let l = Isa::detected();
                match LEVEL.compare_exchange(u8::MAX, l as u8, Ordering::Relaxed, Ordering::Relaxed)
                {
                    Ok(_) => l,
                    Err(_) => Isa::current(),
                }
            }
        }
    }

    /// Caps the level for the whole process at `to` (or at the detected level, if
    /// lower): benchmarks and tests compare levels, and a controller may pin one.
    pub fn limit(to: Isa) {
        LEVEL.store(Isa::detected().min(to) as u8, Ordering::Relaxed);
    }
}

/// The current level as a number; `u8::MAX` until first asked.
static LEVEL: AtomicU8 = AtomicU8::new(u8::MAX);

/// Runs `f` compiled for the current level. `f` must be `#[inline(always)]` (closure
/// attribute) for its body to be compiled with the level's instructions.
#[inline(always)]
pub(crate) fn run<R>(f: impl FnOnce() -> R) -> R {
    #[cfg(target_arch = "x86_64")]
    {
        match Isa::current() {
            // SAFETY: `current()` is at most `detected()`, so the CPU has every feature
            // these functions are compiled for.
            Isa::Avx512 => return unsafe { run_avx512(f) },
            Isa::Avx2 => return unsafe { run_avx2(f) },
            Isa::Baseline => {}
        }
    }
    f()
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,avx512f,avx512dq,avx512vl,avx512bw")]
unsafe fn run_avx512<R>(f: impl FnOnce() -> R) -> R {
    f()
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn run_avx2<R>(f: impl FnOnce() -> R) -> R {
    f()
}
