//! The training stages on synthetic clips (W = 32, a few iterations each): checkpoints that the
//! inference side loads, exact resume, NaN stops, corrupt checkpoints.

use std::path::{Path, PathBuf};

use burn::prelude::*;
use data::SynthOptions;

mod common;
use common::{assert_same_generator, options, small_clips, train_interrupted};
use model::{Checkpoint, Generator, GeneratorKind};
use train::{Error, PerceptualNet, Stage, TrainConfig};

fn config(stage: Stage) -> TrainConfig {
    TrainConfig {
        stage,
        size: 32,
        batch: 2,
        epoch_iters: 2,
        max_epochs: 2,
        perceptual_net: if data::shared_path("weights").is_ok() {
            PerceptualNet::Alex
        } else {
            PerceptualNet::None
        },
        gan: stage != Stage::Background,
        checkpoint_every: 2,
        holdout: 1,
        validation_batches: 1,
        workers: 1,
        ..TrainConfig::default()
    }
}

#[test]
fn each_stage_trains_and_writes_loadable_checkpoints() {
    let dir = tempfile::tempdir().unwrap();
    let root = small_clips(dir.path());
    let mut last = PathBuf::new();
    for (stage, kind) in [
        (Stage::Fluid, Some(GeneratorKind::SingleLayer)),
        (Stage::Background, None),
        (Stage::Joint, Some(GeneratorKind::Slr)),
    ] {
        let out = dir.path().join(stage.name());
        let mut opts = options(config(stage), &root, &out);
        opts.max_iters = Some(2);
        if stage == Stage::Joint {
            // Stage 3 starts from a stage-1 and a stage-2 checkpoint, fresh alpha networks.
            opts.init = vec![dir.path().join("fluid/checkpoints/latest"), last.clone()]
                .into_iter()
                .map(|p| {
                    if p.ends_with("latest") {
                        train::run_dir::latest(&dir.path().join("fluid"))
                            .unwrap()
                            .join("generator.safetensors")
                    } else {
                        p
                    }
                })
                .collect();
        }
        let summary = train::train(&opts).unwrap();
        assert_eq!(summary.iterations, 2);
        assert!(summary.validation.0.is_finite() && summary.validation.1.is_finite());
        let g = summary.checkpoint.join("generator.safetensors");
        let ckpt = Checkpoint::open(&g).unwrap();
        assert_eq!(ckpt.option_usize("W"), Some(32));
        if let Some(kind) = kind {
            assert_eq!(GeneratorKind::of(&ckpt).unwrap(), kind);
            Generator::load(&ckpt, &Device::flex()).unwrap();
        }
        let log = std::fs::read_to_string(out.join("log.jsonl")).unwrap();
        assert_eq!(log.lines().count(), 2);
        let first: serde_json::Value = serde_json::from_str(log.lines().next().unwrap()).unwrap();
        assert!(first["total"].as_f64().unwrap().is_finite());
        if stage != Stage::Background {
            assert!(
                first.get("gan").is_some() && first.get("discriminator").is_some(),
                "{first}"
            );
        }
        if stage == Stage::Joint {
            for term in ["alpha_tv", "alpha_consistency", "fluid_region", "l1_bg"] {
                assert!(first.get(term).is_some(), "joint term {term} in {first}");
            }
        }
        // Validation lines carry the image metrics of `infer` (LPIPS with the AlexNet
        // perceptual network).
        let val = std::fs::read_to_string(out.join("validation.jsonl")).unwrap();
        let line: serde_json::Value = serde_json::from_str(val.lines().last().unwrap()).unwrap();
        let psnr = line["psnr"].as_f64().unwrap();
        let ssim = line["ssim"].as_f64().unwrap();
        assert!(
            psnr > 0.0 && psnr <= 100.0 && (-1.0..=1.0).contains(&ssim),
            "{line}"
        );
        if data::shared_path("weights").is_ok() {
            let lpips = line["lpips"].as_f64().unwrap();
            assert!((0.0..2.0).contains(&lpips), "{line}");
        }
        for f in [
            "config.toml",
            "loss.png",
            "validation.png",
            "checkpoints/best/state.json",
        ] {
            assert!(out.join(f).exists(), "{f}");
        }
        last = g;
    }
}

