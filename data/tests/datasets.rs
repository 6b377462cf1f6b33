//! The readers against `../shared/data/datasets`: decoded frames equal ffmpeg's reference
//! decodes, means equal the official arithmetic bit for bit, rock labels rasterise like the
//! official loader, layouts list what the official loaders list, every corrupt file is an
//! error naming it.

use std::path::{Path, PathBuf};

use data::{Dataset, DatasetKind, FrameSource, Split};
use sha2::{Digest, Sha256};

fn root() -> Option<PathBuf> {
    testkit::shared_for_test("data/datasets")
}

fn meta(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("meta.json")).unwrap()).unwrap()
}

fn clips_with_references(root: &Path) -> Vec<(data::Clip, PathBuf)> {
    let mut out = Vec::new();
    for split in [Split::Train, Split::Validation] {
        for c in Dataset::open(DatasetKind::Holynski, &root.join("holynski_sample"), split)
            .unwrap()
            .clips
        {
            let r = root.join("reference/holynski").join(&c.id);
            out.push((c, r));
        }
    }
    for c in Dataset::open(DatasetKind::Claw, &root.join("claw_sample"), Split::Test)
        .unwrap()
        .clips
    {
        let r = root.join("reference/claw").join(&c.id);
        out.push((c, r));
    }
    out
}

#[test]
fn layouts_list_what_the_official_loaders_list() {
    let Some(root) = root() else { return };
    let h = root.join("holynski_sample");
    let train: Vec<String> = Dataset::open(DatasetKind::Holynski, &h, Split::Train)
        .unwrap()
        .clips
        .into_iter()
        .map(|c| c.id)
        .collect();
    assert_eq!(
        train,
        ["00001_00000", "00001_00120", "00001_00400", "00002_00000"]
    );
    let val = Dataset::open(DatasetKind::Holynski, &h, Split::Validation).unwrap();
    assert_eq!(
        val.clips.iter().map(|c| c.id.as_str()).collect::<Vec<_>>(),
        ["00980_00000", "00981_00076"]
    );
    assert_eq!(val.clip("00981_00076").unwrap().align, Some(1));
    let shallow = data::read_string_list(&h.join("imageset_shallow.npy")).unwrap();
    assert_eq!(shallow, ["00001_00000", "00002_00000"]);
    let t = Dataset::open(DatasetKind::Holynski, &h, Split::Train).unwrap();
    assert!(t.clip("00001_00000").unwrap().shallow && !t.clip("00001_00120").unwrap().shallow);
    assert!(
        t.clip("00001_00400").unwrap().rocks.is_some()
            && t.clip("00002_00000").unwrap().rocks.is_none()
    );
    let claw = Dataset::open(DatasetKind::Claw, &root.join("claw_sample"), Split::Test).unwrap();
    assert_eq!(claw.clips.len(), 3);
    assert_eq!(
        claw.clip("man-talking-in-car-qcif-carphone").unwrap().align,
        Some(19)
    );
    let folder = Dataset::open(
        DatasetKind::Folder,
        &root.join("frames_sample"),
        Split::Train,
    )
    .unwrap();
    assert_eq!(folder.clips.len(), 1);
    let src = FrameSource::open(&folder.clips[0]).unwrap();
    assert_eq!((src.len(), src.size()), (24, (320, 180)));
    let (flow, _) = data::clip_motion(&folder.clips[0], 320, 180).unwrap();
    assert_eq!((flow.width(), flow.height()), (320, 180));
    assert!(
        Dataset::open(DatasetKind::Claw, &h, Split::Test)
            .unwrap_err()
            .to_string()
            .contains("test/")
    );
}

#[test]
fn decoded_frames_equal_the_ffmpeg_reference_decodes() {
    let Some(root) = root() else { return };
    for (clip, reference) in clips_with_references(&root) {
        let src = FrameSource::open(&clip).unwrap();
        let count: usize = std::fs::read_to_string(reference.join("frame_count.txt"))
            .unwrap()
            .trim()
            .parse()
            .unwrap();
        assert_eq!(src.len(), count, "{}", clip.id);
        let names: Vec<String> =
            serde_json::from_value(meta(&reference)["reference_frames"].clone()).unwrap();
        let indices: Vec<usize> = names
            .iter()
            .map(|n| n["frame_".len()..n.len() - 4].parse().unwrap())
            .collect();
        let frames = src.read(&indices).unwrap();
        for (name, frame) in names.iter().zip(frames) {
            let expected = image::open(reference.join(name)).unwrap().to_rgb8();
            assert!(
                frame == expected,
                "{} {name} differs from ffmpeg's decode",
                clip.id
            );
        }
    }
}

