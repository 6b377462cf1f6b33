//! `slr prepare` and `slr synth`: datasets on disk.

use std::process::ExitCode;

use data::{ClipOutcome, DatasetKind, PrepareOptions, SynthOptions};

use crate::cli::{DatasetArg, PrepareArgs, SynthArgs};
use crate::progress;

/// The layout for a CLI value.
pub fn kind(d: DatasetArg) -> DatasetKind {
    match d {
        DatasetArg::Holynski => DatasetKind::Holynski,
        DatasetArg::Claw => DatasetKind::Claw,
        DatasetArg::Folder => DatasetKind::Folder,
    }
}

/// Runs `slr prepare`: exit 0 when every clip is good, [`PARTIAL_FAILURE`](crate::commands::PARTIAL_FAILURE)
/// (3) when some failed (each reported on stderr and in the index), 1 on an error that stops
/// the run.
pub fn run(args: &PrepareArgs) -> anyhow::Result<ExitCode> {
    let shard = args.shard.map(|s| (s.0 - 1, s.1)).unwrap_or((0, 1));
    let opts = PrepareOptions {
        out: args.out.clone(),
        shard,
    };
    let mut bar: Option<indicatif::ProgressBar> = None;
    let summary = data::prepare(
        kind(args.dataset),
        &args.root,
        &opts,
        |k, total, id, outcome| {
            let b = bar.get_or_insert_with(|| progress::bar(total as u64, "preparing"));
            if let ClipOutcome::Failed(e) = outcome {
                b.suspend(|| eprintln!("skipped {id}: {e}"));
            }
            b.set_position(k as u64 + 1);
        },
    )?;
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    println!(
        "{} clips prepared, {} already done, {} failed; index: {}",
        summary.done,
        summary.skipped,
        summary.failed.len(),
        summary.index.display()
    );
    Ok(if summary.failed.is_empty() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(crate::commands::PARTIAL_FAILURE)
    })
}

/// Runs `slr synth`.
pub fn synth(args: &SynthArgs) -> anyhow::Result<ExitCode> {
    let photo = match &args.background {
        Some(p) => data::read_image(p)?,
        None => data::read_image(&crate::commands::demo::examples_dir()?.join("chenonceau.jpg"))?,
    };
    let opts = SynthOptions {
        clips: args.clips,
        size: args.size,
        frames: args.frames,
        seed: args.seed,
        ..Default::default()
    };
    let clips = data::synthesize(&photo, &args.out, &opts)?;
    println!(
        "wrote {} synthetic clips ({}x{}, {} frames) under {}",
        clips.len(),
        args.size,
        args.size,
        args.frames,
        args.out.display()
    );
    Ok(ExitCode::SUCCESS)
}
