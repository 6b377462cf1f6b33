//! Motion files: Holynski's `_motion.pth` (an LZ4 frame around a pickled numpy float32 array
//! `[1, 2, H, W]`, pixels per frame, u then v), `.flo` and `.npy` (through `sim`).

use std::io::Read;
use std::path::Path;

use sim::MotionField;

use crate::{Error, Result};
use formats::pickle::unpickle_array;

/// The most bytes a `_motion.pth` may decompress to: a float64 `[1, 2, 4096, 4096]` array
/// and its pickle.
pub const MAX_MOTION_PICKLE: usize = (256 << 20) + (1 << 20);

/// Reads a `_motion.pth`: LZ4 frame (linked or independent blocks, with or without content
/// size and checksums, all verified), then the numpy pickle. The array must be `[1, 2, H, W]`
/// (or `[2, H, W]`); float64 is converted to float32; values must be finite.
pub fn read_motion_pth(path: &Path) -> Result<MotionField> {
    let bytes = std::fs::read(path).map_err(|e| Error::file(path, e.to_string()))?;
    parse_motion_pth(&bytes).map_err(|reason| Error::file(path, reason))
}

/// [`read_motion_pth`] on bytes; the error is the reason only.
pub fn parse_motion_pth(bytes: &[u8]) -> std::result::Result<MotionField, String> {
    if bytes.is_empty() {
        return Err("empty file".into());
    }
    if bytes.len() < 4 || bytes[..4] != [0x04, 0x22, 0x4d, 0x18] {
        return Err(
            "not an LZ4 frame (bad magic; a Holynski _motion.pth is an LZ4-compressed pickle)"
                .into(),
        );
    }
    // A small frame can claim to decompress to any size: read at most MAX_MOTION_PICKLE.
    let mut pickle = Vec::new();
    lz4_flex::frame::FrameDecoder::new(bytes)
        .take(MAX_MOTION_PICKLE as u64 + 1)
        .read_to_end(&mut pickle)
        .map_err(|e| format!("LZ4 frame: {e}"))?;
    if pickle.len() > MAX_MOTION_PICKLE {
        return Err(format!(
            "decompresses to more than {} MiB, more than any motion field (float64 at 4096x4096 is 256 MiB)",
            MAX_MOTION_PICKLE >> 20
        ));
    }
    let arr = unpickle_array(&pickle)?;
    let (h, w) = match arr.shape.as_slice() {
        [1, 2, h, w] | [2, h, w] => (*h, *w),
        s => {
            return Err(format!(
                "motion array has shape {s:?}, expected [1, 2, H, W]"
            ));
        }
    };
    if h == 0 || w == 0 {
        return Err("motion array is empty".into());
    }
    let field = MotionField::from_planar(w, h, arr.data).map_err(|e| e.to_string())?;
    field.check_finite("motion").map_err(|e| e.to_string())?;
    Ok(field)
}

/// Reads any motion file by its name: `*.pth` (Holynski), `.flo` (Middlebury) or `.npy`
/// (`[1, 2, H, W]` or `[2, H, W]`).
pub fn read_motion(path: &Path) -> Result<MotionField> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("pth") => read_motion_pth(path),
        Some("flo" | "npy") => {
            let f = sim::read_flow(path).map_err(|e| Error::file(path, e.reason()))?;
            f.check_finite("flow")
                .map_err(|e| Error::file(path, e.reason()))?;
            Ok(f)
        }
        _ => Err(Error::file(
            path,
            "unknown motion format (expected _motion.pth, .flo or .npy)",
        )),
    }
}
