//! Training mode of the networks: parameter counts against the official ones, export under the
//! official keys, NoiseBN batch statistics and noise, spectral-norm power iteration, and
//! gradients through the training forwards and the discriminator.

use std::collections::BTreeMap;

use burn::prelude::*;
use model::layers::{Conv2d, NoiseBn};
use model::{
    Checkpoint, Discriminator, MotionTranslator, SingleLayer, Slr, Vgg19, feature_matching_loss,
    hinge_discriminator_loss, hinge_generator_loss, noise, state_dict, tensor_from_vec,
    tensor_to_vec,
};

mod common;
use common::triplet;

fn is_buffer(key: &str) -> bool {
    ["weight_u", "weight_v", "stored_mean", "stored_var"]
        .iter()
        .any(|b| key.ends_with(b))
}

/// (parameters, buffers) per top-level key segment of a module's official state dict.
fn counts<M: Module>(module: &M, ckpt: &Checkpoint) -> BTreeMap<String, (usize, usize)> {
    let mut out: BTreeMap<String, (usize, usize)> = BTreeMap::new();
    for (k, t) in state_dict(module, &ckpt.used_keys()) {
        let top = k.split('.').next().unwrap().to_string();
        let n = t.data.len();
        let e = out.entry(top).or_default();
        if is_buffer(&k) { e.1 += n } else { e.0 += n }
    }
    out
}

#[test]
fn parameter_counts_equal_the_official_ones() {
    let device = Device::flex();
    // Official counts: `numel` of the parameters and buffers per sub-network, from the key
    // listings of the official checkpoints (`fixtures/official/*_keys.txt`); the buffers
    // without the NoiseBN `accumulation_counter`s (one float each, unused by the official code:
    // `accumulate_standing` is always False), which are not kept.
    let ckpt = Checkpoint::fresh(1, None);
    let slr = Slr::load(&ckpt, &device).unwrap();
    let c = counts(&slr, &ckpt);
    let expect = [
        ("encoder", 437_068, 11_786 - 16),
        ("net_bg", 3_540_746, 32_618 - 16),
        ("net_alpha_encoder", 356_050, 10_778 - 16),
        ("net_alpha_decoder", 3_661_403, 34_222 - 16),
        ("projector", 3_663_439, 34_240 - 16),
    ];
    for (name, params, buffers) in expect {
        assert_eq!(c[name], (params, buffers), "{name}: (parameters, buffers)");
    }
    let ckpt = Checkpoint::fresh(2, None);
    let motion = MotionTranslator::load(&ckpt, &device).unwrap();
    assert_eq!(
        counts(&motion, &ckpt)["motion_predictor"],
        (15_565_826, 47_586)
    );
    // The discriminator (not in the trimmed fixture): per scale 3*64*16+64 + 64*128*16 +
    // 128*256*16 + 256*512*16 + 512*16+1 = 2 763 841 parameters, two scales.
    let ckpt = Checkpoint::fresh(3, None);
    let d = Discriminator::load(&ckpt, &device).unwrap();
    assert_eq!(counts(&d, &ckpt)["netD"].0, 2 * 2_763_841);
    // VGG19 up to relu5_1: the 13 convolutions of torchvision's `features[0..30]`.
    let ckpt = Checkpoint::fresh(4, None);
    let vgg = Vgg19::load(&ckpt, &device);
    assert!(
        vgg.is_err(),
        "a fresh checkpoint has no VGG keys to recognise"
    );
    let mut tensors = BTreeMap::new();
    for (i, c_in, c_out) in [
        (0, 3, 64),
        (2, 64, 64),
        (5, 64, 128),
        (7, 128, 128),
        (10, 128, 256),
        (12, 256, 256),
        (14, 256, 256),
        (16, 256, 256),
        (19, 256, 512),
        (21, 512, 512),
        (23, 512, 512),
        (25, 512, 512),
        (28, 512, 512),
    ] {
        tensors.insert(
            format!("features.{i}.weight"),
            model::RawTensor {
                shape: vec![c_out, c_in, 3, 3],
                data: vec![0.01; c_out * c_in * 9],
            },
        );
        tensors.insert(
            format!("features.{i}.bias"),
            model::RawTensor {
                shape: vec![c_out],
                data: vec![0.0; c_out],
            },
        );
    }
    let ckpt = Checkpoint::from_tensors(std::path::Path::new("vgg19.pth"), tensors, None);
    let vgg = Vgg19::load(&ckpt, &device).unwrap();
    assert_eq!(counts(&vgg, &ckpt)["features"].0, 12_944_960);
    let taps = vgg.forward(Tensor::zeros([1, 3, 32, 32], &device));
    let sizes: Vec<[usize; 4]> = taps.iter().map(|t| t.dims()).collect();
    assert_eq!(
        sizes,
        vec![
            [1, 64, 32, 32],
            [1, 128, 16, 16],
            [1, 256, 8, 8],
            [1, 512, 4, 4],
            [1, 512, 2, 2]
        ]
    );
}