#[test]
fn the_network_table_trains_smaller_networks_that_load_as_themselves() {
    let dir = tempfile::tempdir().unwrap();
    let root = small_clips(dir.path());
    let sizes = train::NetworkSizes {
        features: Some(8),
        encoder_widths: Some([8, 8, 8, 16, 16, 16, 16]),
        up_down_widths: Some([16, 16, 32, 32, 16, 16, 16]),
        ..Default::default()
    };
    let mut last = PathBuf::new();
    for stage in [Stage::Fluid, Stage::Background, Stage::Joint] {
        let out = dir.path().join(stage.name());
        let cfg = TrainConfig {
            network: sizes.clone(),
            ..config(stage)
        };
        let mut opts = options(cfg, &root, &out);
        opts.max_iters = Some(2);
        if stage == Stage::Joint {
            let fluid = train::run_dir::latest(&dir.path().join("fluid")).unwrap();
            opts.init = vec![fluid.join("generator.safetensors"), last.clone()];
        }
        let summary = train::train(&opts).unwrap();
        let g = summary.checkpoint.join("generator.safetensors");
        // The stored config keeps the table; the checkpoint's weights show the sizes.
        let stored = TrainConfig::load(&out.join("config.toml")).unwrap();
        assert_eq!(stored.network, sizes);
        let ckpt = Checkpoint::open(&g).unwrap();
        let want = sizes.slr(model::SlrConfig::official_v1());
        let got = model::SlrConfig::from_checkpoint(&ckpt).unwrap();
        match stage {
            Stage::Background => assert_eq!(got.up_down_widths, want.up_down_widths),
            _ => assert_eq!(got, want),
        }
        if stage == Stage::Joint {
            let slr = model::Slr::load(&ckpt, &Device::flex()).unwrap();
            assert_eq!(slr.config(), want);
        } else if stage == Stage::Fluid {
            Generator::load(&ckpt, &Device::flex()).unwrap();
        }
        last = g;
    }
    // An --init of other sizes than the table's is an error naming the key.
    let out = dir.path().join("mismatch");
    let cfg = TrainConfig {
        network: train::NetworkSizes {
            features: Some(4),
            ..Default::default()
        },
        ..config(Stage::Fluid)
    };
    let mut opts = options(cfg, &root, &out);
    opts.max_iters = Some(1);
    opts.init = vec![
        train::run_dir::latest(&dir.path().join("fluid"))
            .unwrap()
            .join("generator.safetensors"),
    ];
    let err = train::train(&opts).unwrap_err().to_string();
    assert!(err.contains("encoder.gblocks.7"), "{err}");
    // The table in a config file; unknown keys are refused.
    let toml = dir.path().join("small.toml");
    std::fs::write(
        &toml,
        "stage = \"motion\"\n[network]\nnum_filters = 8\nspade_hidden = 16\n",
    )
    .unwrap();
    let cfg = TrainConfig::load(&toml).unwrap();
    let t = cfg
        .network
        .translator(model::MotionTranslatorConfig::official());
    assert_eq!((t.num_filters, t.spade_hidden), (8, 16));
    std::fs::write(&toml, "stage = \"fluid\"\n[network]\nfeature = 8\n").unwrap();
    let msg = TrainConfig::load(&toml).unwrap_err().to_string();
    assert!(msg.contains("feature"), "{msg}");
}

#[test]
fn an_interrupted_run_resumes_to_the_same_weights() {
    let dir = tempfile::tempdir().unwrap();
    let root = small_clips(dir.path());
    // With a standing pass before each checkpoint, which a resumed run must not repeat.
    let cfg = TrainConfig {
        epoch_iters: 4,
        max_epochs: 1,
        standing_stats: 2,
        ..config(Stage::Fluid)
    };
    let straight = dir.path().join("straight");
    train::train(&options(cfg.clone(), &root, &straight)).unwrap();
    let split = dir.path().join("split");
    train_interrupted(|out| options(cfg.clone(), &root, out), &split, 2, 4);
    assert_same_generator(&straight, &split);
}

#[test]
fn a_non_finite_loss_stops_the_run_and_keeps_the_last_good_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let root = small_clips(dir.path());
    // A learning rate that blows the weights up after the first steps.
    let cfg = TrainConfig {
        lr_g: 1e30,
        lr_d: 1e30,
        checkpoint_every: 1,
        epoch_iters: 6,
        max_epochs: 1,
        ..config(Stage::Fluid)
    };
    let out = dir.path().join("run");
    let err = train::train(&options(cfg, &root, &out)).unwrap_err();
    let Error::NonFinite {
        iteration, term, ..
    } = &err
    else {
        panic!("expected a non-finite loss, got {err}")
    };
    assert!(!term.is_empty());
    let msg = err.to_string();
    assert!(
        msg.contains(&format!("iteration {iteration}")) && msg.contains(term.as_str()),
        "{msg}"
    );
    let latest = train::run_dir::latest(&out).unwrap();
    let state: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(latest.join("state.json")).unwrap()).unwrap();
    assert_eq!(
        state["iteration"].as_u64().unwrap() as usize,
        iteration - 1,
        "the last good checkpoint is the one before"
    );
}

