//! `mamic sweep` through the real binary: each point is the `mamic train` run by hand, a
//! sweep killed with SIGKILL (its children too) and run again ends with the same
//! metrics, a finished sweep runs nothing, and bad specs are refused before anything is
//! written.
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant, SystemTime};

mod common;
use common::*;

fn scratch(name: &str) -> PathBuf {
    common::scratch("mamic-sweep", name)
}

/// The tiny reach budget of every test point: 1 worker, epochs of 2 cycles, 2 test
/// episodes, a small batch.
const TINY: [&str; 4] = [
    "run.workers=1",
    "schedule.cycles_per_epoch=2",
    "schedule.test_episodes_per_worker=2",
    "ddpg.batch_size=64",
];

/// A spec under `dir` (root `dir/root`) with the tiny budget as its common overrides,
/// then `grids`; returns the spec's path and the root.
fn write_spec(dir: &Path, epochs: usize, grids: &str) -> (PathBuf, PathBuf) {
    let root = dir.join("root");
    let mut text = format!("root = {:?}\nepochs = {epochs}\n[set]\n", root.to_str().unwrap());
    for assignment in TINY {
        let (field, value) = assignment.split_once('=').unwrap();
        text.push_str(&format!("{field:?} = {value}\n"));
    }
    text.push_str(grids);
    let spec = dir.join("spec.toml");
    std::fs::write(&spec, text).unwrap();
    (spec, root)
}

/// Two points: reach with HER, and reach with HER and a larger batch (a named override set).
const TWO_POINTS: &str = r#"
[[grid]]
scenes = ["reach"]
algos = ["her"]
seeds = [3]
[grid.overrides.plain]
[grid.overrides.b128]
"ddpg.batch_size" = 128
"#;

fn sweep(spec: &Path, extra: &[&str]) -> Output {
    mamic(&[&["sweep", spec.to_str().unwrap()], extra].concat())
}

fn epochs_in(dir: &Path) -> usize {
    std::fs::read_to_string(dir.join("metrics.csv"))
        .map(|t| t.lines().count().saturating_sub(1))
        .unwrap_or(0)
}

#[test]
fn each_point_is_the_mamic_train_run_by_hand() {
    let dir = scratch("by-hand");
    let (spec, root) = write_spec(&dir, 2, TWO_POINTS);
    let text = ok(&sweep(&spec, &["--jobs", "2"]));
    assert!(text.contains("2 points done"), "{text}");
    for (name, batch) in [("reach-her-plain-seed3", "64"), ("reach-her-b128-seed3", "128")] {
        let hand = dir.join(format!("hand-{name}"));
        let batch = format!("ddpg.batch_size={batch}");
        // By hand as one would type it: --workers, not --set run.workers; the same config.
        ok(&mamic(&[
            "train",
            "reach",
            "--algo",
            "her",
            "--seed",
            "3",
            "--epochs",
            "2",
            "--workers",
            "1",
            "--set",
            "schedule.cycles_per_epoch=2",
            "--set",
            "schedule.test_episodes_per_worker=2",
            "--set",
            &batch,
            "--out",
            hand.to_str().unwrap(),
        ]));
        let point = root.join(name);
        let config = |d: &Path| std::fs::read_to_string(d.join("config.toml")).unwrap();
        assert_eq!(config(&point), config(&hand), "{name}: config.toml");
        let (got, want) = (metrics_without_wall_clock(&point), metrics_without_wall_clock(&hand));
        assert_eq!(got.len(), 3, "{name}: header and two epochs: {got:?}");
        assert_eq!(got, want, "{name}: metrics.csv");
    }
    // The two points differ in their batch: their runs differ (the comparison above can fail).
    assert_ne!(
        metrics_without_wall_clock(&root.join("reach-her-plain-seed3")),
        metrics_without_wall_clock(&root.join("reach-her-b128-seed3"))
    );

    // The spec changed under a finished sweep: the directories hold other points' runs,
    // and the first point listed (override sets go by name: b128 before plain) is named.
    let before = std::fs::read(root.join("reach-her-b128-seed3/metrics.csv")).unwrap();
    let changed = std::fs::read_to_string(&spec)
        .unwrap()
        .replace("\"schedule.cycles_per_epoch\" = 2", "\"schedule.cycles_per_epoch\" = 3");
    std::fs::write(&spec, changed).unwrap();
    let err = refused(&sweep(&spec, &[]));
    assert!(
        err.contains("reach-her-b128-seed3")
            && err.contains("holds a run of another point")
            && err.contains("`schedule.cycles_per_epoch` = 2")
            && err.contains("the point has 3"),
        "{err}"
    );
    assert_eq!(
        std::fs::read(root.join("reach-her-b128-seed3/metrics.csv")).unwrap(),
        before,
        "nothing is overwritten"
    );
    std::fs::remove_dir_all(dir).ok();
}

