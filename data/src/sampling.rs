//! Training samples: triplets of frame indices `(s, t, e)`, the official augmentation (random
//! square crop, resize, flow scaled with it, horizontal flip) and the validation resize.
//!
//! Every item draws from its own RNG seeded by `(seed, epoch, index)`, so items are
//! reproducible, differ between epochs, and two workers never replay the same sequence (the
//! official loader seeds numpy once per process, so every worker of a `DataLoader` draws the
//! same crops and indices: not reproduced).

use image::RgbImage;
use image::imageops::FilterType;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sim::{Mask, MotionField};

use crate::labels::alpha_labels;
use crate::online_hints::online_hints;
use crate::{Clip, FrameSource, Result, RockLabels};

/// The RNG of item `index` of `epoch`.
pub fn item_rng(seed: u64, epoch: u64, index: u64) -> ChaCha8Rng {
    // SplitMix64 of the three numbers: distinct streams for distinct (seed, epoch, index).
    let mut z = seed ^ 0x9E37_79B9_7F4A_7C15;
    for v in [epoch, index] {
        z = z
            .wrapping_add(v.wrapping_mul(0xBF58_476D_1CE4_E5B9))
            .wrapping_add(0x94D0_49BB_1331_11EB);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
    }
    ChaCha8Rng::seed_from_u64(z)
}

/// Draws `(s, t, e)` for a clip of `n` frames as the official training: `s` in `[0, n/3)`, `e`
/// in `[2n/3, n)`, `t` in `[s, e)`. Needs `n >= 3`.
pub fn triplet(rng: &mut impl Rng, n: usize) -> [usize; 3] {
    let third = (n / 3).max(1);
    let s = rng.random_range(0..third);
    let e = rng.random_range((2 * n / 3).max(s + 1)..n);
    let t = rng.random_range(s..e);
    [s, t, e]
}

/// The geometric transform of one training item.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Augment {
    /// Left edge of the square crop, pixels.
    pub x: usize,
    /// Top edge of the square crop.
    pub y: usize,
    /// Side of the square crop (`min(H, W)`).
    pub side: usize,
    /// Mirror horizontally (u negated).
    pub flip: bool,
}

impl Augment {
    /// Draws the official training augmentation for a `width x height` frame: a random
    /// `min(H, W)` square (720 of 1280x720 in the official data) and a flip with p = 0.5.
    pub fn draw(rng: &mut impl Rng, width: usize, height: usize) -> Self {
        let side = width.min(height);
        let x = rng.random_range(0..=width - side);
        let y = rng.random_range(0..=height - side);
        Self {
            x,
            y,
            side,
            flip: rng.random_bool(0.5),
        }
    }

    /// Crops, resizes to `size x size` (bicubic) and flips an image.
    pub fn image(&self, img: &RgbImage, size: usize) -> RgbImage {
        let crop = image::imageops::crop_imm(
            img,
            self.x as u32,
            self.y as u32,
            self.side as u32,
            self.side as u32,
        )
        .to_image();
        let mut out =
            image::imageops::resize(&crop, size as u32, size as u32, FilterType::CatmullRom);
        if self.flip {
            image::imageops::flip_horizontal_in_place(&mut out);
        }
        out
    }

    /// Crops the flow, scales it by `size / side`, resizes it bilinearly and flips it (u
    /// negated): pixels per frame at `size`.
    pub fn flow(&self, flow: &MotionField, size: usize) -> MotionField {
        let crop = MotionField::from_fn(self.side, self.side, |x, y| {
            flow.get(x + self.x, y + self.y)
        });
        let r = crop.resize_bilinear(size, size);
        if self.flip {
            MotionField::from_fn(size, size, |x, y| {
                let [u, v] = r.get(size - 1 - x, y);
                [-u, v]
            })
        } else {
            r
        }
    }

    /// Crops, resizes (nearest) and flips a mask.
    pub fn mask(&self, m: &Mask, size: usize) -> Mask {
        let crop = Mask::from_fn(self.side, self.side, |x, y| m.get(x + self.x, y + self.y))
            .resize_nearest(size, size);
        if self.flip {
            Mask::from_fn(size, size, |x, y| crop.get(size - 1 - x, y))
        } else {
            crop
        }
    }
}

/// One training or validation item at `W x W`.
#[derive(Clone, Debug)]
pub struct Sample {
    /// The clip.
    pub clip: String,
    /// `(s, t, e)`.
    pub index: [usize; 3],
    /// Frames `s`, `t`, `e`, each planar `[3, W, W]` in [-1, 1].
    pub frames: [Vec<f32>; 3],
    /// The motion, pixels per frame at `W`.
    pub flow: MotionField,
    /// The averaged background `[3, W, W]` in [-1, 1], when the clip has one.
    pub background: Option<Vec<f32>>,
    /// Alpha labels `[W, W]` (0.25 rock & moving, 1 moving, 0.5 ignored).
    pub alpha_label: Vec<f32>,
    /// The motion translator's dense hint at `W`, pixels per frame ([`online_hints`], when
    /// [`SampleOptions::hints`] asks for it).
    pub hint: Option<MotionField>,
    /// Whether the clip is in the shallow list.
    pub shallow: bool,
}

/// How items are made.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SampleOptions {
    /// Working size `W`.
    pub size: usize,
    /// Training augmentation (crop + flip) instead of the validation resize.
    pub augment: bool,
    /// Also draw the motion translator's [`online_hints`] (at the raw resolution, then cropped,
    /// scaled, resized and flipped with the motion).
    pub hints: bool,
}

