//! Records a short hand-made episode (no physics) to an MCAP file, for checking the
//! Foxglove output without running the simulator:
//!
//! ```text
//! cargo run -q -p mamic-io --example record_sample -- [OUT]   # default target/mcap-check/episode.mcap
//! ```
//!
//! `tests/python/test_mcap_foxglove.py` runs this and reads the file with the official
//! Python `mcap` package. Open the file in Foxglove's 3D panel to see the scene.

use std::f32::consts::FRAC_PI_2;
use std::path::PathBuf;

use mamic_io::record::EpisodeRecorder;
use mamic_sim::snapshot::{SceneSnapshot, ShapeInstance, ShapeKind};

const FRAMES: usize = 25;
const STEP_SECONDS: f64 = 0.04;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::env::args().nth(1).map_or_else(
        || PathBuf::from("target/mcap-check/episode.mcap"),
        PathBuf::from,
    );
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)?;
    }
    let mut recorder = EpisodeRecorder::create_with_metadata(
        &out,
        &[
            ("scene", "push"),
            ("seed", "0"),
            ("source", "record_sample"),
        ],
    )?;
    for i in 0..FRAMES {
        recorder.write_frame(&frame(i))?;
    }
    recorder.finish()?;
    println!("wrote {FRAMES} frames to {}", out.display());
    Ok(())
}

/// Frame `i`: the gripper pushes the object towards the target along +x.
fn frame(i: usize) -> SceneSnapshot {
    let progress = i as f32 / (FRAMES - 1) as f32;
    let object_x = 1.25 + 0.15 * progress;
    let grey = [0.6, 0.6, 0.65, 1.0];
    let shapes = vec![
        shape(
            "table",
            ShapeKind::Box {
                half_extents: [0.25, 0.35, 0.2],
            },
            [1.3, 0.75, 0.2],
            IDENTITY,
            [0.55, 0.4, 0.3, 1.0],
        ),
        shape(
            "arm/shoulder_link/0",
            ShapeKind::Capsule {
                radius: 0.06,
                half_height: 0.12,
            },
            [0.9, 0.75, 0.75],
            IDENTITY,
            grey,
        ),
        // A forearm lying along x: the capsule's z axis turned a quarter turn about y.
        shape(
            "arm/forearm_link/0",
            ShapeKind::Capsule {
                radius: 0.04,
                half_height: 0.15,
            },
            [object_x - 0.25, 0.75, 0.6],
            about_y(FRAC_PI_2),
            grey,
        ),
        shape(
            "arm/wrist_link/0",
            ShapeKind::Cylinder {
                radius: 0.035,
                half_height: 0.03,
            },
            [object_x - 0.07, 0.75, 0.5],
            IDENTITY,
            grey,
        ),
        shape(
            "gripper/left_finger",
            ShapeKind::Box {
                half_extents: [0.01, 0.005, 0.03],
            },
            [object_x - 0.04, 0.77, 0.44],
            IDENTITY,
            grey,
        ),
        shape(
            "gripper/right_finger",
            ShapeKind::Box {
                half_extents: [0.01, 0.005, 0.03],
            },
            [object_x - 0.04, 0.73, 0.44],
            IDENTITY,
            grey,
        ),
        shape(
            "object",
            ShapeKind::Box {
                half_extents: [0.025; 3],
            },
            [object_x, 0.75, 0.425],
            IDENTITY,
            [0.1, 0.3, 0.9, 1.0],
        ),
        shape(
            "target",
            ShapeKind::Sphere { radius: 0.025 },
            [1.4, 0.75, 0.425],
            IDENTITY,
            [1.0, 0.1, 0.1, 0.35],
        ),
        shape(
            "receptor",
            ShapeKind::Cylinder {
                radius: 0.05,
                half_height: 0.005,
            },
            [1.4, 0.75, 0.4],
            IDENTITY,
            [0.2, 0.8, 0.2, 0.6],
        ),
    ];
    SceneSnapshot {
        time: i as f64 * STEP_SECONDS,
        shapes,
    }
}

const IDENTITY: [f32; 4] = [0.0, 0.0, 0.0, 1.0];

/// The (x, y, z, w) quaternion of a rotation by `angle` about the y axis.
fn about_y(angle: f32) -> [f32; 4] {
    [0.0, (angle / 2.0).sin(), 0.0, (angle / 2.0).cos()]
}

fn shape(
    name: &str,
    kind: ShapeKind,
    position: [f32; 3],
    rotation: [f32; 4],
    color: [f32; 4],
) -> ShapeInstance {
    ShapeInstance {
        name: name.to_string(),
        kind,
        position,
        rotation,
        color,
    }
}
