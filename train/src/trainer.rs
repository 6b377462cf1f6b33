//! [`train`]: the run directory's checks, the one dispatch over the stages, and the training
//! loop (batches from the loader, the step, logs, the schedules, and at each checkpoint the
//! standing pass, validation, checkpoint and plots). The parts live beside it: `setup.rs`
//! (datasets, networks, resume), `step.rs` (forward, losses, backward, data-parallel shards,
//! optimisers), `validation.rs`, `logs.rs`, `run_dir.rs` (checkpoints) and `stage/` (what each
//! stage predicts and its losses).

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use data::Dataset;

use crate::loader::{Loader, LoaderOptions};

use crate::batches::{FixedBatches, loader_options};
use crate::init::{merge, merge_checkpoints};
use crate::logs::IterationLog;
use crate::report::{Reporter, validation_text};
use crate::run::Run;
use crate::run_dir;
use crate::setup::datasets;
use crate::stage::{Background, Finetune, Fluid, Joint, MOTION_FILE, Motion, TrainStage};
use crate::{Error, Result, RunInputs, Stage, Summary, TrainConfig, TrainOptions};

/// Trains as `opts` says.
pub fn train(opts: &TrainOptions) -> Result<Summary> {
    let cfg = &opts.config;
    cfg.check().map_err(Error::Config)?;
    if !opts.device.is_autodiff() {
        return Err(Error::NotAutodiff);
    }
    crate::keep_freed_memory();
    let parts = 1 + opts.replicas.len();
    if opts.replicas.iter().any(|d| !d.is_autodiff()) {
        return Err(Error::NotAutodiff);
    }
    if !cfg.batch.is_multiple_of(parts) {
        return Err(Error::Usage(format!(
            "batch {} does not split evenly over {parts} devices",
            cfg.batch
        )));
    }
    if opts.resume && opts.overwrite {
        return Err(Error::Usage(
            "--resume continues a run and --overwrite replaces it: give one".into(),
        ));
    }
    let holds_something = std::fs::read_dir(&opts.out).is_ok_and(|mut d| d.next().is_some());
    if !opts.resume && holds_something {
        if !opts.overwrite {
            return Err(Error::file(
                &opts.out,
                "the folder is not empty (an earlier run?): --resume continues that run, \
                 --overwrite replaces it, or choose another --out",
            ));
        }
        if !opts.out.join("checkpoints").is_dir() && !opts.out.join("log.jsonl").is_file() {
            return Err(Error::file(
                &opts.out,
                "--overwrite replaces a run directory, and this folder holds no run: \
                 nothing is removed",
            ));
        }
        std::fs::remove_dir_all(&opts.out).map_err(|e| Error::file(&opts.out, e))?;
    }
    let created = !opts.out.exists();
    std::fs::create_dir_all(&opts.out).map_err(|e| Error::file(&opts.out, e))?;
    let result = train_stage(opts);
    if result.is_err() && created && !opts.out.join("checkpoints").exists() {
        // A start that failed before anything worth keeping leaves no run directory behind.
        let empty = std::fs::read_dir(&opts.out).is_ok_and(|d| {
            d.flatten()
                .all(|e| e.file_name() == "config.toml" || e.file_name() == MOTION_FILE)
        });
        if empty {
            let _ = std::fs::remove_dir_all(&opts.out);
        }
    }
    result
}

/// [`train`] once the run directory exists: the stage's run, started or resumed, then
/// [`run`]. The one place that names every stage.
fn train_stage(opts: &TrainOptions) -> Result<Summary> {
    let sets = datasets(opts)?;
    crate::memory::note("datasets opened");
    // A resumed run reads its own checkpoint, not `--init`.
    let fresh_init = || -> Result<Option<model::Checkpoint>> {
        Ok(if opts.resume || opts.init.is_empty() {
            None
        } else {
            Some(merge_checkpoints(&opts.init)?)
        })
    };
    fn go<S: TrainStage>(
        opts: &TrainOptions,
        sets: (Dataset, Dataset),
        stage: S,
        init: Option<model::Checkpoint>,
    ) -> Result<Summary> {
        let run = if opts.resume {
            Run::resume(opts, stage)?
        } else {
            Run::start(opts, stage, init)?
        };
        crate::memory::note("networks loaded");
        self::run(opts, sets, run)
    }
    match opts.config.stage {
        Stage::Fluid => go(opts, sets, Fluid, fresh_init()?),
        Stage::Background => go(opts, sets, Background, fresh_init()?),
        Stage::Joint => go(opts, sets, Joint, fresh_init()?),
        Stage::Motion => go(opts, sets, Motion, fresh_init()?),
        Stage::Finetune if opts.resume => go(
            opts,
            sets,
            Finetune::from_run(&opts.out, &opts.device)?,
            None,
        ),
        Stage::Finetune => {
            let (stage, rest) = Finetune::from_init(&opts.init, &opts.out, &opts.device)?;
            go(opts, sets, stage, (!rest.is_empty()).then(|| merge(rest)))
        }
    }
}

