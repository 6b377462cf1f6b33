//! `slr eval`: the paper's evaluation.

use std::path::Path;
use std::process::ExitCode;

use burn::prelude::*;
use data::{Dataset, DatasetKind, Frames, Split};
use infer::{AnimateOptions, EvalReport, MetricNet, Renderer, SceneOptions, Still};

use crate::cli::{EvalArgs, EvalCommand, EvalDatasetArg};
use crate::commands::Given;
use crate::commands::metrics::metric_net;
use crate::commands::motion::check_output;
use crate::progress;

fn write_report(report: &EvalReport, out: Option<&Path>) -> anyhow::Result<()> {
    if let Some(out) = out {
        let json = serde_json::to_string_pretty(report)?;
        formats::write_atomic(out, json.as_bytes())?;
    }
    print!("{}", report.table());
    if let Some(out) = out {
        println!("wrote {}", out.display());
    }
    Ok(())
}

/// Runs `slr eval` (sequence, dataset or merge).
pub fn run(args: &EvalArgs, given: &Given) -> anyhow::Result<ExitCode> {
    if let Some(EvalCommand::Merge { parts, out }) = &args.merge {
        check_output(out, &["json"], "--out")?;
        let mut reports = Vec::new();
        for p in parts {
            let text =
                std::fs::read_to_string(p).map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?;
            reports
                .push(serde_json::from_str::<EvalReport>(&text).map_err(|e| {
                    anyhow::anyhow!("{}: not an slr eval result: {e}", p.display())
                })?);
        }
        write_report(&EvalReport::merge(reports), Some(out))?;
        return Ok(ExitCode::SUCCESS);
    }
    if let Some(out) = &args.out {
        check_output(out, &["json"], "--out")?;
    }
    if args.frames == 0 {
        anyhow::bail!("--frames must be at least 1");
    }
    // A bad working size is one error before any work (not a skip per scene).
    if let Some(s) = args.size {
        infer::check_network_size(s)?;
    }
    if args.pred.is_some() {
        given.refuse(
            &["size", "align", "shard"],
            "only matter when a checkpoint is evaluated on a dataset (--checkpoint); --pred frames are compared as they are",
        )?;
    }
    let device = crate::commands::device(&args.device)?;
    let net = metric_net(&args.lpips, &device)?;
    if let Some(pred) = &args.pred {
        return sequence(args, pred, &net, &device);
    }
    let (Some(ckpt), Some(dataset), Some(root)) = (&args.checkpoint, args.dataset, &args.root)
    else {
        anyhow::bail!(
            "give --pred, --gt and --flow (one sequence), or --checkpoint, --dataset and --root"
        );
    };
    let file = crate::commands::locate::checkpoint_file(ckpt)?;
    let checkpoint = crate::commands::locate::open_checkpoint(&file)?;
    // The same working size as `slr animate`: --size, else the checkpoint's stored W, else 256.
    let size = args
        .size
        .or(checkpoint.option_usize("W"))
        .unwrap_or(infer::DEFAULT_NETWORK_SIZE);
    infer::check_network_size(size)?;
    let renderer = Renderer::Network(model::Generator::load(&checkpoint, &device)?);
    let ds = match dataset {
        EvalDatasetArg::Claw => Dataset::open(DatasetKind::Claw, root, Split::Test)?,
        EvalDatasetArg::HolynskiVal => {
            Dataset::open(DatasetKind::Holynski, root, Split::Validation)?
        }
    };
    let align = args
        .align
        .as_ref()
        .map(|p| data::read_align(p))
        .transpose()?;
    let opts = SceneOptions {
        animate: AnimateOptions {
            size: Some(size),
            frames: args.frames,
            speed: 1.0,
            layers: false,
            ..Default::default()
        },
        align,
    };
    let setup = infer::EvalSetup {
        slr_version: env!("CARGO_PKG_VERSION").to_string(),
        checkpoint: Some(if file == *ckpt {
            file.display().to_string()
        } else {
            format!("{} ({})", ckpt.display(), file.display())
        }),
        size: Some(size),
        frames: args.frames,
        dataset: Some(format!(
            "{} {}",
            match dataset {
                EvalDatasetArg::Claw => "claw",
                EvalDatasetArg::HolynskiVal => "holynski-val",
            },
            root.display()
        )),
        align: args.align.as_ref().map(|p| p.display().to_string()),
        shard: args.shard.map(|s| format!("{}/{}", s.0, s.1)),
    };
    let (i, n) = args.shard.map(|s| (s.0 - 1, s.1)).unwrap_or((0, 1));
    let clips: Vec<_> = ds
        .clips
        .iter()
        .enumerate()
        .filter(|(k, _)| k % n == i)
        .map(|(_, c)| c)
        .collect();
    let bar = progress::bar((clips.len() * args.frames) as u64, "evaluating");
    let mut report = EvalReport {
        setup: Some(setup),
        ..EvalReport::default()
    };
    for clip in clips {
        match infer::evaluate_scene(&renderer, &net, clip, &opts, &device, |_| bar.inc(1)) {
            Ok(v) => {
                report.videos.insert(clip.id.clone(), v);
            }
            Err(e) => {
                bar.suspend(|| eprintln!("skipped {}: {e}", clip.id));
                report.failed.insert(clip.id.clone(), e.to_string());
            }
        }
    }
    bar.finish_and_clear();
    report.finish();
    write_report(&report, args.out.as_deref())?;
    Ok(if report.failed.is_empty() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(crate::commands::PARTIAL_FAILURE)
    })
}

