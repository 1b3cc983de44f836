//! What the binary's tests share: running `mamic`, and a fresh scratch directory.
use std::path::PathBuf;
use std::process::{Command, Output};

/// Runs the `mamic` binary this test was built with.
pub fn mamic(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mamic"))
        .args(args)
        .output()
        .unwrap()
}

/// A fresh, empty directory under the system's temp dir, per process and `name`.
pub fn scratch(prefix: &str, name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("{prefix}-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}
