//! One handler per subcommand: convert the parsed options, call the library, report.

mod animate;
mod bench;
mod checkpoint;
mod demo;
mod depth;
mod edit;
mod eval;
mod flow;
mod hint_motion;
mod locate;
mod metrics;
mod motion;
mod prepare;
mod train;

use std::process::ExitCode;

use clap::ArgMatches;
use clap::parser::ValueSource;

use crate::cli::{Command, DeviceArgs};

/// The exit code of a run that finished but left some items out (`slr prepare`, `slr eval`
/// with some bad clips): each is reported on stderr and in the output. Not 2, which is clap's
/// code for a usage error.
pub const PARTIAL_FAILURE: u8 = 3;

/// Runs a subcommand; `matches` are its parsed arguments (to tell flags given on the command
/// line from defaults).
pub fn dispatch(command: Command, matches: &ArgMatches) -> anyhow::Result<ExitCode> {
    let given = Given(matches.subcommand().map(|(_, m)| m));
    match command {
        Command::Motion(args) => motion::run(&args, &given),
        Command::Metrics(args) => metrics::run(&args),
        Command::Animate(args) => animate::run(&args, &given),
        Command::Completions(args) => completions(&args),
        Command::Demo(args) => demo::run(&args),
        Command::Prepare(args) => prepare::run(&args, &given),
        Command::Synth(args) => prepare::synth(&args),
        Command::Eval(args) => eval::run(&args, &given),
        Command::Export(args) => checkpoint::export(&args),
        Command::Info(args) => checkpoint::info(&args),
        Command::Edit(args) => edit::run(&args),
        Command::Train(args) => train::run(&args),
        Command::Bench(args) => bench::run(&args),
        Command::Depth(args) => depth::run(&args),
        Command::Flow(args) => flow::run(&args),
    }
}

/// Checks a `--size` before any file is read or any buffer allocated.
pub fn check_size(size: Option<usize>) -> anyhow::Result<()> {
    check_size_of(size, "--size")
}

/// Checks a working size given by `flag` (`--size`, `--motion-size`) as [`check_size`] does,
/// the error naming that flag.
pub fn check_size_of(size: Option<usize>, flag: &str) -> anyhow::Result<()> {
    if let Some(s) = size {
        sim::check_working_size(s, flag)?;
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

/// Which flags were given on the command line (not defaults).
pub struct Given<'a>(Option<&'a ArgMatches>);

impl Given<'_> {
    /// Whether flag `id` (its field name) was given on the command line.
    pub fn has(&self, id: &str) -> bool {
        self.0.is_some_and(|m| {
            m.try_get_raw(id).is_ok_and(|v| v.is_some())
                && m.value_source(id) == Some(ValueSource::CommandLine)
        })
    }

    /// Refuses the flags of `ids` that were given, with `why` (what the mode does instead).
    pub fn refuse(&self, ids: &[&str], why: &str) -> anyhow::Result<()> {
        let given: Vec<String> = ids
            .iter()
            .filter(|id| self.has(id))
            .map(|id| format!("--{}", id.replace('_', "-")))
            .collect();
        if !given.is_empty() {
            anyhow::bail!("{} {why}", given.join(", "));
        }
        Ok(())
    }
}

/// The flags of the simulation (`SimArgs`), by id.
pub const SIM_FLAGS: [&str; 14] = [
    "sigma",
    "sim",
    "depth",
    "depth_kind",
    "depth_model",
    "depth_size",
    "obstacles",
    "obstacle_depth",
    "steps",
    "incompressibility",
    "flip",
    "stride",
    "keep_sim_speed",
    "seed",
];

/// The device `--device` names.
pub fn device(args: &DeviceArgs) -> anyhow::Result<burn::prelude::Device> {
    Ok(model::device_named(args.kind.name())?)
}

/// Runs `slr completions SHELL`: the shell's completion script on stdout.
fn completions(args: &crate::cli::CompletionsArgs) -> anyhow::Result<ExitCode> {
    let mut cmd = <crate::cli::Opts as clap::CommandFactory>::command();
    clap_complete::generate(args.shell, &mut cmd, "slr", &mut std::io::stdout());
    Ok(ExitCode::SUCCESS)
}
