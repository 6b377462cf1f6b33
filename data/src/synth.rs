//! Synthetic clips with ground truth, in the folder layout: a background photo with rocks, a
//! fluid layer whose texture is advected by a known smooth flow, and an alpha map that is
//! transparent (shallow) over the rocks. Tests and training smoke runs use them.
//!
//! Clip `k` is `<out>/synth_<k>/` with `frames/%06d.png` (the composite), `flow.npy`
//! (`[2, W, W]`, forward, pixels per frame), and the ground truth `background_gt.png`,
//! `fluid/%06d.png`, `alpha.npy` (`[1, W, W]` in [0, 1]), `mask.png` (the fluid), `rocks.png`
//! and `meta.json`.

use std::path::{Path, PathBuf};

use image::{Rgb, RgbImage};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sim::{Hint, Hints, Mask, MotionField};

use crate::{Error, Result};

/// Options of [`synthesize`].
#[derive(Clone, Debug)]
pub struct SynthOptions {
    /// Number of clips.
    pub clips: usize,
    /// Frame size `W` (square).
    pub size: usize,
    /// Frames per clip.
    pub frames: usize,
    /// Seed.
    pub seed: u64,
    /// Alpha of the fluid over the rocks (the transparent shallows).
    pub shallow_alpha: f32,
}

impl Default for SynthOptions {
    fn default() -> Self {
        Self {
            clips: 4,
            size: 64,
            frames: 30,
            seed: 0,
            shallow_alpha: 0.3,
        }
    }
}

/// The ground truth of one synthetic clip (returned for tests).
#[derive(Clone, Debug)]
pub struct SynthClip {
    /// Its folder.
    pub dir: PathBuf,
    /// The fluid.
    pub fluid: Mask,
    /// The rocks (inside the fluid, under transparent water).
    pub rocks: Mask,
    /// Alpha, row-major `[W, W]`.
    pub alpha: Vec<f32>,
    /// The flow.
    pub flow: MotionField,
}

fn io(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::file(path, e.to_string())
}

