//! MCAP files on disk, written atomically: the error type every writer and reader of this
//! crate shares, and [`McapOutput`], an MCAP stream on a temporary file that replaces its
//! destination only when committed (used by [`crate::demo_io`]; [`crate::record`] writes
//! through the Foxglove SDK onto the same kind of temporary file).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{self, BufWriter};
use std::path::{Path, PathBuf};

use mcap::records::MessageHeader;
use mcap::{McapError, WriteOptions, Writer};

use mamic_util::atomic::PendingFile;

/// The MCAP well-known encodings used for every channel this crate writes.
pub(crate) const JSON_ENCODING: &str = "json";
pub(crate) const JSONSCHEMA_ENCODING: &str = "jsonschema";

/// Anything that can go wrong writing or reading an MCAP file. Every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The file system refused: opening, writing, renaming, ...
    #[error("{}: could not {action}: {cause}", .path.display())]
    Io {
        path: PathBuf,
        action: &'static str,
        cause: io::Error,
    },
    /// The MCAP writer failed (usually an I/O error underneath).
    #[error("{}: writing MCAP failed: {}", .path.display(), describe_mcap_error(.cause))]
    McapWrite { path: PathBuf, cause: McapError },
    /// The Foxglove SDK's MCAP writer failed.
    #[error("{}: writing MCAP failed: {cause}", .path.display())]
    Foxglove {
        path: PathBuf,
        cause: foxglove::FoxgloveError,
    },
    /// The file is not an MCAP file, or is damaged.
    #[error("{}: not a readable MCAP file: {}", .path.display(), describe_mcap_error(.cause))]
    McapRead { path: PathBuf, cause: McapError },
    /// The file is valid MCAP but its content is not what we expect (a missing channel,
    /// a malformed message, ...). `what` says which message and field.
    #[error("{}: {what}", .path.display())]
    Format { path: PathBuf, what: String },
    /// The data handed to a writer cannot be stored (e.g. a NaN, which JSON cannot hold).
    /// Nothing of the offending frame or demo has been written.
    #[error("{}: cannot write: {what}", .path.display())]
    InvalidInput { path: PathBuf, what: String },
}

/// `McapError::Io`'s own message hides the underlying error; spell it out.
fn describe_mcap_error(error: &McapError) -> String {
    match error {
        McapError::Io(inner) => format!("{error}: {inner}"),
        McapError::Parse(inner) => format!("{error}: {inner}"),
        other => other.to_string(),
    }
}

// ---------------------------------------------------------------------------------------
// Atomic MCAP output, shared with demo_io.
// ---------------------------------------------------------------------------------------

/// The MCAP options of every file this crate writes (the crate's default compression).
pub(crate) fn write_options() -> WriteOptions {
    // One recorder per env is common: don't spawn a zstd thread pool for each.
    WriteOptions::new().compression_threads(0)
}

/// An MCAP writer on a temporary file that becomes `dest` only on [`McapOutput::commit`].
pub(crate) struct McapOutput {
    /// `None` only transiently, while `commit` or `drop` takes it apart.
    writer: Option<Writer<BufWriter<File>>>,
    /// The temporary file (removed when dropped uncommitted).
    pending: Option<PendingFile>,
    dest: PathBuf,
}

impl McapOutput {
    /// Opens a fresh temporary file in `dest`'s directory (same file system, so the final
    /// rename is atomic) and starts an MCAP stream in it.
    pub(crate) fn create(dest: &Path) -> Result<Self, RecordError> {
        let (pending, file) = PendingFile::create(dest).map_err(|cause| RecordError::Io {
            path: dest.to_path_buf(),
            action: "create a temporary file beside it",
            cause,
        })?;
        // On an error, `pending` drops and removes the temporary file.
        let writer = write_options()
            .create(BufWriter::new(file))
            .map_err(|cause| RecordError::McapWrite {
                path: dest.to_path_buf(),
                cause,
            })?;
        Ok(Self {
            writer: Some(writer),
            pending: Some(pending),
            dest: dest.to_path_buf(),
        })
    }

    /// The final path, for error messages.
    pub(crate) fn dest(&self) -> &Path {
        &self.dest
    }

    pub(crate) fn writer(&mut self) -> &mut Writer<BufWriter<File>> {
        self.writer
            .as_mut()
            .expect("the writer is only taken by commit or drop")
    }

    /// Wraps an MCAP error with the destination path.
    pub(crate) fn write_error(&self, cause: McapError) -> RecordError {
        RecordError::McapWrite {
            path: self.dest().to_path_buf(),
            cause,
        }
    }

    /// Adds a JSON channel with a JSON-schema schema, returning its channel id.
    pub(crate) fn add_json_channel(
        &mut self,
        topic: &str,
        schema_name: &str,
        schema: &serde_json::Value,
        metadata: &BTreeMap<String, String>,
    ) -> Result<u16, RecordError> {
        let schema_bytes = serde_json::to_vec(schema).expect("a JSON value always serialises");
        let writer = self.writer();
        let added = writer
            .add_schema(schema_name, JSONSCHEMA_ENCODING, &schema_bytes)
            .and_then(|schema_id| writer.add_channel(schema_id, topic, JSON_ENCODING, metadata));
        added.map_err(|cause| self.write_error(cause))
    }

    /// Writes one message whose log and publish times are both `time_ns`.
    pub(crate) fn write_message(
        &mut self,
        channel_id: u16,
        sequence: u32,
        time_ns: u64,
        data: &[u8],
    ) -> Result<(), RecordError> {
        let header = MessageHeader {
            channel_id,
            sequence,
            log_time: time_ns,
            publish_time: time_ns,
        };
        let written = self.writer().write_to_known_channel(&header, data);
        written.map_err(|cause| self.write_error(cause))
    }

    /// Finishes the MCAP stream, flushes it to disk and renames it over `dest`.
    pub(crate) fn commit(mut self) -> Result<(), RecordError> {
        let mut writer = self.writer.take().expect("commit runs once");
        // On any error below, `self` drops and removes the temporary file.
        if let Err(cause) = writer.finish() {
            return Err(self.write_error(cause));
        }
        let pending = self.pending.take().expect("commit runs once");
        commit_buffered(&self.dest, writer.into_inner(), pending)
    }
}

/// Flushes `buffered` (the temporary file of `pending`) and renames it over `dest`.
pub(crate) fn commit_buffered(
    dest: &Path,
    buffered: BufWriter<File>,
    pending: PendingFile,
) -> Result<(), RecordError> {
    let io_error = |action, cause| RecordError::Io {
        path: dest.to_path_buf(),
        action,
        cause,
    };
    let file = buffered
        .into_inner()
        .map_err(|e| io_error("flush", e.into_error()))?;
    pending
        .commit(file)
        .map_err(|e| io_error("sync and rename the finished file into place", e))
}

impl Drop for McapOutput {
    fn drop(&mut self) {
        if let Some(writer) = self.writer.take() {
            // `into_inner` skips the summary that `Writer`'s own Drop would write: the file
            // is about to be deleted anyway. Dropping the file closes it before `pending`
            // (dropped after this) removes it.
            drop(writer.into_inner());
        }
    }
}

/// Seconds to MCAP nanoseconds, or `None` if negative, non-finite or beyond u64.
pub(crate) fn seconds_to_ns(seconds: f64) -> Option<u64> {
    let ns = (seconds * 1e9).round();
    // 2^64 is exactly representable; anything at or above it does not fit. NaN fails too.
    (0.0..18_446_744_073_709_551_616.0)
        .contains(&ns)
        .then_some(ns as u64)
}
