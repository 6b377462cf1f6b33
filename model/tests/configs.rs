//! The network configurations: the official ones are what the official checkpoints hold, other
//! sizes build, run, export and load back as themselves, and they save and load as JSON.

use std::path::Path;

use burn::config::Config;
use burn::prelude::*;
use model::{
    Checkpoint, Discriminator, DiscriminatorConfig, Error, MotionTranslator,
    MotionTranslatorConfig, PerceptualConfig, SingleLayer, SingleLayerConfig, Slr, SlrConfig,
    state_dict, tensor_from_vec, tensor_to_vec,
};

fn image(c: usize, w: usize, device: &Device) -> Tensor<4> {
    tensor_from_vec(
        (0..c * w * w)
            .map(|i| ((i * 37 % 101) as f32 / 50.0) - 1.0)
            .collect(),
        [1, c, w, w],
        device,
    )
}

/// `module` exported under the keys `ckpt` gave it and opened again.
fn reexported<M: burn::module::Module>(module: &M, ckpt: &Checkpoint) -> Checkpoint {
    Checkpoint::from_tensors(
        Path::new("export"),
        state_dict(module, &ckpt.used_keys()),
        None,
    )
}

#[test]
fn the_official_configs_are_what_the_official_checkpoints_hold() {
    let Some(official) = testkit::shared_for_test("fixtures/official") else {
        return;
    };
    let slr = Checkpoint::open(&official.join("slr_v1_random_init.pth")).unwrap();
    assert_eq!(
        SlrConfig::from_checkpoint(&slr).unwrap(),
        SlrConfig::official_v1()
    );
    assert_eq!(
        Slr::load(&slr, &Device::flex()).unwrap().config(),
        SlrConfig::official_v1()
    );
    assert_eq!(
        DiscriminatorConfig::from_checkpoint(&slr),
        DiscriminatorConfig::official()
    );
    let motion = Checkpoint::open(&official.join("motion_random_init.pth")).unwrap();
    assert_eq!(
        MotionTranslatorConfig::from_checkpoint(&motion),
        MotionTranslatorConfig::official()
    );
    assert_eq!(
        DiscriminatorConfig::from_checkpoint(&motion),
        DiscriminatorConfig::official().with_channels(2)
    );
    // The official numbers, written out.
    let c = SlrConfig::official_v1();
    assert_eq!(c.encoder_channels(), [3, 32, 32, 32, 64, 64, 64, 64, 65]);
    assert_eq!(c.alpha_encoder_channels()[8], 2);
    assert_eq!(
        c.background_channels(),
        [3, 64, 128, 256, 256, 128, 128, 128, 3]
    );
    assert_eq!(c.fluid_decoder_channels()[0], 64);
    assert_eq!(c.alpha_refiner_channels()[0], 65);
    assert_eq!(
        DiscriminatorConfig::official().layers(),
        [
            (3, 64, 2),
            (64, 128, 2),
            (128, 256, 2),
            (256, 512, 1),
            (512, 1, 1)
        ]
    );
    assert_eq!(
        MotionTranslatorConfig::official().decoder_channels(),
        [
            (256, 256),
            (512, 256),
            (512, 256),
            (512, 256),
            (512, 128),
            (256, 64),
            (128, 32),
            (64, 2)
        ]
    );
}

#[test]
fn a_config_that_does_not_match_the_checkpoint_names_the_key() {
    let Some(official) = testkit::shared_for_test("fixtures/official") else {
        return;
    };
    let ckpt = Checkpoint::open(&official.join("slr_v1_random_init.pth")).unwrap();
    let small = SlrConfig::official_v1().with_features(16);
    match small.load_weights(&ckpt, &Device::flex()) {
        Err(Error::Shape { key, .. }) => assert!(key.starts_with("encoder.gblocks.7"), "{key}"),
        other => panic!("expected a shape error, got {other:?}"),
    }
    let zero = SlrConfig::official_v1().with_encoder_widths([32, 32, 0, 64, 64, 64, 64]);
    assert!(matches!(
        zero.init(&Device::flex()),
        Err(Error::Architecture { .. })
    ));
}

#[test]
fn a_smaller_slr_renders_and_loads_back_as_itself() {
    let device = Device::flex();
    let config = SlrConfig::official_v1()
        .with_features(8)
        .with_encoder_widths([8, 8, 8, 16, 16, 16, 16])
        .with_up_down_widths([16, 16, 32, 32, 16, 16, 16]);
    let fresh = Checkpoint::fresh(3, None);
    let slr = config.load_weights(&fresh, &device).unwrap();
    assert_eq!(slr.config(), config);
    let state = slr.encode(image(3, 16, &device)).unwrap();
    assert_eq!(state.features.dims(), [1, 8, 16, 16]);
    let still = Tensor::<4>::zeros([1, 2, 16, 16], &device);
    let frame = slr.render(&state, still.clone(), still.clone(), 5, 10);
    assert_eq!(frame.splat_sum.dims(), [1, 11, 16, 16]);
    assert_eq!(frame.image.dims(), [1, 3, 16, 16]);
    assert!(
        tensor_to_vec(frame.image.clone())
            .iter()
            .all(|v| v.is_finite())
    );

    // Exported and opened again, it is recognised from its weights and renders the same.
    let again = reexported(&slr, &fresh);
    assert_eq!(SlrConfig::from_checkpoint(&again).unwrap(), config);
    let slr2 = Slr::load(&again, &device).unwrap();
    assert!(again.unused("").is_empty(), "{:?}", again.unused(""));
    let frame2 = slr2.render(
        &slr2.encode(image(3, 16, &device)).unwrap(),
        still.clone(),
        still,
        5,
        10,
    );
    assert_eq!(tensor_to_vec(frame.image), tensor_to_vec(frame2.image));

    // The single-layer baseline of the same widths, likewise.
    let baseline = SingleLayerConfig::new().with_widths(config.clone());
    let fresh = Checkpoint::fresh(4, None);
    let single = baseline.load_weights(&fresh, &device).unwrap();
    let again = reexported(&single, &fresh);
    assert_eq!(
        SingleLayerConfig::from_checkpoint(&again).unwrap(),
        baseline
    );
    let single2 = SingleLayer::load(&again, &device).unwrap();
    let still = Tensor::<4>::zeros([1, 2, 16, 16], &device);
    let a = single.render(
        &single.encode(image(3, 16, &device)).unwrap(),
        still.clone(),
        still.clone(),
        2,
        10,
    );
    let b = single2.render(
        &single2.encode(image(3, 16, &device)).unwrap(),
        still.clone(),
        still,
        2,
        10,
    );
    assert_eq!(tensor_to_vec(a), tensor_to_vec(b));
}

