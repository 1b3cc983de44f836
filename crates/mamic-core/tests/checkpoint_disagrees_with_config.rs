//! Regression (issue 17): a checkpoint whose sha256 entry is valid but whose arrays
//! disagree with its own config (a normaliser of the wrong length, say) must be refused
//! with an error naming the file and the array before anything uses it. Each case loads
//! a real checkpoint, changes one array or entry through the `Checkpoint` API (which
//! recomputes the digest), saves it and rebuilds a trainer from it.
mod common;
use common::*;
use mamic_core::{Algo, CheckpointKind, Trainer};
use mamic_nn::checkpoint::{Array, Checkpoint};
use serde_json::json;
use std::path::Path;

/// A point-mass trainer after one short epoch (the replay buffer holds episodes).
fn trained() -> Trainer<PointMass> {
    let mut config = point_mass_config(Algo::Her, 3);
    config.schedule.cycles_per_epoch = 1;
    config.schedule.updates_per_cycle = 2;
    config.schedule.test_episodes_per_worker = 1;
    let mut trainer = Trainer::new(config, point_mass_envs(2)).unwrap();
    trainer.train_epoch(&mut |_| {}).unwrap();
    trainer
}

fn f64s(ck: &Checkpoint, name: &str) -> Vec<f64> {
    ck.f64(Path::new("x"), name).unwrap().to_vec()
}

fn f32s(ck: &Checkpoint, name: &str) -> Vec<f32> {
    ck.f32(Path::new("x"), name).unwrap().to_vec()
}

/// Replaces tensor `name`.
fn replace(ck: &mut Checkpoint, name: &str, shape: &[usize], values: Array) {
    ck.remove(name).expect("the tensor exists");
    ck.put(name, shape, values);
}

/// Sets one field of a component's metadata entry.
fn set_meta(ck: &mut Checkpoint, component: &str, field: &str, value: serde_json::Value) {
    let mut meta: serde_json::Value = ck.meta(Path::new("x"), component).unwrap();
    meta[field] = value;
    ck.put_meta(component, meta);
}

/// Saves `ck` (a valid digest), reads it back and rebuilds a trainer from it: the error.
fn refusal(ck: &Checkpoint, path: &Path) -> String {
    ck.save(path).unwrap();
    let loaded = Checkpoint::load(path).expect("the sha256 entry is valid");
    match Trainer::from_checkpoint(&loaded, path, point_mass_envs(2)) {
        Ok(_) => panic!("{}: accepted", path.display()),
        Err(e) => e.to_string(),
    }
}

fn scratch(name: &str) -> std::path::PathBuf {
    scratch_dir("disagree", name)
}

