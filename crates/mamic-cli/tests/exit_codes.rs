//! The binary itself: errors are one clear line and a non-zero exit, never a panic.
use std::process::Command;

fn mamic(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_mamic"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn unknown_scene_exits_non_zero_with_the_valid_names() {
    let out = mamic(&["render", "pusj", "-o", "/tmp/never.png"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("unknown scene 'pusj'") && err.contains("slide_far"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    assert!(!std::path::Path::new("/tmp/never.png").exists());
}

#[test]
fn unwritable_output_names_the_path() {
    let out = mamic(&[
        "demo",
        "reach",
        "--episodes",
        "1",
        "-o",
        "/nonexistent-dir/demos.mcap",
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("/nonexistent-dir"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn an_io_error_is_said_once() {
    // A directory that exists but takes no new files (a missing directory is found
    // before any work, without an I/O error).
    let out = mamic(&["render", "reach", "-o", "/proc/frame.png"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("/proc/frame.png"), "{err}");
    assert_eq!(err.matches("os error").count(), 1, "{err}");
}

#[test]
fn scenes_lists_every_scene() {
    let out = mamic(&["scenes"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for name in [
        "reach",
        "push",
        "slide",
        "pick_and_place",
        "push_hard",
        "slide_hard",
        "push_far",
        "slide_far",
        "receptor",
    ] {
        assert!(text.contains(name), "{text}");
    }
}
