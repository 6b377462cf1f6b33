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