#[test]
fn an_exported_state_dict_loads_back_to_the_same_network() {
    let device = Device::flex();
    let ckpt = Checkpoint::fresh(7, None);
    let slr = Slr::load(&ckpt, &device).unwrap();
    let tensors = state_dict(&slr, &ckpt.used_keys());
    let again = Checkpoint::from_tensors(std::path::Path::new("export"), tensors, None);
    let slr2 = Slr::load(&again, &device).unwrap();
    assert!(
        again.unused("").is_empty(),
        "every exported key is used: {:?}",
        again.unused("")
    );
    let image = tensor_from_vec(
        (0..3 * 16 * 16)
            .map(|i| ((i * 37 % 101) as f32 / 50.0) - 1.0)
            .collect(),
        [1, 3, 16, 16],
        &device,
    );
    let a = slr.encode(image.clone()).unwrap();
    let b = slr2.encode(image).unwrap();
    assert_eq!(tensor_to_vec(a.features), tensor_to_vec(b.features));
    assert_eq!(tensor_to_vec(a.background), tensor_to_vec(b.background));
    // Fresh initialisation is a function of the seed.
    let c = Checkpoint::fresh(7, None);
    let _ = Slr::load(&c, &device).unwrap();
    let k = "encoder.gblocks.0.ch_a.2.weight_orig";
    assert_eq!(
        c.get(k, &[32, 3, 3, 3]).unwrap(),
        ckpt.get(k, &[32, 3, 3, 3]).unwrap()
    );
}

#[test]
fn noise_bn_uses_batch_statistics_and_updates_the_stored_ones_in_training() {
    let device = Device::flex().autodiff();
    let ckpt = Checkpoint::fresh(11, None);
    let bn = NoiseBn::load(&ckpt, "bn", 3, &device).unwrap();
    let data: Vec<f32> = (0..2 * 3 * 5 * 4)
        .map(|i| ((i * 29 % 23) as f32) * 0.3 + (i / 20) as f32)
        .collect();
    let x = tensor_from_vec(data.clone(), [2, 3, 5, 4], &device);
    noise::reseed(0, false);
    let y = tensor_to_vec(bn.forward(x.clone()));
    let mut batch_mean = [0f64; 3];
    for c in 0..3 {
        let vals: Vec<f64> = (0..2)
            .flat_map(|b| (0..20).map(move |p| (b, p)))
            .map(|(b, p)| y[(b * 3 + c) * 20 + p] as f64)
            .collect();
        let mean = vals.iter().sum::<f64>() / 40.0;
        let var = vals.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / 40.0;
        assert!(
            mean.abs() < 1e-4 && (var - 1.0).abs() < 1e-3,
            "channel {c}: mean {mean}, var {var}"
        );
        batch_mean[c] = (0..2)
            .flat_map(|b| (0..20).map(move |p| (b, p)))
            .map(|(b, p)| data[(b * 3 + c) * 20 + p] as f64)
            .sum::<f64>()
            / 40.0;
    }
    let stored = tensor_to_vec(bn.stored_mean.value_sync());
    for c in 0..3 {
        assert!(
            (stored[c] as f64 - 0.1 * batch_mean[c]).abs() < 1e-4,
            "momentum 0.1 update"
        );
    }
    // With noise, gain and bias differ per sample, reproducibly for a seed (two copies: each
    // training forward also advances the noise layers' spectral-norm power iteration).
    let twin = NoiseBn::load(&Checkpoint::fresh(11, None), "bn", 3, &device).unwrap();
    let _ = twin.forward(x.clone());
    noise::reseed(5, true);
    let n1 = tensor_to_vec(bn.forward(x.clone()));
    noise::reseed(5, true);
    let n2 = tensor_to_vec(twin.forward(x.clone()));
    assert_eq!(n1, n2);
    assert!(n1.iter().zip(&y).any(|(a, b)| (a - b).abs() > 1e-3));
    // Eval (a plain device after `valid()`): the stored statistics, no noise.
    let eval = bn.valid();
    let xe = tensor_from_vec(data.clone(), [2, 3, 5, 4], &Device::flex());
    let ye = tensor_to_vec(eval.forward(xe));
    let mean = tensor_to_vec(eval.stored_mean.value());
    let var = tensor_to_vec(eval.stored_var.value());
    let expect = (data[3] - mean[0]) / (var[0] + 1e-5).sqrt();
    assert!((ye[3] - expect).abs() < 1e-5, "{} vs {expect}", ye[3]);
}

