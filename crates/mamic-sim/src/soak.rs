//! The physics soak: long runs of random actions with random resets, checking after every
//! step what must always hold (issue 17). `mamic bench soak` runs 10^5 steps per scene;
//! the test suite runs a short version.
//!
//! Checked every step: every observation number is finite; the object is never below the
//! table top while over the table (no tunnelling), never below the floor and never
//! outside the world; its speed and spin, and the gripper's speed, stay bounded. Checked
//! per scene: a replay of the first episodes with the same seeds gives the same
//! observations, bit for bit.
use crate::env::{FetchEnv, GoalEnv, MAX_EPISODE_STEPS};
use crate::error::Result;
use crate::scene::{ObjectShape, SceneConfig, SceneKind};
use mamic_util::rng::{derive_seed, Rng};

/// Object speed (m/s) and spin (rad/s), and gripper speed (m/s), beyond which a step is
/// a physics blow-up: the gripper tops out near 0.8 m/s and a slide stroke launches the
/// puck at about 1.1 m/s.
pub const MAX_OBJECT_SPEED: f64 = 5.0;
pub const MAX_OBJECT_SPIN: f64 = 100.0;
pub const MAX_GRIPPER_SPEED: f64 = 2.0;
/// How far (m) the object's centre may sink below its resting height over the table
/// (contacts are soft by about a millimetre).
pub const SINK_TOLERANCE: f64 = 0.01;
/// The world's extent (m) around the table's centre, horizontally.
pub const WORLD_HALF_EXTENT: f64 = 3.0;
/// How many of the first episodes are replayed to check determinism.
const REPLAYED_EPISODES: usize = 3;

/// What a soak of one scene found.
#[derive(Clone, Debug, PartialEq)]
pub struct SoakReport {
    pub scene: String,
    pub steps: u64,
    pub episodes: u64,
    pub seconds: f64,
    pub max_object_speed: f64,
    pub max_object_spin: f64,
    pub max_gripper_speed: f64,
    /// Deepest the object's centre came below its resting height while over the table (m).
    pub max_sink: f64,
    /// Steps on which the object was off the table (pushed or dropped to the floor).
    pub steps_object_off_table: u64,
    /// The first violated promise, with the scene, episode seed and step; `None` if all held.
    pub violation: Option<String>,
    /// Whether the replayed episodes gave the same observations.
    pub replay_identical: bool,
}

/// Runs `steps` random-action steps of `config`'s scene, resetting at the end of each
/// episode and, with probability 1/20 per step, in the middle of one; every reset seed and
/// action comes from `seed`.
pub fn soak(config: &SceneConfig, steps: u64, seed: u64) -> Result<SoakReport> {
    let start = std::time::Instant::now();
    let mut env = FetchEnv::new(config.clone());
    let mut rng = Rng::new(seed);
    let mut report = SoakReport {
        scene: config.label(),
        steps: 0,
        episodes: 0,
        seconds: 0.0,
        max_object_speed: 0.0,
        max_object_spin: 0.0,
        max_gripper_speed: 0.0,
        max_sink: 0.0,
        steps_object_off_table: 0,
        violation: None,
        replay_identical: true,
    };
    let mut recorded: Vec<(u64, Vec<[f64; 4]>, Vec<Vec<f64>>)> = Vec::new();
    let mut episode_seed = derive_seed(seed, 0);
    env.reset(Some(episode_seed));
    let mut episode: (Vec<[f64; 4]>, Vec<Vec<f64>>) = (Vec::new(), Vec::new());
    let mut step_in_episode = 0;
    while report.steps < steps && report.violation.is_none() {
        let action = [0, 1, 2, 3].map(|_| rng.uniform(-1.0, 1.0));
        let step = env.step(&action)?;
        report.steps += 1;
        step_in_episode += 1;
        if let Err(what) = check(&env, &step.obs.observation, &mut report) {
            report.violation = Some(format!(
                "{}, episode seed {episode_seed}, step {step_in_episode}: {what}",
                report.scene
            ));
        }
        if recorded.len() < REPLAYED_EPISODES {
            episode.0.push(action);
            episode.1.push(step.obs.observation.clone());
        }
        let random_reset = rng.unit() < 0.05;
        if step_in_episode >= MAX_EPISODE_STEPS || random_reset {
            if recorded.len() < REPLAYED_EPISODES {
                recorded.push((episode_seed, episode.0, episode.1));
                episode = (Vec::new(), Vec::new());
            }
            report.episodes += 1;
            episode_seed = derive_seed(seed, report.episodes);
            env.reset(Some(episode_seed));
            step_in_episode = 0;
        }
    }
    report.seconds = start.elapsed().as_secs_f64();
    // The replay: a fresh environment, the same seeds and actions.
    let mut replay = FetchEnv::new(config.clone());
    for (episode_seed, actions, observations) in &recorded {
        replay.reset(Some(*episode_seed));
        for (action, expected) in actions.iter().zip(observations) {
            let got = replay.step(action)?.obs.observation;
            if got != *expected {
                report.replay_identical = false;
            }
        }
    }
    Ok(report)
}

