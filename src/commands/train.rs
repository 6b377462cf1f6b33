//! `slr train`: a new run from a config and a dataset, or `--resume RUN` from what the run
//! directory records.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use train::{Stage, TrainConfig, TrainOptions};

use crate::cli::{DatasetArg, StageArg, TrainArgs};

fn stage_of(s: StageArg) -> Stage {
    match s {
        StageArg::Fluid => Stage::Fluid,
        StageArg::Background => Stage::Background,
        StageArg::Joint => Stage::Joint,
        StageArg::Motion => Stage::Motion,
        StageArg::Finetune => Stage::Finetune,
    }
}

/// Runs `slr train`.
pub fn run(args: &TrainArgs) -> anyhow::Result<ExitCode> {
    // `--devices N`: data parallel over N devices (the first is the main one).
    let mut devices = model::devices_named(args.device.kind.name(), args.devices)?
        .into_iter()
        .map(|d| d.autodiff());
    let device = devices.next().expect("at least one device");
    let replicas: Vec<_> = devices.collect();
    if args.log_every == 0 {
        anyhow::bail!("--log-every must be at least 1");
    }
    let (config, inputs, out, resume) = match &args.resume {
        Some(run) => {
            let (c, i, o) = resumed(args, run.as_deref())?;
            (c, i, o, true)
        }
        None => {
            let (c, i) = fresh(args)?;
            let out = args
                .out
                .clone()
                .unwrap_or_else(|| default_run_dir(c.stage.name()));
            (c, i, out, false)
        }
    };
    let opts = TrainOptions {
        config,
        dataset: inputs.dataset,
        root: inputs.root,
        prepared: inputs.prepared,
        init: args.init.clone(),
        resume,
        overwrite: args.overwrite,
        max_iters: args.max_iters,
        out: out.clone(),
        perceptual_weights: inputs.perceptual_weights,
        device,
        replicas,
        progress: true,
        log_every: args.log_every,
    };
    let summary = train::train(&opts)?;
    println!(
        "{} iterations; validation {} {:.4} -> {:.4}; checkpoint: {}",
        summary.iterations,
        if opts.config.stage == Stage::Motion {
            "EPE"
        } else {
            "L1"
        },
        summary.validation.0,
        summary.validation.1,
        summary.checkpoint.join("generator.safetensors").display()
    );
    Ok(ExitCode::SUCCESS)
}

/// The config and inputs of a new run: the flags, else the config's `[inputs]`.
fn fresh(args: &TrainArgs) -> anyhow::Result<(TrainConfig, train::RunInputs)> {
    let path = args.config.as_ref().expect("clap requires --config");
    let mut config = TrainConfig::load(path)?;
    config.stage = stage_of(args.stage.expect("clap requires --stage"));
    let from_config = config.inputs.take();
    let dataset = match (args.dataset, &from_config) {
        (Some(d), _) => super::prepare::kind(d),
        (None, Some(i)) => i.dataset,
        (None, None) => {
            anyhow::bail!("--dataset is needed (or `dataset` in the config's [inputs] table)")
        }
    };
    let root = match (&args.root, &from_config) {
        (Some(r), _) => r.clone(),
        (None, Some(i)) => i.root.clone(),
        (None, None) => {
            anyhow::bail!("--root is needed (or `root` in the config's [inputs] table)")
        }
    };
    let inputs = train::RunInputs {
        dataset,
        root,
        prepared: args
            .prepared
            .clone()
            .or_else(|| from_config.as_ref().and_then(|i| i.prepared.clone())),
        perceptual_weights: args
            .perceptual
            .clone()
            .or_else(|| from_config.and_then(|i| i.perceptual_weights)),
    };
    Ok((config, inputs))
}

