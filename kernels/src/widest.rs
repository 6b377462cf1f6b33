//! `widest!`: one kernel body compiled for the baseline, AVX2 + FMA and AVX-512, picked at run
//! time.

/// Defines `fn $name` over one body compiled three times and picked at run time: for AVX-512
/// or AVX2 + FMA when the CPU has them (the kernels are plain loops that the compiler
/// vectorises to the widest registers it may use; the build's baseline is SSE2), otherwise for
/// the baseline.
macro_rules! widest {
    ($(#[$doc:meta])* fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)? $body:block) => {
        $(#[$doc])*
        #[allow(clippy::too_many_arguments)]
        fn $name($($arg: $ty),*) $(-> $ret)? {
            #[inline(always)]
            #[allow(clippy::too_many_arguments)]
            fn body($($arg: $ty),*) $(-> $ret)? $body
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f,avx2,fma")]
                #[allow(clippy::too_many_arguments)]
                fn avx512($($arg: $ty),*) $(-> $ret)? {
                    body($($arg),*)
                }
                #[target_feature(enable = "avx2,fma")]
                #[allow(clippy::too_many_arguments)]
                fn avx2($($arg: $ty),*) $(-> $ret)? {
                    body($($arg),*)
                }
                match $crate::widest::level() {
                    // SAFETY: the CPU has the features `avx512` is compiled for.
                    $crate::widest::Level::Avx512 => return unsafe { avx512($($arg),*) },
                    // SAFETY: the CPU has the features `avx2` is compiled for.
                    $crate::widest::Level::Avx2 => return unsafe { avx2($($arg),*) },
                    $crate::widest::Level::Baseline => {}
                }
            }
            body($($arg),*)
        }
    };
}

/// The widest instruction set `widest!`'s kernels have a build for that this CPU runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
pub(crate) enum Level {
    /// AVX-512F with AVX2 and FMA.
    Avx512,
    /// AVX2 with FMA.
    Avx2,
    /// The build's baseline (SSE2 on x86_64).
    Baseline,
}

/// This CPU's [`Level`] (the standard library caches the detection).
#[inline]
pub(crate) fn level() -> Level {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            return Level::Avx512;
        }
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            return Level::Avx2;
        }
    }
    Level::Baseline
}

/// The instruction set that the kernels built by `widest!` run with on this CPU: `"avx512"`
/// (AVX-512F with AVX2 and FMA), `"avx2"` (with FMA) or `"baseline"`.
pub fn simd() -> &'static str {
    match level() {
        Level::Avx512 => "avx512",
        Level::Avx2 => "avx2",
        Level::Baseline => "baseline",
    }
}
