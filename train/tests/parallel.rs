//! Data-parallel training (`TrainOptions::replicas`, `slr train --devices N`): the all-reduce
//! gives the whole batch's gradient, and a run over two devices (two shards on the CPU) is
//! deterministic, resumes exactly and checks that the batch splits.

use std::path::Path;

use burn::optim::GradientsParams;
use burn::prelude::*;
use model::layers::Conv2d;
use model::{Checkpoint, tensor_from_vec, tensor_to_vec};
use train::{Error, Stage, TrainConfig};

mod common;
use common::{assert_same_generator, latest_generator, options, small_clips, train_interrupted};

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
    let shards = || -> Vec<GradientsParams> {
        (0..2)
            .map(|i| {
                let part = x.clone().narrow(0, 2 * i, 2);
                GradientsParams::from_grads((loss(part) / 2.0).backward(), &conv)
            })
            .collect()
    };
    let reduced = train::all_reduce(&conv, shards(), &device.clone().inner());
    // On CPU devices the sum is a gather (flex has no collectives), the same as `all_reduce`.
    let sum = train::GradientSum::for_devices(&[device.clone(), device.clone()]);
    assert!(!sum.is_collective());
    let gathered = sum.sum(&conv, shards());
    assert_eq!(
        tensor_to_vec(gathered.get::<4>(conv.weight.id).unwrap()),
        tensor_to_vec(reduced.get::<4>(conv.weight.id).unwrap())
    );
    let max_diff = |a: Vec<f32>, b: Vec<f32>| {
        assert_eq!(a.len(), b.len());
        a.iter()
            .zip(&b)
            .map(|(p, q)| (p - q).abs())
            .fold(0.0, |m: f32, d| if d > m || d.is_nan() { d } else { m })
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

#[test]
fn a_run_over_two_devices_trains_repeats_and_resumes_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let root = small_clips(dir.path());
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
    train_interrupted(two, &split, 2, 4);
    for other in [&again, &split] {
        assert_same_generator(&straight, other);
    }
    // The weights moved from the one-device run's (a different split of the batch).
    let one = dir.path().join("one");
    train::train(&options(config(), &root, &one)).unwrap();
    let (reference, single) = (latest_generator(&straight), latest_generator(&one));
    assert!(reference.iter().any(|(k, t)| single[k].data != t.data));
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
