//! The checkpoint container: one file, written atomically.
//!
//! Layout: 8-byte magic `MAMICKP1`, u64 (little-endian) length of a JSON header, the
//! header (metadata plus the list of arrays with their type and length), the arrays'
//! raw little-endian bytes in that order, and a u64 FNV-1a checksum of everything
//! before it, so that a truncated or corrupt file is recognised rather than half-read.
use crate::error::{CoreError, Result};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::io::{Read, Write};
use std::path::Path;

const MAGIC: &[u8; 8] = b"MAMICKP1";

#[derive(Clone, Debug, PartialEq)]
pub enum Array {
    F32(Vec<f32>),
    F64(Vec<f64>),
    Bool(Vec<bool>),
}

#[derive(Serialize, Deserialize)]
struct ArrayEntry {
    name: String,
    dtype: String,
    len: usize,
}

#[derive(Serialize, Deserialize)]
struct Header {
    meta: serde_json::Value,
    arrays: Vec<ArrayEntry>,
}

/// FNV-1a, 64 bits.
struct Fnv(u64);
impl Fnv {
    fn new() -> Self {
        Fnv(0xcbf2_9ce4_8422_2325)
    }
    fn feed(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0 ^ b as u64).wrapping_mul(0x0000_0100_0000_01B3);
        }
    }
}

/// Metadata and named arrays, as saved or loaded.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Checkpoint {
    pub meta: serde_json::Value,
    pub arrays: HashMap<String, Array>,
    order: Vec<String>,
}

impl Checkpoint {
    pub fn new(meta: serde_json::Value) -> Self {
        Checkpoint {
            meta,
            arrays: HashMap::new(),
            order: Vec::new(),
        }
    }

    pub fn push(&mut self, name: &str, array: Array) {
        self.order.push(name.to_string());
        self.arrays.insert(name.to_string(), array);
    }

    pub fn save(&self, path: &Path) -> Result<()> {
        let entries: Vec<ArrayEntry> = self
            .order
            .iter()
            .map(|name| {
                let (dtype, len) = match &self.arrays[name] {
                    Array::F32(v) => ("f32", v.len()),
                    Array::F64(v) => ("f64", v.len()),
                    Array::Bool(v) => ("bool", v.len()),
                };
                ArrayEntry {
                    name: name.clone(),
                    dtype: dtype.into(),
                    len,
                }
            })
            .collect();
        let header = serde_json::to_vec(&Header {
            meta: self.meta.clone(),
            arrays: entries,
        })
        .expect("header serialises");
        mamic_sim::atomic::write_atomically(path, |w| {
            let mut hash = Fnv::new();
            let mut put = |w: &mut dyn Write, bytes: &[u8]| -> std::io::Result<()> {
                hash.feed(bytes);
                w.write_all(bytes)
            };
            put(w, MAGIC)?;
            put(w, &(header.len() as u64).to_le_bytes())?;
            put(w, &header)?;
            let mut chunk = Vec::with_capacity(1 << 16);
            for name in &self.order {
                match &self.arrays[name] {
                    Array::F32(v) => {
                        for part in v.chunks(1 << 14) {
                            chunk.clear();
                            part.iter()
                                .for_each(|x| chunk.extend_from_slice(&x.to_le_bytes()));
                            put(w, &chunk)?;
                        }
                    }
                    Array::F64(v) => {
                        for part in v.chunks(1 << 13) {
                            chunk.clear();
                            part.iter()
                                .for_each(|x| chunk.extend_from_slice(&x.to_le_bytes()));
                            put(w, &chunk)?;
                        }
                    }
                    Array::Bool(v) => {
                        chunk.clear();
                        chunk.extend(v.iter().map(|&b| b as u8));
                        put(w, &chunk)?;
                    }
                }
            }
            w.write_all(&hash.0.to_le_bytes())
        })
        .map_err(|e| CoreError::Checkpoint {
            path: path.into(),
            message: format!("cannot write: {e}"),
        })
    }

    pub fn load(path: &Path) -> Result<Self> {
        let corrupt = |message: String| CoreError::Checkpoint {
            path: path.into(),
            message,
        };
        let mut bytes = Vec::new();
        std::fs::File::open(path)
            .and_then(|mut f| f.read_to_end(&mut bytes))
            .map_err(|e| {
                corrupt(if e.kind() == std::io::ErrorKind::NotFound {
                    "no such file".into()
                } else {
                    format!("cannot read: {e}")
                })
            })?;
        if bytes.len() < 24 || &bytes[..8] != MAGIC {
            return Err(corrupt("not a mamic checkpoint (bad magic)".into()));
        }
        let (body, tail) = bytes.split_at(bytes.len() - 8);
        let mut hash = Fnv::new();
        hash.feed(body);
        if hash.0.to_le_bytes() != tail {
            return Err(corrupt("corrupt or truncated (checksum mismatch)".into()));
        }
        let header_len = u64::from_le_bytes(body[8..16].try_into().expect("8 bytes")) as usize;
        let header_end = 16usize
            .checked_add(header_len)
            .filter(|&e| e <= body.len())
            .ok_or_else(|| corrupt("header length out of range".into()))?;
        let header: Header = serde_json::from_slice(&body[16..header_end])
            .map_err(|e| corrupt(format!("bad header: {e}")))?;
        let mut offset = header_end;
        let mut checkpoint = Checkpoint::new(header.meta);
        for entry in header.arrays {
            let width = match entry.dtype.as_str() {
                "f32" => 4,
                "f64" => 8,
                "bool" => 1,
                other => {
                    return Err(corrupt(format!(
                        "array {}: unknown dtype {other}",
                        entry.name
                    )))
                }
            };
            let end = entry
                .len
                .checked_mul(width)
                .and_then(|n| n.checked_add(offset))
                .filter(|&e| e <= body.len());
            let end =
                end.ok_or_else(|| corrupt(format!("array {} runs past the end", entry.name)))?;
            let raw = &body[offset..end];
            let array = match width {
                4 => Array::F32(
                    raw.chunks_exact(4)
                        .map(|c| f32::from_le_bytes(c.try_into().expect("4")))
                        .collect(),
                ),
                8 => Array::F64(
                    raw.chunks_exact(8)
                        .map(|c| f64::from_le_bytes(c.try_into().expect("8")))
                        .collect(),
                ),
                _ => Array::Bool(raw.iter().map(|&b| b != 0).collect()),
            };
            checkpoint.push(&entry.name, array);
            offset = end;
        }
        Ok(checkpoint)
    }

    fn missing(&self, path: &Path, name: &str, what: &str) -> CoreError {
        CoreError::Checkpoint {
            path: path.into(),
            message: format!("array `{name}` is missing or not {what}"),
        }
    }

    pub fn f32(&self, path: &Path, name: &str) -> Result<&[f32]> {
        match self.arrays.get(name) {
            Some(Array::F32(v)) => Ok(v),
            _ => Err(self.missing(path, name, "f32")),
        }
    }
    pub fn f64(&self, path: &Path, name: &str) -> Result<&[f64]> {
        match self.arrays.get(name) {
            Some(Array::F64(v)) => Ok(v),
            _ => Err(self.missing(path, name, "f64")),
        }
    }
    pub fn bools(&self, path: &Path, name: &str) -> Result<&[bool]> {
        match self.arrays.get(name) {
            Some(Array::Bool(v)) => Ok(v),
            _ => Err(self.missing(path, name, "bool")),
        }
    }
}
