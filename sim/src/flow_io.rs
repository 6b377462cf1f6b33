//! Flow files: Middlebury `.flo` and NumPy `.npy`, read and written next to [`MotionField`].
//!
//! `.flo`: the float 202021.25 (bytes `PIEH`), i32 width, i32 height (little-endian), then
//! `H * W` pairs `(u, v)` of little-endian f32, row-major. `.npy`: f32 `[2, H, W]` or
//! `[1, 2, H, W]` (channel 0 = u, 1 = v); `[H, W, 2]` is also read.

use std::path::Path;

use crate::{Error, MotionField, Result};
use formats::npy::{read_npy, write_npy};

const FLO_MAGIC: f32 = 202021.25;
/// The largest side a flow file may declare (guards against absurd headers).
const MAX_SIDE: usize = 1 << 16;

/// Reads a flow from `.flo` or `.npy`, chosen by the extension.
pub fn read_flow(path: &Path) -> Result<MotionField> {
    match extension(path).as_str() {
        "flo" => read_flo(path),
        "npy" => read_flow_npy(path),
        other => Err(Error::format(
            path,
            format!("unknown flow format '.{other}' (expected .flo or .npy)"),
        )),
    }
}

/// Writes a flow as `.flo` or `.npy` (`[1, 2, H, W]` f32), chosen by the extension.
pub fn write_flow(path: &Path, flow: &MotionField) -> Result<()> {
    flow.check_finite(&path.display().to_string())?;
    match extension(path).as_str() {
        "flo" => write_flo(path, flow),
        "npy" => Ok(write_npy(
            path,
            &[1, 2, flow.height(), flow.width()],
            flow.as_planar(),
        )?),
        other => Err(Error::format(
            path,
            format!("unknown flow format '.{other}' (expected .flo or .npy)"),
        )),
    }
}

fn extension(path: &Path) -> String {
    path.extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase()
}

/// Reads a Middlebury `.flo` file.
pub fn read_flo(path: &Path) -> Result<MotionField> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    parse_flo(&bytes).map_err(|reason| Error::format(path, reason))
}

/// Parses the bytes of a `.flo` file.
pub fn parse_flo(bytes: &[u8]) -> std::result::Result<MotionField, String> {
    if bytes.len() < 12 {
        return Err(format!(
            "not a .flo file: {} bytes, shorter than the 12-byte header",
            bytes.len()
        ));
    }
    let word = |i: usize| [bytes[i], bytes[i + 1], bytes[i + 2], bytes[i + 3]];
    if f32::from_le_bytes(word(0)) != FLO_MAGIC {
        return Err(
            "not a .flo file (bad magic, expected 'PIEH' = 202021.25 little-endian)".into(),
        );
    }
    let (w, h) = (i32::from_le_bytes(word(4)), i32::from_le_bytes(word(8)));
    if w <= 0 || h <= 0 {
        return Err(format!("invalid size {w}x{h} in header"));
    }
    let (w, h) = (w as usize, h as usize);
    if w > MAX_SIDE || h > MAX_SIDE {
        return Err(format!(
            "implausible size {w}x{h} in header (largest side allowed: {MAX_SIDE})"
        ));
    }
    let need = 12 + 8 * w * h;
    if bytes.len() < need {
        return Err(format!(
            "truncated: {} bytes of flow data for {w}x{h} (need {})",
            bytes.len() - 12,
            need - 12
        ));
    }
    if bytes.len() > need {
        return Err(format!(
            "{} bytes of trailing data after the {w}x{h} flow",
            bytes.len() - need
        ));
    }
    let mut flow = MotionField::zeros(w, h);
    let n = w * h;
    let data = flow.as_planar_mut();
    for (i, pair) in bytes[12..].chunks_exact(8).enumerate() {
        data[i] = f32::from_le_bytes([pair[0], pair[1], pair[2], pair[3]]);
        data[n + i] = f32::from_le_bytes([pair[4], pair[5], pair[6], pair[7]]);
    }
    Ok(flow)
}

