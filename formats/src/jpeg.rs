//! JPEG decoding through libjpeg, so that a photo gives the pixels the reference code sees.
//!
//! The official SLR-SFS code reads its photos with PIL, and transformers' image processors and
//! torchvision's readers take PIL images too; PIL decodes JPEG with libjpeg-turbo (accurate
//! integer IDCT, "fancy" triangular chroma upsampling). The `image` crate's decoder (zune-jpeg)
//! rounds differently: on this project's photos it differs from PIL by up to 5 levels in 1 to 21%
//! of the values (4:2:0 chroma), which moved Depth Anything's output by 0.4% of its range. With
//! the `libjpeg` feature, JPEG goes through MozJPEG's libjpeg (a fork of libjpeg-turbo, built
//! from source by `mozjpeg-sys` with the C compiler, no assembler: its SIMD paths give the same
//! values), which gives PIL's pixels exactly (every photo in `../shared/data/photos`, and
//! progressive, 4:4:4, 4:2:2, odd-sized, greyscale and arithmetic-coded files:
//! `tests/jpeg_pil.rs`). Arithmetic decoding, which libjpeg-turbo (and so PIL) has and MozJPEG's
//! build leaves out by default, is turned on through `mozjpeg-sys`'s `arith_dec`.
//!
//! CMYK and YCCK files, which libjpeg gives as CMYK, are converted to RGB as PIL converts them
//! (Adobe's inverted values, then Pillow's `cmyk2rgb`).

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;

use image::{DynamicImage, GrayImage, RgbImage};
use mozjpeg::{ColorSpace, Decompress};

use crate::{Error, Result};

/// Decodes a JPEG held in memory as libjpeg does: greyscale files as `Luma8`, the others as
/// `Rgb8` (CMYK and YCCK through [`cmyk_to_rgb`]); `None` only when libjpeg's output does not
/// fill the image (left to the `image` crate). libjpeg's fatal errors become
/// an [`Error::Format`] naming `path`; its warnings (corrupt data it can recover from) are
/// silent, as in PIL.
pub fn decode(bytes: &[u8], path: &Path) -> Result<Option<DynamicImage>> {
    // MozJPEG's error manager unwinds out of libjpeg with the message as the payload (without
    // the panic hook, so nothing is printed).
    let decoded = catch_unwind(AssertUnwindSafe(|| -> std::io::Result<_> {
        let d = Decompress::new_mem(bytes)?;
        let (w, h) = (d.width() as u32, d.height() as u32);
        // Every colour space is read as 8-bit scanlines; CMYK is converted afterwards.
        let pixels = |mut s: mozjpeg::decompress::DecompressStarted<&[u8]>| {
            let px = s.read_scanlines::<u8>()?;
            s.finish()?;
            Ok::<_, std::io::Error>(px)
        };
        Ok(match d.color_space() {
            ColorSpace::JCS_CMYK | ColorSpace::JCS_YCCK => {
                let cmyk = pixels(d.to_colorspace(ColorSpace::JCS_CMYK)?)?;
                RgbImage::from_raw(w, h, cmyk_to_rgb(&cmyk)).map(DynamicImage::ImageRgb8)
            }
            ColorSpace::JCS_GRAYSCALE => {
                GrayImage::from_raw(w, h, pixels(d.grayscale()?)?).map(DynamicImage::ImageLuma8)
            }
            _ => RgbImage::from_raw(w, h, pixels(d.rgb()?)?).map(DynamicImage::ImageRgb8),
        })
    }));
    match decoded {
        Ok(Ok(img)) => Ok(img),
        Ok(Err(e)) => Err(Error::format(path, format!("not a readable JPEG ({e})"))),
        Err(payload) => {
            let reason = payload
                .downcast_ref::<String>()
                .map(|m| m.trim_start_matches("libjpeg fatal error: ").to_string())
                .or_else(|| payload.downcast_ref::<&str>().map(|m| m.to_string()))
                .unwrap_or_else(|| "libjpeg could not decode it".into());
            Err(Error::format(
                path,
                format!("not a readable JPEG ({reason})"),
            ))
        }
    }
}

/// CMYK values as libjpeg gives them (Adobe's convention: inverted, 255 = no ink) to RGB as
/// PIL converts them: it reads every CMYK JPEG as inverted (`CMYK;I`), then `convert("RGB")`
/// runs Pillow's `cmyk2rgb`, `r = (255 - k) - (c (255 - k)) / 255` rounded as its `MULDIV255`.
pub fn cmyk_to_rgb(cmyk: &[u8]) -> Vec<u8> {
    let muldiv255 = |a: i32, b: i32| {
        let t = a * b + 128;
        ((t >> 8) + t) >> 8
    };
    cmyk.chunks_exact(4)
        .flat_map(|p| {
            // PIL's `255 - k` after its inversion is the stored k.
            let nk = i32::from(p[3]);
            [p[0], p[1], p[2]].map(|v| (nk - muldiv255(255 - i32::from(v), nk)).clamp(0, 255) as u8)
        })
        .collect()
}
