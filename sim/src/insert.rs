//! Objects inserted into the photo (the paper's section 5: "augment objects in the fluid region
//! ... and simulate the interactions between the fluids and objects"): an RGBA image placed at a
//! photo pixel, a solid obstacle for the motion where its alpha is at least one half, and
//! composited over every output frame.
//!
//! Depth is not used: an object stands in front of the water and the background everywhere it
//! covers (no part of it is submerged), and all of it that is solid blocks the water.

use std::path::{Path, PathBuf};

use image::RgbaImage;

use crate::{Error, Mask, Result};

/// The alpha from which an object's pixel is a solid obstacle for the motion.
pub const SOLID_ALPHA: f32 = 0.5;

/// The largest side an inserted object may have after scaling, pixels.
pub const MAX_OBJECT_SIDE: usize = crate::MAX_WORKING_SIZE;

/// An RGBA object placed with its top-left corner at photo pixel `(x, y)`, already scaled.
#[derive(Clone, Debug)]
pub struct InsertedObject {
    /// The file it came from.
    pub path: PathBuf,
    /// Left edge, photo pixels.
    pub x: i64,
    /// Top edge, photo pixels.
    pub y: i64,
    /// The object at its placed size (straight, not premultiplied, alpha).
    pub rgba: RgbaImage,
}

impl InsertedObject {
    /// Loads `path` (an image with an alpha channel: PNG, WebP, ...), scales it by `scale`
    /// (bilinear on premultiplied colours, so that transparent pixels do not bleed) and places
    /// it at `(x, y)` of a `width x height` photo. `(x, y)` must lie in the photo; the parts of
    /// the object outside it are clipped. An image without alpha is refused: as an opaque
    /// rectangle it would only hide the photo.
    pub fn load(path: &Path, at: (i64, i64), scale: f32, size: (usize, usize)) -> Result<Self> {
        Self::check_placement(at, scale, size)?;
        Self::from_image(path, formats::image_io::open(path)?, at, scale, size)
    }

    fn check_placement(
        (x, y): (i64, i64),
        scale: f32,
        (width, height): (usize, usize),
    ) -> Result<()> {
        if !(x >= 0 && y >= 0 && (x as usize) < width && (y as usize) < height) {
            return Err(Error::invalid(
                "--at",
                format!("{x},{y} lies outside the {width}x{height} photo"),
            ));
        }
        if !(scale.is_finite() && scale > 0.0) {
            return Err(Error::invalid(
                "--insert-scale",
                format!("must be a positive number, got {scale}"),
            ));
        }
        Ok(())
    }

    /// [`InsertedObject::load`] of an image already decoded (an upload); `path` names it.
    pub fn from_image(
        path: &Path,
        img: image::DynamicImage,
        (x, y): (i64, i64),
        scale: f32,
        size: (usize, usize),
    ) -> Result<Self> {
        Self::check_placement((x, y), scale, size)?;
        if !img.color().has_alpha() {
            return Err(Error::format(
                path,
                "has no alpha channel: an inserted object needs transparency around it (an RGBA PNG)",
            ));
        }
        let rgba = img.to_rgba8();
        let (w0, h0) = rgba.dimensions();
        let (w, h) = (
            (w0 as f32 * scale).round().max(1.0),
            (h0 as f32 * scale).round().max(1.0),
        );
        if w > MAX_OBJECT_SIDE as f32 || h > MAX_OBJECT_SIDE as f32 {
            return Err(Error::invalid(
                "--insert-scale",
                format!(
                    "{} scaled by {scale} would be {w}x{h}, more than {MAX_OBJECT_SIDE} px a side",
                    path.display()
                ),
            ));
        }
        let (w, h) = (w as u32, h as u32);
        let rgba = if (w, h) == (w0, h0) {
            rgba
        } else {
            resize_premultiplied(&rgba, w, h)
        };
        Ok(Self {
            path: path.to_path_buf(),
            x,
            y,
            rgba,
        })
    }

    /// The object's alpha at photo pixel `(px, py)` (0 outside it), in [0, 1].
    pub fn alpha_at(&self, px: usize, py: usize) -> f32 {
        let (ox, oy) = (px as i64 - self.x, py as i64 - self.y);
        if ox < 0 || oy < 0 || ox >= self.rgba.width() as i64 || oy >= self.rgba.height() as i64 {
            return 0.0;
        }
        self.rgba.get_pixel(ox as u32, oy as u32).0[3] as f32 / 255.0
    }

    /// Where the object is solid (alpha >= [`SOLID_ALPHA`]) on a `width x height` photo.
    pub fn solid(&self, width: usize, height: usize) -> Mask {
        Mask::from_fn(width, height, |x, y| self.alpha_at(x, y) >= SOLID_ALPHA)
    }

