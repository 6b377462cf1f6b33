//! Data-parallel training (`TrainOptions::replicas`, `slr train --devices N`): the all-reduce
//! gives the whole batch's gradient, and a run over two devices (two shards on the CPU) is
//! deterministic, resumes exactly and checks that the batch splits.

use std::path::Path;

use burn::optim::GradientsParams;
use burn::prelude::*;
use data::SynthOptions;
use model::layers::Conv2d;
use model::{Checkpoint, tensor_from_vec, tensor_to_vec};
use train::{Error, Stage, TrainConfig};

mod common;
use common::options;

#[test]
fn the_all_reduced_shard_gradients_are_the_whole_batchs() {
    let device = Device::flex().autodiff();
    let conv = Conv2d::load_plain(&Checkpoint::fresh(5, None), "c", [3, 4, 3], 1, &device).unwrap();
    let x = tensor_from_vec(
        (0..4 * 3 * 9 * 7)
            .map(|i| ((i * 7919 % 211) as f32 / 105.5) - 1.0)
            .collect(),
        [4, 3, 9, 7],
        &device,
    );
    let loss = |x: Tensor<4>| conv.forward(x).powi_scalar(2).mean();
    let whole = GradientsParams::from_grads(loss(x.clone()).backward(), &conv);
    // Two shards of two items, each loss halved; one shard computed on a second replica.
    let shards: Vec<GradientsParams> = (0..2)
        .map(|i| {
            let part = x.clone().narrow(0, 2 * i, 2);
            GradientsParams::from_grads((loss(part) / 2.0).backward(), &conv)
        })
        .collect();
    let reduced = train::all_reduce(&conv, shards, &device.clone().inner());
    let max_diff = |a: Vec<f32>, b: Vec<f32>| {
        assert_eq!(a.len(), b.len());
        a.iter()
            .zip(&b)
            .map(|(p, q)| (p - q).abs())
            .fold(0.0, f32::max)
    };
    let id = conv.weight.id;
    let err = max_diff(
        tensor_to_vec(whole.get::<4>(id).unwrap()),
        tensor_to_vec(reduced.get::<4>(id).unwrap()),
    );
    assert!(err < 1e-6, "weight: max |diff| {err}");
    let id = conv.bias.as_ref().unwrap().id;
    let err = max_diff(
        tensor_to_vec(whole.get::<1>(id).unwrap()),
        tensor_to_vec(reduced.get::<1>(id).unwrap()),
    );
    assert!(err < 1e-6, "bias: max |diff| {err}");
}

fn config() -> TrainConfig {
    TrainConfig {
        stage: Stage::Fluid,
        size: 32,
        batch: 2,
        epoch_iters: 4,
        max_epochs: 1,
        perceptual_net: train::PerceptualNet::None,
        gan: true,
        checkpoint_every: 2,
        holdout: 1,
        validation_batches: 1,
        workers: 1,
        ..TrainConfig::default()
    }
}

fn clips(dir: &Path) -> std::path::PathBuf {
    let photo = image::RgbImage::from_fn(96, 64, |x, y| {
        image::Rgb([(x * 2) as u8, (y * 3) as u8, ((x + y) % 256) as u8])
    });
    common::synth_clips(
        &photo,
        &dir.join("clips"),
        &SynthOptions {
            clips: 3,
            size: 32,
            frames: 12,
            seed: 1,
            shallow_alpha: 0.3,
        },
    )
}

fn generator(run: &Path) -> std::collections::BTreeMap<String, model::RawTensor> {
    let dir = train::run_dir::latest(run).unwrap();
    Checkpoint::open(&dir.join("generator.safetensors"))
        .unwrap()
        .tensors()
        .clone()
}

#[test]
fn a_run_over_two_devices_trains_repeats_and_resumes_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let root = clips(dir.path());
    let two = |out: &Path| {
        let mut o = options(config(), &root, out);
        o.replicas = vec![Device::flex().autodiff()];
        o
    };
    let straight = dir.path().join("straight");
    let summary = train::train(&two(&straight)).unwrap();
    assert_eq!(summary.iterations, 4);
    assert!(summary.validation.1.is_finite());
    let log = std::fs::read_to_string(straight.join("log.jsonl")).unwrap();
    assert_eq!(log.lines().count(), 4);
    for line in log.lines() {
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        for term in ["l1", "gan", "discriminator", "total"] {
            assert!(v[term].as_f64().unwrap().is_finite(), "{term} in {line}");
        }
    }
    // The same run again gives the same weights; so does one interrupted and resumed.
    let again = dir.path().join("again");
    train::train(&two(&again)).unwrap();
    let split = dir.path().join("split");
    let mut first = two(&split);
    first.max_iters = Some(2);
    assert_eq!(train::train(&first).unwrap().iterations, 2);
    let mut rest = two(&split);
    rest.resume = true;
    assert_eq!(train::train(&rest).unwrap().iterations, 4);
    let reference = generator(&straight);
    // The weights moved from the one-device run's (a different split of the batch).
    let one = dir.path().join("one");
    train::train(&options(config(), &root, &one)).unwrap();
    let single = generator(&one);
    assert!(reference.iter().any(|(k, t)| single[k].data != t.data));
    for other in [&again, &split] {
        let b = generator(other);
        assert_eq!(reference.len(), b.len());
        for (k, t) in &reference {
            assert_eq!(&b[k].data, &t.data, "{k} differs in {}", other.display());
        }
    }
}

#[test]
fn a_batch_that_does_not_split_over_the_devices_is_a_usage_error() {
    let dir = tempfile::tempdir().unwrap();
    let mut o = options(
        TrainConfig {
            batch: 3,
            ..config()
        },
        dir.path(),
        &dir.path().join("run"),
    );
    o.replicas = vec![Device::flex().autodiff()];
    match train::train(&o) {
        Err(Error::Usage(m)) => assert!(m.contains("does not split"), "{m}"),
        other => panic!("expected a usage error, got {other:?}"),
    }
}
