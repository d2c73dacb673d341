//! The instruction sets the slicer's hot loops are compiled for, chosen at run time.
//!
//! The workspace builds for the x86-64 baseline (SSE2, no FMA) so that one binary runs
//! everywhere. The loops that dominate a view — sampling a tile of the slice and combining
//! the bands over the slab — are compiled a second time with AVX2 + FMA, and the combine a
//! third time with AVX-512 (when built by Rust ≥ 1.89, whose AVX-512 target features it
//! needs: `build.rs`); each view runs the widest the CPU reports, except that the tiles stay
//! at AVX2 on AVX-512 CPUs ([`Isa::sampler`]: measured no faster, and slower for narrow
//! kernels). The portable build stays the reference: the
//! wider ones sum in another order and fuse multiply-adds, within 1e-6 relative of it (tests).
//! On aarch64, NEON with fused multiply-add is the baseline: the same loops written with its
//! intrinsics (`crate::lanes::Neon`) run without a run-time check, the portable build staying
//! the reference there too. Other architectures run the portable build.

use std::sync::OnceLock;

/// An instruction set a hot loop can run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Isa {
    /// The build target's baseline (x86-64: SSE2 without FMA).
    Portable,
    /// aarch64's NEON with fused multiply-add (its baseline).
    Neon,
    /// AVX2 with fused multiply-add.
    Avx2Fma,
    /// AVX-512F (and AVX2, FMA).
    Avx512,
}

impl Isa {
    pub const ALL: [Isa; 4] = [Isa::Portable, Isa::Neon, Isa::Avx2Fma, Isa::Avx512];

    pub fn name(self) -> &'static str {
        match self {
            Isa::Portable => "portable",
            Isa::Neon => "neon",
            Isa::Avx2Fma => "avx2+fma",
            Isa::Avx512 => "avx512f",
        }
    }

    /// Parses a name of [`Isa::name`] (also `avx2`, `avx512`).
    pub fn parse(s: &str) -> Option<Isa> {
        match s.trim().to_ascii_lowercase().as_str() {
            "portable" | "scalar" => Some(Isa::Portable),
            "neon" => Some(Isa::Neon),
            "avx2" | "avx2+fma" => Some(Isa::Avx2Fma),
            "avx512" | "avx512f" => Some(Isa::Avx512),
            _ => None,
        }
    }

    /// Whether this CPU runs it and this build has it.
    pub fn available(self) -> bool {
        match self {
            Isa::Portable => true,
            #[cfg(all(target_arch = "aarch64", target_feature = "neon"))]
            Isa::Neon => true,
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2Fma => {
                std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma")
            }
            #[cfg(all(target_arch = "x86_64", fvr_avx512))]
            Isa::Avx512 => std::is_x86_feature_detected!("avx512f") && Isa::Avx2Fma.available(),
            #[allow(unreachable_patterns)]
            _ => false,
        }
    }

    /// The set the slicer's sampling tiles run where this one is selected: AVX2 + FMA in
    /// place of AVX-512, which only the slab's band combine runs. Measured on both AVX-512
    /// hosts of BENCHMARKS.md ("Instruction-set dispatch"; "Narrow kernels' one-band sums,
    /// and AVX-512 for the combine only"): the AVX-512 build of the tiles was never faster
    /// than the AVX2 one by more than noise, and 1.5–1.65× slower for X-ray at kernel widths
    /// 3 and 4.
    pub fn sampler(self) -> Isa {
        match self {
            Isa::Avx512 => Isa::Avx2Fma,
            other => other,
        }
    }

    /// The widest set this CPU runs and this build has.
    pub fn best() -> Isa {
        static BEST: OnceLock<Isa> = OnceLock::new();
        *BEST.get_or_init(|| {
            Isa::ALL
                .into_iter()
                .rev()
                .find(|i| i.available())
                .unwrap_or(Isa::Portable)
        })
    }

    /// What the slicer runs by default: [`Isa::best`], or the narrower set named by the
    /// environment variable `FVR_ISA` (`portable`, `neon`, `avx2`, `avx512`) for comparisons;
    /// a name this CPU cannot run, or an unknown one, leaves the best (a wider set than the
    /// CPU has is never run).
    pub fn selected() -> Isa {
        static SELECTED: OnceLock<Isa> = OnceLock::new();
        *SELECTED.get_or_init(|| {
            std::env::var("FVR_ISA")
                .ok()
                .and_then(|v| Isa::parse(&v))
                .filter(|i| i.available())
                .unwrap_or_else(Isa::best)
        })
    }
}

impl std::fmt::Display for Isa {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Runs `$body::<generics…, L>(args)`, an `#[inline(always)]` function generic over the
/// [`crate::lanes::Lanes`] `L` it sums with, compiled for `$isa`: `$body::<…, Portable>`
/// directly, or through `$avx2` and `$avx512`, wrappers of the other generics that carry the
/// target features (`#[target_feature(enable = "avx2,fma")]`, and `"avx512f,avx2,fma"` under
/// `cfg(fvr_avx512)`) and only call `$body::<…, Avx2>` or `$body::<…, Avx512>`. `$isa`
/// must be [`Isa::available`]. On aarch64 `$body::<…, Neon>` is called directly (NEON is the
/// target's baseline: no wrapper, no target features to add).
macro_rules! run_as {
    ($isa:expr, $body:ident, $avx2:ident, $avx512:ident, <$($g:ty),*>, ($($arg:expr),* $(,)?)) => {
        match $isa {
            // SAFETY: the caller's `$isa` is available: this CPU runs the wrapper's features.
            #[cfg(all(target_arch = "x86_64", fvr_avx512))]
            $crate::isa::Isa::Avx512 => unsafe { $avx512::<$($g),*>($($arg),*) },
            // SAFETY: as above.
            #[cfg(target_arch = "x86_64")]
            $crate::isa::Isa::Avx2Fma => unsafe { $avx2::<$($g),*>($($arg),*) },
            #[cfg(all(target_arch = "aarch64", target_feature = "neon"))]
            $crate::isa::Isa::Neon => $body::<$($g,)* $crate::lanes::Neon>($($arg),*),
            _ => $body::<$($g,)* $crate::lanes::Portable>($($arg),*),
        }
    };
}
pub(crate) use run_as;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_the_best_is_available() {
        for i in Isa::ALL {
            assert_eq!(Isa::parse(i.name()), Some(i));
        }
        assert_eq!(Isa::parse("sve"), None);
        // The tiles' set: AVX2 in place of AVX-512, runnable wherever the selection is.
        assert_eq!(Isa::Avx512.sampler(), Isa::Avx2Fma);
        for i in Isa::ALL {
            assert!(i.sampler() <= i);
            assert!(!i.available() || i.sampler().available(), "{i}");
            if i != Isa::Avx512 {
                assert_eq!(i.sampler(), i);
            }
        }
        // Each architecture's own sets, and only those, are available.
        assert_eq!(Isa::Neon.available(), cfg!(target_arch = "aarch64"));
        if !cfg!(target_arch = "x86_64") {
            assert!(!Isa::Avx2Fma.available() && !Isa::Avx512.available());
        }
        assert!(Isa::best().available());
        assert!(Isa::selected() <= Isa::best());
        assert!(Isa::Portable.available());
    }
}