#[test]
fn spectral_norm_power_iteration_converges_to_unit_spectral_norm() {
    let device = Device::flex().autodiff();
    let ckpt = Checkpoint::fresh(13, None);
    let conv = Conv2d::load(&ckpt, "c", [4, 6, 3], true, 1, &device).unwrap();
    for _ in 0..60 {
        let _ = conv.effective_weight();
    }
    let w = tensor_to_vec(conv.effective_weight().inner());
    // Largest singular value of the effective weight [6, 36] by power iteration in f64.
    let (rows, cols) = (6, 36);
    let mut v = vec![1.0f64; cols];
    let mut sigma = 0.0;
    for _ in 0..500 {
        let u: Vec<f64> = (0..rows)
            .map(|r| (0..cols).map(|c| w[r * cols + c] as f64 * v[c]).sum())
            .collect();
        let nu = u.iter().map(|x| x * x).sum::<f64>().sqrt();
        let vn: Vec<f64> = (0..cols)
            .map(|c| (0..rows).map(|r| w[r * cols + c] as f64 * u[r] / nu).sum())
            .collect();
        sigma = vn.iter().map(|x| x * x).sum::<f64>().sqrt();
        v = vn.iter().map(|x| x / sigma).collect();
    }
    assert!(
        (sigma - 1.0).abs() < 1e-3,
        "spectral norm after normalisation: {sigma}"
    );
}

#[test]
fn training_forwards_backpropagate_into_every_sub_network() {
    let device = Device::flex().autodiff();
    noise::reseed(1, true);
    let ckpt = Checkpoint::fresh(17, None);
    let slr = Slr::load(&ckpt, &device).unwrap();
    let x = triplet(&device, 16);
    let out = slr.forward_train(&x).unwrap();
    assert_eq!(out.image.dims(), [2, 3, 16, 16]);
    let loss = out.image.clone().abs().mean()
        + out.composite_alpha0.clone().mean()
        + out.refined_alpha_logit.clone().mean();
    let grads = loss.backward();
    for (name, w) in [
        ("encoder", slr.encoder.gblocks[0].conv_a.weight.val()),
        ("net_bg", slr.net_bg.eblocks[0].conv_a.weight.val()),
        (
            "net_alpha_encoder",
            slr.net_alpha_encoder.gblocks[0].conv_a.weight.val(),
        ),
        (
            "projector",
            slr.projector.eblocks[0].conv_a.conv.weight.val(),
        ),
        (
            "net_alpha_decoder",
            slr.net_alpha_decoder.eblocks[0].conv_a.conv.weight.val(),
        ),
    ] {
        let g = tensor_to_vec(
            w.grad(&grads)
                .unwrap_or_else(|| panic!("{name} has a gradient")),
        );
        assert!(
            g.iter().any(|v| *v != 0.0) && g.iter().all(|v| v.is_finite()),
            "{name}"
        );
    }
    let single = SingleLayer::load(&Checkpoint::fresh(18, None), &device).unwrap();
    let img = single.forward_train(&x).unwrap();
    let grads = img.abs().mean().backward();
    assert!(
        single.encoder.gblocks[7]
            .conv_b
            .weight
            .val()
            .grad(&grads)
            .is_some()
    );
}

