//! NumPy `.npy` arrays (format versions 1.0, 2.0 and 3.0), read as f32 and written as `<f4`.
//!
//! Reads little- and big-endian `f4`/`f8`, `u1`/`i1`, `u2`/`i2`, `i4`/`u4`, `i8` and `bool`, in C
//! order. Fortran order and object arrays are rejected with an error.

use std::path::Path;

use crate::{Error, Result};

/// An n-dimensional array of f32 in C (row-major) order.
#[derive(Clone, Debug, PartialEq)]
pub struct NpyArray {
    /// The shape, outermost first.
    pub shape: Vec<usize>,
    /// The values, row-major.
    pub data: Vec<f32>,
}

const MAGIC: &[u8] = b"\x93NUMPY";

/// Reads a `.npy` file.
pub fn read_npy(path: &Path) -> Result<NpyArray> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    parse_npy(&bytes).map_err(|reason| Error::format(path, reason))
}

/// Parses the bytes of a `.npy` file.
pub fn parse_npy(bytes: &[u8]) -> std::result::Result<NpyArray, String> {
    if bytes.len() < 10 || &bytes[..6] != MAGIC {
        return Err("not a .npy file (bad magic)".into());
    }
    let major = bytes[6];
    let (header_len, start) = match major {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10usize),
        2 | 3 => {
            if bytes.len() < 12 {
                return Err("truncated .npy header".into());
            }
            (
                u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize,
                12,
            )
        }
        v => return Err(format!("unsupported .npy version {v}")),
    };
    let end = start
        .checked_add(header_len)
        .filter(|&e| e <= bytes.len())
        .ok_or("truncated .npy header")?;
    let header = std::str::from_utf8(&bytes[start..end]).map_err(|_| "header is not text")?;
    let descr = dict_value(header, "descr").ok_or("header has no 'descr'")?;
    let descr = descr.trim_matches(|c| c == '\'' || c == '"');
    if dict_value(header, "fortran_order").is_some_and(|v| v.starts_with("True")) {
        return Err("Fortran-order arrays are not supported".into());
    }
    let shape = parse_shape(header)?;
    let count = shape
        .iter()
        .try_fold(1usize, |a, &d| a.checked_mul(d))
        .ok_or("shape overflows")?;
    let (kind, size, big) = parse_descr(descr)?;
    let body = &bytes[end..];
    let need = count.checked_mul(size).ok_or("shape overflows")?;
    if body.len() < need {
        return Err(format!(
            "data is truncated: {} bytes for {count} values of {size} bytes",
            body.len()
        ));
    }
    if body.len() > need {
        return Err(format!(
            "{} bytes of trailing data after {count} values",
            body.len() - need
        ));
    }
    let data = body
        .chunks_exact(size)
        .map(|c| decode(c, kind, big))
        .collect();
    Ok(NpyArray { shape, data })
}

/// The header of a little-endian f32 `.npy` (version 1.0) of `shape`: magic, version, length
/// and the dict, padded so that the data starts on a 64-byte boundary.
pub fn npy_header(shape: &[usize]) -> Vec<u8> {
    let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    let shape_txt = if dims.len() == 1 {
        format!("({},)", dims[0])
    } else {
        format!("({})", dims.join(", "))
    };
    let mut header = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': {shape_txt}, }}");
    let total = MAGIC.len() + 4 + header.len() + 1;
    header.push_str(&" ".repeat((64 - total % 64) % 64));
    header.push('\n');
    let mut out = Vec::with_capacity(10 + header.len());
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&[1, 0]);
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    out
}

/// Writes `data` with `shape` as a little-endian f32 `.npy` (version 1.0).
pub fn write_npy(path: &Path, shape: &[usize], data: &[f32]) -> Result<()> {
    assert_eq!(
        shape.iter().product::<usize>(),
        data.len(),
        "shape does not match data length"
    );
    let mut out = npy_header(shape);
    out.reserve(4 * data.len());
    for v in data {
        out.extend_from_slice(&v.to_le_bytes());
    }
    crate::write_atomic(path, &out)
}

fn dict_value<'a>(header: &'a str, key: &str) -> Option<&'a str> {
    let pos = header
        .find(&format!("'{key}'"))
        .or_else(|| header.find(&format!("\"{key}\"")))?;
    let rest = &header[pos + key.len() + 2..];
    let rest = rest.trim_start().strip_prefix(':')?.trim_start();
    let end = rest.find([',', '}']).unwrap_or(rest.len());
    Some(rest[..end].trim())
}

fn parse_shape(header: &str) -> std::result::Result<Vec<usize>, String> {
    let pos = header
        .find("'shape'")
        .or_else(|| header.find("\"shape\""))
        .ok_or("header has no 'shape'")?;
    let rest = &header[pos..];
    let open = rest.find('(').ok_or("malformed shape")?;
    // The first `)` after the `(` (a stray `)` before it must not make an inverted range).
    let close = rest[open..].find(')').ok_or("malformed shape")? + open;
    rest[open + 1..close]
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| {
            s.trim_end_matches('L')
                .parse::<usize>()
                .map_err(|_| format!("bad dimension '{s}' in shape"))
        })
        .collect()
}

