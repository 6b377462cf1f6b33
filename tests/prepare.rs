//! End-to-end tests of `slr prepare` and `slr synth`.

use std::path::Path;

mod common;

use common::slr;

fn link(from: &Path, to: &Path) {
    std::fs::copy(from, to).unwrap();
}

#[test]
fn prepare_finishes_the_good_clips_and_reports_the_bad_ones() {
    let Some(shared) = testkit::shared_for_test("data/datasets") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("eulerian_data");
    let (src, corrupt) = (shared.join("holynski_sample"), shared.join("corrupt"));
    std::fs::create_dir_all(root.join("train")).unwrap();
    std::fs::create_dir_all(root.join("fluid_region_rock_labels/all")).unwrap();
    // Two good clips.
    for id in ["00001_00000", "00002_00000"] {
        for suffix in ["_gt.mp4", "_motion.pth", "_input.jpg"] {
            link(
                &src.join(format!("train/{id}{suffix}")),
                &root.join(format!("train/{id}{suffix}")),
            );
        }
    }
    // A truncated video, a corrupt motion, labels of the wrong size, a missing motion.
    link(
        &corrupt.join("truncated_mdat_gt.mp4"),
        &root.join("train/00003_00000_gt.mp4"),
    );
    link(
        &src.join("train/00001_00000_motion.pth"),
        &root.join("train/00003_00000_motion.pth"),
    );
    link(
        &src.join("train/00001_00120_gt.mp4"),
        &root.join("train/00004_00000_gt.mp4"),
    );
    link(
        &corrupt.join("bad_lz4_data_motion.pth"),
        &root.join("train/00004_00000_motion.pth"),
    );
    link(
        &src.join("train/00001_00120_gt.mp4"),
        &root.join("train/00005_00000_gt.mp4"),
    );
    link(
        &src.join("train/00001_00120_motion.pth"),
        &root.join("train/00005_00000_motion.pth"),
    );
    link(
        &corrupt.join("size_mismatch.png.json"),
        &root.join("fluid_region_rock_labels/all/00005_00000.png.json"),
    );
    link(
        &src.join("train/00001_00120_gt.mp4"),
        &root.join("train/00006_00000_gt.mp4"),
    );
    let out = slr(
        &[
            "prepare",
            "--dataset",
            "holynski",
            "--root",
            root.to_str().unwrap(),
        ],
        tmp.path(),
    );
    let (stdout, stderr) = (
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
    );
    // A partial failure: 3, not clap's usage code 2.
    assert_eq!(out.status.code(), Some(3), "{stdout}\n{stderr}");
    assert!(
        stdout.contains("2 clips prepared") && stdout.contains("4 failed"),
        "{stdout}"
    );
    for name in [
        "00003_00000_gt.mp4",
        "00004_00000_motion.pth",
        "00005_00000.png.json",
        "00006_00000_motion.pth",
    ] {
        assert!(stderr.contains(name), "{name} not reported: {stderr}");
    }
    assert!(!stderr.contains("panicked"));
    let index: data::Index =
        serde_json::from_str(&std::fs::read_to_string(root.join("index.json")).unwrap()).unwrap();
    assert_eq!(
        index.clips.keys().collect::<Vec<_>>(),
        ["00001_00000", "00002_00000"]
    );
    assert_eq!(index.failed.len(), 4);
    assert_eq!(index.clips["00002_00000"].frames, 56);
    let avr = image::open(root.join("avr_image/00001_00000.png"))
        .unwrap()
        .to_rgb8();
    assert!(
        avr == image::open(src.join("avr_image/00001_00000.png"))
            .unwrap()
            .to_rgb8()
    );
    // A second run skips what is done.
    let again = slr(
        &[
            "prepare",
            "--dataset",
            "holynski",
            "--root",
            root.to_str().unwrap(),
        ],
        tmp.path(),
    );
    assert!(
        String::from_utf8_lossy(&again.stdout).contains("0 clips prepared, 2 already done"),
        "{}",
        String::from_utf8_lossy(&again.stdout)
    );
    // Shards split the clips.
    let shard_out = tmp.path().join("sharded");
    for s in ["1/2", "2/2"] {
        slr(
            &[
                "prepare",
                "--dataset",
                "holynski",
                "--root",
                root.to_str().unwrap(),
                "--out",
                shard_out.to_str().unwrap(),
                "--shard",
                s,
            ],
            tmp.path(),
        );
    }
    let a: data::Index = serde_json::from_str(
        &std::fs::read_to_string(shard_out.join("index-1-of-2.json")).unwrap(),
    )
    .unwrap();
    let b: data::Index = serde_json::from_str(
        &std::fs::read_to_string(shard_out.join("index-2-of-2.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(
        a.clips.len() + a.failed.len() + b.clips.len() + b.failed.len(),
        6
    );
    assert_eq!(a.clips.len() + b.clips.len(), 2);
    // The loaders find the backgrounds written elsewhere.
    let ds = data::Dataset::open(data::DatasetKind::Holynski, &root, data::Split::Train)
        .unwrap()
        .with_backgrounds(&shard_out);
    let clip = ds.clip("00001_00000").unwrap();
    assert!(clip.background.as_ref().unwrap().starts_with(&shard_out));
}

#[test]
fn synth_writes_clips_that_prepare_accepts() {
    let tmp = tempfile::tempdir().unwrap();
    let out = slr(
        &[
            "synth", "--out", "synth", "--clips", "2", "--size", "32", "--frames", "5",
        ],
        tmp.path(),
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let p = slr(
        &["prepare", "--dataset", "folder", "--root", "synth"],
        tmp.path(),
    );
    assert!(p.status.success(), "{}", String::from_utf8_lossy(&p.stderr));
    assert!(tmp.path().join("synth/avr_image/synth_0000.png").is_file());
}
