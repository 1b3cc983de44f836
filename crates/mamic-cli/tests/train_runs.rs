//! `mamic train` / `mamic eval` through the real binary: the run directory, kill -9 and
//! resume, and bad input.
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

mod common;
use common::*;

fn scratch(name: &str) -> PathBuf {
    common::scratch("mamic-train", name)
}

/// A tiny reach budget: epochs of 3 cycles, 2 test episodes.
fn tiny_reach(out: &Path, epochs: &str) -> Vec<String> {
    let out = out.to_str().unwrap().to_string();
    [
        "train",
        "reach",
        "--epochs",
        epochs,
        "--workers",
        "1",
        "--seed",
        "3",
        "--set",
        "schedule.cycles_per_epoch=3",
        "--set",
        "schedule.test_episodes_per_worker=2",
        "--out",
        &out,
    ]
    .iter()
    .map(|s| s.to_string())
    .collect()
}

/// A tiny micro curriculum on push_hard: like `tiny_reach`, with a GAN that trains 10
/// iterations after every 30 updates (4 times an epoch) and an alpha that rises after
/// every epoch with generated goals, so that a resume must restore all of it.
fn tiny_micro(algo: &str, out: &Path, epochs: &str) -> Vec<String> {
    let mut args = tiny_reach(out, epochs);
    args[1] = "push_hard".into();
    for extra in [
        "--algo",
        algo,
        "--set",
        "curriculum.gan_every_updates=30",
        "--set",
        "curriculum.gan_iterations=10",
        "--set",
        "curriculum.alpha_threshold=0",
        "--set",
        "curriculum.alpha_epochs=1",
    ] {
        args.push(extra.into());
    }
    args
}

#[test]
fn train_writes_every_file_and_eval_reads_them() {
    let dir = scratch("files");
    let run = dir.join("run");
    let args = tiny_reach(&run, "2");
    let text = ok(&mamic(&args.iter().map(String::as_str).collect::<Vec<_>>()));
    assert!(
        text.contains("epoch   2"),
        "epoch lines are printed: {text}"
    );
    for file in [
        "config.toml",
        "metrics.csv",
        "learning_curve.svg",
        "checkpoint_latest.safetensors",
        "checkpoint_best.safetensors",
    ] {
        assert!(run.join(file).is_file(), "{file} missing");
    }
    assert!(
        !run.join("goals").exists() && !run.join("goals.gif").exists(),
        "HER has no curriculum goals to draw"
    );
    let rows = metrics_without_wall_clock(&run);
    assert_eq!(rows.len(), 3, "header and two epochs: {rows:?}");
    assert!(rows[0].starts_with("epoch,env_steps,updates,test_success"));
    assert!(
        rows[2].starts_with("2,600,240,"),
        "2 epochs x 3 cycles x 2 episodes x 50 steps, 40 updates per cycle: {}",
        rows[2]
    );
    let config = std::fs::read_to_string(run.join("config.toml")).unwrap();
    let parsed = mamic_core::TrainConfig::from_toml(&config, "config.toml").unwrap();
    assert_eq!(
        (
            parsed.scene.name.as_str(),
            parsed.run.seed,
            parsed.run.workers,
            parsed.schedule.epochs
        ),
        ("reach", 3, 1, 2)
    );
    assert!(std::fs::read_to_string(run.join("learning_curve.svg"))
        .unwrap()
        .starts_with("<svg"));

    let (mcap, gif) = (dir.join("eval.mcap"), dir.join("eval.gif"));
    let text = ok(&mamic(&[
        "eval",
        run.to_str().unwrap(),
        "--episodes",
        "3",
        "--record",
        mcap.to_str().unwrap(),
        "--render",
        gif.to_str().unwrap(),
    ]));
    assert!(
        text.contains("success rate") && text.contains("over 3 deterministic episodes"),
        "{text}"
    );
    assert!(
        std::fs::metadata(&mcap).unwrap().len() > 1000
            && std::fs::metadata(&gif).unwrap().len() > 1000
    );
    // A run directory is never overwritten by a new run.
    let err = refused(&mamic(&args.iter().map(String::as_str).collect::<Vec<_>>()));
    assert!(
        err.contains("already holds a run") && err.contains("--resume"),
        "{err}"
    );
    std::fs::remove_dir_all(dir).ok();
}

