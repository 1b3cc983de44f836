//! Atomic file writes: the destination either keeps its old contents or gets the complete
//! new ones. Bytes go to a temporary file in the same directory (so the rename cannot
//! cross file systems), are synced, then renamed over the destination. Every writer of
//! the project (checkpoints, metrics, configs, pictures, MCAP recordings and demos) goes
//! through [`PendingFile`], so temporary files have one naming pattern:
//! `.<file name>.<pid>.<n>.tmp` beside the destination.
use std::fs::{File, OpenOptions};
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// The directory a file path's file lies in ("." for a bare file name).
pub fn directory_of(path: &Path) -> &Path {
    match path.parent() {
        Some(parent) if !parent.as_os_str().is_empty() => parent,
        _ => Path::new("."),
    }
}

/// Makes temporary names unique among the writers of one process.
static TEMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// A temporary file beside its destination that becomes the destination only on
/// [`PendingFile::commit`]; dropped without a commit, it is removed.
#[derive(Debug)]
pub struct PendingFile {
    temp: PathBuf,
    dest: PathBuf,
}

impl PendingFile {
    /// Creates a fresh temporary file beside `dest` (never reusing an existing one: a
    /// leftover of a crashed process with the same pid is skipped) and opens it for
    /// writing.
    pub fn create(dest: &Path) -> io::Result<(PendingFile, File)> {
        let Some(name) = dest.file_name() else {
            return Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                "the path has no file name",
            ));
        };
        let dir = directory_of(dest);
        loop {
            let n = TEMP_COUNTER.fetch_add(1, Ordering::Relaxed);
            let temp = dir.join(format!(
                ".{}.{}.{n}.tmp",
                name.to_string_lossy(),
                std::process::id()
            ));
            match OpenOptions::new().write(true).create_new(true).open(&temp) {
                Ok(file) => {
                    let pending = PendingFile {
                        temp,
                        dest: dest.to_path_buf(),
                    };
                    return Ok((pending, file));
                }
                Err(e) if e.kind() == io::ErrorKind::AlreadyExists => continue,
                Err(e) => return Err(e),
            }
        }
    }

    /// Syncs `file` (the one `create` opened, fully written) and renames it over the
    /// destination. Without the sync, a crash soon after the rename could leave an empty
    /// file at the destination.
    pub fn commit(mut self, file: File) -> io::Result<()> {
        file.sync_all()?;
        drop(file);
        std::fs::rename(&self.temp, &self.dest)?;
        // The temporary path no longer exists: nothing for Drop to remove.
        self.temp = PathBuf::new();
        Ok(())
    }
}

/// Whether `name` is a temporary file of an atomic write of `dest` (`.<dest>.<pid>.<n>.tmp`,
/// what [`PendingFile`] creates).
pub fn is_temp_file_of(name: &str, dest: &str) -> bool {
    name.strip_prefix('.')
        .and_then(|n| n.strip_prefix(dest))
        .and_then(|n| n.strip_prefix('.'))
        .and_then(|n| n.strip_suffix(".tmp"))
        .is_some_and(|ids| {
            let parts: Vec<&str> = ids.split('.').collect();
            parts.len() == 2
                && parts
                    .iter()
                    .all(|p| !p.is_empty() && p.bytes().all(|b| b.is_ascii_digit()))
        })
}

/// Removes the temporary files that writers of `dest_names` in `dir` left behind when
/// their process was killed (`.<name>.<pid>.<n>.tmp`). Call it only while no other
/// process writes there. Returns how many were removed.
pub fn remove_stale_temp_files(dir: &Path, dest_names: &[&str]) -> io::Result<usize> {
    let mut removed = 0;
    for entry in std::fs::read_dir(dir)? {
        let name = entry?.file_name();
        let name = name.to_string_lossy();
        if dest_names.iter().any(|dest| is_temp_file_of(&name, dest)) {
            std::fs::remove_file(dir.join(&*name))?;
            removed += 1;
        }
    }
    Ok(removed)
}