/// Writes a Middlebury `.flo` file.
pub fn write_flo(path: &Path, flow: &MotionField) -> Result<()> {
    flow.check_finite(&path.display().to_string())?;
    let (w, h) = (flow.width(), flow.height());
    let mut out = Vec::with_capacity(12 + 8 * w * h);
    out.extend_from_slice(&FLO_MAGIC.to_le_bytes());
    out.extend_from_slice(&(w as i32).to_le_bytes());
    out.extend_from_slice(&(h as i32).to_le_bytes());
    for (u, v) in flow.u().iter().zip(flow.v()) {
        out.extend_from_slice(&u.to_le_bytes());
        out.extend_from_slice(&v.to_le_bytes());
    }
    Ok(formats::write_atomic(path, &out)?)
}

/// Reads a flow stored as `.npy`: `[2, H, W]`, `[1, 2, H, W]` or `[H, W, 2]`.
pub fn read_flow_npy(path: &Path) -> Result<MotionField> {
    let arr = read_npy(path)?;
    let bad = || {
        Error::format(
            path,
            format!(
                "shape {:?} is not a flow ([2,H,W], [1,2,H,W] or [H,W,2])",
                arr.shape
            ),
        )
    };
    match arr.shape.as_slice() {
        [2, h, w] | [1, 2, h, w] => {
            MotionField::from_planar(*w, *h, arr.data.clone()).map_err(|_| bad())
        }
        [h, w, 2] => {
            let (h, w) = (*h, *w);
            let mut flow = MotionField::zeros(w, h);
            for y in 0..h {
                for x in 0..w {
                    let i = 2 * (y * w + x);
                    flow.set(x, y, [arr.data[i], arr.data[i + 1]]);
                }
            }
            Ok(flow)
        }
        _ => Err(bad()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> MotionField {
        MotionField::from_fn(7, 5, |x, y| {
            [x as f32 * 0.25 - 1.0, y as f32 * -0.5 + 0.125]
        })
    }

    #[test]
    fn flo_round_trip_is_exact() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("f.flo");
        write_flow(&p, &sample()).unwrap();
        assert_eq!(std::fs::metadata(&p).unwrap().len(), 12 + 8 * 35);
        assert_eq!(read_flow(&p).unwrap(), sample());
    }

    #[test]
    fn npy_round_trip_is_exact() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("f.npy");
        write_flow(&p, &sample()).unwrap();
        assert_eq!(read_flow(&p).unwrap(), sample());
    }

    #[test]
    fn bad_flo_headers_are_errors() {
        let mut ok = Vec::new();
        ok.extend_from_slice(&FLO_MAGIC.to_le_bytes());
        ok.extend_from_slice(&2i32.to_le_bytes());
        ok.extend_from_slice(&1i32.to_le_bytes());
        ok.extend_from_slice(&[0u8; 16]);
        assert!(parse_flo(&ok).is_ok());
        assert!(parse_flo(&ok[..20]).unwrap_err().contains("truncated"));
        let mut neg = ok.clone();
        neg[4..8].copy_from_slice(&(-2i32).to_le_bytes());
        assert!(parse_flo(&neg).unwrap_err().contains("invalid size"));
        let mut huge = ok.clone();
        huge[4..8].copy_from_slice(&(1i32 << 30).to_le_bytes());
        huge[8..12].copy_from_slice(&(1i32 << 30).to_le_bytes());
        assert!(parse_flo(&huge).unwrap_err().contains("implausible"));
        assert!(parse_flo(b"PIEXabcdefgh").unwrap_err().contains("magic"));
        assert!(parse_flo(b"").unwrap_err().contains("header"));
    }

    #[test]
    fn unknown_extension_is_an_error() {
        let err = write_flow(Path::new("x.txt"), &sample())
            .unwrap_err()
            .to_string();
        assert!(err.contains("x.txt") && err.contains(".txt"), "{err}");
    }
}
