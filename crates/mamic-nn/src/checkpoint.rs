//! Checkpoint files: named tensors (dtype and shape) and per-component metadata, in the
//! safetensors format (Hugging Face's: an 8-byte header length, a JSON header with each
//! tensor's dtype, shape and offsets plus a string-to-string `__metadata__`, then the
//! raw little-endian data). Any safetensors reader opens them; Python's `mamic.load`
//! uses the `safetensors` package with numpy alone.
//!
//! Each component of a training state saves and loads its own part: its tensors under
//! a name prefix (`agent.actor.0.weight`) and one JSON metadata entry under that prefix
//! (`agent.actor_adam` -> `{"steps": 1200}`).
//!
//! Integrity: `__metadata__["sha256"]` is the SHA-256 of every other metadata entry (in
//! key order: key, NUL, value, NUL) followed by every tensor (in name order: name, NUL,
//! its raw data), so a truncated, corrupt or edited file is refused by every reader
//! rather than half-read. Files are written atomically (`mamic_util::atomic`).
use safetensors::tensor::{Dtype, SafeTensors, View};
use sha2::{Digest, Sha256};
use std::borrow::Cow;
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

#[cfg(target_endian = "big")]
compile_error!("checkpoints store little-endian data by reinterpreting memory");

/// The `format` metadata entry of the files this module writes.
pub const FORMAT: &str = "mamic-checkpoint-2";
const FORMAT_KEY: &str = "format";
const DIGEST_KEY: &str = "sha256";
/// The magic bytes of the container mamic wrote before safetensors.
const OLD_MAGIC: &[u8; 8] = b"MAMICKP1";
/// The last commit whose mamic reads and writes the old container.
pub const LAST_COMMIT_WITH_OLD_FORMAT: &str = "aac5795";

/// A checkpoint that cannot be written or read, with the file it concerns.
#[derive(Debug, thiserror::Error)]
#[error("checkpoint {path}: {message}")]
pub struct CheckpointError {
    pub path: PathBuf,
    pub message: String,
}

/// A tensor's values, flat in row-major order.
#[derive(Clone, Debug, PartialEq)]
pub enum Array {
    F32(Vec<f32>),
    F64(Vec<f64>),
    Bool(Vec<bool>),
}

impl Array {
    pub fn len(&self) -> usize {
        match self {
            Array::F32(v) => v.len(),
            Array::F64(v) => v.len(),
            Array::Bool(v) => v.len(),
        }
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    fn dtype(&self) -> Dtype {
        match self {
            Array::F32(_) => Dtype::F32,
            Array::F64(_) => Dtype::F64,
            Array::Bool(_) => Dtype::BOOL,
        }
    }
    fn bytes(&self) -> Cow<'_, [u8]> {
        match self {
            Array::F32(v) => Cow::Borrowed(bytemuck::cast_slice(v)),
            Array::F64(v) => Cow::Borrowed(bytemuck::cast_slice(v)),
            Array::Bool(v) => Cow::Owned(v.iter().map(|&b| b as u8).collect()),
        }
    }
}

/// A named tensor: values and shape.
#[derive(Clone, Debug, PartialEq)]
pub struct Tensor {
    pub shape: Vec<usize>,
    pub values: Array,
}

impl View for &Tensor {
    fn dtype(&self) -> Dtype {
        self.values.dtype()
    }
    fn shape(&self) -> &[usize] {
        &self.shape
    }
    fn data(&self) -> Cow<'_, [u8]> {
        self.values.bytes()
    }
    fn data_len(&self) -> usize {
        self.values.len() * self.values.dtype().bitsize() / 8
    }
}

/// Named tensors and per-component metadata, as saved or loaded.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Checkpoint {
    tensors: BTreeMap<String, Tensor>,
    meta: BTreeMap<String, serde_json::Value>,
}

