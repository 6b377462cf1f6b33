//! One handler per subcommand: convert the parsed options, call the library, report.

mod animate;
mod checkpoint;
mod demo;
mod edit;
mod eval;
mod hint_motion;
mod metrics;
mod motion;
mod prepare;
mod train;

use std::process::ExitCode;

use crate::cli::Command;

/// Runs a subcommand.
pub fn dispatch(command: Command) -> anyhow::Result<ExitCode> {
    match command {
        Command::Motion(args) => motion::run(&args),
        Command::Metrics(args) => metrics::run(&args),
        Command::Animate(args) => animate::run(&args),
        Command::Demo(args) => demo::run(&args),
        Command::Prepare(args) => prepare::run(&args),
        Command::Synth(args) => prepare::synth(&args),
        Command::Eval(args) => eval::run(&args),
        Command::Export(args) => checkpoint::export(&args),
        Command::Info(args) => checkpoint::info(&args),
        Command::Edit(args) => edit::run(&args),
        Command::Train(args) => train::run(&args),
    }
}

/// Checks a `--size` before any file is read or any buffer allocated.
pub fn check_size(size: Option<usize>) -> anyhow::Result<()> {
    if let Some(s) = size {
        sim::check_working_size(s, "--size")?;
    }
    Ok(())
}

/// The fastest frame rate mp4 and GIF output take (frames per second).
pub const MAX_FPS: f64 = 240.0;

/// Checks a `--fps` value: positive and at most [`MAX_FPS`].
pub fn check_fps(fps: f64) -> anyhow::Result<()> {
    if !(fps.is_finite() && fps > 0.0 && fps <= MAX_FPS) {
        anyhow::bail!("--fps must be positive and at most {MAX_FPS}, got {fps}");
    }
    Ok(())
}
