//! What the binary's tests share: running `mamic`, and a fresh scratch directory.
#![allow(dead_code)]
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

/// The stdout and stderr of a command that must succeed (both shown if it did not).
pub fn ok(out: &Output) -> String {
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "{text}");
    text
}

/// The error text of a command that must fail cleanly: an error's exit status (1, or 2
/// for a command line clap refuses), not a panic's (101) nor a signal's, and no panic
/// message.
pub fn refused(out: &Output) -> String {
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(
        matches!(out.status.code(), Some(1) | Some(2)),
        "exit status {:?}: {err}",
        out.status
    );
    assert!(
        !err.contains("panicked") && !err.contains("RUST_BACKTRACE"),
        "{err}"
    );
    err
}

/// A run directory's metrics.csv without its wall-clock columns (the rest of a row is
/// what a fixed seed makes bit-identical); empty while the file does not exist yet.
pub fn metrics_without_wall_clock(dir: &std::path::Path) -> Vec<String> {
    let text = std::fs::read_to_string(dir.join("metrics.csv")).unwrap_or_default();
    let Some(header) = text.lines().next() else {
        return Vec::new();
    };
    let clock: Vec<usize> = header
        .split(',')
        .enumerate()
        .filter(|(_, name)| matches!(*name, "epoch_seconds" | "wall_seconds"))
        .map(|(i, _)| i)
        .collect();
    text.lines()
        .map(|line| {
            line.split(',')
                .enumerate()
                .filter(|(i, _)| !clock.contains(i))
                .map(|(_, cell)| cell)
                .collect::<Vec<_>>()
                .join(",")
        })
        .collect()
}