#[derive(Clone, Copy)]
enum Kind {
    Float,
    Signed,
    Unsigned,
    Bool,
}

fn parse_descr(descr: &str) -> std::result::Result<(Kind, usize, bool), String> {
    let (order, rest) = match descr.as_bytes().first() {
        Some(b'<' | b'=') => (false, &descr[1..]),
        Some(b'|') => (false, &descr[1..]),
        Some(b'>') => (true, &descr[1..]),
        _ => (false, descr),
    };
    let kind = match rest.as_bytes().first() {
        Some(b'f') => Kind::Float,
        Some(b'i') => Kind::Signed,
        Some(b'u') => Kind::Unsigned,
        Some(b'b') => Kind::Bool,
        _ => return Err(format!("unsupported dtype '{descr}'")),
    };
    let size: usize = rest[1..]
        .parse()
        .map_err(|_| format!("unsupported dtype '{descr}'"))?;
    let ok = match kind {
        Kind::Float => matches!(size, 4 | 8),
        Kind::Signed | Kind::Unsigned => matches!(size, 1 | 2 | 4 | 8),
        Kind::Bool => size == 1,
    };
    if !ok {
        return Err(format!("unsupported dtype '{descr}'"));
    }
    Ok((kind, size, order))
}

fn decode(c: &[u8], kind: Kind, big: bool) -> f32 {
    let mut b = [0u8; 8];
    b[..c.len()].copy_from_slice(c);
    if big {
        b[..c.len()].reverse();
    }
    match (kind, c.len()) {
        (Kind::Float, 4) => f32::from_le_bytes([b[0], b[1], b[2], b[3]]),
        (Kind::Float, _) => f64::from_le_bytes(b) as f32,
        (Kind::Bool, _) | (Kind::Unsigned, 1) => b[0] as f32,
        (Kind::Signed, 1) => b[0] as i8 as f32,
        (Kind::Unsigned, 2) => u16::from_le_bytes([b[0], b[1]]) as f32,
        (Kind::Signed, 2) => i16::from_le_bytes([b[0], b[1]]) as f32,
        (Kind::Unsigned, 4) => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f32,
        (Kind::Signed, 4) => i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f32,
        (Kind::Unsigned, _) => u64::from_le_bytes(b) as f32,
        (Kind::Signed, _) => i64::from_le_bytes(b) as f32,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.npy");
        let data: Vec<f32> = (0..24).map(|i| i as f32 * 0.5 - 3.0).collect();
        write_npy(&p, &[2, 3, 4], &data).unwrap();
        let back = read_npy(&p).unwrap();
        assert_eq!(back.shape, vec![2, 3, 4]);
        assert_eq!(back.data, data);
        let bytes = std::fs::read(&p).unwrap();
        let header_end = 10 + u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
        assert_eq!(header_end % 64, 0, "data must start on a 64-byte boundary");
    }

    #[test]
    fn rejects_truncated_and_garbage() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.npy");
        write_npy(&p, &[4], &[1.0, 2.0, 3.0, 4.0]).unwrap();
        let bytes = std::fs::read(&p).unwrap();
        assert!(
            parse_npy(&bytes[..bytes.len() - 2])
                .unwrap_err()
                .contains("truncated")
        );
        let mut longer = bytes.clone();
        longer.push(0);
        assert!(parse_npy(&longer).unwrap_err().contains("trailing"));
        assert!(
            parse_npy(b"hello world, not numpy")
                .unwrap_err()
                .contains("magic")
        );
    }

    #[test]
    fn reads_f64_big_endian() {
        let header = "{'descr': '>f8', 'fortran_order': False, 'shape': (2,), }";
        let mut bytes = MAGIC.to_vec();
        bytes.extend_from_slice(&[1, 0]);
        bytes.extend_from_slice(&(header.len() as u16).to_le_bytes());
        bytes.extend_from_slice(header.as_bytes());
        bytes.extend_from_slice(&1.5f64.to_be_bytes());
        bytes.extend_from_slice(&(-2.0f64).to_be_bytes());
        assert_eq!(parse_npy(&bytes).unwrap().data, vec![1.5, -2.0]);
    }

    #[test]
    fn a_stray_parenthesis_before_the_shape_is_an_error() {
        // Found by the fuzzer (fuzz/): `)` before `(` made an inverted slice range.
        let header = "{'descr': '<f4', 'fortran_order': False, 'shape': \\2,),e, 'shape': (2,), }";
        let mut bytes = MAGIC.to_vec();
        bytes.extend_from_slice(&[1, 0]);
        bytes.extend_from_slice(&(header.len() as u16).to_le_bytes());
        bytes.extend_from_slice(header.as_bytes());
        bytes.extend_from_slice(&[0; 8]);
        // The shape is the parenthesised one.
        assert_eq!(parse_npy(&bytes).unwrap().shape, vec![2]);
    }
}
