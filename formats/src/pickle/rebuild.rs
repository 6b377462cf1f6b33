//! What REDUCE and BUILD make of their arguments: numpy's `_reconstruct` / `_frombuffer`
//! rebuilt as an [`NdArray`] (dtype, shape, C or Fortran order, f16 to f64 decoded to f32), and
//! any other class kept as its name, arguments and state.

use super::{Dtype, NdArray, Value};

const RECONSTRUCT: [&str; 2] = [
    "numpy.core.multiarray._reconstruct",
    "numpy._core.multiarray._reconstruct",
];
const FROMBUFFER: [&str; 2] = [
    "numpy.core.numeric._frombuffer",
    "numpy._core.numeric._frombuffer",
];

pub(super) fn reduce(f: Value, args: Value) -> Result<Value, String> {
    let name = match f {
        Value::Global(name) => name,
        Value::Object { class, .. } => format!("{class}(...)"),
        other => return Err(format!("REDUCE on {}", other.describe())),
    };
    let Value::Tuple(args) = args else {
        return Err("REDUCE arguments are not a tuple".into());
    };
    match name.as_str() {
        n if RECONSTRUCT.contains(&n) => Ok(Value::Array(None)),
        "numpy.dtype" => match args.first() {
            Some(Value::Str(s)) => Ok(Value::Dtype(parse_dtype(s)?)),
            _ => Err("numpy.dtype without a type string".into()),
        },
        "_codecs.encode" => match args.as_slice() {
            [Value::Str(s), Value::Str(enc)] if enc == "latin1" || enc == "latin-1" => s
                .chars()
                .map(|c| u8::try_from(c as u32).map_err(|_| "non-latin-1 character".to_string()))
                .collect::<Result<Vec<u8>, _>>()
                .map(Value::Bytes),
            _ => Err("unsupported _codecs.encode call".into()),
        },
        "builtins.bytearray" => match args.as_slice() {
            [Value::Bytes(b)] => Ok(Value::Bytes(b.clone())),
            [] => Ok(Value::Bytes(Vec::new())),
            _ => Err("unsupported bytearray call".into()),
        },
        n if FROMBUFFER.contains(&n) => match args.as_slice() {
            [
                Value::Bytes(buf),
                Value::Dtype(dt),
                Value::Tuple(shape),
                Value::Str(order),
            ] => {
                let shape = shape_of(shape)?;
                Ok(Value::Array(Some(decode(buf, dt, &shape, order == "F")?)))
            }
            _ => Err("unsupported _frombuffer call".into()),
        },
        "collections.OrderedDict" if args.is_empty() => Ok(Value::Dict(Vec::new())),
        _ => Ok(Value::Object {
            class: name,
            args,
            state: None,
        }),
    }
}

pub(super) fn build(obj: Value, state: Value) -> Result<Value, String> {
    let s = match (state, &obj) {
        (Value::Tuple(s), _) => s,
        (other, Value::Object { class, args, .. }) => {
            return Ok(Value::Object {
                class: class.clone(),
                args: args.clone(),
                state: Some(Box::new(other)),
            });
        }
        (Value::Dict(_), Value::Dict(_)) => return Ok(obj),
        _ => return Err("BUILD state is not a tuple".into()),
    };
    match obj {
        Value::Dtype(mut dt) => {
            if let Some(Value::Str(order)) = s.get(1) {
                match order.as_str() {
                    ">" => dt.big_endian = true,
                    "<" => dt.big_endian = false,
                    "|" | "=" => {}
                    o => return Err(format!("unknown byte order '{o}'")),
                }
            }
            Ok(Value::Dtype(dt))
        }
        Value::Array(None) => match s.as_slice() {
            [
                _,
                Value::Tuple(shape),
                Value::Dtype(dt),
                Value::Bool(fortran),
                Value::Bytes(data),
            ] => {
                let shape = shape_of(shape)?;
                Ok(Value::Array(Some(decode(data, dt, &shape, *fortran)?)))
            }
            [_, _, _, _, other] => Err(format!(
                "the array data is {}, not raw bytes (object arrays are not supported)",
                other.describe()
            )),
            _ => Err("unexpected ndarray state".into()),
        },
        Value::Object { class, args, .. } => Ok(Value::Object {
            class,
            args,
            state: Some(Box::new(Value::Tuple(s))),
        }),
        other => Err(format!("BUILD on {}", other.describe())),
    }
}

