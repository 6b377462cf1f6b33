//! Training items: deterministic per (seed, epoch, index), different across epochs and items
//! (so workers never replay each other), geometry that keeps the flow consistent with the
//! frames (the loader's own tests are in `train/tests/loader.rs`).

use data::{Augment, Dataset, DatasetKind, Split, item_rng, triplet};
use sim::MotionField;

#[test]
fn triplets_respect_the_official_ranges_and_are_deterministic() {
    for n in [3, 20, 56, 60] {
        for i in 0..200 {
            let [s, t, e] = triplet(&mut item_rng(7, 0, i), n);
            assert!(
                s < (n / 3).max(1) && e >= 2 * n / 3 && e < n && s <= t && t < e,
                "n = {n}: {s} {t} {e}"
            );
        }
    }
    let draw = |seed, epoch, i| triplet(&mut item_rng(seed, epoch, i), 60);
    assert_eq!(draw(1, 2, 3), draw(1, 2, 3));
    // Across items (what different workers get) and epochs the draws differ.
    let items: std::collections::BTreeSet<_> = (0..50).map(|i| draw(1, 0, i)).collect();
    let epochs: std::collections::BTreeSet<_> = (0..50).map(|e| draw(1, e, 0)).collect();
    assert!(
        items.len() > 30 && epochs.len() > 30,
        "{} {}",
        items.len(),
        epochs.len()
    );
    let a = Augment::draw(&mut item_rng(1, 0, 0), 1280, 720);
    assert_eq!(a.side, 720);
}

/// A smooth texture, and the same texture moved by `(du, dv)` pixels.
fn texture(w: u32, h: u32, du: f32, dv: f32) -> image::RgbImage {
    image::RgbImage::from_fn(w, h, |x, y| {
        let (x, y) = (x as f32 - du, y as f32 - dv);
        let v = 128.0
            + 60.0 * (x * 0.09).sin() * (y * 0.07).cos()
            + 40.0 * ((x + 2.0 * y) * 0.05).sin();
        image::Rgb([v as u8, (255.0 - v) as u8, 100])
    })
}

#[test]
fn crop_resize_and_flip_keep_the_flow_consistent_with_the_frames() {
    // Frame 1 is frame 0 moved by (3, 1) px; the flow says so. After any augmentation, frame 1
    // must still be frame 0 moved by the augmented flow.
    let (w, h) = (320u32, 180u32);
    let (f0, f1) = (texture(w, h, 0.0, 0.0), texture(w, h, 3.0, 1.0));
    let flow = MotionField::from_fn(w as usize, h as usize, |_, _| [3.0, 1.0]);
    let size = 96;
    for i in 0..8 {
        let aug = Augment::draw(&mut item_rng(3, 0, i), w as usize, h as usize);
        let (a0, a1, af) = (
            aug.image(&f0, size),
            aug.image(&f1, size),
            aug.flow(&flow, size),
        );
        let [u, v] = af.get(40, 40);
        assert!(
            (u.abs() - 3.0 * size as f32 / 180.0).abs() < 1e-4
                && (v - size as f32 / 180.0).abs() < 1e-4
        );
        assert_eq!(u < 0.0, aug.flip, "u is negated by the flip");
        // Backward warp of frame 0 by the flow reproduces frame 1 (bilinear sampling).
        let (mut err, mut base, mut count) = (0.0f64, 0.0f64, 0);
        for y in 10..size - 10 {
            for x in 10..size - 10 {
                let [u, v] = af.get(x, y);
                let (sx, sy) = (x as f32 - u, y as f32 - v);
                let (x0, y0) = (sx.floor() as u32, sy.floor() as u32);
                let (fx, fy) = (sx - x0 as f32, sy - y0 as f32);
                let p = |xx: u32, yy: u32| a0.get_pixel(xx, yy)[0] as f32;
                let warped = (1.0 - fy) * ((1.0 - fx) * p(x0, y0) + fx * p(x0 + 1, y0))
                    + fy * ((1.0 - fx) * p(x0, y0 + 1) + fx * p(x0 + 1, y0 + 1));
                let target = a1.get_pixel(x as u32, y as u32)[0] as f32;
                err += (warped - target).abs() as f64;
                base += (a0.get_pixel(x as u32, y as u32)[0] as f32 - target).abs() as f64;
                count += 1;
            }
        }
        let (err, base) = (err / count as f64, base / count as f64);
        assert!(
            err < 0.25 * base,
            "augmentation {aug:?}: warp error {err:.2} vs no-warp {base:.2}"
        );
    }
}

#[test]
fn synthetic_clips_have_consistent_ground_truth() {
    let tmp = tempfile::tempdir().unwrap();
    let photo = image::RgbImage::from_fn(96, 80, |x, y| {
        image::Rgb([(x * 2) as u8, (y * 3) as u8, 90])
    });
    let clips = data::synthesize(
        &photo,
        tmp.path(),
        &data::SynthOptions {
            clips: 2,
            size: 32,
            frames: 6,
            seed: 1,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(clips.len(), 2);
    let ds = Dataset::open(DatasetKind::Folder, tmp.path(), Split::Train).unwrap();
    assert_eq!(ds.clips.len(), 2);
    let src = data::FrameSource::open(&ds.clips[0]).unwrap();
    assert_eq!((src.len(), src.size()), (6, (32, 32)));
    let c = &clips[0];
    assert!(c.rocks.count() > 0 && c.fluid.count() > 0);
    for i in 0..32 * 32 {
        let a = c.alpha[i];
        if !c.fluid.as_slice()[i] {
            assert_eq!(a, 0.0);
        } else if c.rocks.as_slice()[i] {
            assert!((a - 0.3).abs() < 1e-6);
        }
    }
    // The composite is alpha fluid + (1 - alpha) background, within 8-bit rounding.
    let f = image::open(c.dir.join("frames/000003.png"))
        .unwrap()
        .to_rgb8();
    let fl = image::open(c.dir.join("fluid/000003.png"))
        .unwrap()
        .to_rgb8();
    let bg = image::open(c.dir.join("background_gt.png"))
        .unwrap()
        .to_rgb8();
    for (i, ((p, q), r)) in f.pixels().zip(fl.pixels()).zip(bg.pixels()).enumerate() {
        let a = c.alpha[i];
        for k in 0..3 {
            let expect = a * q[k] as f32 + (1.0 - a) * r[k] as f32;
            assert!((p[k] as f32 - expect).abs() <= 1.5, "pixel {i}");
        }
    }
    // The fluid moves where the flow says: frames differ inside the fluid only.
    let f0 = image::open(c.dir.join("frames/000000.png"))
        .unwrap()
        .to_rgb8();
    let moved = f0
        .pixels()
        .zip(f.pixels())
        .enumerate()
        .filter(|(_, (a, b))| a != b)
        .map(|(i, _)| i)
        .collect::<Vec<_>>();
    assert!(!moved.is_empty() && moved.iter().all(|&i| c.fluid.as_slice()[i]));
}
