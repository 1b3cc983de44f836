//! `mamic train receptor` runs MaMiC through the real binary (issue 15): it prepares and
//! caches F from scripted demonstrations on the first run and reuses it on the next, a
//! run killed with SIGKILL resumes to the same metrics with F, the GAN and the stage
//! schedule restored, and `mamic eval` pursues the task through the stages.
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

mod common;
use common::*;

/// The receptor preset (MaMiC) on a tiny budget: F from 30 demonstrations cached under
/// `cache`, epochs of 2 cycles with one worker, a GAN that trains after every 30 updates,
/// and the first stage handed on after one epoch whatever its success.
fn tiny_receptor(out: &Path, cache: &Path) -> Vec<String> {
    let cache = format!("stages.cache_dir={}", cache.display());
    [
        "train",
        "receptor",
        "--epochs",
        "3",
        "--workers",
        "1",
        "--seed",
        "2",
        "--set",
        "schedule.cycles_per_epoch=2",
        "--set",
        "schedule.test_episodes_per_worker=2",
        "--set",
        "stages.demos=30",
        "--set",
        &cache,
        "--set",
        "stages.advance_success=0",
        "--set",
        "stages.advance_epochs=1",
        "--set",
        "curriculum.gan_every_updates=30",
        "--set",
        "curriculum.gan_iterations=10",
        "--out",
        out.to_str().unwrap(),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect()
}

#[test]
fn train_receptor_runs_mamic_caches_f_and_resumes_exactly_after_sigkill() {
    let dir = common::scratch("mamic-stages", "receptor");
    let cache = dir.join("cache");
    let (straight, killed) = (dir.join("straight"), dir.join("killed"));
    let args = |out: &Path| tiny_receptor(out, &cache);
    let as_str = |a: &[String]| a.iter().map(|s| s.to_string()).collect::<Vec<String>>();

    let text = ok(&mamic(
        &args(&straight).iter().map(String::as_str).collect::<Vec<_>>(),
    ));
    assert!(text.contains("DDPG+MaMiC"), "{text}");
    assert!(
        text.contains("scripted-expert demonstrations"),
        "the first run makes the demonstrations: {text}"
    );
    let rows = metrics_without_wall_clock(&straight);
    assert!(
        rows[0].ends_with(",stage,subgoal_1,subgoal_2"),
        "per-stage columns: {rows:?}"
    );
    let stages: Vec<&str> = rows[1..]
        .iter()
        .map(|r| r.split(',').rev().nth(2).unwrap())
        .collect();
    assert_eq!(stages, ["1", "2", "3"], "one stage after another: {rows:?}");
    let config = std::fs::read_to_string(straight.join("config.toml")).unwrap();
    assert!(
        config.contains("algo = \"mamic\"") && config.contains("subgoals.safetensors"),
        "the run's config names F: {config}"
    );

    // kill -9 after the first epoch, then --resume: the same metrics, and F was not made
    // again (the cache holds it).
    let mut child = Command::new(env!("CARGO_BIN_EXE_mamic"))
        .args(as_str(&args(&killed)))
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while metrics_without_wall_clock(&killed).len() < 2 {
        assert!(start.elapsed() < Duration::from_secs(300), "no first epoch");
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(!out.status.success(), "killed before the end");
    let first = String::from_utf8_lossy(&out.stderr);
    assert!(
        !first.contains("scripted-expert demonstrations"),
        "the second run reuses the cached F: {first}"
    );
    assert!(metrics_without_wall_clock(&killed).len() - 1 < 3, "killed before its last epoch");
    ok(&mamic(&["train", "--resume", killed.to_str().unwrap()]));
    assert_eq!(metrics_without_wall_clock(&killed), rows, "resumed to the same metrics");
    // Each epoch's picture is of the stage it learnt, the same after the resume.
    for file in [
        "goals/epoch_0001.png",
        "goals/epoch_0002.png",
        "goals/epoch_0003.png",
        "goals.gif",
    ] {
        assert!(
            std::fs::read(straight.join(file)).unwrap() == std::fs::read(killed.join(file)).unwrap(),
            "{file} differs after the resume"
        );
    }

    // eval through the stages, from the best checkpoint (policy and F).
    let text = ok(&mamic(&[
        "eval",
        straight.to_str().unwrap(),
        "--episodes",
        "3",
        "--json",
    ]));
    assert!(
        text.contains("\"success_rate\"") && text.contains("\"subgoals_reached\":["),
        "{text}"
    );
    std::fs::remove_dir_all(dir).ok();
}