/// The per-step promises; updates the report's extremes.
fn check(
    env: &FetchEnv,
    observation: &[f64],
    report: &mut SoakReport,
) -> std::result::Result<(), String> {
    if let Some(i) = observation.iter().position(|v| !v.is_finite()) {
        return Err(format!("observation component {i} is {}", observation[i]));
    }
    let grip_speed = env.world().grip_velocity().norm();
    report.max_gripper_speed = report.max_gripper_speed.max(grip_speed);
    if grip_speed > MAX_GRIPPER_SPEED {
        return Err(format!("gripper speed {grip_speed:.3} m/s"));
    }
    let (Some(object), Some(shape)) = (env.world().object_state(), env.params().object) else {
        return Ok(());
    };
    let speed = object.linvel.norm();
    let spin = object.angvel.norm();
    report.max_object_speed = report.max_object_speed.max(speed);
    report.max_object_spin = report.max_object_spin.max(spin);
    if speed > MAX_OBJECT_SPEED || spin > MAX_OBJECT_SPIN {
        return Err(format!("object speed {speed:.3} m/s, spin {spin:.3} rad/s"));
    }
    let table = env.params().table;
    let p = object.position;
    let over_table = (p.x - table.center[0]).abs() < table.half_extents[0]
        && (p.y - table.center[1]).abs() < table.half_extents[1];
    // The smallest height of the object's centre above a surface it rests on, any way up.
    let lowest_rest = match shape {
        ObjectShape::Cube { half } => half,
        ObjectShape::Puck {
            radius,
            half_height,
        } => radius.min(half_height),
    };
    if over_table {
        let sink = table.top() + lowest_rest - p.z;
        report.max_sink = report.max_sink.max(sink);
        if sink > SINK_TOLERANCE {
            return Err(format!(
                "object centre {sink:.4} m below its resting height over the table (z {:.4})",
                p.z
            ));
        }
    } else {
        report.steps_object_off_table += 1;
    }
    let outside = (p.x - table.center[0]).abs() > WORLD_HALF_EXTENT
        || (p.y - table.center[1]).abs() > WORLD_HALF_EXTENT
        || p.z < -SINK_TOLERANCE
        || p.z > 3.0;
    if outside {
        return Err(format!("object outside the world at {:?}", [p.x, p.y, p.z]));
    }
    Ok(())
}

/// Every scene's soak, one after the other.
pub fn soak_all(steps: u64, seed: u64) -> Result<Vec<SoakReport>> {
    SceneKind::ALL
        .iter()
        .map(|&kind| {
            soak(
                &SceneConfig::new(kind),
                steps,
                derive_seed(seed, kind as u64),
            )
        })
        .collect()
}