fn bilinear(m: &MotionField, x: f32, y: f32) -> [f32; 2] {
    let (w, h) = (m.width(), m.height());
    let x = x.clamp(0.0, (w - 1) as f32);
    let y = y.clamp(0.0, (h - 1) as f32);
    let (x0, y0) = (x.floor() as usize, y.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (fx, fy) = (x - x0 as f32, y - y0 as f32);
    let mut out = [0.0; 2];
    for (c, o) in out.iter_mut().enumerate() {
        let g = |xx: usize, yy: usize| m.get(xx, yy)[c];
        *o = (1.0 - fy) * ((1.0 - fx) * g(x0, y0) + fx * g(x1, y0))
            + fy * ((1.0 - fx) * g(x0, y1) + fx * g(x1, y1));
    }
    out
}

/// A smooth procedural water texture: a blue-green base with a few anisotropic ripples.
struct Texture {
    base: [f32; 3],
    waves: Vec<(f32, f32, f32, f32, [f32; 3])>,
}

impl Texture {
    fn new(rng: &mut impl Rng, size: usize) -> Self {
        let base = [
            rng.random_range(0.15..0.3),
            rng.random_range(0.35..0.5),
            rng.random_range(0.45..0.6),
        ];
        let waves = (0..6)
            .map(|_| {
                let period = rng.random_range(size as f32 / 10.0..size as f32 / 3.0);
                let angle: f32 = rng.random_range(0.0..std::f32::consts::TAU);
                let k = std::f32::consts::TAU / period;
                let amp = rng.random_range(0.04..0.12);
                let tint = [
                    rng.random_range(0.6..1.0),
                    rng.random_range(0.8..1.2),
                    rng.random_range(0.9..1.3),
                ];
                (
                    k * angle.cos(),
                    k * angle.sin(),
                    rng.random_range(0.0..std::f32::consts::TAU),
                    amp,
                    tint,
                )
            })
            .collect();
        Self { base, waves }
    }

    fn at(&self, x: f32, y: f32) -> [f32; 3] {
        let mut c = self.base;
        for &(kx, ky, phase, amp, tint) in &self.waves {
            let s = (kx * x + ky * y + phase).sin() * amp;
            for i in 0..3 {
                c[i] += s * tint[i];
            }
        }
        c.map(|v| v.clamp(0.0, 1.0))
    }
}

/// Written atomically: a full disk leaves no zero-byte PNG under its final name.
fn save_png(img: &RgbImage, path: &Path) -> Result<()> {
    formats::image_io::save_png(path, img).map_err(|e| io(path, e.reason()))
}

fn to_u8(v: f32) -> u8 {
    (v * 255.0).round().clamp(0.0, 255.0) as u8
}

/// Writes `opts.clips` synthetic clips under `out`, each on a random square crop of `photo`.
pub fn synthesize(photo: &RgbImage, out: &Path, opts: &SynthOptions) -> Result<Vec<SynthClip>> {
    let (w, n) = (opts.size, opts.frames);
    if w < 16 || n < 3 || opts.clips == 0 {
        return Err(Error::file(
            out,
            "synthetic clips need size >= 16, frames >= 3 and at least one clip",
        ));
    }
    sim::check_working_size(w, "--size").map_err(|e| io(out, e))?;
    std::fs::create_dir_all(out).map_err(|e| io(out, e))?;
    let mut result = Vec::new();
    for k in 0..opts.clips {
        let mut rng =
            ChaCha8Rng::seed_from_u64(opts.seed.wrapping_mul(0x9E37_79B9).wrapping_add(k as u64));
        let dir = out.join(format!("synth_{k:04}"));
        for sub in ["frames", "fluid"] {
            std::fs::create_dir_all(dir.join(sub)).map_err(|e| io(&dir, e))?;
        }
        // Background: a random square of the photo, with rocks drawn in the water.
        let side = photo.width().min(photo.height());
        let (ox, oy) = (
            rng.random_range(0..=photo.width() - side),
            rng.random_range(0..=photo.height() - side),
        );
        let crop = image::imageops::crop_imm(photo, ox, oy, side, side).to_image();
        let mut bg = image::imageops::resize(
            &crop,
            w as u32,
            w as u32,
            image::imageops::FilterType::Triangle,
        );
        let horizon = rng.random_range(0.3..0.45) * w as f32;
        let wobble = rng.random_range(0.0..std::f32::consts::TAU);
        let fluid = Mask::from_fn(w, w, |x, y| {
            y as f32 > horizon + (x as f32 / w as f32 * 6.0 + wobble).sin() * w as f32 * 0.04
        });
        let mut rocks = Mask::filled(w, w, false);
        let mut alpha = vec![0.0f32; w * w];
        for (i, a) in alpha.iter_mut().enumerate() {
            if fluid.as_slice()[i] {
                *a = 1.0;
            }
        }
        let n_rocks = rng.random_range(1..=3);
        for _ in 0..n_rocks {
            let r = rng.random_range(w as f32 / 12.0..w as f32 / 7.0);
            let cx = rng.random_range(r..w as f32 - r);
            let cy = rng.random_range((horizon + 2.0 * r).min(w as f32 - r - 1.0)..w as f32 - r);
            let shade: [u8; 3] = [
                rng.random_range(60..110),
                rng.random_range(50..90),
                rng.random_range(40..70),
            ];
            for y in 0..w {
                for x in 0..w {
                    let d = ((x as f32 - cx).powi(2) + (y as f32 - cy).powi(2)).sqrt();
                    if d <= r && fluid.get(x, y) {
                        rocks.set(x, y, true);
                        let light = 1.0 - 0.4 * d / r;
                        bg.put_pixel(
                            x as u32,
                            y as u32,
                            Rgb(shade.map(|s| (s as f32 * light) as u8)),
                        );
                    }
                    // Transparent shallows over the rock, fading out over half a radius.
                    let t = ((d - r) / (0.5 * r)).clamp(0.0, 1.0);
                    let i = y * w + x;
                    if fluid.get(x, y) {
                        alpha[i] =
                            alpha[i].min(opts.shallow_alpha + (1.0 - opts.shallow_alpha) * t);
                    }
                }
            }
        }
        // Flow: a few hints in one general direction, densified in the fluid.
        let dir_angle: f32 = rng.random_range(-0.6..0.6)
            + if rng.random_bool(0.5) {
                0.0
            } else {
                std::f32::consts::PI
            };
        let speed = rng.random_range(0.4..0.9) * w as f32 / 64.0;
        let hints = Hints {
            hints: (0..3)
                .map(|_| {
                    let a = dir_angle + rng.random_range(-0.3..0.3);
                    let s = speed * rng.random_range(0.7..1.3);
                    Hint {
                        x: rng.random_range(0.0..w as f32 - 1.0),
                        y: rng.random_range(horizon..w as f32 - 1.0),
                        u: s * a.cos(),
                        v: 0.3 * s * a.sin(),
                    }
                })
                .collect(),
            sigma: Some(w as f32 / 3.0),
        };
        let flow = hints.densify(&fluid);
        // Frames: the texture traced back along the flow, composited over the background.
        let tex = Texture::new(&mut rng, w);
        let mut qx: Vec<f32> = (0..w * w).map(|i| (i % w) as f32).collect();
        let mut qy: Vec<f32> = (0..w * w).map(|i| (i / w) as f32).collect();
        for t in 0..n {
            if t > 0 {
                for i in 0..w * w {
                    let [u, v] = bilinear(&flow, qx[i], qy[i]);
                    qx[i] -= u;
                    qy[i] -= v;
                }
            }
            let mut layer = RgbImage::new(w as u32, w as u32);
            let mut frame = RgbImage::new(w as u32, w as u32);
            for i in 0..w * w {
                let f = tex.at(qx[i], qy[i]);
                let b = bg.as_raw()[3 * i..3 * i + 3]
                    .iter()
                    .map(|&v| v as f32 / 255.0)
                    .collect::<Vec<_>>();
                let a = alpha[i];
                let (x, y) = ((i % w) as u32, (i / w) as u32);
                layer.put_pixel(x, y, Rgb(f.map(to_u8)));
                frame.put_pixel(
                    x,
                    y,
                    Rgb([0, 1, 2].map(|c| to_u8(a * f[c] + (1.0 - a) * b[c]))),
                );
            }
            save_png(&frame, &dir.join(format!("frames/{t:06}.png")))?;
            save_png(&layer, &dir.join(format!("fluid/{t:06}.png")))?;
        }
        save_png(&bg, &dir.join("background_gt.png"))?;
        formats::npy::write_npy(&dir.join("flow.npy"), &[2, w, w], flow.as_planar())
            .map_err(|e| io(&dir, e))?;
        formats::npy::write_npy(&dir.join("alpha.npy"), &[1, w, w], &alpha)
            .map_err(|e| io(&dir, e))?;
        fluid
            .save_png(&dir.join("mask.png"))
            .map_err(|e| io(&dir, e))?;
        rocks
            .save_png(&dir.join("rocks.png"))
            .map_err(|e| io(&dir, e))?;
        let meta = serde_json::json!({
            "size": w, "frames": n, "seed": opts.seed, "clip": k,
            "shallow_alpha": opts.shallow_alpha, "hints": hints,
            "files": {"frames": "frames/%06d.png (composite)", "flow": "flow.npy [2,W,W] px/frame forward",
                      "background": "background_gt.png", "fluid": "fluid/%06d.png", "alpha": "alpha.npy [1,W,W]",
                      "mask": "mask.png", "rocks": "rocks.png"}
        });
        let meta_path = dir.join("meta.json");
        formats::write_atomic(
            &meta_path,
            serde_json::to_string_pretty(&meta)
                .expect("json")
                .as_bytes(),
        )
        .map_err(|e| io(&meta_path, e.reason()))?;
        result.push(SynthClip {
            dir,
            fluid,
            rocks,
            alpha,
            flow,
        });
    }
    Ok(result)
}
