//! Bad checkpoints give clear errors naming the file and the key, never a panic.

use burn::prelude::*;
use model::{Checkpoint, Error, Slr};

#[test]
fn truncated_and_foreign_files_are_errors() {
    let Some(official) = testkit::shared_for_test("fixtures/official") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let bytes = std::fs::read(official.join("slr_v1_random_init.pth")).unwrap();
    let cut = dir.path().join("cut.pth");
    std::fs::write(&cut, &bytes[..bytes.len() / 3]).unwrap();
    let err = Checkpoint::open(&cut).unwrap_err().to_string();
    assert!(err.contains("cut.pth"), "{err}");
    let text = dir.path().join("notes.pth");
    std::fs::write(&text, "this is not a checkpoint").unwrap();
    let err = Checkpoint::open(&text).unwrap_err().to_string();
    assert!(err.contains("notes.pth"), "{err}");
    let err = Checkpoint::open(&dir.path().join("missing.pth"))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("missing.pth") && err.contains("no such file"),
        "{err}"
    );
    // A folder (the weights' folder instead of the file in it) is named as one.
    let folder = dir.path().join("weights");
    std::fs::create_dir(&folder).unwrap();
    let err = Checkpoint::open(&folder).unwrap_err().to_string();
    assert!(
        err.contains("weights") && err.contains("a folder, not a weights file"),
        "{err}"
    );
}

#[test]
fn a_motion_checkpoint_is_not_an_slr_checkpoint() {
    let Some(official) = testkit::shared_for_test("fixtures/official") else {
        return;
    };
    let ckpt = Checkpoint::open(&official.join("motion_random_init.pth")).unwrap();
    match Slr::load(&ckpt, &Device::flex()) {
        Err(Error::MissingKey { key, .. }) => assert!(key.starts_with("encoder."), "{key}"),
        other => panic!("expected a missing key, got {other:?}"),
    }
}

#[test]
fn shape_mismatches_name_the_key() {
    let Some(official) = testkit::shared_for_test("fixtures/official") else {
        return;
    };
    let ckpt = Checkpoint::open(&official.join("slr_v1_random_init.pth")).unwrap();
    let err = ckpt
        .get("encoder.gblocks.0.ch_a.2.weight_orig", &[32, 4, 3, 3])
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("encoder.gblocks.0.ch_a.2.weight_orig") && err.contains("[32, 3, 3, 3]"),
        "{err}"
    );
}

#[test]
fn keys_the_generator_does_not_read_are_reported() {
    let Some(official) = testkit::shared_for_test("fixtures/official") else {
        return;
    };
    let ckpt = Checkpoint::open(&official.join("slr_v1_random_init.pth")).unwrap();
    model::Generator::load(&ckpt, &Device::flex()).unwrap();
    // Every key of the official checkpoint is read (or a known training-only family).
    assert_eq!(model::unexpected_keys(&ckpt), Vec::<String>::new());
    // A key of another architecture is reported; the training families are not.
    let mut tensors = ckpt.tensors().clone();
    let any = tensors.values().next().unwrap().clone();
    for key in [
        "encoder.extra_block.weight",
        "netD.model.0.weight",
        "loss_function.losses.1.model.slice1.0.weight",
    ] {
        tensors.insert(key.into(), any.clone());
    }
    let grown = Checkpoint::from_tensors(ckpt.path(), tensors, ckpt.options().cloned());
    model::Generator::load(&grown, &Device::flex()).unwrap();
    assert_eq!(
        model::unexpected_keys(&grown),
        vec!["encoder.extra_block.weight".to_string()]
    );
}

#[test]
fn the_translator_and_the_discriminator_read_every_key_of_their_family() {
    let Some(official) = testkit::shared_for_test("fixtures/official") else {
        return;
    };
    let device = Device::flex();
    // The official motion checkpoint: its translator reads all of `motion_predictor.*` (so
    // `MotionTranslator::load` warns about nothing).
    let motion = Checkpoint::open(&official.join("motion_random_init.pth")).unwrap();
    model::MotionTranslator::load(&motion, &device).unwrap();
    assert_eq!(motion.unused("motion_predictor."), Vec::<String>::new());
    // The discriminator (the fixtures hold none: a fresh one, saved under the official keys
    // and read back) reads all of its family, and leaves a foreign key of it unused.
    let prefix = format!("{}.", model::DISCRIMINATOR_PREFIX);
    for channels in [2, 3] {
        let fresh = Checkpoint::fresh(7, None);
        let d = model::Discriminator::load_channels(&fresh, channels, &device).unwrap();
        let mut tensors = model::state_dict(&d, &fresh.used_keys());
        let saved = Checkpoint::from_tensors(motion.path(), tensors.clone(), None);
        model::Discriminator::load_channels(&saved, channels, &device).unwrap();
        assert_eq!(saved.unused(&prefix), Vec::<String>::new());
        let any = tensors.values().next().unwrap().clone();
        let foreign = format!("{prefix}discriminator_2.weight");
        tensors.insert(foreign.clone(), any);
        let grown = Checkpoint::from_tensors(motion.path(), tensors, None);
        model::Discriminator::load_channels(&grown, channels, &device).unwrap();
        assert_eq!(grown.unused(&prefix), vec![foreign]);
    }
    // A key the translator does not know is left unused, which the load reports.
    let mut tensors = motion.tensors().clone();
    let any = tensors.values().next().unwrap().clone();
    tensors.insert("motion_predictor.conv9.weight".into(), any);
    let grown = Checkpoint::from_tensors(motion.path(), tensors, motion.options().cloned());
    model::MotionTranslator::load(&grown, &device).unwrap();
    assert_eq!(
        grown.unused("motion_predictor."),
        vec!["motion_predictor.conv9.weight".to_string()]
    );
}