#[test]
fn the_out_channel_option_and_the_weights_must_agree() {
    let device = Device::flex();
    let fresh = Checkpoint::fresh(5, None);
    let slr = SlrConfig::official_v1()
        .with_features(8)
        .load_weights(&fresh, &device)
        .unwrap();
    let tensors = state_dict(&slr, &fresh.used_keys());
    let opts = serde_json::json!({ "out_channel": 65 });
    let lying = Checkpoint::from_tensors(Path::new("lying.safetensors"), tensors, Some(opts));
    let err = SlrConfig::from_checkpoint(&lying).unwrap_err().to_string();
    assert!(
        err.contains("lying.safetensors") && err.contains("out_channel = 65") && err.contains("9"),
        "{err}"
    );
    // Options alone (a fresh checkpoint with the official options) set the feature count.
    let opts = serde_json::json!({ "out_channel": 17 });
    let c = SlrConfig::from_checkpoint(&Checkpoint::fresh(0, Some(opts))).unwrap();
    assert_eq!(c.features, 16);
}

#[test]
fn a_smaller_motion_translator_and_discriminator_run_and_load_back() {
    let device = Device::flex();
    let config = MotionTranslatorConfig::new()
        .with_num_filters(4)
        .with_spade_hidden(8);
    let fresh = Checkpoint::fresh(6, None);
    let net = config.load_weights(&fresh, &device).unwrap();
    let x = image(6, 256, &device);
    let flow = net.forward(x.clone()).unwrap();
    assert_eq!(flow.dims(), [1, 2, 256, 256]);
    let again = reexported(&net, &fresh);
    assert_eq!(MotionTranslatorConfig::from_checkpoint(&again), config);
    let net2 = MotionTranslator::load(&again, &device).unwrap();
    assert_eq!(tensor_to_vec(flow), tensor_to_vec(net2.forward(x).unwrap()));

    let d = DiscriminatorConfig::new()
        .with_ndf(8)
        .with_n_layers(3)
        .with_num_scales(3);
    assert_eq!(d.layers(), [(3, 8, 2), (8, 16, 2), (16, 32, 1), (32, 1, 1)]);
    let disc: Discriminator = d.init(&device).unwrap();
    let out = disc.forward(image(3, 64, &device));
    assert_eq!(out.len(), 3);
    assert!(out.iter().all(|scale| scale.len() == 4));
    assert_eq!(out[0][3].dims()[1], 1);
    assert!(matches!(
        d.clone().with_num_scales(0).init(&device),
        Err(Error::Architecture { .. })
    ));
}

#[test]
fn configs_save_and_load_as_json() {
    let dir = tempfile::tempdir().unwrap();
    let slr = SlrConfig::official_v1()
        .with_features(32)
        .with_up_down_widths([32, 64, 128, 128, 64, 64, 64]);
    let p = dir.path().join("slr.json");
    slr.save(&p).unwrap();
    assert_eq!(SlrConfig::load(&p).unwrap(), slr);
    let text = std::fs::read_to_string(&p).unwrap();
    assert!(text.contains("\"features\": 32"), "{text}");

    let single = SingleLayerConfig::new().with_clamp_z(false);
    let p = dir.path().join("single.json");
    single.save(&p).unwrap();
    assert_eq!(SingleLayerConfig::load(&p).unwrap(), single);

    let motion = MotionTranslatorConfig::new().with_num_filters(16);
    let p = dir.path().join("motion.json");
    motion.save(&p).unwrap();
    assert_eq!(MotionTranslatorConfig::load(&p).unwrap(), motion);

    let disc = DiscriminatorConfig::new()
        .with_channels(2)
        .with_num_scales(3);
    let p = dir.path().join("disc.json");
    disc.save(&p).unwrap();
    assert_eq!(DiscriminatorConfig::load(&p).unwrap(), disc);

    let perceptual = PerceptualConfig::new().with_layer_weights([1.0; 5]);
    let p = dir.path().join("perceptual.json");
    perceptual.save(&p).unwrap();
    assert_eq!(PerceptualConfig::load(&p).unwrap(), perceptual);
    assert_eq!(
        PerceptualConfig::official().layer_weights,
        model::PERCEPTUAL_WEIGHTS
    );
}