#[test]
fn discriminator_hinge_and_feature_matching_losses() {
    let device = Device::flex().autodiff();
    let d = Discriminator::load(&Checkpoint::fresh(19, None), &device).unwrap();
    let x = triplet(&device, 64);
    let fake = d.forward(x.start.clone().require_grad());
    let real = d.forward(x.end.clone());
    assert_eq!(fake.len(), 2);
    let dims: Vec<[usize; 4]> = fake[0].iter().map(|t| t.dims()).collect();
    // 64 -> 33 -> 17 -> 9 -> 10 -> 11 (kernel 4, padding 2).
    assert_eq!(
        dims,
        vec![
            [2, 64, 33, 33],
            [2, 128, 17, 17],
            [2, 256, 9, 9],
            [2, 512, 10, 10],
            [2, 1, 11, 11]
        ]
    );
    assert_eq!(fake[1][0].dims(), [2, 64, 17, 17]);
    let ld = tensor_to_vec(hinge_discriminator_loss(&fake, &real))[0];
    // Logits near 0 at initialisation: each hinge term is close to 1.
    assert!((ld - 2.0).abs() < 0.2, "hinge D loss {ld}");
    let lg = tensor_to_vec(hinge_generator_loss(&fake))[0];
    assert!(lg.abs() < 0.2);
    let fm = feature_matching_loss(&fake, &real, 10.0);
    let same = tensor_to_vec(feature_matching_loss(&real, &real, 10.0))[0];
    assert_eq!(same, 0.0);
    let grads = fm.backward();
    assert!(d.scales[0].convs[1].weight.val().grad(&grads).is_some());
}

/// `discriminate` is the official batched pass (fake and real concatenated, one power iteration
/// per layer for the pair): the same outputs as `forward` on the concatenation, and the stored
/// singular vectors advanced once.
#[test]
fn discriminate_is_the_batched_pass_with_one_power_iteration() {
    let device = Device::flex().autodiff();
    let pair = Discriminator::load(&Checkpoint::fresh(23, None), &device).unwrap();
    let batched = Discriminator::load(&Checkpoint::fresh(23, None), &device).unwrap();
    let x = triplet(&device, 64);
    let (fake, real) = pair.discriminate(x.start.clone(), x.end.clone());
    let both = batched.forward(Tensor::cat(vec![x.start.clone(), x.end.clone()], 0));
    let b = x.start.dims()[0];
    let mut worst = 0.0f32;
    for (scale, outs) in both.iter().enumerate() {
        for (layer, out) in outs.iter().enumerate() {
            for (half, got) in [(0, &fake[scale][layer]), (b, &real[scale][layer])] {
                let want = tensor_to_vec(out.clone().narrow(0, half, b));
                let got = tensor_to_vec(got.clone());
                assert_eq!(got.len(), want.len());
                let scale_of = want.iter().fold(1e-3f32, |m, v| m.max(v.abs()));
                for (g, w) in got.iter().zip(&want) {
                    worst = worst.max((g - w).abs() / scale_of);
                }
            }
        }
    }
    assert!(worst < 1e-5, "largest relative difference {worst}");
    // One power iteration each: the same singular vectors afterwards.
    for (p, q) in pair.scales.iter().zip(&batched.scales) {
        for (cp, cq) in p.convs.iter().zip(&q.convs) {
            if let (Some(sp), Some(sq)) = (&cp.spectral, &cq.spectral) {
                let (up, uq) = (tensor_to_vec(sp.u.value()), tensor_to_vec(sq.u.value()));
                for (a, c) in up.iter().zip(&uq) {
                    assert!((a - c).abs() < 1e-6, "u {a} against {c}");
                }
            }
        }
    }
}