/// One predicted sequence against its ground truth.
fn sequence(
    args: &EvalArgs,
    pred: &Path,
    net: &MetricNet,
    device: &Device,
) -> anyhow::Result<ExitCode> {
    let (gt, flow) = (
        args.gt.as_ref().expect("clap requires --gt"),
        args.flow.as_ref().expect("clap requires --flow"),
    );
    if !pred.is_dir() {
        anyhow::bail!("{}: --pred must be a folder of PNG frames", pred.display());
    }
    let mut names: Vec<_> = std::fs::read_dir(pred)?
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("png")))
        .collect();
    names.sort();
    names.truncate(args.frames);
    if names.is_empty() {
        anyhow::bail!("{}: no PNG frames", pred.display());
    }
    let frames = if gt.is_dir() {
        let mut f: Vec<_> = std::fs::read_dir(gt)?
            .filter_map(|e| e.ok())
            .map(|e| e.path())
            .filter(|p| p.is_file())
            .collect();
        f.sort();
        Frames::Images(f)
    } else {
        Frames::Video(gt.clone())
    };
    let clip = data::Clip {
        id: pred.display().to_string(),
        split: Split::Test,
        frames,
        motion: flow.clone(),
        input: args.input.clone(),
        background: None,
        rocks: None,
        align: None,
        shallow: false,
    };
    let source = data::FrameSource::open(&clip)?;
    if source.len() < names.len() {
        anyhow::bail!(
            "{}: {} frames, {} predicted",
            gt.display(),
            source.len(),
            names.len()
        );
    }
    let gts = source.read(&(0..names.len()).collect::<Vec<_>>())?;
    let preds = names
        .iter()
        .map(|p| Ok(data::read_image(p)?))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let input = match &args.input {
        Some(p) => Still::load(p)?,
        None => Still::from_image(&gts[0]),
    };
    let flow = data::read_motion(flow)?;
    let video = infer::evaluate_sequence(net, &preds, &gts, &flow, &input, device)?;
    let mut report = EvalReport {
        setup: Some(infer::EvalSetup {
            slr_version: env!("CARGO_PKG_VERSION").to_string(),
            frames: names.len(),
            ..Default::default()
        }),
        ..EvalReport::default()
    };
    report.videos.insert(
        pred.file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default(),
        video,
    );
    report.finish();
    write_report(&report, args.out.as_deref())?;
    Ok(ExitCode::SUCCESS)
}