/// Runs `args` (a run into `killed`), kills it with SIGKILL after its first epoch,
/// resumes it, and returns how many epochs it had finished when killed.
fn kill_after_an_epoch_and_resume(args: &[String], killed: &Path, epochs: usize) -> usize {
    let mut child = Command::new(env!("CARGO_BIN_EXE_mamic"))
        .args(args)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while !killed.join("metrics.csv").exists() || metrics_without_wall_clock(killed).len() < 2 {
        assert!(
            start.elapsed() < Duration::from_secs(300),
            "the first epoch never finished"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().unwrap(); // SIGKILL
    let status = child.wait().unwrap();
    assert!(!status.success(), "the run was killed before it finished");
    let partial = metrics_without_wall_clock(killed).len() - 1;
    assert!(partial < epochs, "killed after {partial} epochs");
    let text = ok(&mamic(&["train", "--resume", killed.to_str().unwrap()]));
    assert!(text.contains("resuming"), "{text}");
    partial
}

#[test]
fn a_micro_g_run_killed_with_sigkill_resumes_to_the_same_metrics() {
    let dir = scratch("resume-micro");
    let (straight, again, killed) = (dir.join("straight"), dir.join("again"), dir.join("killed"));
    let text = ok(&mamic(
        &tiny_micro("micro-g", &straight, "3")
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>(),
    ));
    assert!(
        text.contains("DDPG+micro-g") && text.contains("alpha 0.100"),
        "{text}"
    );
    let rows = metrics_without_wall_clock(&straight);
    assert!(
        rows[0].ends_with("alpha,gen_success,gen_feasible,gen_to_desired,gen_to_achieved"),
        "{rows:?}"
    );
    ok(&mamic(
        &tiny_micro("micro-g", &again, "3")
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>(),
    ));
    assert_eq!(
        metrics_without_wall_clock(&again),
        rows,
        "same seed, same metrics"
    );
    let partial = kill_after_an_epoch_and_resume(&tiny_micro("micro-g", &killed, "3"), &killed, 3);
    assert_eq!(
        metrics_without_wall_clock(&killed),
        rows,
        "resumed after {partial} epochs"
    );
    // The pictures too: those drawn before the kill and after the resume, and the
    // animation the resumed process assembled from both.
    for file in [
        "goals/epoch_0001.png",
        "goals/epoch_0002.png",
        "goals/epoch_0003.png",
        "goals.gif",
    ] {
        assert!(
            std::fs::read(straight.join(file)).unwrap()
                == std::fs::read(killed.join(file)).unwrap(),
            "{file} differs after the resume"
        );
    }
    std::fs::remove_dir_all(dir).ok();
}

/// Decodes a PNG: (width, height, RGB pixels).
fn read_png(path: &Path) -> (u32, u32, Vec<u8>) {
    let file = std::io::BufReader::new(std::fs::File::open(path).unwrap());
    let mut reader = png::Decoder::new(file).read_info().unwrap();
    let mut pixels = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut pixels).unwrap();
    assert_eq!(
        (info.color_type, info.bit_depth),
        (png::ColorType::Rgb, png::BitDepth::Eight)
    );
    pixels.truncate(info.buffer_size());
    (info.width, info.height, pixels)
}

#[test]
fn a_curriculum_run_draws_its_goals_each_epoch_and_animates_them() {
    let dir = scratch("pictures");
    let run = dir.join("run");
    let mut args = tiny_micro("micro-g", &run, "2");
    args.extend(["--set".into(), "schedule.cycles_per_epoch=2".into()]);
    ok(&mamic(&args.iter().map(String::as_str).collect::<Vec<_>>()));
    let names: Vec<String> = std::fs::read_dir(run.join("goals"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect::<std::collections::BTreeSet<_>>()
        .into_iter()
        .collect();
    assert_eq!(
        names,
        ["epoch_0001.png", "epoch_0002.png"],
        "one per epoch, no temporary files"
    );
    let mut pictures = Vec::new();
    for name in &names {
        let (width, height, pixels) = read_png(&run.join("goals").join(name));
        assert_eq!((width, height), (960, 480), "{name}");
        // Below the caption and legend: dots of each kind, by their dominant channel
        // (desired red, achieved blue, generated green; the panels are grey).
        let below = &pixels[(100 * width * 3) as usize..];
        let count = |channel: usize| {
            below
                .chunks_exact(3)
                .filter(|p| (0..3).all(|c| c == channel || p[channel] as i32 > p[c] as i32 + 40))
                .count()
        };
        let (red, green, blue) = (count(0), count(1), count(2));
        assert!(
            red > 0 && blue > 0 && green > 0,
            "{name}: {red} red, {green} green, {blue} blue"
        );
        pictures.push(pixels);
    }
    assert!(
        pictures[0] != pictures[1],
        "the second epoch's picture is its own"
    );
    let mut options = gif::DecodeOptions::new();
    options.set_color_output(gif::ColorOutput::RGBA);
    let mut decoder = options
        .read_info(std::fs::File::open(run.join("goals.gif")).unwrap())
        .unwrap();
    assert_eq!((decoder.width(), decoder.height()), (960, 480));
    let mut frames = 0;
    while decoder.read_next_frame().unwrap().is_some() {
        frames += 1;
    }
    assert_eq!(frames, 2, "the animation has every epoch");
    // What a process killed while writing a picture leaves is removed on resume, and
    // nothing else.
    let stale = [
        run.join("goals/.epoch_0003.png.4242.0.tmp"),
        run.join(".goals.gif.4242.1.tmp"),
    ];
    let kept = run.join("goals/notes.txt");
    for file in stale.iter().chain([&kept]) {
        std::fs::write(file, b"x").unwrap();
    }
    ok(&mamic(&["train", "--resume", run.to_str().unwrap()]));
    assert!(stale.iter().all(|f| !f.exists()) && kept.exists());
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn a_run_killed_with_sigkill_resumes_to_the_same_metrics() {
    let dir = scratch("resume");
    let (straight, killed) = (dir.join("straight"), dir.join("killed"));
    let a = tiny_reach(&straight, "4");
    ok(&mamic(&a.iter().map(String::as_str).collect::<Vec<_>>()));

    let b = tiny_reach(&killed, "4");
    let partial = kill_after_an_epoch_and_resume(&b, &killed, 4);
    assert_eq!(
        metrics_without_wall_clock(&killed),
        metrics_without_wall_clock(&straight),
        "resumed after {partial} epochs"
    );
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn a_finished_run_resumed_with_more_epochs_is_the_run_started_with_them() {
    let dir = scratch("extend");
    let args = |out: &Path, epochs: &str| tiny_reach(out, epochs);
    let run = |a: Vec<String>| ok(&mamic(&a.iter().map(String::as_str).collect::<Vec<_>>()));
    let (three, four, extended) = (dir.join("three"), dir.join("four"), dir.join("extended"));
    run(args(&three, "3"));
    run(args(&four, "4"));
    run(args(&extended, "2"));
    let config = |d: &Path| std::fs::read_to_string(d.join("config.toml")).unwrap();
    let resume = |extra: &[&str]| {
        mamic(&[&["train", "--resume", extended.to_str().unwrap()], extra].concat())
    };

    // Below the epochs done: refused, naming both, and the run is left as it was.
    let before = (config(&extended), metrics_without_wall_clock(&extended));
    let err = refused(&resume(&["--epochs", "1"]));
    assert!(
        err.contains("--epochs 1") && err.contains("below the 2 epochs"),
        "{err}"
    );
    assert_eq!((config(&extended), metrics_without_wall_clock(&extended)), before);

    let text = ok(&resume(&["--epochs", "3"]));
    assert!(text.contains("resuming") && text.contains("at epoch 2 of 3"), "{text}");
    assert_eq!(config(&extended), config(&three), "config.toml holds the new budget");
    assert_eq!(
        metrics_without_wall_clock(&extended),
        metrics_without_wall_clock(&three),
        "extended from 2 to 3 epochs"
    );

    // What a run killed right after `--epochs` rewrote its config.toml leaves: a budget
    // there above its checkpoint's. A plain --resume goes on to config.toml's.
    std::fs::write(
        extended.join("config.toml"),
        config(&extended).replace("\nepochs = 3\n", "\nepochs = 4\n"),
    )
    .unwrap();
    assert_eq!(config(&extended), config(&four));
    ok(&resume(&[]));
    assert_eq!(
        metrics_without_wall_clock(&extended),
        metrics_without_wall_clock(&four),
        "extended from 3 to 4 epochs through config.toml"
    );
    assert_ne!(
        metrics_without_wall_clock(&three),
        metrics_without_wall_clock(&four),
        "4 epochs are not 3 (the comparisons above can fail)"
    );
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn bad_training_input_is_a_clear_error() {
    let dir = scratch("bad");
    let config = dir.join("bad.toml");
    std::fs::write(&config, "[ddpg]\nbatch_sise = 128\n").unwrap();
    let out_dir = dir.join("never");
    let err = refused(&mamic(&[
        "train",
        "reach",
        "--config",
        config.to_str().unwrap(),
        "--out",
        out_dir.to_str().unwrap(),
    ]));
    assert!(
        err.contains("bad.toml") && err.contains("batch_sise"),
        "{err}"
    );
    assert!(!out_dir.exists(), "nothing is written for a bad config");
    std::fs::write(&config, "[schedule]\nepochs = \"many\"\n").unwrap();
    let err = refused(&mamic(&[
        "train",
        "reach",
        "--config",
        config.to_str().unwrap(),
        "--out",
        out_dir.to_str().unwrap(),
    ]));
    assert!(err.contains("epochs"), "{err}");
    let err = refused(&mamic(&[
        "train",
        "reach",
        "--set",
        "ddpg.gamma=2",
        "--out",
        out_dir.to_str().unwrap(),
    ]));
    assert!(err.contains("ddpg.gamma"), "{err}");
    // An unknown algorithm or curriculum field names itself.
    let err = refused(&mamic(&[
        "train",
        "push_hard",
        "--algo",
        "micro-x",
        "--out",
        out_dir.to_str().unwrap(),
    ]));
    assert!(err.contains("micro-x") && err.contains("micro-g"), "{err}");
    std::fs::write(
        &config,
        "algo = \"micro-g\"\n[curriculum]\nalpha_stepp = 0.2\n",
    )
    .unwrap();
    let err = refused(&mamic(&[
        "train",
        "push_hard",
        "--config",
        config.to_str().unwrap(),
        "--out",
        out_dir.to_str().unwrap(),
    ]));
    assert!(
        err.contains("bad.toml") && err.contains("alpha_stepp"),
        "{err}"
    );
    let err = refused(&mamic(&[
        "train",
        "push_hard",
        "--algo",
        "micro-g",
        "--set",
        "curriculum.alpha_threshold=1.5",
        "--out",
        out_dir.to_str().unwrap(),
    ]));
    assert!(err.contains("curriculum.alpha_threshold"), "{err}");
    // A malformed device, and a well-formed one that this machine lacks (no machine has
    // a hundred GPUs).
    for (device, says) in [("gpu", "\"gpu\""), ("cuda:99", "CUDA device")] {
        let err = refused(&mamic(&[
            "train",
            "reach",
            "--device",
            device,
            "--out",
            out_dir.to_str().unwrap(),
        ]));
        assert!(err.contains("run.device") && err.contains(says), "{err}");
    }
    assert!(
        !out_dir.exists(),
        "nothing is written for a device that cannot be used"
    );

    let err = refused(&mamic(&[
        "eval",
        dir.join("nothing.safetensors").to_str().unwrap(),
    ]));
    assert!(
        err.contains("nothing.safetensors") && err.contains("no such file"),
        "{err}"
    );
    let err = refused(&mamic(&[
        "eval",
        dir.join("nothing.safetensors").to_str().unwrap(),
        "--record",
        "/nonexistent-dir/episode.mcap",
    ]));
    assert!(
        err.contains("--record /nonexistent-dir/episode.mcap: no directory"),
        "an unwritable output is found before the checkpoint is read: {err}"
    );
    let corrupt = dir.join("corrupt.safetensors");
    std::fs::write(&corrupt, b"\x10\0\0\0\0\0\0\0garbage that is long enough").unwrap();
    let err = refused(&mamic(&["eval", corrupt.to_str().unwrap()]));
    assert!(
        err.contains("corrupt.safetensors") && err.contains("corrupt"),
        "{err}"
    );
    // A run directory of an earlier mamic: its checkpoints are refused with what to do.
    let old_run = dir.join("old-run");
    std::fs::create_dir_all(&old_run).unwrap();
    std::fs::write(
        old_run.join("checkpoint_latest.mamic"),
        b"MAMICKP1\x02\0\0\0\0\0\0\0{}",
    )
    .unwrap();
    for args in [
        vec!["eval", old_run.to_str().unwrap()],
        vec!["train", "--resume", old_run.to_str().unwrap()],
    ] {
        let err = refused(&mamic(&args));
        assert!(
            err.contains("checkpoint_latest.mamic")
                && err.contains("MAMICKP1")
                && err.contains("git worktree"),
            "{args:?}: {err}"
        );
    }
    let empty = dir.join("empty-run");
    std::fs::create_dir_all(&empty).unwrap();
    let err = refused(&mamic(&["train", "--resume", empty.to_str().unwrap()]));
    assert!(
        err.contains("checkpoint_latest.safetensors") && err.contains("nothing to resume"),
        "{err}"
    );
    std::fs::remove_dir_all(dir).ok();
}
