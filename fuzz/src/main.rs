//! `slr-fuzz [--iters N] [--seed S] [--reader NAME]...`: the long fuzzing run (outside CI),
//! all readers in parallel threads, one report line each; exit 1 when any input failed.

use std::process::ExitCode;

#[global_allocator]
static GUARD: fuzz::GuardAlloc = fuzz::GuardAlloc;

fn main() -> ExitCode {
    let mut iters = 1_000_000u64;
    let mut seed = 0x5EEDu64;
    let mut only: Vec<String> = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = || args.next().unwrap_or_default();
        match a.as_str() {
            "--iters" => iters = value().parse().unwrap_or(iters),
            "--seed" => seed = value().parse().unwrap_or(seed),
            "--reader" => only.push(value()),
            _ => {
                eprintln!("usage: slr-fuzz [--iters N] [--seed S] [--reader NAME]...");
                return ExitCode::from(2);
            }
        }
    }
    fuzz::watchdog();
    fuzz::quiet_panics();
    let readers: Vec<_> = fuzz::readers()
        .into_iter()
        .filter(|r| only.is_empty() || only.iter().any(|o| o == r.name))
        .collect();
    let reports: Vec<fuzz::Report> = std::thread::scope(|s| {
        let handles: Vec<_> = readers
            .iter()
            .map(|r| s.spawn(move || fuzz::run(r, iters, seed)))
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
