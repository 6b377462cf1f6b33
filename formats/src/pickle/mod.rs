//! A small unpickler for what numpy emits for one array: `ndarray.__reduce__` through
//! `numpy.core.multiarray._reconstruct` (numpy 1.x) or `numpy._core.multiarray` (numpy 2.x),
//! protocols 2 to 5 (protocol 2 stores bytes as `_codecs.encode(str, 'latin1')`, protocol 5
//! in-band uses `numeric._frombuffer` with a `BYTEARRAY8`). Only the opcodes such a stream uses
//! (plus plain containers, so that a pickled dict or list is reported as "not an array") are
//! implemented, plus what a PyTorch checkpoint's `data.pkl` needs to be inspected ([`unpickle`]:
//! any other object is kept as its class name, arguments and state; persistent ids are not
//! resolved). No code is ever executed.

mod reader;
mod rebuild;

use reader::Reader;
use rebuild::{build, reduce};

/// An n-dimensional numeric array, converted to f32 in C (row-major) order.
#[derive(Clone, Debug, PartialEq)]
pub struct NdArray {
    /// Extents, outermost first.
    pub shape: Vec<usize>,
    /// Values in C order.
    pub data: Vec<f32>,
}

/// A value of a pickle, as read without executing anything: containers, scalars, numpy
/// arrays, and every other object as its class name with its arguments and state.
#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    /// `None`.
    None,
    /// A bool.
    Bool(bool),
    /// An int (up to 64 bits).
    Int(i64),
    /// A float.
    Float(f64),
    /// A str.
    Str(String),
    /// bytes / bytearray.
    Bytes(Vec<u8>),
    /// A tuple.
    Tuple(Vec<Value>),
    /// A list.
    List(Vec<Value>),
    /// A dict (or `collections.OrderedDict`), in insertion order.
    Dict(Vec<(Value, Value)>),
    /// A class or function, `module.name`.
    Global(String),
    /// A numpy dtype.
    Dtype(Dtype),
    /// A numpy array (`None` until its BUILD).
    Array(Option<NdArray>),
    /// Any other object: what `REDUCE`/`NEWOBJ` would have called, with what, and the state
    /// its `BUILD` would have set (e.g. an `argparse.Namespace` and its attribute dict).
    Object {
        /// `module.name` of the callable.
        class: String,
        /// Its arguments.
        args: Vec<Value>,
        /// The state of `BUILD`, if any.
        state: Option<Box<Value>>,
    },
    /// A persistent id (PyTorch's tensor storages), not resolved.
    Persistent(Box<Value>),
}

/// A numpy dtype: kind (`f`, `i`, `u`), size in bytes, byte order.
#[derive(Clone, Debug, PartialEq)]
pub struct Dtype {
    kind: char,
    size: usize,
    big_endian: bool,
}

impl Value {
    fn describe(&self) -> &'static str {
        match self {
            Value::None => "None",
            Value::Bool(_) => "a bool",
            Value::Int(_) => "an int",
            Value::Float(_) => "a float",
            Value::Str(_) => "a str",
            Value::Bytes(_) => "bytes",
            Value::Tuple(_) => "a tuple",
            Value::List(_) => "a list",
            Value::Dict(_) => "a dict",
            Value::Global(_) => "a global",
            Value::Dtype(_) => "a dtype",
            Value::Array(_) => "an array",
            Value::Object { .. } => "an object",
            Value::Persistent(_) => "a persistent id",
        }
    }

    /// As JSON: containers and scalars as themselves (non-finite floats, bytes, arrays and
    /// persistent ids as null), an object with a dict state (an `argparse.Namespace`) as that
    /// dict, other objects as `{"__class__": name}`.
    pub fn to_json(&self) -> serde_json::Value {
        use serde_json::Value as J;
        match self {
            Value::None
            | Value::Bytes(_)
            | Value::Array(_)
            | Value::Persistent(_)
            | Value::Dtype(_) => J::Null,
            Value::Bool(b) => J::Bool(*b),
            Value::Int(i) => J::from(*i),
            Value::Float(f) => serde_json::Number::from_f64(*f)
                .map(J::Number)
                .unwrap_or(J::Null),
            Value::Str(s) => J::String(s.clone()),
            Value::Tuple(v) | Value::List(v) => J::Array(v.iter().map(Value::to_json).collect()),
            Value::Dict(items) => J::Object(
                items
                    .iter()
                    .map(|(k, v)| {
                        (
                            match k {
                                Value::Str(s) => s.clone(),
                                other => format!("{:?}", other.to_json()),
                            },
                            v.to_json(),
                        )
                    })
                    .collect(),
            ),
            Value::Global(g) => serde_json::json!({ "__class__": g }),
            Value::Object { class, state, .. } => match state.as_deref() {
                Some(d @ Value::Dict(_)) => d.to_json(),
                _ => serde_json::json!({ "__class__": class }),
            },
        }
    }

    /// The value of `key` in a dict.
    pub fn get(&self, key: &str) -> Option<&Value> {
        match self {
            Value::Dict(items) => items
                .iter()
                .find(|(k, _)| matches!(k, Value::Str(s) if s == key))
                .map(|(_, v)| v),
            _ => None,
        }
    }
}