#[test]
fn corrupt_checkpoints_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let root = small_clips(dir.path());
    let bad = dir.path().join("bad.safetensors");
    std::fs::write(&bad, b"not a checkpoint at all").unwrap();
    let mut opts = options(config(Stage::Fluid), &root, &dir.path().join("run"));
    opts.init = vec![bad.clone()];
    let msg = train::train(&opts).unwrap_err().to_string();
    assert!(msg.contains("bad.safetensors"), "{msg}");
    // --resume of a run whose latest checkpoint is damaged.
    let run = dir.path().join("run2");
    let mut ok = options(config(Stage::Fluid), &root, &run);
    ok.max_iters = Some(1);
    train::train(&ok).unwrap();
    let latest = train::run_dir::latest(&run).unwrap();
    let g = latest.join("generator.safetensors");
    let bytes = std::fs::read(&g).unwrap();
    std::fs::write(&g, &bytes[..bytes.len() / 2]).unwrap();
    let mut again = options(config(Stage::Fluid), &root, &run);
    again.resume = true;
    let msg = train::train(&again).unwrap_err().to_string();
    assert!(msg.contains("generator.safetensors"), "{msg}");
    // --resume of a folder that holds no run.
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let mut nothing = options(config(Stage::Fluid), &root, &empty);
    nothing.resume = true;
    let msg = train::train(&nothing).unwrap_err().to_string();
    assert!(
        msg.contains("empty") && msg.contains("no checkpoint to resume from"),
        "{msg}"
    );
    // A config with an unknown key.
    let toml = dir.path().join("c.toml");
    std::fs::write(&toml, "stage = \"fluid\"\nlearning_rate = 1\n").unwrap();
    let msg = TrainConfig::load(&toml).unwrap_err().to_string();
    assert!(
        msg.contains("c.toml") && msg.contains("learning_rate"),
        "{msg}"
    );
}

/// Two synthetic clips at 256 x 256 (the motion translator's smallest size).
fn clips_256(dir: &Path) -> PathBuf {
    let root = dir.join("clips256");
    let photo = image::RgbImage::from_fn(384, 256, |x, y| {
        image::Rgb([(x / 2) as u8, (y * 3 / 4) as u8, ((x + y) % 256) as u8])
    });
    data::synthesize(
        &photo,
        &root,
        &SynthOptions {
            clips: 2,
            size: 256,
            frames: 9,
            seed: 3,
            shallow_alpha: 0.3,
        },
    )
    .unwrap();
    root
}

