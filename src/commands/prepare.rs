//! `slr prepare` and `slr synth`: datasets on disk.

use std::process::ExitCode;

use data::{ClipOutcome, DatasetKind, PrepareOptions, SynthOptions};

use crate::cli::{DatasetArg, PrepareArgs, PrepareDatasetArg, SynthArgs};
use crate::commands::Given;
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
pub fn run(args: &PrepareArgs, given: &Given) -> anyhow::Result<ExitCode> {
    let shard = args.shard.map(|s| (s.0 - 1, s.1)).unwrap_or((0, 1));
    let dataset = match args.dataset {
        PrepareDatasetArg::Holynski => DatasetKind::Holynski,
        PrepareDatasetArg::Claw => DatasetKind::Claw,
        PrepareDatasetArg::Folder => DatasetKind::Folder,
        PrepareDatasetArg::Videos => return videos(args, shard),
    };
    given.refuse(
        &[
            "flow_model",
            "size",
            "flow_window",
            "iters",
            "max_frames",
            "device",
        ],
        "only matter with --dataset videos (flow estimated by RAFT)",
    )?;
    let opts = PrepareOptions {
        out: args.out.clone(),
        shard,
    };
    index(dataset, &args.root, &opts)
}

/// `slr prepare --dataset videos`: every video becomes a `folder` clip (frames + the mean RAFT
/// flow), then the dataset is validated and indexed as any `folder` dataset.
fn videos(args: &PrepareArgs, shard: (usize, usize)) -> anyhow::Result<ExitCode> {
    let out = args.out.as_ref().expect("clap requires --out with videos");
    let flow_model = args
        .flow_model
        .as_ref()
        .expect("clap requires --flow-model with videos");
    if !args.root.is_dir() {
        anyhow::bail!("{}: no such folder", args.root.display());
    }
    if out.canonicalize().ok() == args.root.canonicalize().ok() {
        anyhow::bail!(
            "{}: --out must be a new dataset folder, not the folder of videos",
            out.display()
        );
    }
    let device = crate::commands::device(&args.device)?;
    let raft = model::flow::Raft::open(flow_model, &device)?;
    let opts = infer::VideoOptions {
        size: args.size,
        flow_window: args.flow_window,
        iters: args.iters,
        max_frames: args.max_frames,
        shard,
    };
    let clips = progress::bar(0, "videos");
    let mut frames: Option<indicatif::ProgressBar> = None;
    let outcomes = infer::prepare_videos(
        &args.root,
        out,
        &raft,
        &opts,
        &device,
        |event| match event {
            infer::VideoEvent::Start {
                k,
                total,
                id,
                frames: n,
            } => {
                clips.set_length(total as u64);
                clips.set_position(k as u64);
                let bar = progress::bar(n as u64, id);
                frames = Some(bar);
            }
            infer::VideoEvent::Frame(t) => {
                if let Some(b) = &frames {
                    b.set_position(t as u64 + 1);
                }
            }
            infer::VideoEvent::End { k, id, outcome } => {
                if let Some(b) = frames.take() {
                    b.finish_and_clear();
                }
                clips.set_position(k as u64 + 1);
                match outcome {
                    infer::VideoOutcome::Failed(e) => {
                        clips.suspend(|| eprintln!("skipped {id}: {e}"))
                    }
                    infer::VideoOutcome::Skipped => {
                        clips.suspend(|| eprintln!("{id}: already prepared, kept"))
                    }
                    infer::VideoOutcome::Done { .. } => {}
                }
            }
        },
    )?;
    clips.finish_and_clear();
    let done = outcomes
        .iter()
        .filter(|(_, o)| matches!(o, infer::VideoOutcome::Done { .. }))
        .count();
    let failed = outcomes
        .iter()
        .filter(|(_, o)| matches!(o, infer::VideoOutcome::Failed(_)))
        .count();
    println!(
        "{done} videos made into clips, {} already there, {failed} failed: {}",
        outcomes.len() - done - failed,
        out.display()
    );
    if outcomes.len() == failed {
        anyhow::bail!("{}: no video could be used", args.root.display());
    }
    let partial = if failed > 0 {
        ExitCode::from(crate::commands::PARTIAL_FAILURE)
    } else {
        ExitCode::SUCCESS
    };
    if shard != (0, 1) {
        // Shards run side by side: one index of the whole dataset, once they are all done.
        println!(
            "shard {}/{}: once every shard is done, `slr prepare --dataset folder --root {}` computes the averaged backgrounds and the index",
            shard.0 + 1,
            shard.1,
            out.display()
        );
        return Ok(partial);
    }
    let opts = PrepareOptions {
        out: None,
        shard: (0, 1),
    };
    let code = index(DatasetKind::Folder, out, &opts)?;
    Ok(if failed > 0 {
        ExitCode::from(crate::commands::PARTIAL_FAILURE)
    } else {
        code
    })
}

/// Validates and indexes a dataset (the averaged backgrounds included).
fn index(
    dataset: DatasetKind,
    root: &std::path::Path,
    opts: &PrepareOptions,
) -> anyhow::Result<ExitCode> {
    let mut bar: Option<indicatif::ProgressBar> = None;
    let summary = data::prepare(dataset, root, opts, |k, total, id, outcome| {
        let b = bar.get_or_insert_with(|| progress::bar(total as u64, "preparing"));
        if let ClipOutcome::Failed(e) = outcome {
            b.suspend(|| eprintln!("skipped {id}: {e}"));
        }
        b.set_position(k as u64 + 1);
    })?;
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
