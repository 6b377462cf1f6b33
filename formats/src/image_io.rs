//! Reading images with errors that name the file.

use std::path::Path;

use crate::{Error, Result};

/// Opens and decodes an image (PNG or JPEG), naming the file in any error. With the `libjpeg`
/// feature a JPEG decodes to exactly PIL's pixels (see [`crate::jpeg`]).
pub fn open(path: &Path) -> Result<image::DynamicImage> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    decode(bytes, path)
}

/// Decodes an image held in memory with the checks of [`open`] (truncated JPEG, a header that
/// claims more pixels than the bytes can hold); `path` names it in errors (an upload's name).
pub fn decode(bytes: Vec<u8>, path: &Path) -> Result<image::DynamicImage> {
    // JPEG decoders fill a cut-off file with grey; a complete JPEG ends with EOI (FF D9),
    // possibly followed by a little padding.
    if bytes.starts_with(&[0xFF, 0xD8]) {
        let tail = &bytes[bytes.len().saturating_sub(64)..];
        if !tail.windows(2).any(|w| w == [0xFF, 0xD9]) {
            return Err(Error::format(
                path,
                "truncated JPEG (no end-of-image marker)",
            ));
        }
    }
    let reader = image::ImageReader::new(std::io::Cursor::new(&bytes))
        .with_guessed_format()
        .map_err(|e| Error::io(path, e))?;
    let Some(format) = reader.format() else {
        return Err(Error::format(path, "not a PNG or JPEG image"));
    };
    check_not_a_bomb(&bytes, format, path)?;
    #[cfg(feature = "libjpeg")]
    if format == image::ImageFormat::Jpeg
        && let Some(img) = crate::jpeg::decode(&bytes, path)?
    {
        return Ok(img);
    }
    let reader = image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| Error::io(path, e))?;
    reader.decode().map_err(|source| Error::Image {
        path: path.to_path_buf(),
        source,
    })
}

/// The fewest bytes a real image of `pixels` pixels can take: a JPEG codes every 8x8 block
/// with at least a few bits (one byte per 512 pixels; 1/4096 leaves 8x room), deflate
/// compresses PNG rows at most ~1032:1.
fn min_bytes(format: image::ImageFormat, pixels: u64) -> u64 {
    match format {
        image::ImageFormat::Jpeg => pixels / 4096,
        image::ImageFormat::Png => pixels / 1100,
        _ => 0,
    }
}

/// Refuses a file whose header claims far more pixels than its bytes can hold (a 382-byte JPEG
/// claiming 65304x1279 took 1.5 s and 250 MB to decode into nothing; found by the fuzzer).
fn check_not_a_bomb(bytes: &[u8], format: image::ImageFormat, path: &Path) -> Result<()> {
    let reader = image::ImageReader::with_format(std::io::Cursor::new(bytes), format);
    // A header that cannot be read is left to the decoder's own error.
    let Ok((w, h)) = reader.into_dimensions() else {
        return Ok(());
    };
    let pixels = w as u64 * h as u64;
    if (bytes.len() as u64) < min_bytes(format, pixels) {
        return Err(Error::format(
            path,
            format!(
                "claims {w}x{h} pixels in {} bytes: a damaged header, not an image",
                bytes.len()
            ),
        ));
    }
    Ok(())
}

/// Opens an image as 8-bit RGB, as PIL's `Image.open(path).convert("RGB")` gives it (see
/// [`rgb8`]).
pub fn open_rgb(path: &Path) -> Result<image::RgbImage> {
    Ok(rgb8(open(path)?))
}

/// An image as 8-bit RGB as PIL converts it: alpha dropped, grey repeated, and 16-bit colour
/// (RGB or RGBA PNG) by the high byte of each value, as PIL opens such a file (the `image`
/// crate's `to_rgb8` rounds `v / 257` instead, one level above PIL for some values).
pub fn rgb8(img: image::DynamicImage) -> image::RgbImage {
    let (w, h) = (img.width(), img.height());
    let high_bytes = |v: &[u16], channels: usize| -> Vec<u8> {
        v.chunks_exact(channels)
            .flat_map(|p| p[..3].iter().map(|&x| (x >> 8) as u8))
            .collect()
    };
    let rgb = match &img {
        image::DynamicImage::ImageRgb16(i) => high_bytes(i.as_raw(), 3),
        image::DynamicImage::ImageRgba16(i) => high_bytes(i.as_raw(), 4),
        _ => return img.to_rgb8(),
    };
    image::RgbImage::from_raw(w, h, rgb).expect("three values a pixel")
}

/// Writes an image as PNG atomically (see [`crate::atomic`]): a full disk or a kill leaves the
/// old file or none, never a truncated one under the final name.
pub fn save_png<P>(path: &Path, img: &image::ImageBuffer<P, Vec<P::Subpixel>>) -> Result<()>
where
    P: image::PixelWithColorType,
    [P::Subpixel]: image::EncodableLayout,
{
    crate::write_atomic_with(path, |w| {
        img.write_with_encoder(image::codecs::png::PngEncoder::new(w))
            .map_err(std::io::Error::other)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_16_bit_colour_png_opens_by_the_high_byte_as_pil_does() {
        let dir = tempfile::tempdir().unwrap();
        // Values whose high byte and rounded v / 257 differ (e.g. 0x05F0: 5 against 6).
        let img = image::ImageBuffer::<image::Rgb<u16>, _>::from_fn(3, 2, |x, y| {
            image::Rgb([0x05F0 + x as u16 * 0x1111, 0xFFFF - y as u16, 0x0080])
        });
        let p = dir.path().join("rgb16.png");
        img.save(&p).unwrap();
        let ours = open_rgb(&p).unwrap();
        for (a, b) in ours.as_raw().iter().zip(img.as_raw()) {
            assert_eq!(*a, (*b >> 8) as u8);
        }
        let grey = image::ImageBuffer::<image::Luma<u16>, _>::from_fn(3, 2, |x, _| {
            image::Luma([x as u16 * 1000 + 7])
        });
        let g = dir.path().join("grey16.png");
        grey.save(&g).unwrap();
        assert_eq!(open(&g).unwrap().to_luma16().as_raw(), grey.as_raw());
    }

    #[test]
    fn a_header_claiming_more_pixels_than_the_file_holds_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        // A real 64x48 JPEG, its frame header then set to 65304x1279.
        let img =
            image::RgbImage::from_fn(64, 48, |x, y| image::Rgb([x as u8 * 4, y as u8 * 5, 9]));
        let mut bytes = Vec::new();
        img.write_to(
            &mut std::io::Cursor::new(&mut bytes),
            image::ImageFormat::Jpeg,
        )
        .unwrap();
        let ok = dir.path().join("ok.jpg");
        std::fs::write(&ok, &bytes).unwrap();
        assert_eq!(open(&ok).unwrap().width(), 64);
        let sof = bytes.windows(2).position(|w| w == [0xFF, 0xC0]).unwrap();
        bytes[sof + 5..sof + 9].copy_from_slice(&[0x04, 0xFF, 0xFF, 0x18]);
        let bomb = dir.path().join("bomb.jpg");
        std::fs::write(&bomb, &bytes).unwrap();
        let t = std::time::Instant::now();
        let e = open(&bomb).unwrap_err().to_string();
        assert!(e.contains("65304x1279") && e.contains("bomb.jpg"), "{e}");
        assert!(t.elapsed().as_secs_f64() < 0.5);
    }
}