#[test]
fn the_motion_stage_trains_the_translator_and_the_finetune_stage_uses_it() {
    let dir = tempfile::tempdir().unwrap();
    let root = clips_256(dir.path());
    let motion_cfg = TrainConfig {
        stage: Stage::Motion,
        size: 256,
        batch: 1,
        epoch_iters: 2,
        max_epochs: 1,
        perceptual: 0.0,
        perceptual_net: PerceptualNet::None,
        checkpoint_every: 2,
        validation_batches: 1,
        workers: 1,
        ..TrainConfig::default()
    };
    let motion_run = dir.path().join("motion");
    let summary = train::train(&options(motion_cfg, &root, &motion_run)).unwrap();
    assert_eq!(summary.iterations, 2);
    assert!(summary.validation.0.is_finite() && summary.validation.1.is_finite());
    let log = std::fs::read_to_string(motion_run.join("log.jsonl")).unwrap();
    let first: serde_json::Value = serde_json::from_str(log.lines().next().unwrap()).unwrap();
    for term in ["epe", "gan", "gan_feat", "discriminator"] {
        assert!(
            first[term].as_f64().is_some_and(f64::is_finite),
            "{term} in {first}"
        );
    }
    let val = std::fs::read_to_string(motion_run.join("validation.jsonl")).unwrap();
    assert!(val.contains("\"epe\""), "{val}");
    let motion_ckpt = summary.checkpoint.join("generator.safetensors");
    let ckpt = Checkpoint::open(&motion_ckpt).unwrap();
    let net = model::MotionTranslator::load(&ckpt, &Device::flex()).unwrap();
    // The discriminator judges flows: 2 input channels.
    let disc = Checkpoint::open(&summary.checkpoint.join("discriminator.safetensors")).unwrap();
    let w = disc
        .tensors()
        .iter()
        .find(|(k, _)| k.ends_with("discriminator_0.model0.0.weight"))
        .map(|(_, t)| t.shape.clone())
        .unwrap();
    assert_eq!(w[1], 2);
    let flow = net
        .forward(Tensor::zeros([1, 6, 256, 256], &Device::flex()))
        .unwrap();
    assert_eq!(flow.dims(), [1, 2, 256, 256]);

    // Stage 1 briefly (at W = 32: the network is size-agnostic), then the fine-tune on the
    // translator's motion at 256.
    let fluid_run = dir.path().join("fluid");
    let mut fluid = options(
        TrainConfig {
            batch: 1,
            gan: false,
            perceptual_net: PerceptualNet::None,
            ..config(Stage::Fluid)
        },
        &root,
        &fluid_run,
    );
    fluid.max_iters = Some(1);
    let stage1 = train::train(&fluid).unwrap().checkpoint;
    let finetune_cfg = TrainConfig {
        stage: Stage::Finetune,
        size: 256,
        batch: 1,
        epoch_iters: 2,
        max_epochs: 1,
        gan: false,
        perceptual_net: PerceptualNet::None,
        checkpoint_every: 1,
        validation_batches: 1,
        workers: 1,
        ..TrainConfig::default()
    };
    let ft_run = dir.path().join("finetune");
    let mut ft = options(finetune_cfg.clone(), &root, &ft_run);
    ft.init = vec![stage1.join("generator.safetensors")];
    let msg = train::train(&ft).unwrap_err().to_string();
    assert!(msg.contains("motion translator"), "{msg}");
    // A run directory names its latest checkpoint.
    ft.init = vec![fluid_run.clone(), motion_ckpt];
    ft.max_iters = Some(1);
    assert_eq!(train::train(&ft).unwrap().iterations, 1);
    assert!(ft_run.join("motion.safetensors").exists());
    let mut rest = options(finetune_cfg, &root, &ft_run);
    rest.resume = true;
    let s = train::train(&rest).unwrap();
    assert_eq!(s.iterations, 2);
    let g = Checkpoint::open(&s.checkpoint.join("generator.safetensors")).unwrap();
    assert_eq!(GeneratorKind::of(&g).unwrap(), GeneratorKind::SingleLayer);
}

#[test]
fn a_new_run_never_mixes_with_an_old_one() {
    let dir = tempfile::tempdir().unwrap();
    let root = small_clips(dir.path());
    let run = dir.path().join("run");
    let mut first = options(config(Stage::Fluid), &root, &run);
    first.max_iters = Some(2);
    train::train(&first).unwrap();
    // Again without --resume: refused, the old run untouched.
    let err = train::train(&first).unwrap_err().to_string();
    assert!(
        err.contains("--resume") && err.contains("--overwrite"),
        "{err}"
    );
    assert_eq!(
        train::run_dir::latest(&run).unwrap(),
        train::run_dir::checkpoint_dir(&run, 2)
    );
    // --overwrite replaces it: the log holds the new run only.
    let mut again = options(config(Stage::Fluid), &root, &run);
    again.max_iters = Some(1);
    again.overwrite = true;
    train::train(&again).unwrap();
    let log = std::fs::read_to_string(run.join("log.jsonl")).unwrap();
    assert_eq!(log.lines().count(), 1, "{log}");
    assert!(!train::run_dir::checkpoint_dir(&run, 2).exists());
    // A start that fails leaves no folder behind.
    let missing = dir.path().join("nowhere");
    let fresh = dir.path().join("fresh");
    assert!(train::train(&options(config(Stage::Fluid), &missing, &fresh)).is_err());
    assert!(!fresh.exists());
    // A folder that holds something else is not a run to overwrite.
    let other = dir.path().join("other");
    std::fs::create_dir(&other).unwrap();
    std::fs::write(other.join("notes.txt"), "mine").unwrap();
    let mut o = options(config(Stage::Fluid), &root, &other);
    o.overwrite = true;
    assert!(train::train(&o).is_err());
    assert!(other.join("notes.txt").is_file());
}