/// The training loop of `run`: iterations from the loader, logs, the per-epoch schedules,
/// and at each checkpoint the standing pass, validation, the checkpoint and the plots.
fn run<S: TrainStage>(
    opts: &TrainOptions,
    (train_set, val_set): (Dataset, Dataset),
    mut run: Run<S>,
) -> Result<Summary> {
    let cfg = &opts.config;
    run.spread_over(&opts.replicas);
    // The config with what the run reads: `--resume RUN` needs nothing retyped.
    let stored = TrainConfig {
        inputs: Some(
            RunInputs {
                dataset: opts.dataset,
                root: opts.root.clone(),
                prepared: opts.prepared.clone(),
                perceptual_weights: opts.perceptual_weights.clone(),
            }
            .absolute(),
        ),
        ..cfg.clone()
    };
    formats::write_atomic(&opts.out.join("config.toml"), stored.to_toml().as_bytes())?;
    let eval_device = opts.device.clone().inner();
    let validation = FixedBatches::validation(&val_set, cfg, &eval_device)?;
    crate::memory::note("validation items drawn");
    // No items (and no pass) when `standing_stats` is 0.
    let standing = FixedBatches::standing(&train_set, cfg, &opts.device)?;
    crate::memory::note("standing items drawn");
    if !opts.resume {
        // (A resumed run's checkpoint was saved right after its standing pass.)
        run.standing(&standing)?;
        crate::memory::note("standing pass");
    }
    // A new run logs its iteration-0 validation (the starting point of `validation.png`); a
    // resumed one has it already.
    let (first_val, first_line) =
        run.validate(&validation, (!opts.resume).then_some((&opts.out, 0)))?;
    crate::memory::note("first validation");
    let total = cfg.max_epochs * cfg.epoch_iters;
    let end = opts.max_iters.map_or(total, |m| m.min(total));
    let start_iter = run.state.iteration;
    let loader = Loader::new(
        Arc::new(train_set),
        LoaderOptions {
            batches: Some(end.saturating_sub(start_iter)),
            first_batch: start_iter,
            ..loader_options(cfg)
        },
        &opts.device,
    );
    let mut report = Reporter::new(opts.progress, opts.log_every, start_iter, end);
    if let Some(line) = &first_line {
        report.line(&validation_text(line, false));
    }
    let mut log = IterationLog::open(&opts.out)?;
    let mut last_checkpoint = if start_iter > 0 {
        run_dir::latest(&opts.out)?
    } else {
        PathBuf::new()
    };
    let mut last_val = first_val;
    for batch in loader {
        let batch = batch?;
        let t0 = Instant::now();
        let iteration = run.state.iteration + 1;
        let terms = run.step(&batch, iteration)?;
        crate::memory::note(&format!("iteration {iteration}"));
        run.state.iteration = iteration;
        log.write(
            iteration,
            &terms,
            (run.state.lr_g, run.state.lr_d),
            t0.elapsed().as_secs_f64(),
        )?;
        report.step(iteration, &terms);
        let epoch_end = iteration.is_multiple_of(cfg.epoch_iters);
        if epoch_end {
            run.end_of_epoch(iteration / cfg.epoch_iters);
        }
        if epoch_end || iteration.is_multiple_of(cfg.checkpoint_every) || iteration == end {
            run.standing(&standing)?;
            let line;
            (last_val, line) = run.validate(&validation, Some((&opts.out, iteration)))?;
            let better = run.state.best_validation.is_none_or(|b| last_val < b);
            if let Some(line) = &line {
                report.line(&validation_text(line, better));
            }
            if better {
                run.state.best_validation = Some(last_val);
                run.state.best_iteration = Some(iteration);
            }
            last_checkpoint = run.save(&opts.out)?;
            if better {
                run_dir::mark_best(&opts.out, &last_checkpoint)?;
            }
            run_dir::prune(&opts.out, 2);
            crate::plot::plot_run(&opts.out);
        }
    }
    report.finish();
    if run.state.iteration < end {
        return Err(Error::LoaderStopped {
            iteration: run.state.iteration,
            end,
        });
    }
    if last_checkpoint.as_os_str().is_empty() {
        last_checkpoint = run.save(&opts.out)?;
    }
    Ok(Summary {
        iterations: run.state.iteration,
        checkpoint: last_checkpoint,
        validation: (first_val, last_val),
        best_validation: run.state.best_validation.unwrap_or(last_val),
    })
}
