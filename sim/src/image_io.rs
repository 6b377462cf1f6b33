//! Reading images with errors that name the file.

use std::path::Path;

use crate::{Error, Result};

/// Opens and decodes an image (PNG or JPEG), naming the file in any error.
pub fn open(path: &Path) -> Result<image::DynamicImage> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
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
    let reader = image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| Error::io(path, e))?;
    if reader.format().is_none() {
        return Err(Error::format(path, "not a PNG or JPEG image"));
    }
    reader.decode().map_err(|source| Error::Image {
        path: path.to_path_buf(),
        source,
    })
}

/// Opens an RGB image and returns it with its size.
pub fn open_rgb(path: &Path) -> Result<image::RgbImage> {
    Ok(open(path)?.to_rgb8())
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
