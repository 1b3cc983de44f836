//! End-to-end: the real `mamic` command line, driven in-process, writing real files.
use mamic_io::demo_io::read_demos;
use mamic_sim::expert::{expert_for, run_episode};
use mamic_sim::{FetchEnv, SceneConfig, SceneKind};
use std::path::PathBuf;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("mamic-e2e-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn demo_writes_mcap_that_reads_back_into_the_same_trajectories() {
    let dir = scratch("demo");
    let out = dir.join("push.mcap");
    mamic_cli::run_args([
        "mamic",
        "demo",
        "push",
        "--episodes",
        "3",
        "--seed",
        "10",
        "-o",
        out.to_str().unwrap(),
    ])
    .unwrap();
    let demos = read_demos(&out).unwrap();
    assert_eq!(demos.len(), 3);
    let mut env = FetchEnv::new(SceneConfig::new(SceneKind::Push));
    let mut expert = expert_for(SceneKind::Push);
    for (i, d) in demos.iter().enumerate() {
        let again = run_episode(&mut env, expert.as_mut(), 10 + i as u64).unwrap();
        assert_eq!(*d, again, "episode {i} differs after the MCAP round trip");
        assert_eq!(d.len(), 50);
        assert_eq!(d.observations.len(), 51);
    }
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn render_draws_png_and_gif() {
    let dir = scratch("render");
    let png = dir.join("frame.png");
    let gif = dir.join("episode.gif");
    mamic_cli::run_args([
        "mamic",
        "render",
        "receptor",
        "--seed",
        "1",
        "-o",
        png.to_str().unwrap(),
        "--width",
        "320",
        "--height",
        "240",
    ])
    .unwrap();
    mamic_cli::run_args([
        "mamic",
        "render",
        "pick_and_place",
        "--expert",
        "-o",
        gif.to_str().unwrap(),
        "--width",
        "160",
        "--height",
        "120",
    ])
    .unwrap();
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&png).unwrap()));
    let info = decoder.read_info().unwrap().info().clone();
    assert_eq!((info.width, info.height), (320, 240));
    let mut frames = 0;
    let mut gif_decoder = gif::DecodeOptions::new()
        .read_info(std::fs::File::open(&gif).unwrap())
        .unwrap();
    while gif_decoder.read_next_frame().unwrap().is_some() {
        frames += 1;
    }
    assert_eq!(frames, 51, "one frame after reset and one per step");
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn record_writes_a_foxglove_episode() {
    let dir = scratch("record");
    let out = dir.join("episode.mcap");
    mamic_cli::run_args([
        "mamic",
        "record",
        "slide",
        "--expert",
        "-o",
        out.to_str().unwrap(),
    ])
    .unwrap();
    let bytes = std::fs::read(&out).unwrap();
    let mut schemas = std::collections::BTreeSet::new();
    let mut messages = 0;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        schemas.insert(m.channel.schema.as_ref().unwrap().name.clone());
        messages += 1;
    }
    assert!(
        schemas.contains("foxglove.SceneUpdate") && schemas.contains("foxglove.FrameTransforms"),
        "{schemas:?}"
    );
    assert_eq!(messages, 2 * 51, "a scene update and a transform per frame");
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn bad_command_lines_are_errors_naming_the_problem() {
    let e = mamic_cli::run_args(["mamic", "demo", "shove", "-o", "/tmp/x.mcap"])
        .unwrap_err()
        .to_string();
    assert!(e.contains("shove") && e.contains("pick_and_place"), "{e}");
    let e = mamic_cli::run_args(["mamic", "render", "push", "-o", "/tmp/x.bmp"])
        .unwrap_err()
        .to_string();
    assert!(e.contains(".png or .gif"), "{e}");
    let e = mamic_cli::run_args([
        "mamic",
        "demo",
        "pick_and_place",
        "--air-goals",
        "sometimes",
        "-o",
        "/tmp/x.mcap",
    ])
    .unwrap_err()
    .to_string();
    assert!(e.contains("sometimes") && e.contains("always"), "{e}");
}