/// Unpickles one numpy array.
pub fn unpickle_array(bytes: &[u8]) -> Result<NdArray, String> {
    match unpickle(bytes)? {
        Value::Array(Some(a)) => Ok(a),
        Value::Array(None) => Err("the pickled array has no data (BUILD missing)".into()),
        other => Err(format!(
            "the pickle holds {}, not a numpy array",
            other.describe()
        )),
    }
}

/// Reads any pickle (protocols 2 to 5) into a [`Value`] tree without executing anything.
pub fn unpickle(bytes: &[u8]) -> Result<Value, String> {
    let mut r = Reader { bytes, pos: 0 };
    let mut stack: Vec<Value> = Vec::new();
    let mut marks: Vec<usize> = Vec::new();
    let mut memo: std::collections::HashMap<usize, Value> = std::collections::HashMap::new();
    let pop = |stack: &mut Vec<Value>| {
        stack
            .pop()
            .ok_or_else(|| "pickle stack underflow".to_string())
    };
    loop {
        let op = r.u8()?;
        match op {
            0x80 => {
                let proto = r.u8()?;
                if !(2..=5).contains(&proto) {
                    return Err(format!(
                        "pickle protocol {proto} is not supported (2 to 5 are)"
                    ));
                }
            }
            0x95 => {
                r.u64()?; // FRAME: only a length hint
            }
            b'.' => return pop(&mut stack),
            b'(' => marks.push(stack.len()),
            b'N' => stack.push(Value::None),
            0x88 => stack.push(Value::Bool(true)),
            0x89 => stack.push(Value::Bool(false)),
            b'K' => stack.push(Value::Int(r.u8()? as i64)),
            b'M' => stack.push(Value::Int(r.u16()? as i64)),
            b'J' => stack.push(Value::Int(r.i32()?)),
            0x8a => {
                let n = r.u8()? as usize;
                let b = r.take(n)?;
                if n > 8 {
                    return Err("integer too large".into());
                }
                let mut v: i64 = 0;
                for (i, &x) in b.iter().enumerate() {
                    v |= (x as i64) << (8 * i);
                }
                if n > 0 && n < 8 && b[n - 1] & 0x80 != 0 {
                    v -= 1i64 << (8 * n);
                }
                stack.push(Value::Int(v));
            }
            b'G' => {
                let b = r.take(8)?;
                stack.push(Value::Float(f64::from_be_bytes(
                    b.try_into().expect("8 bytes"),
                )));
            }
            0x8c => {
                let n = r.u8()? as usize;
                stack.push(Value::Str(r.utf8(n)?));
            }
            b'X' => {
                let n = r.u32()?;
                stack.push(Value::Str(r.utf8(n)?));
            }
            0x8d => {
                let n = r.u64()?;
                stack.push(Value::Str(r.utf8(n)?));
            }
            b'C' => {
                let n = r.u8()? as usize;
                stack.push(Value::Bytes(r.take(n)?.to_vec()));
            }
            b'B' => {
                let n = r.u32()?;
                stack.push(Value::Bytes(r.take(n)?.to_vec()));
            }
            0x8e | 0x96 => {
                let n = r.u64()?;
                stack.push(Value::Bytes(r.take(n)?.to_vec()));
            }
            b'U' => {
                let n = r.u8()? as usize;
                stack.push(Value::Bytes(r.take(n)?.to_vec()));
            }
            b'T' => {
                let n = r.u32()?;
                stack.push(Value::Bytes(r.take(n)?.to_vec()));
            }
            b')' => stack.push(Value::Tuple(Vec::new())),
            0x85..=0x87 => {
                let n = (op - 0x84) as usize;
                if stack.len() < n {
                    return Err("pickle stack underflow".into());
                }
                let items = stack.split_off(stack.len() - n);
                stack.push(Value::Tuple(items));
            }
            b't' | b'l' => {
                let m = marks.pop().ok_or("MARK missing")?;
                if m > stack.len() {
                    return Err("pickle stack underflow".into());
                }
                let items = stack.split_off(m);
                stack.push(if op == b't' {
                    Value::Tuple(items)
                } else {
                    Value::List(items)
                });
            }
            b']' => stack.push(Value::List(Vec::new())),
            b'}' => stack.push(Value::Dict(Vec::new())),
            b'a' => {
                let v = pop(&mut stack)?;
                match stack.last_mut() {
                    Some(Value::List(l)) => l.push(v),
                    _ => return Err("APPEND on a non-list".into()),
                }
            }
            b'e' => {
                let m = marks.pop().ok_or("MARK missing")?;
                let items = stack.split_off(m.min(stack.len()));
                match stack.last_mut() {
                    Some(Value::List(l)) => l.extend(items),
                    _ => return Err("APPENDS on a non-list".into()),
                }
            }
            b's' => {
                let v = pop(&mut stack)?;
                let k = pop(&mut stack)?;
                match stack.last_mut() {
                    Some(Value::Dict(d)) => d.push((k, v)),
                    _ => return Err("SETITEM on a non-dict".into()),
                }
            }
            b'u' => {
                let m = marks.pop().ok_or("MARK missing")?;
                let items = stack.split_off(m.min(stack.len()));
                let Some(Value::Dict(d)) = stack.last_mut() else {
                    return Err("SETITEMS on a non-dict".into());
                };
                let mut it = items.into_iter();
                while let (Some(k), Some(v)) = (it.next(), it.next()) {
                    d.push((k, v));
                }
            }
            0x94 => {
                let top = stack.last().ok_or("MEMOIZE on an empty stack")?.clone();
                memo.insert(memo.len(), top);
            }
            b'q' => {
                let i = r.u8()? as usize;
                memo.insert(i, stack.last().ok_or("BINPUT on an empty stack")?.clone());
            }
            b'r' => {
                let i = r.u32()?;
                memo.insert(
                    i,
                    stack.last().ok_or("LONG_BINPUT on an empty stack")?.clone(),
                );
            }
            b'h' | b'j' => {
                let i = if op == b'h' {
                    r.u8()? as usize
                } else {
                    r.u32()?
                };
                stack.push(
                    memo.get(&i)
                        .cloned()
                        .ok_or_else(|| format!("memo entry {i} missing"))?,
                );
            }
            b'c' => {
                let module = r.line()?;
                let name = r.line()?;
                stack.push(global(&module, &name)?);
            }
            0x93 => {
                let name = pop(&mut stack)?;
                let module = pop(&mut stack)?;
                match (module, name) {
                    (Value::Str(m), Value::Str(n)) => stack.push(global(&m, &n)?),
                    _ => return Err("STACK_GLOBAL needs two strings".into()),
                }
            }
            b'R' => {
                let args = pop(&mut stack)?;
                let f = pop(&mut stack)?;
                stack.push(reduce(f, args)?);
            }
            0x81 => {
                let args = pop(&mut stack)?;
                let cls = pop(&mut stack)?;
                stack.push(reduce(cls, args)?);
            }
            b'Q' => {
                let pid = pop(&mut stack)?;
                stack.push(Value::Persistent(Box::new(pid)));
            }
            b'\x8f' => stack.push(Value::List(Vec::new())),
            b'b' => {
                let state = pop(&mut stack)?;
                let obj = pop(&mut stack)?;
                stack.push(build(obj, state)?);
            }
            other => {
                return Err(format!(
                    "unsupported pickle opcode 0x{other:02x} at byte {}",
                    r.pos - 1
                ));
            }
        }
    }
}

fn global(module: &str, name: &str) -> Result<Value, String> {
    Ok(Value::Global(format!("{module}.{name}")))
}