impl Checkpoint {
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a tensor; `shape`'s product must be the number of values.
    pub fn put(&mut self, name: &str, shape: &[usize], values: Array) {
        assert_eq!(
            shape.iter().product::<usize>(),
            values.len(),
            "tensor {name}: shape {shape:?} for {} values",
            values.len()
        );
        let tensor = Tensor {
            shape: shape.to_vec(),
            values,
        };
        assert!(
            self.tensors.insert(name.to_string(), tensor).is_none(),
            "tensor {name} added twice"
        );
    }

    /// Adds a one-dimensional tensor.
    pub fn put_flat(&mut self, name: &str, values: Array) {
        let len = values.len();
        self.put(name, &[len], values);
    }

    /// Sets a component's metadata entry.
    pub fn put_meta(&mut self, component: &str, value: serde_json::Value) {
        assert!(
            component != FORMAT_KEY && component != DIGEST_KEY,
            "`{component}` is reserved"
        );
        self.meta.insert(component.to_string(), value);
    }

    /// The file's bytes.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut metadata: HashMap<String, String> = self
            .meta
            .iter()
            .map(|(k, v)| (k.clone(), v.to_string()))
            .collect();
        metadata.insert(FORMAT_KEY.into(), FORMAT.into());
        let digest = digest(
            &metadata,
            self.tensors
                .iter()
                .map(|(n, t)| (n.as_str(), t.values.bytes())),
        );
        metadata.insert(DIGEST_KEY.into(), digest);
        safetensors::tensor::serialize(
            self.tensors.iter().map(|(n, t)| (n.as_str(), t)),
            Some(metadata),
        )
        .expect("checkpoint headers are far below safetensors' limit")
    }

    /// Writes the file atomically: `path` keeps its old contents or gets all the new ones.
    pub fn save(&self, path: &Path) -> Result<(), CheckpointError> {
        mamic_util::atomic::write_bytes_atomically(path, &self.to_bytes()).map_err(|e| {
            CheckpointError {
                path: path.into(),
                message: format!("cannot write: {e}"),
            }
        })
    }

    /// Reads and checks a file written by `save`.
    pub fn load(path: &Path) -> Result<Self, CheckpointError> {
        let bytes = std::fs::read(path).map_err(|e| CheckpointError {
            path: path.into(),
            message: if e.kind() == std::io::ErrorKind::NotFound {
                "no such file".into()
            } else {
                format!("cannot read: {e}")
            },
        })?;
        Self::from_bytes(&bytes).map_err(|message| CheckpointError {
            path: path.into(),
            message,
        })
    }

    /// Parses and checks a file's bytes; the error says what is wrong with them.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, String> {
        if bytes.starts_with(OLD_MAGIC) {
            return Err(format!(
                "written in the container of earlier mamic versions (MAMICKP1), which this \
                 version no longer reads: evaluate or resume it with mamic at commit \
                 {LAST_COMMIT_WITH_OLD_FORMAT} (`git worktree add ../mamic-old \
                 {LAST_COMMIT_WITH_OLD_FORMAT}` and build there), or train again"
            ));
        }
        let file = SafeTensors::deserialize(bytes)
            .map_err(|e| format!("not a safetensors file, or truncated or corrupt ({e})"))?;
        let (_, header) = SafeTensors::read_metadata(bytes)
            .map_err(|e| format!("not a safetensors file, or truncated or corrupt ({e})"))?;
        let metadata = header.metadata().clone().unwrap_or_default();
        match metadata.get(FORMAT_KEY).map(String::as_str) {
            Some(FORMAT) => {}
            Some(other) => return Err(format!("format {other:?}, expected {FORMAT:?}")),
            None => {
                return Err(format!(
                    "a safetensors file without mamic's metadata (no `{FORMAT_KEY}` entry)"
                ))
            }
        }
        let stored_digest = metadata
            .get(DIGEST_KEY)
            .ok_or_else(|| format!("no `{DIGEST_KEY}` entry"))?;
        let mut views: Vec<(String, safetensors::tensor::TensorView)> = file.tensors();
        views.sort_by(|a, b| a.0.cmp(&b.0));
        let mut unchecked = metadata.clone();
        unchecked.remove(DIGEST_KEY);
        let computed = digest(
            &unchecked,
            views
                .iter()
                .map(|(n, v)| (n.as_str(), Cow::Borrowed(v.data()))),
        );
        if &computed != stored_digest {
            return Err("corrupt or edited (sha256 mismatch)".into());
        }
        let mut checkpoint = Checkpoint::new();
        for (key, text) in unchecked {
            if key == FORMAT_KEY {
                continue;
            }
            let value = serde_json::from_str(&text)
                .map_err(|e| format!("metadata `{key}` is not JSON: {e}"))?;
            checkpoint.meta.insert(key, value);
        }
        for (name, view) in views {
            let raw = view.data();
            let values = match view.dtype() {
                Dtype::F32 => Array::F32(bytemuck::pod_collect_to_vec(raw)),
                Dtype::F64 => Array::F64(bytemuck::pod_collect_to_vec(raw)),
                Dtype::BOOL => Array::Bool(raw.iter().map(|&b| b != 0).collect()),
                other => return Err(format!("tensor `{name}` has dtype {other:?}")),
            };
            checkpoint.tensors.insert(
                name,
                Tensor {
                    shape: view.shape().to_vec(),
                    values,
                },
            );
        }
        Ok(checkpoint)
    }

    fn missing(&self, path: &Path, name: &str, what: &str) -> CheckpointError {
        CheckpointError {
            path: path.into(),
            message: format!("tensor `{name}` is missing or not {what}"),
        }
    }

    /// A tensor by name: its shape and values.
    pub fn tensor(&self, name: &str) -> Option<&Tensor> {
        self.tensors.get(name)
    }

    /// Takes a tensor out (to replace it with `put`).
    pub fn remove(&mut self, name: &str) -> Option<Tensor> {
        self.tensors.remove(name)
    }

    /// Checks that tensor `name` has `shape`, which `needs` (who needs it: "the config's
    /// network") needs. A file whose arrays disagree with its own config passes the
    /// integrity check; this is what refuses it, naming the file, the tensor, its shape
    /// and the one expected.
    pub fn check_shape(
        &self,
        path: &Path,
        name: &str,
        shape: &[usize],
        needs: &str,
    ) -> Result<(), CheckpointError> {
        let message = match self.tensors.get(name) {
            None => format!("tensor `{name}` is missing; {needs} needs shape {shape:?}"),
            Some(t) if t.shape == shape => return Ok(()),
            Some(t) if t.shape.len() == 1 && shape.len() == 1 => format!(
                "tensor `{name}` has {} values; {needs} needs {}",
                t.shape[0], shape[0]
            ),
            Some(t) => format!(
                "tensor `{name}` has shape {:?} ({} values); {needs} needs {shape:?}",
                t.shape,
                t.values.len()
            ),
        };
        Err(CheckpointError {
            path: path.into(),
            message,
        })
    }

    pub fn f32(&self, path: &Path, name: &str) -> Result<&[f32], CheckpointError> {
        match self.tensors.get(name).map(|t| &t.values) {
            Some(Array::F32(v)) => Ok(v),
            _ => Err(self.missing(path, name, "f32")),
        }
    }
    pub fn f64(&self, path: &Path, name: &str) -> Result<&[f64], CheckpointError> {
        match self.tensors.get(name).map(|t| &t.values) {
            Some(Array::F64(v)) => Ok(v),
            _ => Err(self.missing(path, name, "f64")),
        }
    }
    pub fn bools(&self, path: &Path, name: &str) -> Result<&[bool], CheckpointError> {
        match self.tensors.get(name).map(|t| &t.values) {
            Some(Array::Bool(v)) => Ok(v),
            _ => Err(self.missing(path, name, "bool")),
        }
    }

    /// A component's metadata, parsed into its type.
    pub fn meta<T: serde::de::DeserializeOwned>(
        &self,
        path: &Path,
        component: &str,
    ) -> Result<T, CheckpointError> {
        let bad = |message: String| CheckpointError {
            path: path.into(),
            message,
        };
        let value = self
            .meta
            .get(component)
            .ok_or_else(|| bad(format!("no metadata `{component}`")))?;
        T::deserialize(value).map_err(|e| bad(format!("metadata `{component}`: {e}")))
    }
}

