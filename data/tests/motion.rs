//! Motion files against the sample datasets: every `_motion.pth` equals its reference array
//! bit for bit (sha256 of the float32 bytes in `meta.json`), every variant equals its reference,
//! every corrupt file is an error that names it.

use std::path::Path;

use sha2::{Digest, Sha256};

fn sha_of(values: &[f32]) -> String {
    let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    format!("{:x}", Sha256::digest(&bytes))
}

fn meta(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("meta.json")).unwrap()).unwrap()
}

#[test]
fn holynski_motions_equal_the_reference_arrays() {
    let Some(root) = testkit::shared_for_test("data/datasets") else {
        return;
    };
    let mut checked = 0;
    for split in ["train", "validation"] {
        for entry in std::fs::read_dir(root.join("holynski_sample").join(split)).unwrap() {
            let path = entry.unwrap().path();
            let name = path.file_name().unwrap().to_string_lossy().into_owned();
            let Some(id) = name.strip_suffix("_motion.pth") else {
                continue;
            };
            let m = data::read_motion(&path).unwrap();
            let reference = meta(&root.join("reference/holynski").join(id));
            let shape: Vec<usize> =
                serde_json::from_value(reference["motion"]["shape"].clone()).unwrap();
            assert_eq!(shape, vec![1, 2, m.height(), m.width()], "{name}");
            assert_eq!(
                sha_of(m.as_planar()),
                reference["motion"]["sha256_of_float32_le_bytes"]
                    .as_str()
                    .unwrap(),
                "{name}"
            );
            checked += 1;
        }
    }
    assert_eq!(checked, 6);
}

#[test]
fn every_variant_equals_its_reference() {
    let Some(dir) = testkit::shared_for_test("data/datasets/variants") else {
        return;
    };
    let small = formats::npy::read_npy(&dir.join("small_motion_reference.npy")).unwrap();
    let crop = formats::npy::read_npy(&dir.join("crop_motion_reference.npy")).unwrap();
    let mut checked = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        if !name.ends_with("_motion.pth") {
            continue;
        }
        let m = data::read_motion(&path).unwrap_or_else(|e| panic!("{e}"));
        let reference = if name.contains("lz4_") { &crop } else { &small };
        assert_eq!(reference.shape, vec![1, 2, m.height(), m.width()], "{name}");
        if name.contains("float64") {
            // Stored as float64: equal after the conversion to float32.
            let max = m
                .as_planar()
                .iter()
                .zip(&reference.data)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, |m: f32, d| if d > m || d.is_nan() { d } else { m });
            assert!(max == 0.0, "{name}: {max}");
        } else {
            assert_eq!(m.as_planar(), reference.data.as_slice(), "{name}");
        }
        checked += 1;
    }
    assert_eq!(checked, 10);
    let flo = data::read_motion(&dir.join("small_valid.flo")).unwrap();
    assert_eq!((flo.width(), flo.height()), (32, 24));
}

#[test]
fn flo_round_trip() {
    let tmp = tempfile::tempdir().unwrap();
    let f = sim::MotionField::from_fn(13, 7, |x, y| [x as f32 * 0.25 - 1.0, y as f32 * -0.5]);
    let p = tmp.path().join("a.flo");
    sim::write_flo(&p, &f).unwrap();
    assert_eq!(data::read_motion(&p).unwrap(), f);
}

#[test]
fn every_corrupt_motion_or_flow_is_an_error_naming_the_file() {
    let Some(dir) = testkit::shared_for_test("data/datasets/corrupt") else {
        return;
    };
    let mut checked = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        if !(name.ends_with(".pth") || name.ends_with(".flo")) {
            continue;
        }
        let err = data::read_motion(&path)
            .err()
            .unwrap_or_else(|| panic!("{name} was accepted"));
        let msg = err.to_string();
        assert!(msg.contains(&name), "{msg}");
        assert!(!msg.contains('\n'), "{msg}");
        checked += 1;
    }
    assert_eq!(checked, 18);
}