/// The config, inputs and run directory of `--resume [RUN]`, from `RUN/config.toml`; flags
/// given again must agree with it.
fn resumed(
    args: &TrainArgs,
    run: Option<&Path>,
) -> anyhow::Result<(TrainConfig, train::RunInputs, PathBuf)> {
    let dir = match (run, &args.out) {
        (Some(r), Some(o)) if !same_path(r, o) => anyhow::bail!(
            "--resume {} and --out {} name two run directories: give one",
            r.display(),
            o.display()
        ),
        (Some(r), _) => r.to_path_buf(),
        (None, Some(o)) => o.clone(),
        (None, None) => {
            anyhow::bail!("--resume needs the run directory: --resume RUN (or --out RUN)")
        }
    };
    if !args.init.is_empty() {
        anyhow::bail!(
            "--init starts a run from other weights; a resumed run continues from its own latest checkpoint (start a new run with --init instead)"
        );
    }
    let stored_path = dir.join("config.toml");
    if !stored_path.is_file() {
        anyhow::bail!(
            "{}: not a run directory (it has no config.toml)",
            dir.display()
        );
    }
    let mut stored = TrainConfig::load(&stored_path)?;
    let mut disagree = Vec::new();
    if let Some(s) = args.stage
        && stage_of(s) != stored.stage
    {
        disagree.push(format!(
            "--stage {} (the run trains {})",
            stage_of(s).name(),
            stored.stage.name()
        ));
    }
    if let Some(path) = &args.config {
        let mut given = TrainConfig::load(path)?;
        given.stage = stored.stage;
        let diff = given.differences(&stored);
        if !diff.is_empty() {
            disagree.push(format!(
                "--config {} differs from the run's config.toml in {}",
                path.display(),
                diff.join(", ")
            ));
        }
    }
    let inputs = match stored.inputs.take() {
        Some(i) => i,
        None => {
            // A run of an earlier slr, whose config.toml does not say what it read.
            let (Some(d), Some(r)) = (args.dataset, &args.root) else {
                anyhow::bail!(
                    "{}: records no [inputs] (a run of an earlier slr): give --dataset and --root again",
                    stored_path.display()
                );
            };
            train::RunInputs {
                dataset: super::prepare::kind(d),
                root: r.clone(),
                prepared: args.prepared.clone(),
                perceptual_weights: args.perceptual.clone(),
            }
        }
    };
    if let Some(d) = args.dataset
        && super::prepare::kind(d) != inputs.dataset
    {
        disagree.push(format!(
            "--dataset {} (the run reads {:?})",
            dataset_name(d),
            inputs.dataset
        ));
    }
    let check =
        |flag: &str, given: &Option<PathBuf>, stored: &Option<PathBuf>, out: &mut Vec<String>| {
            if let Some(g) = given
                && !stored.as_ref().is_some_and(|s| same_path(g, s))
            {
                out.push(format!(
                    "{flag} {} (the run reads {})",
                    g.display(),
                    stored
                        .as_ref()
                        .map_or_else(|| "none".to_string(), |s| s.display().to_string())
                ));
            }
        };
    check(
        "--root",
        &args.root,
        &Some(inputs.root.clone()),
        &mut disagree,
    );
    check(
        "--prepared",
        &args.prepared,
        &inputs.prepared,
        &mut disagree,
    );
    check(
        "--perceptual",
        &args.perceptual,
        &inputs.perceptual_weights,
        &mut disagree,
    );
    if !disagree.is_empty() {
        anyhow::bail!(
            "{}: resuming continues the run as it was started, and {}; leave these flags out, or start a new run",
            dir.display(),
            disagree.join("; ")
        );
    }
    Ok((stored, inputs, dir))
}

fn dataset_name(d: DatasetArg) -> &'static str {
    match d {
        DatasetArg::Holynski => "holynski",
        DatasetArg::Claw => "claw",
        DatasetArg::Folder => "folder",
    }
}

/// Whether two paths name the same file or folder.
fn same_path(a: &Path, b: &Path) -> bool {
    let canon = |p: &Path| {
        std::fs::canonicalize(p)
            .or_else(|_| std::path::absolute(p))
            .unwrap_or_else(|_| p.to_path_buf())
    };
    canon(a) == canon(b)
}

/// `runs/<stage>-<UTC date>-<time>`: each new run gets its own folder.
fn default_run_dir(stage: &str) -> std::path::PathBuf {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let (days, rest) = (secs / 86_400, secs % 86_400);
    // Days since 1970-01-01 to a civil date (H. Hinnant's algorithm, proleptic Gregorian).
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    std::path::PathBuf::from("runs").join(format!(
        "{stage}-{year:04}{month:02}{day:02}-{:02}{:02}{:02}",
        rest / 3600,
        rest % 3600 / 60,
        rest % 60
    ))
}
