//! `slr-fuzz [--iters N] [--seed S] [--seconds T] [--reader NAME]...`: the long fuzzing run
//! (outside CI), all readers in parallel threads, one report line each (`--seconds` stops
//! every reader after T seconds, with the count it reached); exit 1 when any input failed.

use std::process::ExitCode;

#[global_allocator]
static GUARD: fuzz::GuardAlloc = fuzz::GuardAlloc;

fn main() -> ExitCode {
    let mut iters = 1_000_000u64;
    let mut seed = 0x5EEDu64;
    let mut only: Vec<String> = Vec::new();
    let mut seconds: Option<u64> = None;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = || args.next().unwrap_or_default();
        match a.as_str() {
            "--iters" => iters = value().parse().unwrap_or(iters),
            "--seed" => seed = value().parse().unwrap_or(seed),
            "--reader" => only.push(value()),
            "--seconds" => seconds = value().parse().ok(),
            _ => {
                eprintln!(
                    "usage: slr-fuzz [--iters N] [--seed S] [--seconds T] [--reader NAME]..."
                );
                return ExitCode::from(2);
            }
        }
    }
    let deadline = seconds.map(|t| std::time::Instant::now() + std::time::Duration::from_secs(t));
    fuzz::watchdog();
    fuzz::quiet_panics();
    let readers: Vec<_> = fuzz::readers()
        .into_iter()
        .filter(|r| only.is_empty() || only.iter().any(|o| o == r.name))
        .collect();
    let reports: Vec<fuzz::Report> = std::thread::scope(|s| {
        let handles: Vec<_> = readers
            .iter()
            .map(|r| s.spawn(move || fuzz::run_until(r, iters, seed, deadline)))
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("a fuzz thread"))
            .collect()
    });
    let mut clean = true;
    for r in &reports {
        println!("{}", r.line());
        for (k, msg, path) in &r.panics {
            println!("  panic at input {k}: {msg} (saved to {})", path.display());
        }
        for (k, secs, path) in &r.slow {
            println!("  input {k} took {secs:.2} s (saved to {})", path.display());
        }
        clean &= r.clean() && r.inputs > 0;
    }
    if clean {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    }
}