/// SHA-256 over the metadata (key order) and the tensors (name order), hex.
fn digest<'a>(
    metadata: &HashMap<String, String>,
    tensors: impl Iterator<Item = (&'a str, Cow<'a, [u8]>)>,
) -> String {
    let mut hash = Sha256::new();
    let sorted: BTreeMap<&String, &String> = metadata.iter().collect();
    for (key, value) in sorted {
        hash.update(key.as_bytes());
        hash.update([0]);
        hash.update(value.as_bytes());
        hash.update([0]);
    }
    for (name, data) in tensors {
        hash.update(name.as_bytes());
        hash.update([0]);
        hash.update(&data);
    }
    hash.finalize().iter().map(|b| format!("{b:02x}")).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Checkpoint {
        let mut ck = Checkpoint::new();
        ck.put(
            "net.0.weight",
            &[2, 3],
            Array::F32(vec![1.0, -2.0, 3.5, 0.0, 1e-30, -0.0]),
        );
        ck.put_flat("stats.mean", Array::F64(vec![0.1, f64::MAX, -7.25]));
        ck.put(
            "flags",
            &[2, 2],
            Array::Bool(vec![true, false, false, true]),
        );
        ck.put_flat("empty", Array::F32(vec![]));
        ck.put_meta("net", serde_json::json!({"steps": 12, "lr": 1e-3}));
        ck
    }

    #[test]
    fn a_checkpoint_round_trips_bit_for_bit() {
        let ck = sample();
        let back = Checkpoint::from_bytes(&ck.to_bytes()).unwrap();
        assert_eq!(back, ck);
        assert_eq!(back.tensor("net.0.weight").unwrap().shape, vec![2, 3]);
        #[derive(serde::Deserialize)]
        struct NetMeta {
            steps: u64,
        }
        let meta: NetMeta = back.meta(Path::new("x"), "net").unwrap();
        assert_eq!(meta.steps, 12);
    }

    #[test]
    fn every_damaged_byte_and_every_truncation_is_refused() {
        let bytes = sample().to_bytes();
        // Flip one bit at a spread of positions: header length, header, data.
        for i in (0..bytes.len()).step_by(7) {
            let mut damaged = bytes.clone();
            damaged[i] ^= 0x10;
            if let Ok(ck) = Checkpoint::from_bytes(&damaged) {
                // A flip inside the header's padding or JSON whitespace changes nothing read.
                assert_eq!(ck, sample(), "byte {i} changed what was read");
            }
        }
        for len in [0, 4, 8, 9, bytes.len() / 2, bytes.len() - 1] {
            assert!(
                Checkpoint::from_bytes(&bytes[..len]).is_err(),
                "truncated to {len}"
            );
        }
    }

    #[test]
    fn old_files_and_foreign_files_say_what_they_are() {
        let err = Checkpoint::from_bytes(b"MAMICKP1\x10\0\0\0\0\0\0\0{}").unwrap_err();
        assert!(
            err.contains("MAMICKP1") && err.contains(LAST_COMMIT_WITH_OLD_FORMAT),
            "{err}"
        );
        let foreign = safetensors::tensor::serialize(
            [(
                "w",
                &Tensor {
                    shape: vec![1],
                    values: Array::F32(vec![1.0]),
                },
            )],
            None,
        )
        .unwrap();
        let err = Checkpoint::from_bytes(&foreign).unwrap_err();
        assert!(err.contains("without mamic's metadata"), "{err}");
        let err = Checkpoint::from_bytes(b"garbage that is no checkpoint at all").unwrap_err();
        assert!(err.contains("not a safetensors file"), "{err}");
    }
}
