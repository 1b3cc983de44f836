//! Issue 17's careless-user findings, each through the real binary: a clear error that
//! names the field or file, a non-zero exit, no panic, and nothing written.
use std::path::PathBuf;
use std::process::{Command, Output};
use std::time::{Duration, Instant};

mod common;
use common::*;

fn scratch(name: &str) -> PathBuf {
    common::scratch("mamic-careless", name)
}

fn train_reach_with(dir: &std::path::Path, sets: &[&str]) -> Output {
    let out = dir.join("run");
    let mut args = vec!["train", "reach", "--out", out.to_str().unwrap()];
    for set in sets {
        args.extend(["--set", set]);
    }
    let output = mamic(&args);
    assert!(
        !out.exists(),
        "nothing is written for a bad config ({sets:?})"
    );
    output
}

#[test]
fn out_of_range_numbers_are_errors_naming_the_field_not_panics() {
    let dir = scratch("ranges");
    for (set, field) in [
        ("normalizer.clip=-1", "normalizer.clip"),
        ("normalizer.clip_obs=nan", "normalizer.clip_obs"),
        ("normalizer.eps=0", "normalizer.eps"),
        ("exploration.noise_eps=nan", "exploration.noise_eps"),
        ("schedule.epochs=0", "schedule.epochs"),
        ("schedule.updates_per_cycle=0", "schedule.updates_per_cycle"),
        (
            "schedule.test_episodes_per_worker=0",
            "schedule.test_episodes_per_worker",
        ),
        ("ddpg.hidden_units=10000000", "ddpg.hidden_units"),
        ("ddpg.batch_size=1000000000", "ddpg.batch_size"),
        ("run.workers=100000", "run.workers"),
    ] {
        let err = refused(&train_reach_with(&dir, &[set]));
        assert!(err.contains(field), "--set {set}: {err}");
    }
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn a_seed_beyond_toml_integers_with_a_set_is_an_error_not_a_panic() {
    let dir = scratch("seed");
    let out = dir.join("run");
    let err = refused(&mamic(&[
        "train",
        "reach",
        "--seed",
        "9223372036854775808",
        "--set",
        "ddpg.batch_size=64",
        "--out",
        out.to_str().unwrap(),
    ]));
    assert!(err.contains("run.seed") || err.contains("TOML"), "{err}");
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn a_run_too_large_for_the_memory_is_refused_before_allocating() {
    let dir = scratch("memory");
    let start = Instant::now();
    let err = refused(&train_reach_with(&dir, &["replay.buffer_size=4000000000"]));
    assert!(err.contains("GiB") && err.contains("available"), "{err}");
    assert!(
        start.elapsed() < Duration::from_secs(30),
        "refused only after {:?}",
        start.elapsed()
    );
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn an_unknown_scene_with_a_set_blames_the_scene_not_the_set() {
    let err = refused(&mamic(&[
        "train",
        "reahc",
        "--set",
        "ddpg.batch_size=64",
        "--out",
        "/tmp/never-run",
    ]));
    assert!(
        err.contains("reahc") && !err.contains("--set ddpg.batch_size"),
        "{err}"
    );
}

#[test]
fn eval_record_refuses_to_overwrite_the_checkpoint_it_evaluates() {
    let dir = scratch("record-over-input");
    let checkpoint = dir.join("checkpoint_best.safetensors");
    std::fs::write(&checkpoint, b"precious").unwrap();
    for (flag, out) in [
        ("--record", checkpoint.clone()),
        ("--render", checkpoint.clone()),
    ] {
        let err = refused(&mamic(&[
            "eval",
            dir.to_str().unwrap(),
            flag,
            out.to_str().unwrap(),
        ]));
        assert!(err.contains(flag) && err.contains("must end in"), "{err}");
    }
    // Same name with the right extension: still this command's input.
    let mcap_named = dir.join("policy.mcap");
    std::fs::write(&mcap_named, b"precious").unwrap();
    let err = refused(&mamic(&[
        "eval",
        mcap_named.to_str().unwrap(),
        "--record",
        mcap_named.to_str().unwrap(),
    ]));
    assert!(err.contains("input"), "{err}");
    assert_eq!(std::fs::read(&checkpoint).unwrap(), b"precious");
    assert_eq!(std::fs::read(&mcap_named).unwrap(), b"precious");
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn demo_and_record_check_their_extension_and_what_they_would_replace() {
    let dir = scratch("extensions");
    for (verb, name) in [("demo", "demos.txt"), ("record", "episode.gif")] {
        let out = dir.join(name);
        let err = refused(&mamic(&[verb, "reach", "-o", out.to_str().unwrap()]));
        assert!(err.contains("must end in .mcap"), "{verb}: {err}");
        assert!(!out.exists());
    }
    // An existing file that is not MCAP is not replaced by one.
    let notes = dir.join("notes.mcap");
    std::fs::write(&notes, b"my notes").unwrap();
    let err = refused(&mamic(&["record", "reach", "-o", notes.to_str().unwrap()]));
    assert!(err.contains("not overwritten"), "{err}");
    assert_eq!(std::fs::read(&notes).unwrap(), b"my notes");
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn render_refuses_a_picture_too_large_to_allocate() {
    let dir = scratch("render-size");
    let out = dir.join("huge.png");
    let start = Instant::now();
    let err = refused(&mamic(&[
        "render",
        "push",
        "--width",
        "100000",
        "--height",
        "100000",
        "-o",
        out.to_str().unwrap(),
    ]));
    assert!(err.contains("8192 x 8192"), "{err}");
    assert!(start.elapsed() < Duration::from_secs(30));
    assert!(!out.exists());
    std::fs::remove_dir_all(dir).ok();
}

/// A tiny reach run: 2 epochs of 2 cycles.
fn tiny_reach(out: &std::path::Path) -> Vec<String> {
    [
        "train",
        "reach",
        "--epochs",
        "2",
        "--workers",
        "1",
        "--seed",
        "4",
        "--set",
        "schedule.cycles_per_epoch=2",
        "--set",
        "schedule.test_episodes_per_worker=1",
        "--out",
        out.to_str().unwrap(),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect()
}

fn run_ok(args: &[String]) -> String {
    ok(&Command::new(env!("CARGO_BIN_EXE_mamic"))
        .args(args)
        .output()
        .unwrap())
}

#[test]
fn a_run_killed_before_its_first_epoch_resumes_from_the_start_and_ends_like_an_uninterrupted_one() {
    let dir = scratch("killed-early");
    let straight = dir.join("straight");
    run_ok(&tiny_reach(&straight));
    // What a kill before the first epoch leaves: config.toml, and a temporary file.
    let killed = dir.join("killed");
    std::fs::create_dir_all(&killed).unwrap();
    std::fs::copy(straight.join("config.toml"), killed.join("config.toml")).unwrap();
    let stale = killed.join(".checkpoint_latest.safetensors.4242.0.tmp");
    std::fs::write(&stale, b"half a checkpoint").unwrap();
    let text = run_ok(&[
        "train".into(),
        "--resume".into(),
        killed.to_str().unwrap().into(),
    ]);
    assert!(text.contains("starting it again"), "{text}");
    assert!(
        !stale.exists(),
        "the killed process's temporary file is removed"
    );
    let metrics = |d: &std::path::Path| {
        std::fs::read_to_string(d.join("metrics.csv"))
            .unwrap()
            .lines()
            .map(|l| l.split(',').take(8).collect::<Vec<_>>().join(","))
            .collect::<Vec<_>>()
    };
    // Every column but the wall-clock ones (losses and Q included: bit-identical training).
    assert_eq!(metrics(&killed), metrics(&straight));
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn a_directory_without_config_is_not_free_and_resume_refuses_foreign_checkpoints() {
    let dir = scratch("not-free");
    // Not ours: files in a directory without config.toml are never overwritten.
    let other = dir.join("other");
    std::fs::create_dir_all(&other).unwrap();
    std::fs::write(other.join("metrics.csv"), b"someone's data").unwrap();
    let err = refused(&mamic(&[
        "train",
        "reach",
        "--out",
        other.to_str().unwrap(),
    ]));
    assert!(err.contains("not empty"), "{err}");
    assert_eq!(
        std::fs::read(other.join("metrics.csv")).unwrap(),
        b"someone's data"
    );
    // A run, then a best checkpoint copied over its latest: refused (no replay buffer).
    let run = dir.join("run");
    run_ok(&tiny_reach(&run));
    let latest = run.join("checkpoint_latest.safetensors");
    std::fs::copy(run.join("checkpoint_best.safetensors"), &latest).unwrap();
    let err = refused(&mamic(&["train", "--resume", run.to_str().unwrap()]));
    assert!(err.contains("best checkpoint"), "{err}");
    // Another run's latest checkpoint (another seed): refused, naming both.
    let second = dir.join("second");
    let mut args = tiny_reach(&second);
    args[7] = "5".into(); // --seed
    run_ok(&args);
    std::fs::copy(second.join("checkpoint_latest.safetensors"), &latest).unwrap();
    let err = refused(&mamic(&["train", "--resume", run.to_str().unwrap()]));
    assert!(
        err.contains("another run's checkpoint")
            && err.contains("seed 4")
            && err.contains("seed 5"),
        "{err}"
    );
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn a_checkpoint_whose_arrays_disagree_with_its_config_is_refused_by_eval_and_resume() {
    use mamic_nn::checkpoint::{Array, Checkpoint};
    let dir = scratch("disagrees");
    let run = dir.join("run");
    run_ok(&tiny_reach(&run));
    // Reach observes 10 numbers; a normaliser of 25 (push's), saved through the
    // checkpoint API so that its sha256 entry is valid.
    let name = "agent.obs_normalizer.mean";
    for file in [
        "checkpoint_latest.safetensors",
        "checkpoint_best.safetensors",
    ] {
        let path = run.join(file);
        let mut ck = Checkpoint::load(&path).unwrap();
        let mut mean = ck.f64(&path, name).unwrap().to_vec();
        mean.resize(25, 0.0);
        ck.remove(name).unwrap();
        ck.put_flat(name, Array::F64(mean));
        ck.save(&path).unwrap();
    }
    let metrics = std::fs::read(run.join("metrics.csv")).unwrap();
    let wants = format!("tensor `{name}` has 25 values; the config's scene needs 10");
    for (args, file) in [
        (
            vec!["eval", run.to_str().unwrap(), "--episodes", "1"],
            "checkpoint_best.safetensors",
        ),
        (
            vec!["train", "--resume", run.to_str().unwrap()],
            "checkpoint_latest.safetensors",
        ),
    ] {
        let err = refused(&mamic(&args));
        assert!(
            err.contains(file) && err.contains(&wants),
            "{args:?}: {err}"
        );
    }
    assert_eq!(
        std::fs::read(run.join("metrics.csv")).unwrap(),
        metrics,
        "the refused resume wrote nothing"
    );
    std::fs::remove_dir_all(dir).ok();
}