#[test]
fn averaged_backgrounds_equal_the_official_means() {
    let Some(root) = root() else { return };
    for (clip, reference) in clips_with_references(&root) {
        let src = FrameSource::open(&clip).unwrap();
        let mean = src.mean().unwrap();
        let bytes: Vec<u8> = mean.iter().flat_map(|v| v.to_le_bytes()).collect();
        let sha = format!("{:x}", Sha256::digest(&bytes));
        assert_eq!(
            sha,
            meta(&reference)["mean_f32"]["sha256_of_float32_le_bytes"]
                .as_str()
                .unwrap(),
            "{}",
            clip.id
        );
        if let Some(avr) = &clip.background {
            let (w, h) = src.size();
            let ours = data::mean_image(&mean, w, h);
            assert!(
                ours == image::open(avr).unwrap().to_rgb8(),
                "{}: avr_image differs",
                clip.id
            );
        }
    }
    // The plain .npy copy: within 1/255 (in fact equal).
    let r = root.join("reference/claw/man-talking-in-car-qcif-carphone");
    let npy = formats::npy::read_npy(&r.join("mean_f32.npy")).unwrap();
    let claw = Dataset::open(DatasetKind::Claw, &root.join("claw_sample"), Split::Test).unwrap();
    let mean = FrameSource::open(claw.clip("man-talking-in-car-qcif-carphone").unwrap())
        .unwrap()
        .mean()
        .unwrap();
    let max = mean
        .iter()
        .zip(&npy.data)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, |m: f32, d| if d > m || d.is_nan() { d } else { m });
    assert!(max <= 1.0, "{max}");
}

#[test]
fn rock_labels_rasterise_like_the_official_loader() {
    let Some(root) = root() else { return };
    for (id, count) in [("00001_00000", 6008), ("00001_00400", 23603)] {
        let p = root.join(format!(
            "holynski_sample/fluid_region_rock_labels/all/{id}.png.json"
        ));
        let labels = data::RockLabels::load(&p).unwrap();
        assert_eq!(labels.polygons.len(), 5);
        let mask = labels.rasterise();
        assert_eq!(mask.count(), count, "{id}");
        let reference = sim::Mask::load(&root.join(format!(
            "reference/holynski/{id}/mask_rock_loader_rasterised.png"
        )))
        .unwrap();
        assert_eq!(mask, reference, "{id}");
    }
}

#[test]
fn alpha_labels_follow_the_official_rule() {
    let flow = sim::MotionField::from_fn(4, 1, |x, _| [[0.0, 0.05, 1.0, 2.0][x], 0.0]);
    // mean speed 0.7625: moving = speed >= 0.07625.
    let rocks = sim::Mask::from_fn(4, 1, |x, _| x == 3);
    assert_eq!(
        data::alpha_labels(&flow, Some(&rocks)),
        vec![0.5, 0.5, 1.0, 0.25]
    );
    assert_eq!(data::alpha_labels(&flow, None), vec![0.5, 0.5, 1.0, 1.0]);
}

#[test]
fn every_corrupt_file_is_an_error_naming_it() {
    let Some(root) = root() else { return };
    let dir = root.join("corrupt");
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    let mut checked = 0;
    for name in names {
        if name.ends_with("MANIFEST.json") || name.ends_with("OUTCOMES.json") {
            continue;
        }
        let p = dir.join(&name);
        let err = if name.ends_with(".mp4") {
            data::Video::open(&p).err().map(|e| e.to_string())
        } else if name.ends_with(".png.json") {
            data::RockLabels::load(&p)
                .and_then(|l| l.mask_for(&p, 640, 360))
                .err()
                .map(|e| e.to_string())
        } else if name.ends_with(".npy") {
            data::read_string_list(&p).err().map(|e| e.to_string())
        } else if name.ends_with(".pth") || name.ends_with(".flo") {
            data::read_motion(&p).err().map(|e| e.to_string())
        } else {
            data::read_image(&p).err().map(|e| e.to_string())
        };
        let msg = err.unwrap_or_else(|| panic!("{name} was accepted"));
        assert!(msg.contains(&name) && !msg.contains('\n'), "{msg}");
        checked += 1;
    }
    assert_eq!(checked, 31);
}