impl Drop for PendingFile {
    fn drop(&mut self) {
        if !self.temp.as_os_str().is_empty() {
            let _ = std::fs::remove_file(&self.temp); // best effort; the caller's error matters
        }
    }
}

/// Writes `path` through `write`; on any error the temporary file is removed and `path`
/// is untouched.
pub fn write_atomically(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<File>) -> io::Result<()>,
) -> io::Result<()> {
    let (pending, file) = PendingFile::create(path)?;
    let mut out = BufWriter::new(file);
    write(&mut out)?;
    let file = out.into_inner().map_err(|e| e.into_error())?;
    pending.commit(file)
}

/// Writes bytes atomically.
pub fn write_bytes_atomically(path: &Path, bytes: &[u8]) -> io::Result<()> {
    write_atomically(path, |w| w.write_all(bytes))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn temp_files_of_a_name_are_told_from_other_files() {
        assert!(is_temp_file_of(".config.toml.123.0.tmp", "config.toml"));
        assert!(!is_temp_file_of(".config.toml.x.0.tmp", "config.toml"));
        assert!(!is_temp_file_of(".config.toml.1.tmp", "config.toml"));
        assert!(!is_temp_file_of("config.toml", "config.toml"));
        assert!(!is_temp_file_of(".metrics.csv.1.2.tmp", "config.toml"));
    }

    #[test]
    fn stale_temp_files_of_the_named_files_are_removed_and_nothing_else() {
        let dir = std::env::temp_dir().join(format!("mamic-atomic-stale-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        for name in [
            ".metrics.csv.123.0.tmp",
            ".checkpoint_latest.safetensors.99.7.tmp",
            ".notes.txt.1.2.tmp",
            ".metrics.csv.tmp",
            "metrics.csv",
        ] {
            std::fs::write(dir.join(name), b"x").unwrap();
        }
        let removed =
            remove_stale_temp_files(&dir, &["metrics.csv", "checkpoint_latest.safetensors"])
                .unwrap();
        assert_eq!(removed, 2);
        let mut left: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        left.sort();
        assert_eq!(
            left,
            [".metrics.csv.tmp", ".notes.txt.1.2.tmp", "metrics.csv"]
        );
        std::fs::remove_dir_all(dir).unwrap();
    }

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("mamic-atomic-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    fn entries(dir: &Path) -> Vec<String> {
        let mut names: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        names
    }

    #[test]
    fn a_failed_write_keeps_the_old_file_and_leaves_no_temporary() {
        let dir = scratch("fail");
        let path = dir.join("a.txt");
        write_bytes_atomically(&path, b"old").unwrap();
        let err = write_atomically(&path, |w| {
            w.write_all(b"half of the new")?;
            Err(io::Error::other("the writer failed"))
        })
        .unwrap_err();
        assert_eq!(err.to_string(), "the writer failed");
        assert_eq!(std::fs::read(&path).unwrap(), b"old");
        assert_eq!(entries(&dir), ["a.txt"]);
        write_bytes_atomically(&path, b"new").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"new");
        assert_eq!(entries(&dir), ["a.txt"]);
        std::fs::remove_dir_all(dir).ok();
    }

    #[test]
    fn a_pending_file_appears_only_on_commit() {
        let dir = scratch("pending");
        let path = dir.join("b.bin");
        let (pending, mut file) = PendingFile::create(&path).unwrap();
        file.write_all(b"data").unwrap();
        assert!(!path.exists());
        assert_eq!(entries(&dir).len(), 1, "only the temporary file");
        pending.commit(file).unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"data");
        let (pending, _file) = PendingFile::create(&path).unwrap();
        drop(pending);
        assert_eq!(
            entries(&dir),
            ["b.bin"],
            "a dropped pending file is removed"
        );
        assert!(PendingFile::create(Path::new("/")).is_err(), "no file name");
        std::fs::remove_dir_all(dir).ok();
    }
}
