//! Depth Anything against transformers' forward on the reduced-size fixture (random weights,
//! `../shared/fixtures/depth`): the processor's resize, the backbone's selected hidden
//! states, the neck's fused maps, the prediction and the post-processed depth.

use burn::prelude::*;
use model::depth::{self, DepthAnything, DepthAnythingConfig};
use model::{Error, tensor_from_vec, tensor_to_vec};

mod common;
use common::{npy, rel};

#[test]
fn the_forward_matches_transformers() {
    let Some(dir) = testkit::shared_for_test("fixtures/depth") else {
        return;
    };
    let device = Device::flex();
    let net = DepthAnything::open(&dir, &device).unwrap();
    let pixels = npy(&dir, "pixel_values.npy");
    let [_, _, h, w] = pixels.shape[..] else {
        panic!()
    };
    let x = tensor_from_vec(pixels.data.clone(), [1, 3, h, w], &device);
    let out = net.forward_all(x);
    for (i, t) in out.backbone.into_iter().enumerate() {
        let r = npy(&dir, &format!("backbone_feature{i}.npy"));
        assert_eq!(t.dims().to_vec(), r.shape);
        let e = rel(&tensor_to_vec(t), &r.data);
        assert!(e <= 1e-4, "backbone feature {i}: {e}");
    }
    for (i, t) in out.neck.into_iter().enumerate() {
        let r = npy(&dir, &format!("neck_output{i}.npy"));
        assert_eq!(t.dims().to_vec(), r.shape);
        let e = rel(&tensor_to_vec(t), &r.data);
        assert!(e <= 1e-4, "neck output {i}: {e}");
    }
    let r = npy(&dir, "predicted_depth.npy");
    assert_eq!(out.depth.dims().to_vec(), r.shape);
    let e = rel(&tensor_to_vec(out.depth), &r.data);
    assert!(e <= 1e-4, "predicted depth: {e}");
}

#[test]
fn the_processor_and_the_post_processing_match_transformers() {
    let Some(dir) = testkit::shared_for_test("fixtures/depth") else {
        return;
    };
    let photo = formats::image_io::open_rgb(&dir.join("input.png")).unwrap();
    let (w, h) = (photo.width() as usize, photo.height() as usize);
    for (size, name) in [(182, "pixel_values.npy"), (518, "pixel_values_518.npy")] {
        let r = npy(&dir, name);
        let [th, tw] = depth::resize_output_size([h, w], size, 14).unwrap();
        assert_eq!(vec![1, 3, th, tw], r.shape, "size {size}");
        let resized = depth::resize_rgb8(photo.as_raw(), [h, w], [th, tw]);
        let ours = depth::normalise(&resized, [th, tw]);
        // The same 8-bit values as torchvision's fixed point: only float rounding remains.
        let worst = ours
            .iter()
            .zip(&r.data)
            .fold(0f32, |m, (a, b)| m.max((a - b).abs()));
        assert!(worst <= 1e-6, "size {size}: {worst}");
    }
    // The whole pipeline: prediction resized back to the photo.
    let device = Device::flex();
    let net = DepthAnything::open(&dir, &device).unwrap();
    let ours = net.predict(photo.as_raw(), [h, w], 182, &device).unwrap();
    let r = npy(&dir, "post_processed_depth.npy");
    assert_eq!(r.shape, vec![h, w]);
    let e = rel(&ours, &r.data);
    assert!(e <= 1e-3, "post-processed depth: {e}");
}

#[test]
fn every_size_comes_from_the_config() {
    let Some(dir) = testkit::shared_for_test("fixtures/depth") else {
        return;
    };
    let small = DepthAnythingConfig::open(&dir.join("small_config.json")).unwrap();
    assert_eq!(small.backbone.hidden_size, 384);
    assert_eq!(small.backbone.num_heads, 6);
    assert_eq!(small.backbone.out_indices, vec![3, 6, 9, 12]);
    assert_eq!(small.neck_hidden_sizes, vec![48, 96, 192, 384]);
    assert_eq!(small.fusion_hidden_size, 64);
    assert_eq!(small.head_hidden_size, 32);
    assert_eq!(small.mlp_hidden(), 1536);
    assert_eq!(small, DepthAnythingConfig::small_v2());
    // The released Small architecture with fresh weights has the README's 24,785,089 values
    // (the mask token, unused at inference and not built, is the C = 384 that is missing).
    let net =
        DepthAnything::load(&model::Checkpoint::fresh(0, None), &small, &Device::flex()).unwrap();
    use burn::module::Module;
    assert_eq!(net.num_params() + 384, 24_785_089);
    // The released Small architecture, fresh weights: 24,785,089 values as the README says
    // (the 1370-position grid and the mask token included).
    let fixture = DepthAnythingConfig::open(&dir.join("config.json")).unwrap();
    assert_eq!(fixture.backbone.hidden_size, 192);
    assert_eq!(fixture.backbone.num_layers, 4);
}

#[test]
fn bad_folders_and_keys_are_clear_errors() {
    let Some(dir) = testkit::shared_for_test("fixtures/depth") else {
        return;
    };
    let device = Device::flex();
    let tmp = tempfile::tempdir().unwrap();
    // No config.json.
    let err = DepthAnything::open(tmp.path(), &device)
        .unwrap_err()
        .to_string();
    assert!(err.contains("config.json"), "{err}");
    // Another architecture.
    std::fs::write(
        tmp.path().join("config.json"),
        r#"{"model_type": "dpt", "backbone_config": {"model_type": "vit"}}"#,
    )
    .unwrap();
    let err = DepthAnything::open(tmp.path(), &device)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("config.json") && err.contains("depth_anything"),
        "{err}"
    );
    // The Small config with the reduced file: a key of the wrong shape, named.
    std::fs::copy(
        dir.join("small_config.json"),
        tmp.path().join("config.json"),
    )
    .unwrap();
    std::fs::copy(
        dir.join("model.safetensors"),
        tmp.path().join("model.safetensors"),
    )
    .unwrap();
    match DepthAnything::open(tmp.path(), &device) {
        Err(Error::Shape { key, .. }) => assert!(key.starts_with("backbone."), "{key}"),
        other => panic!("expected a shape error, got {other:?}"),
    }
    // A photo smaller than one patch.
    let net = DepthAnything::open(&dir, &device).unwrap();
    let err = net
        .predict(&[0u8; 3 * 2 * 200], [2, 200], 14, &device)
        .unwrap_err()
        .to_string();
    assert!(err.contains("patch"), "{err}");
}
