//! A fuzzing harness for every reader of user files in slr, on stable Rust: seeded mutations
//! ([`mutate`]) of valid files (from `../shared`, `configs/`, `examples/`, and small files it
//! writes itself) are fed to each reader ([`readers`]), and every input must end in `Ok` or an
//! `Err`: never a panic, never longer than [`SLOW_SECS`], never an allocation above
//! [`ALLOC_LIMIT`] ([`GuardAlloc`] refuses it, and the process stops naming the reader and the
//! input's number).
//!
//! `cargo test -p fuzz` runs 10,000 inputs per reader (`SLR_FUZZ_ITERS` changes it);
//! `cargo run --release -p fuzz -- --iters 1000000` is the long run, outside CI.

mod alloc;
mod mutate;
mod readers;

use std::panic::AssertUnwindSafe;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};

pub use alloc::{ALLOC_LIMIT, GuardAlloc};
pub use mutate::mutate;
pub use readers::{Reader, readers};

/// An input that takes longer than this is a failure (a hang).
pub const SLOW_SECS: f64 = 1.0;

/// An input still running after this many seconds stops the process (the watchdog).
pub const WATCHDOG_SECS: u64 = 60;

/// What one reader's run found.
#[derive(Debug, Default)]
pub struct Report {
    /// The reader.
    pub reader: &'static str,
    /// Inputs tried.
    pub inputs: u64,
    /// Inputs the reader accepted.
    pub accepted: u64,
    /// Inputs it refused with an error.
    pub refused: u64,
    /// Inputs that panicked: (input number, message, file the input was saved to).
    pub panics: Vec<(u64, String, PathBuf)>,
    /// Inputs slower than [`SLOW_SECS`]: (input number, seconds, file).
    pub slow: Vec<(u64, f64, PathBuf)>,
    /// The slowest input, seconds.
    pub slowest: f64,
    /// Wall time of the run, seconds.
    pub seconds: f64,
}

impl Report {
    /// Whether nothing failed.
    pub fn clean(&self) -> bool {
        self.panics.is_empty() && self.slow.is_empty()
    }

    /// One line: counts, the slowest input, and any failure.
    pub fn line(&self) -> String {
        format!(
            "{:<12} {:>8} inputs: {:>8} accepted, {:>8} refused, {} panics, {} slow (slowest {:.1} ms), {:.1} s",
            self.reader,
            self.inputs,
            self.accepted,
            self.refused,
            self.panics.len(),
            self.slow.len(),
            self.slowest * 1e3,
            self.seconds
        )
    }
}

/// Where failing inputs are saved: `$SLR_FUZZ_OUT`, else `fuzz-failures/` in the system's
/// temporary folder.
fn failures_dir() -> PathBuf {
    std::env::var_os("SLR_FUZZ_OUT")
        .map(PathBuf::from)
        .unwrap_or_else(|| std::env::temp_dir().join("slr-fuzz-failures"))
}

fn save_failure(reader: &str, k: u64, input: &[u8]) -> PathBuf {
    let dir = failures_dir();
    let _ = std::fs::create_dir_all(&dir);
    let path = dir.join(format!("{reader}-{k}.bin"));
    let _ = std::fs::write(&path, input);
    path
}

/// Feeds `iters` mutated inputs (random stream `seed`) to `reader`; input `k` is reproducible
/// from `(seed, k)` alone.
pub fn run(reader: &Reader, iters: u64, seed: u64) -> Report {
    run_until(reader, iters, seed, None)
}

/// [`run`], stopping early at `deadline` (the report counts the inputs done).
pub fn run_until(reader: &Reader, iters: u64, seed: u64, deadline: Option<Instant>) -> Report {
    let mut report = Report {
        reader: reader.name,
        ..Default::default()
    };
    if reader.seeds.is_empty() {
        return report;
    }
    let scratch = tempfile::tempdir().expect("a temporary folder");
    let path = scratch.path().join(format!("input.{}", reader.extension));
    let started = Instant::now();
    for k in 0..iters {
        if k % 256 == 0 && deadline.is_some_and(|d| Instant::now() >= d) {
            break;
        }
        let mut rng =
            rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ k.wrapping_mul(0x9E37_79B9_7F4A_7C15));
        let a = &reader.seeds[rng.random_range(0..reader.seeds.len())];
        let b = &reader.seeds[rng.random_range(0..reader.seeds.len())];
        // One input in 64 is a seed unchanged: the valid files must keep passing.
        let input = if k % 64 == 0 {
            a.clone()
        } else {
            mutate(a, b, &mut rng)
        };
        alloc::enter(reader.name, k);
        let t = Instant::now();
        let outcome = std::panic::catch_unwind(AssertUnwindSafe(|| (reader.read)(&input, &path)));
        let secs = t.elapsed().as_secs_f64();
        alloc::leave();
        report.inputs += 1;
        report.slowest = report.slowest.max(secs);
        match outcome {
            Ok(Ok(())) => report.accepted += 1,
            Ok(Err(_)) => report.refused += 1,
            Err(p) => {
                let msg = p
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_default();
                report
                    .panics
                    .push((k, msg, save_failure(reader.name, k, &input)));
            }
        }
        if secs > SLOW_SECS {
            // Timed once more before it counts: a busy machine can stall any one input.
            alloc::enter(reader.name, k);
            let t = Instant::now();
            let _ = std::panic::catch_unwind(AssertUnwindSafe(|| (reader.read)(&input, &path)));
            let again = t.elapsed().as_secs_f64();
            alloc::leave();
            if again > SLOW_SECS {
                report
                    .slow
                    .push((k, secs.min(again), save_failure(reader.name, k, &input)));
            }
        }
    }
    report.seconds = started.elapsed().as_secs_f64();
    report
}

/// Silences the panic messages of fuzz inputs (they are counted and reported by [`run`], not
/// printed 10,000 times); panics elsewhere print as usual. Call once before the runs.
pub fn quiet_panics() {
    let default = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        if !alloc::in_input() {
            default(info);
        }
    }));
}

/// The number of inputs per reader: `$SLR_FUZZ_ITERS`, else `default`.
pub fn iterations(default: u64) -> u64 {
    std::env::var("SLR_FUZZ_ITERS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// Starts the watchdog: a thread that stops the process when one input has run for
/// [`WATCHDOG_SECS`] (a hang would otherwise stall the run forever).
pub fn watchdog() {
    static STARTED: std::sync::Once = std::sync::Once::new();
    STARTED.call_once(|| {
        std::thread::spawn(|| {
            loop {
                std::thread::sleep(Duration::from_secs(1));
                if let Some((reader, k, secs)) = alloc::longest_running()
                    && secs > WATCHDOG_SECS as f64
                {
                    eprintln!("fuzz: {reader} input {k} has run for {secs:.0} s: a hang; stopping");
                    std::process::exit(3);
                }
            }
        });
    });
}