#[test]
fn a_checkpoint_whose_arrays_disagree_with_its_config_is_refused_naming_the_array() {
    let dir = scratch("cases");
    let trainer = trained();
    let latest = trainer.checkpoint(CheckpointKind::Latest);
    let best = trainer.checkpoint(CheckpointKind::Best);
    // The real files load.
    for (name, ck) in [("latest", &latest), ("best", &best)] {
        let path = dir.join(format!("{name}.safetensors"));
        ck.save(&path).unwrap();
        Trainer::from_checkpoint(&Checkpoint::load(&path).unwrap(), &path, point_mass_envs(2))
            .unwrap();
    }
    let mut cases: Vec<(&str, Checkpoint, Vec<String>)> = Vec::new();
    for (kind, base) in [("latest", &latest), ("best", &best)] {
        // The point mass observes 3 numbers; a normaliser of 5 (another scene's size).
        let mut ck = base.clone();
        let mut mean = f64s(&ck, "agent.obs_normalizer.mean");
        mean.extend([0.0, 0.0]);
        replace(&mut ck, "agent.obs_normalizer.mean", &[5], Array::F64(mean));
        let wants = vec![
            "tensor `agent.obs_normalizer.mean` has 5 values; the config's scene needs 3".into(),
        ];
        cases.push((kind, ck, wants));
    }
    let mut ck = best.clone();
    let std = f64s(&ck, "agent.goal_normalizer.std");
    replace(
        &mut ck,
        "agent.goal_normalizer.std",
        &[1, 3],
        Array::F64(std),
    );
    cases.push((
        "goal-std-shape",
        ck,
        vec![
            "tensor `agent.goal_normalizer.std` has shape [1, 3] (3 values); a goal needs [3]"
                .into(),
        ],
    ));
    // All four arrays of the right length, but the size entry is another scene's.
    let mut ck = best.clone();
    set_meta(&mut ck, "agent.obs_normalizer", "size", json!(25));
    cases.push((
        "norm-size",
        ck,
        vec!["metadata `agent.obs_normalizer`: size 25; the config's scene needs 3".into()],
    ));
    // A clip_obs the config does not have (a negative one made clamp panic).
    let mut ck = latest.clone();
    set_meta(&mut ck, "agent.goal_normalizer", "clip_obs", json!(-1.0));
    cases.push((
        "clip-obs",
        ck,
        vec![
            "`agent.goal_normalizer`: clip_obs -1, but the config's normalizer.clip_obs is 200"
                .into(),
        ],
    ));
    // A network of other sizes.
    let mut ck = best.clone();
    let w = f32s(&ck, "agent.actor.0.weight");
    replace(
        &mut ck,
        "agent.actor.0.weight",
        &[w.len() / 8, 8],
        Array::F32(w.clone()),
    );
    cases.push((
        "actor",
        ck,
        vec!["tensor `agent.actor.0.weight` has shape [48, 8] (384 values); the config's network needs [64, 6]".into()],
    ));
    // Optimiser moments of a smaller network.
    let mut ck = latest.clone();
    let m = f32s(&ck, "agent.critic_adam.m");
    replace(
        &mut ck,
        "agent.critic_adam.m",
        &[m.len() - 1],
        Array::F32(m[1..].to_vec()),
    );
    cases.push((
        "adam",
        ck,
        vec![
            "tensor `agent.critic_adam.m` has".into(),
            "the config's network".into(),
        ],
    ));
    // A replay buffer of another scene's observations, consistent in itself.
    let mut ck = latest.clone();
    let obs = f32s(&ck, "replay.obs");
    let episodes = obs.len() / ((HORIZON + 1) * 3);
    let wide: Vec<f32> = obs.chunks(3).flat_map(|o| [o, o].concat()).collect();
    replace(
        &mut ck,
        "replay.obs",
        &[episodes, HORIZON + 1, 6],
        Array::F32(wide),
    );
    set_meta(&mut ck, "replay", "obs_size", json!(6));
    cases.push((
        "replay-obs-size",
        ck,
        vec!["metadata `replay`: observations of 6 values; the config's scene needs 3".into()],
    ));
    // One replay array short of the episodes its entry counts.
    let mut ck = latest.clone();
    let goals = f64s(&ck, "replay.goals");
    replace(
        &mut ck,
        "replay.goals",
        &[episodes - 1, 3],
        Array::F64(goals[3..].to_vec()),
    );
    cases.push((
        "replay-goals",
        ck,
        vec![format!(
            "tensor `replay.goals` has shape [{}, 3] ({} values); storing {episodes} episodes of the config's scene needs [{episodes}, 3]",
            episodes - 1,
            goals.len() - 3
        )],
    ));
    // Activation flags in a scene without any (storing the next episode panicked).
    let mut ck = latest.clone();
    replace(
        &mut ck,
        "replay.flags",
        &[episodes, HORIZON + 1],
        Array::Bool(vec![false; episodes * (HORIZON + 1)]),
    );
    set_meta(&mut ck, "replay", "has_flags", json!(true));
    cases.push((
        "replay-flags",
        ck,
        vec![
            "metadata `replay`: episodes with activation flags; the config's scene has none".into(),
        ],
    ));
    // A buffer of another replay.buffer_size.
    let mut ck = latest.clone();
    set_meta(&mut ck, "replay", "capacity", json!(7));
    cases.push((
        "replay-capacity",
        ck,
        vec!["room for 7 episodes; the config's replay.buffer_size gives 50000".into()],
    ));
    for (name, ck, wants) in cases {
        let file = format!("{name}.safetensors");
        let err = refusal(&ck, &dir.join(&file));
        assert!(
            err.contains(&file),
            "{name}: the error names the file: {err}"
        );
        for want in wants {
            assert!(err.contains(&want), "{name}: {err}\nwanted: {want}");
        }
    }
    std::fs::remove_dir_all(dir).ok();
}
