//! `slr`: fluid animation from still photos. The command-line interface: parse, delegate, and
//! print any error once, on one line.

mod cli;
mod commands;
mod progress;

use std::process::ExitCode;

use clap::{CommandFactory, FromArgMatches};

fn main() -> ExitCode {
    // Writing to a closed pipe (`slr info ... | head`) ends the program quietly, as Unix tools do,
    // instead of panicking in `println!`.
    #[cfg(unix)]
    // SAFETY: restoring the default disposition of SIGPIPE before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    // Freed memory stays in the heap for the next tensor of that size instead of being unmapped
    // and page-faulted in again (see `train::keep_freed_memory`).
    train::keep_freed_memory();
    match run() {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {}", one_line(&e));
            ExitCode::FAILURE
        }
    }
}

/// The error and its causes on one line, each said once: a cause whose text the message
/// already holds (`file.png: <codec error>` whose source is that codec error) is not repeated.
fn one_line(e: &anyhow::Error) -> String {
    let mut line = e.to_string();
    for cause in e.chain().skip(1) {
        let text = cause.to_string();
        if !line.contains(&text) {
            line.push_str(": ");
            line.push_str(&text);
        }
    }
    line
}

fn run() -> anyhow::Result<ExitCode> {
    let matches = cli::Opts::command().get_matches();
    let opts = cli::Opts::from_arg_matches(&matches).unwrap_or_else(|e| e.exit());
    init_logging(opts.verbose);
    commands::dispatch(opts.command, &matches)
}

/// Logs go to stderr: warnings by default, `-v` info, `-vv` debug, `-vvv` trace (`RUST_LOG`
/// overrides).
fn init_logging(verbose: u8) {
    let level = match verbose {
        0 => "warn",
        1 => "info",
        2 => "debug",
        _ => "trace",
    };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(level));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        // Colours only on a terminal: a log file or `| tee` gets plain text.
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_target(false)
        .init();
}