fn shape_of(items: &[Value]) -> Result<Vec<usize>, String> {
    items
        .iter()
        .map(|v| match v {
            Value::Int(i) if *i >= 0 => Ok(*i as usize),
            _ => Err("invalid array shape".to_string()),
        })
        .collect()
}

fn parse_dtype(s: &str) -> Result<Dtype, String> {
    let (big_endian, rest) = match s.as_bytes().first() {
        Some(b'>') => (true, &s[1..]),
        Some(b'<' | b'=' | b'|') => (false, &s[1..]),
        _ => (false, s),
    };
    let kind = rest.chars().next().ok_or("empty dtype")?;
    let size: usize = rest[1..]
        .parse()
        .map_err(|_| format!("unsupported dtype '{s}'"))?;
    match (kind, size) {
        ('f', 2 | 4 | 8) | ('i' | 'u', 1 | 2 | 4 | 8) => Ok(Dtype {
            kind,
            size,
            big_endian,
        }),
        _ => Err(format!(
            "unsupported dtype '{s}' (floating point or integer arrays only)"
        )),
    }
}

fn decode(data: &[u8], dt: &Dtype, shape: &[usize], fortran: bool) -> Result<NdArray, String> {
    let count = shape
        .iter()
        .try_fold(1usize, |a, &d| a.checked_mul(d))
        .ok_or("array too large")?;
    let need = count.checked_mul(dt.size).ok_or("array too large")?;
    if data.len() != need {
        return Err(format!(
            "array data has {} bytes, the shape {shape:?} of {}-byte values needs {need}",
            data.len(),
            dt.size
        ));
    }
    let value = |c: &[u8]| -> f32 {
        let mut b = c.to_vec();
        if dt.big_endian {
            b.reverse();
        }
        match (dt.kind, dt.size) {
            ('f', 2) => half_to_f32(u16::from_le_bytes([b[0], b[1]])),
            ('f', 4) => f32::from_le_bytes([b[0], b[1], b[2], b[3]]),
            ('f', 8) => f64::from_le_bytes(b[..8].try_into().expect("8")) as f32,
            ('i', 1) => b[0] as i8 as f32,
            ('u', 1) => b[0] as f32,
            ('i', 2) => i16::from_le_bytes([b[0], b[1]]) as f32,
            ('u', 2) => u16::from_le_bytes([b[0], b[1]]) as f32,
            ('i', 4) => i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f32,
            ('u', 4) => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f32,
            ('i', _) => i64::from_le_bytes(b[..8].try_into().expect("8")) as f32,
            _ => u64::from_le_bytes(b[..8].try_into().expect("8")) as f32,
        }
    };
    let flat: Vec<f32> = data.chunks_exact(dt.size).map(value).collect();
    let data = if fortran && shape.len() > 1 {
        fortran_to_c(&flat, shape)
    } else {
        flat
    };
    Ok(NdArray {
        shape: shape.to_vec(),
        data,
    })
}

fn fortran_to_c(f: &[f32], shape: &[usize]) -> Vec<f32> {
    let nd = shape.len();
    let mut fstride = vec![1usize; nd];
    for k in 1..nd {
        fstride[k] = fstride[k - 1] * shape[k - 1];
    }
    let mut out = Vec::with_capacity(f.len());
    let mut idx = vec![0usize; nd];
    for _ in 0..f.len() {
        out.push(f[idx.iter().zip(&fstride).map(|(i, s)| i * s).sum::<usize>()]);
        for k in (0..nd).rev() {
            idx[k] += 1;
            if idx[k] < shape[k] {
                break;
            }
            idx[k] = 0;
        }
    }
    out
}

fn half_to_f32(h: u16) -> f32 {
    let sign = if h & 0x8000 != 0 { -1.0 } else { 1.0 };
    let exp = ((h >> 10) & 0x1f) as i32;
    let frac = (h & 0x3ff) as f32;
    sign * match exp {
        0 => frac * 2f32.powi(-24),
        31 => {
            if frac == 0.0 {
                f32::INFINITY
            } else {
                f32::NAN
            }
        }
        e => (1.0 + frac / 1024.0) * 2f32.powi(e - 15),
    }
}