    /// Composites the object over a planar `[3, height, width]` frame in [0, 1] at the photo's
    /// size: `out = a obj + (1 - a) frame`.
    pub fn composite(&self, frame: &mut [f32], width: usize, height: usize) {
        let plane = width * height;
        let (ow, oh) = (self.rgba.width() as i64, self.rgba.height() as i64);
        let (x0, y0) = (self.x.max(0), self.y.max(0));
        let (x1, y1) = (
            (self.x + ow).min(width as i64),
            (self.y + oh).min(height as i64),
        );
        for py in y0..y1 {
            for px in x0..x1 {
                let p = self
                    .rgba
                    .get_pixel((px - self.x) as u32, (py - self.y) as u32)
                    .0;
                let a = p[3] as f32 / 255.0;
                if a == 0.0 {
                    continue;
                }
                let i = py as usize * width + px as usize;
                for (c, &value) in p.iter().take(3).enumerate() {
                    let k = c * plane + i;
                    frame[k] = if a == 1.0 {
                        value as f32 / 255.0
                    } else {
                        a * (value as f32 / 255.0) + (1.0 - a) * frame[k]
                    };
                }
            }
        }
    }
}

/// Where any of `objects` is solid on a `width x height` photo, with `obstacles` (the user's
/// obstacle mask, same size) added; `None` when there is neither.
pub fn solid_mask(
    objects: &[InsertedObject],
    obstacles: Option<&Mask>,
    width: usize,
    height: usize,
) -> Option<Mask> {
    if objects.is_empty() {
        return obstacles.cloned();
    }
    let solids: Vec<Mask> = objects.iter().map(|o| o.solid(width, height)).collect();
    Some(Mask::from_fn(width, height, |x, y| {
        obstacles.is_some_and(|o| o.get(x, y)) || solids.iter().any(|s| s.get(x, y))
    }))
}

/// Bilinear resize of straight-alpha RGBA through premultiplied colours.
fn resize_premultiplied(img: &RgbaImage, w: u32, h: u32) -> RgbaImage {
    let (w0, h0) = img.dimensions();
    let mut pre = image::Rgba32FImage::new(w0, h0);
    for (x, y, p) in img.enumerate_pixels() {
        let a = p.0[3] as f32 / 255.0;
        pre.put_pixel(
            x,
            y,
            image::Rgba([
                p.0[0] as f32 / 255.0 * a,
                p.0[1] as f32 / 255.0 * a,
                p.0[2] as f32 / 255.0 * a,
                a,
            ]),
        );
    }
    let scaled = image::imageops::resize(&pre, w, h, image::imageops::FilterType::Triangle);
    let mut out = RgbaImage::new(w, h);
    for (x, y, p) in scaled.enumerate_pixels() {
        let a = p.0[3].clamp(0.0, 1.0);
        let un = |v: f32| {
            if a > 0.0 {
                ((v / a).clamp(0.0, 1.0) * 255.0).round() as u8
            } else {
                0
            }
        };
        out.put_pixel(
            x,
            y,
            image::Rgba([
                un(p.0[0]),
                un(p.0[1]),
                un(p.0[2]),
                (a * 255.0).round() as u8,
            ]),
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn object(dir: &Path) -> PathBuf {
        // 4x2: left half opaque red, right half transparent.
        let mut img = RgbaImage::new(4, 2);
        for (x, _, p) in img.enumerate_pixels_mut() {
            *p = if x < 2 {
                image::Rgba([255, 0, 0, 255])
            } else {
                image::Rgba([0, 0, 255, 0])
            };
        }
        let path = dir.join("o.png");
        img.save(&path).unwrap();
        path
    }

    #[test]
    fn objects_are_placed_clipped_solid_and_composited() {
        let dir = tempfile::tempdir().unwrap();
        let o = InsertedObject::load(&object(dir.path()), (6, 3), 1.0, (8, 4)).unwrap();
        let solid = o.solid(8, 4);
        let on: Vec<(usize, usize)> = (0..4)
            .flat_map(|y| (0..8).map(move |x| (x, y)))
            .filter(|&(x, y)| solid.get(x, y))
            .collect();
        // Rows 3..5 of which only row 3 is in the photo; columns 6, 7 opaque.
        assert_eq!(on, [(6, 3), (7, 3)]);
        let mut frame = vec![0.5f32; 3 * 8 * 4];
        o.composite(&mut frame, 8, 4);
        let px = |c: usize, x: usize, y: usize| frame[c * 32 + y * 8 + x];
        assert_eq!((px(0, 6, 3), px(1, 6, 3), px(2, 6, 3)), (1.0, 0.0, 0.0));
        assert_eq!(px(0, 5, 3), 0.5);
        assert_eq!(px(0, 6, 2), 0.5);
    }

    #[test]
    fn bad_placements_and_images_without_alpha_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = object(dir.path());
        assert!(InsertedObject::load(&path, (8, 0), 1.0, (8, 4)).is_err());
        assert!(InsertedObject::load(&path, (-1, 0), 1.0, (8, 4)).is_err());
        assert!(InsertedObject::load(&path, (0, 0), 0.0, (8, 4)).is_err());
        let rgb = dir.path().join("rgb.png");
        image::RgbImage::new(2, 2).save(&rgb).unwrap();
        let e = InsertedObject::load(&rgb, (0, 0), 1.0, (8, 4)).unwrap_err();
        assert!(e.to_string().contains("no alpha channel"), "{e}");
        let big = InsertedObject::load(&path, (0, 0), 2.0, (8, 4)).unwrap();
        assert_eq!(big.rgba.dimensions(), (8, 4));
        // Premultiplied scaling: no blue bleeds from the transparent half into the red.
        assert!(big.rgba.pixels().all(|p| p.0[3] == 0 || p.0[2] == 0));
    }
}