/// The modification times of every point's run files.
fn stamps(root: &Path, names: &[&str]) -> Vec<SystemTime> {
    names
        .iter()
        .flat_map(|n| {
            ["metrics.csv", "checkpoint_latest.safetensors", "config.toml"]
                .map(|f| std::fs::metadata(root.join(n).join(f)).unwrap().modified().unwrap())
        })
        .collect()
}

#[test]
fn a_sweep_killed_with_sigkill_and_run_again_ends_with_the_same_metrics() {
    const EPOCHS: usize = 3;
    // In the order they run: override sets go by name.
    let names = ["reach-her-b128-seed3", "reach-her-plain-seed3"];
    let straight = scratch("straight");
    let (spec, straight_root) = write_spec(&straight, EPOCHS, TWO_POINTS);
    ok(&sweep(&spec, &["--jobs", "1"]));

    let killed = scratch("killed");
    let (spec, root) = write_spec(&killed, EPOCHS, TWO_POINTS);
    // Its own process group, so that one kill takes the sweep and its children.
    let mut child = Command::new(env!("CARGO_BIN_EXE_mamic"))
        .args(["sweep", spec.to_str().unwrap(), "--jobs", "1"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .process_group(0)
        .spawn()
        .unwrap();
    let first = root.join(names[0]);
    let start = Instant::now();
    while epochs_in(&first) < 1 {
        assert!(
            start.elapsed() < Duration::from_secs(300),
            "the first epoch never finished"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let group = format!("-{}", child.id());
    let status = Command::new("kill")
        .args(["-KILL", "--", &group])
        .status()
        .unwrap();
    assert!(status.success());
    assert!(!child.wait().unwrap().success(), "the sweep was killed");
    let done_when_killed = epochs_in(&first);
    assert!(
        done_when_killed < EPOCHS,
        "killed after {done_when_killed} epochs"
    );

    let listed = ok(&sweep(&spec, &["--dry-run"]));
    let line = |name: &str| {
        listed
            .lines()
            .find(|l| l.contains(name))
            .unwrap_or_else(|| panic!("{name} listed: {listed}"))
            .to_string()
    };
    assert!(
        line(names[0]).trim_start().starts_with("partial"),
        "{listed}"
    );
    assert!(line(names[1]).trim_start().starts_with("new"), "{listed}");
    assert!(
        !root.join(names[1]).join("config.toml").exists(),
        "--dry-run runs nothing"
    );

    let text = ok(&sweep(&spec, &["--jobs", "1"]));
    assert!(
        text.contains(&format!("resumed {}", names[0]))
            && text.contains(&format!("started {}", names[1])),
        "{text}"
    );
    for name in names {
        assert_eq!(
            metrics_without_wall_clock(&root.join(name)),
            metrics_without_wall_clock(&straight_root.join(name)),
            "{name}"
        );
        assert_eq!(epochs_in(&root.join(name)), EPOCHS);
    }

    // A finished sweep again: nothing runs, no file is touched.
    let before = stamps(&root, &names);
    let text = ok(&sweep(&spec, &[]));
    assert!(text.contains("nothing to run"), "{text}");
    assert_eq!(stamps(&root, &names), before);
    let listed = ok(&sweep(&spec, &["--dry-run"]));
    assert_eq!(
        listed.lines().filter(|l| l.trim_start().starts_with("done")).count(),
        2,
        "{listed}"
    );

    // A finished sweep of a smaller budget, its spec's `epochs` raised: its points are
    // partial, and resumed they end as the sweep made with the larger budget.
    let shorter = scratch("shorter");
    let (spec, root) = write_spec(&shorter, EPOCHS - 1, TWO_POINTS);
    ok(&sweep(&spec, &["--jobs", "1"]));
    let (spec, _) = write_spec(&shorter, EPOCHS, TWO_POINTS);
    let listed = ok(&sweep(&spec, &["--dry-run"]));
    assert_eq!(
        listed.lines().filter(|l| l.trim_start().starts_with("partial")).count(),
        2,
        "{listed}"
    );
    let text = ok(&sweep(&spec, &["--jobs", "1"]));
    for name in names {
        assert!(text.contains(&format!("resumed {name}")), "{text}");
        assert_eq!(
            metrics_without_wall_clock(&root.join(name)),
            metrics_without_wall_clock(&straight_root.join(name)),
            "{name}: extended from {} to {EPOCHS} epochs",
            EPOCHS - 1
        );
        let config = |r: &Path| std::fs::read_to_string(r.join(name).join("config.toml")).unwrap();
        assert_eq!(config(&root), config(&straight_root), "{name}: config.toml");
    }
    std::fs::remove_dir_all(straight).ok();
    std::fs::remove_dir_all(killed).ok();
    std::fs::remove_dir_all(shorter).ok();
}

#[test]
fn bad_specs_are_refused_naming_the_point_and_the_field_with_nothing_written() {
    let dir = scratch("bad");
    let cases: [(&str, &str, &[&str]); 6] = [
        (
            "unknown scene",
            "[[grid]]\nscenes = [\"reach\", \"pushh\"]\nalgos = [\"her\"]\nseeds = [0]\n",
            &["point pushh-her-seed0", "scene.name", "\"pushh\""],
        ),
        (
            "unknown algo",
            "[[grid]]\nscenes = [\"reach\"]\nalgos = [\"her\", \"hre\"]\nseeds = [0]\n",
            &["point reach-hre-seed0", "--algo", "\"hre\""],
        ),
        (
            "unknown field in an override set",
            "[[grid]]\nscenes = [\"reach\"]\nalgos = [\"her\"]\nseeds = [0]\n\
             [grid.overrides.a]\n\"ddpg.batch_size\" = 32\n\
             [grid.overrides.b]\n\"ddpg.bach_size\" = 32\n",
            &["point reach-her-b-seed0", "ddpg.bach_size=32", "unknown field"],
        ),
        (
            "a value out of range",
            "[[grid]]\nscenes = [\"reach\"]\nalgos = [\"her\"]\nseeds = [0]\n\
             [grid.overrides.big]\n\"ddpg.gamma\" = 2.0\n",
            &["point reach-her-big-seed0", "ddpg.gamma"],
        ),
        (
            "two points with one directory",
            "[[grid]]\nscenes = [\"reach\"]\nalgos = [\"her\"]\nseeds = [0, 1]\n\
             [[grid]]\nscenes = [\"reach\"]\nalgos = [\"her\", \"ddpg\"]\nseeds = [1]\n",
            &["point reach-her-seed1 (grid 1)", "(grid 2)", "one run directory"],
        ),
        (
            "an unknown key of the spec",
            "[[grid]]\nscenes = [\"reach\"]\nalgos = [\"her\"]\nseed = [0]\n",
            &["unknown field `seed`"],
        ),
    ];
    for (what, grids, expected) in cases {
        let (spec, root) = write_spec(&dir, 2, grids);
        for extra in [&[][..], &["--dry-run"][..]] {
            let err = refused(&sweep(&spec, extra));
            for part in expected {
                assert!(err.contains(part), "{what}: {part:?} not in {err}");
            }
            assert!(err.contains("spec.toml"), "{what}: the spec is named: {err}");
            assert_eq!(err.lines().count(), 1, "{what}: one line: {err}");
            assert!(!root.exists(), "{what}: nothing written");
        }
    }
    // The grid's axes are not overrides: a point's name says what it runs.
    let (spec, root) = write_spec(
        &dir,
        2,
        "[[grid]]\nscenes = [\"reach\"]\nalgos = [\"her\"]\nseeds = [0]\n\
         [grid.overrides.x]\n\"run.seed\" = 4\n",
    );
    let err = refused(&sweep(&spec, &[]));
    assert!(err.contains("`run.seed`") && err.contains("`seeds`"), "{err}");
    assert!(!root.exists());
    // A directory under the root that is not a run is not overwritten.
    let (spec, root) = write_spec(
        &dir,
        2,
        "[[grid]]\nscenes = [\"reach\"]\nalgos = [\"her\"]\nseeds = [0]\n",
    );
    std::fs::create_dir_all(root.join("reach-her-seed0")).unwrap();
    std::fs::write(root.join("reach-her-seed0/notes.txt"), "mine").unwrap();
    let err = refused(&sweep(&spec, &[]));
    assert!(
        err.contains("point reach-her-seed0") && err.contains("holds no mamic run"),
        "{err}"
    );
    assert_eq!(
        std::fs::read_dir(&root).unwrap().count(),
        1,
        "no log, no run beside it"
    );
    std::fs::remove_dir_all(dir).ok();
}
