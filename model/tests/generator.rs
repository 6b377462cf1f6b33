//! Recognising the generator of a checkpoint, the single-layer baseline, and the stored options.

use burn::prelude::*;
use model::{Checkpoint, Generator, GeneratorKind, tensor_from_vec, tensor_to_vec};

#[test]
fn the_single_layer_baseline_loads_from_encoder_and_projector_keys_and_renders() {
    let Some(official) = testkit::shared_for_test("fixtures/official") else {
        return;
    };
    let device = Device::flex();
    let full = Checkpoint::open(&official.join("slr_v1_random_init.pth")).unwrap();
    assert_eq!(GeneratorKind::of(&full).unwrap(), GeneratorKind::Slr);
    assert_eq!(full.option_usize("W"), Some(256));
    // A baseline checkpoint: the same fluid encoder and decoder, no layers.
    let tensors = full
        .tensors()
        .iter()
        .filter(|(k, _)| k.starts_with("encoder.") || k.starts_with("projector."))
        .map(|(k, t)| (k.clone(), t.clone()))
        .collect();
    let base = Checkpoint::from_tensors(full.path(), tensors, None);
    assert_eq!(
        GeneratorKind::of(&base).unwrap(),
        GeneratorKind::SingleLayer
    );
    let Generator::SingleLayer(net) = Generator::load(&base, &device).unwrap() else {
        panic!("not the baseline")
    };
    assert!(
        net.clamp_z,
        "without options the baseline keeps the official +-20 clamp"
    );
    let w = 32;
    let image = tensor_from_vec(
        (0..3 * w * w)
            .map(|i| ((i % 97) as f32 / 48.5) - 1.0)
            .collect(),
        [1, 3, w, w],
        &device,
    );
    let state = net.encode(image).unwrap();
    let zero = tensor_from_vec(vec![0.0; 2 * w * w], [1, 2, w, w], &device);
    let far = tensor_from_vec(vec![(w + 1) as f32; 2 * w * w], [1, 2, w, w], &device);
    // t = 0 with an identity forward splat and every backward tap dropped: the decoder sees F.
    let frame = tensor_to_vec(net.render(&state, zero.clone(), far, 0, 60));
    assert_eq!(frame.len(), 3 * w * w);
    assert!(frame.iter().all(|v| v.is_finite() && v.abs() <= 1.0));
    let direct = tensor_to_vec(net.projector.forward(state.features.clone()).tanh());
    let max = frame
        .iter()
        .zip(&direct)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, |m: f32, d| if d > m || d.is_nan() { d } else { m });
    assert!(max < 1e-5, "{max}");
    // `no_clamp_Z` in the options turns the clamp off (the official `in opt` test).
    let tensors = full
        .tensors()
        .iter()
        .filter(|(k, _)| k.starts_with("encoder.") || k.starts_with("projector."))
        .map(|(k, t)| (k.clone(), t.clone()))
        .collect();
    let opts = serde_json::json!({"no_clamp_Z": false});
    let Generator::SingleLayer(net) = Generator::load(
        &Checkpoint::from_tensors(full.path(), tensors, Some(opts)),
        &device,
    )
    .unwrap() else {
        panic!()
    };
    assert!(!net.clamp_z);
}

#[test]
fn unsupported_official_variants_are_refused() {
    let Some(official) = testkit::shared_for_test("fixtures/official") else {
        return;
    };
    let full = Checkpoint::open(&official.join("slr_v1_random_init.pth")).unwrap();
    let mut opts = full.options().unwrap().clone();
    opts["use_3d_splatter"] = serde_json::json!(true);
    let ck = Checkpoint::from_tensors(full.path(), full.tensors().clone(), Some(opts));
    let e = Generator::load(&ck, &Device::flex())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("use_3d_splatter") && e.contains("slr_v1_random_init.pth"),
        "{e}"
    );
}
