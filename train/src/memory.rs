//! The allocator setting of an slr process.
//!
//! A training step at W = 256 allocates a few GiB in tensors of tens of MiB each (what the
//! backward pass keeps) and frees them at its end. glibc serves blocks that large with `mmap` and
//! unmaps them on free, so every step page-faults and zero-fills the same memory again (measured
//! here: a stage-3 step, batch 1, W = 256, 13.7-13.8 s with the default, 12.2 s without, and the
//! step times far less even). With `mmap` off for ordinary allocations and the heap never
//! trimmed, freed blocks are reused by the next step; the process keeps its peak memory.
//! Inference pays the same (measured: Depth Anything at 518 px 1.05 -> 0.89 s, its 3x3
//! convolution at 518 x 518 48 -> 26 ms, a 34 MB bilinear resize 35 -> 9 ms), so the `slr`
//! binary makes the setting at start for every command.

/// Keeps freed memory in the heap for the next step (glibc on Linux; elsewhere nothing). It is a
/// process-wide setting; [`crate::train`] calls it, and so does the `slr` binary at start.
pub fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        static ONCE: std::sync::Once = std::sync::Once::new();
        ONCE.call_once(|| {
            // SAFETY: `mallopt` only changes glibc's allocation parameters (-1: never trim).
            let ok = unsafe {
                libc::mallopt(libc::M_MMAP_MAX, 0) == 1
                    && libc::mallopt(libc::M_TRIM_THRESHOLD, -1) == 1
            };
            if !ok {
                tracing::debug!("mallopt refused the training allocator settings");
            }
        });
    }
}

/// Returns the heap's free pages to the system (glibc's `malloc_trim`; elsewhere nothing), so
/// that the resident memory is again what is in use (`slr bench` before each figure's peak).
pub fn release_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: `malloc_trim` only returns free memory of glibc's heap to the system.
    unsafe {
        libc::malloc_trim(0);
    }
}

/// The process's resident memory in MiB (Linux: `/proc/self/statm`; elsewhere `None`), for
/// the memory notes of a run's debug log.
pub fn resident_mib() -> Option<f64> {
    let statm = std::fs::read_to_string("/proc/self/statm").ok()?;
    let pages: f64 = statm.split_whitespace().nth(1)?.parse().ok()?;
    Some(pages * 4096.0 / (1024.0 * 1024.0))
}

/// Logs the resident memory at a phase of a run (debug level: `slr train -vv`).
pub fn note(phase: &str) {
    if let Some(mib) = resident_mib() {
        tracing::debug!("memory: {phase}: {mib:.0} MiB resident");
    }
}