fn planar(img: &RgbImage) -> Vec<f32> {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let mut out = vec![0.0; 3 * w * h];
    for (i, p) in img.pixels().enumerate() {
        for c in 0..3 {
            out[c * w * h + i] = p[c] as f32 / 127.5 - 1.0;
        }
    }
    out
}

/// Reads the clip's motion, checks it against the frames, and loads its rock mask.
pub fn clip_motion(
    clip: &Clip,
    width: usize,
    height: usize,
) -> Result<(MotionField, Option<Mask>)> {
    let flow = crate::read_motion(&clip.motion)?;
    if (flow.width(), flow.height()) != (width, height) {
        return Err(crate::Error::file(
            &clip.motion,
            format!(
                "motion is {}x{} but the frames are {width}x{height}",
                flow.width(),
                flow.height()
            ),
        ));
    }
    let rocks = match &clip.rocks {
        // A raster mask (`rocks.png`, e.g. from `slr synth`) or the official polygon JSON.
        Some(p) if p.extension().is_some_and(|e| e.eq_ignore_ascii_case("png")) => {
            let m = sim::Mask::load(p).map_err(|e| crate::Error::file(p, e.to_string()))?;
            if (m.width(), m.height()) != (width, height) {
                return Err(crate::Error::file(
                    p,
                    format!(
                        "rock mask is {}x{} but the frames are {width}x{height}",
                        m.width(),
                        m.height()
                    ),
                ));
            }
            Some(m)
        }
        Some(p) => Some(RockLabels::load(p)?.mask_for(p, width, height)?),
        None => None,
    };
    Ok((flow, rocks))
}

/// Makes one item of `clip` from `rng`: a triplet, the augmentation (training) or the
/// anisotropic resize (validation), labels.
pub fn make_sample(
    clip: &Clip,
    source: &FrameSource,
    rng: &mut impl Rng,
    opts: &SampleOptions,
) -> Result<Sample> {
    let (w, h) = source.size();
    let (flow, rocks) = clip_motion(clip, w, h)?;
    let background = clip
        .background
        .as_deref()
        .map(crate::read_image)
        .transpose()?;
    make_sample_with(
        clip,
        source.len(),
        &flow,
        rocks.as_ref(),
        background.as_ref(),
        |idx| source.read(idx),
        rng,
        opts,
    )
}

/// [`make_sample`] with the clip's motion, rocks and averaged background already loaded and a
/// frame reader (`read(indices)` returns those frames), for loaders that cache.
#[allow(clippy::too_many_arguments)]
pub fn make_sample_with(
    clip: &Clip,
    n: usize,
    flow: &MotionField,
    rocks: Option<&Mask>,
    background: Option<&RgbImage>,
    read: impl FnOnce(&[usize]) -> Result<Vec<RgbImage>>,
    rng: &mut impl Rng,
    opts: &SampleOptions,
) -> Result<Sample> {
    let (w, h) = (flow.width(), flow.height());
    if n < 3 {
        return Err(crate::Error::Layout {
            path: clip.motion.clone(),
            reason: format!("clip {} has {n} frames, at least 3 are needed", clip.id),
        });
    }
    let index = triplet(rng, n);
    let frames = read(&index)?;
    let size = opts.size;
    let labels_full = alpha_labels(flow, rocks);
    let raw_flow = flow;
    let (imgs, flow, background, alpha_label, aug) = if opts.augment {
        let aug = Augment::draw(rng, w, h);
        let imgs: Vec<RgbImage> = frames.iter().map(|f| aug.image(f, size)).collect();
        let bg = background.map(|b| aug.image(&resize_to(b, w, h), size));
        let labels = resample_labels(
            &labels_full,
            w,
            h,
            |x, y| (x * aug.side / size + aug.x, y * aug.side / size + aug.y),
            size,
            aug.flip,
        );
        (imgs, aug.flow(flow, size), bg, labels, Some(aug))
    } else {
        let imgs: Vec<RgbImage> = frames
            .iter()
            .map(|f| image::imageops::resize(f, size as u32, size as u32, FilterType::Triangle))
            .collect();
        let bg = background
            .map(|b| image::imageops::resize(b, size as u32, size as u32, FilterType::Triangle));
        let labels = resample_labels(
            &labels_full,
            w,
            h,
            |x, y| (x * w / size, y * h / size),
            size,
            false,
        );
        (imgs, flow.resize_bilinear(size, size), bg, labels, None)
    };
    // Drawn last, so the other draws of an item do not depend on whether hints are made.
    let hint = opts.hints.then(|| {
        let raw = online_hints(raw_flow, rng);
        match aug {
            Some(aug) => aug.flow(&raw, size),
            None => raw.resize_bilinear(size, size),
        }
    });
    Ok(Sample {
        clip: clip.id.clone(),
        index,
        frames: [planar(&imgs[0]), planar(&imgs[1]), planar(&imgs[2])],
        flow,
        background: background.map(|b| planar(&b)),
        alpha_label,
        hint,
        shallow: clip.shallow,
    })
}

fn resize_to(img: &RgbImage, w: usize, h: usize) -> RgbImage {
    if (img.width() as usize, img.height() as usize) == (w, h) {
        img.clone()
    } else {
        image::imageops::resize(img, w as u32, h as u32, FilterType::Triangle)
    }
}

fn resample_labels(
    labels: &[f32],
    w: usize,
    _h: usize,
    src: impl Fn(usize, usize) -> (usize, usize),
    size: usize,
    flip: bool,
) -> Vec<f32> {
    let mut out = vec![0.0; size * size];
    for y in 0..size {
        for x in 0..size {
            let xs = if flip { size - 1 - x } else { x };
            let (sx, sy) = src(xs, y);
            out[y * size + x] = labels[sy * w + sx];
        }
    }
    out
}
