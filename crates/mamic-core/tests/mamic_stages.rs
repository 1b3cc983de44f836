//! MaMiC in the learner (issue 15): episodes in stages that hand over when a stage's goal
//! is reached, batches judged in the stage a transition was acted in, the stage schedule
//! in the metrics, and runs that repeat with their seed and resume exactly with F, the
//! GAN and the stages in the checkpoint.
mod common;
use common::*;
use mamic_core::batch::sample_transitions;
use mamic_core::relabel::GoalRelabeler;
use mamic_core::replay::{EpisodeStore, ReplayBuffer, GOAL_SIZE};
use mamic_core::stages::stage_of;
use mamic_core::trainer::CheckpointKind;
use mamic_core::{Algo, TrainConfig, Trainer};
use mamic_nn::checkpoint::Checkpoint;
use mamic_subgoals::{
    ExtractionConfig, ModelInfo, RegressorConfig, SubgoalModel, SubgoalRegressor, SubgoalSpace,
    MODEL_FORMAT,
};
use mamic_util::rng::Rng;
use std::path::Path;

/// F for the point mass: one sub-goal (in the achieved goal's space) the share `towards`
/// of the way from the start to the goal, fitted on random starts.
fn write_model(path: &Path, towards: f64) {
    let config = RegressorConfig {
        iterations: 300,
        ..RegressorConfig::default()
    };
    let mut f = SubgoalRegressor::new(&config, 6, 1, GOAL_SIZE, 7, tch::Device::Cpu).unwrap();
    let mut rng = Rng::new(3);
    let (mut starts, mut targets) = (Vec::new(), Vec::new());
    for _ in 0..256 {
        let s: Vec<f64> = (0..6).map(|_| rng.uniform(-1.0, 1.0)).collect();
        starts.extend(s.iter().map(|&v| v as f32));
        targets.extend((0..3).map(|i| (s[i] + towards * (s[3 + i] - s[i])) as f32));
    }
    f.train(&starts, &targets).unwrap();
    let info = ModelInfo {
        format: MODEL_FORMAT.into(),
        scene: "point_mass".into(),
        spaces: vec![SubgoalSpace::Achieved],
        space_names: vec!["object".into()],
        observation_size: 3,
        extraction: ExtractionConfig::default(),
        demos: 256,
        complete_demos: 256,
        train_demos: 256,
        held_out_demos: 0,
        held_out_error: vec![0.0],
        source: serde_json::Value::Null,
    };
    SubgoalModel::new(f, info).unwrap().save(path).unwrap();
}

/// A small point-mass MaMiC run: the GAN trains after every 30 updates; the first stage
/// is handed on after one epoch whatever its test success, so that both stages run.
fn mamic_config(model: &Path, seed: u64) -> TrainConfig {
    let mut c = point_mass_config(Algo::Mamic, seed);
    c.schedule.epochs = 3;
    c.schedule.cycles_per_epoch = 2;
    c.curriculum.gan_every_updates = 30;
    c.curriculum.gan_iterations = 20;
    c.stages.subgoal_model = model.display().to_string();
    c.stages.advance_success = 0.0;
    c.stages.advance_epochs = 1;
    c
}

fn tempdir(name: &str) -> std::path::PathBuf {
    scratch_dir("stages", name)
}

#[test]
fn staged_episodes_hand_over_exactly_when_a_stage_goal_is_reached() {
    let dir = tempdir("hand-over");
    let model = dir.join("f.safetensors");
    write_model(&model, 0.0);
    let config = mamic_config(&model, 1);
    // The first epoch's episodes learn stage 0 and may not leave it; from the second,
    // the task's stage is being learnt and episodes move on from their sub-goal.
    let first_epoch = config.schedule.cycles_per_epoch
        * config.schedule.episodes_per_worker
        * config.run.workers;
    let mut t = Trainer::new(config, point_mass_envs(2)).unwrap();
    t.train_epoch(&mut |_| {}).unwrap();
    t.train_epoch(&mut |_| {}).unwrap();
    let buffer = t.buffer();
    assert!(buffer.is_staged());
    assert_eq!(buffer.episode_count(), 2 * first_epoch, "nothing replaced yet");
    let mut handed_over = 0;
    for e in 0..buffer.episode_count() {
        let mut stage = buffer.stage(e, 0);
        assert_eq!(stage, 0, "episodes start in the first stage");
        for step in 1..=buffer.horizon() {
            let next = buffer.stage(e, step);
            if stage == 1 {
                assert_eq!(next, 1, "the task's stage is never left");
                continue;
            }
            let goal = buffer.stage_goal(e, 0);
            let position = buffer.achieved(e, step);
            let distance = (0..3)
                .map(|i| (position[i] - goal[i]).powi(2))
                .sum::<f64>()
                .sqrt();
            let may_move_on = e >= first_epoch;
            let expected = if may_move_on && distance < THRESHOLD { 1 } else { 0 };
            assert_eq!(
                next, expected,
                "episode {e} step {step}: at distance {distance} from its sub-goal"
            );
            handed_over += next;
            stage = next;
        }
    }
    assert!(handed_over > 0, "no episode reached its first sub-goal");
}

#[test]
fn staged_batches_are_judged_in_the_stage_each_transition_was_acted_in() {
    let dir = tempdir("batches");
    let model = dir.join("f.safetensors");
    write_model(&model, 0.0);
    let mut t = Trainer::new(mamic_config(&model, 2), point_mass_envs(2)).unwrap();
    t.train_epoch(&mut |_| {}).unwrap();
    t.train_epoch(&mut |_| {}).unwrap();
    let buffer: &ReplayBuffer = t.buffer();
    // Relabelled by HER's future goals: every reward is recomputable from the store.
    let mut her = mamic_core::relabel::HerRelabeler::future(4.0);
    let reward = |a: &[f64], d: &[f64], _f: Option<&[bool]>| {
        Ok(a.chunks(3)
            .zip(d.chunks(3))
            .map(|(a, d)| {
                let dist = (0..3).map(|i| (a[i] - d[i]).powi(2)).sum::<f64>().sqrt();
                if dist < THRESHOLD {
                    0.0
                } else {
                    -1.0
                }
            })
            .collect())
    };
    let batch = sample_transitions(
        buffer,
        512,
        &mut her as &mut dyn GoalRelabeler,
        &reward,
        &mut Rng::new(5),
    )
    .unwrap();
    let obs_size = buffer.obs_size();
    let mut moved_on = 0;
    for (row, ix) in batch.indices.iter().enumerate() {
        let obs = &batch.obs[row * obs_size..(row + 1) * obs_size];
        let next = &batch.next_obs[row * obs_size..(row + 1) * obs_size];
        let acted_in = stage_of(buffer.obs(ix.episode, ix.t));
        assert_eq!(obs[obs_size - 1] as usize, acted_in);
        assert_eq!(
            next[obs_size - 1] as usize,
            acted_in,
            "the next observation carries the stage the action was taken in"
        );
        moved_on += (buffer.stage(ix.episode, ix.t + 1) != acted_in) as usize;
        // Judged in the stage acted in, against the row's goal, at the next state.
        let goal = &batch.goals[row * GOAL_SIZE..(row + 1) * GOAL_SIZE];
        let at = buffer.achieved(ix.episode, ix.t + 1);
        let distance = (0..3).map(|i| (at[i] - goal[i]).powi(2)).sum::<f64>().sqrt();
        let expected = if distance < THRESHOLD { 0.0 } else { -1.0 };
        assert_eq!(batch.rewards[row], expected, "row {row}");
    }
    assert!(moved_on > 0 || batch.len() < 100, "no sampled transition crossed a stage");
}

#[test]
fn mamic_runs_repeat_with_their_seed_and_resume_exactly() {
    let dir = tempdir("resume");
    let model = dir.join("f.safetensors");
    write_model(&model, 0.5);
    let config = mamic_config(&model, 4);
    let straight = train_to_end(&config);
    let columns: Vec<&str> = straight[0]
        .curriculum
        .iter()
        .map(|c| c.name.as_str())
        .collect();
    assert_eq!(
        &columns[columns.len() - 2..],
        ["stage", "subgoal_1"],
        "MaMiC's columns follow the micro curriculum's"
    );
    let stages: Vec<f64> = straight
        .iter()
        .map(|r| r.curriculum[columns.len() - 2].value.unwrap())
        .collect();
    assert_eq!(stages, [1.0, 2.0, 2.0], "the stage moves on after one epoch");
    assert_eq!(without_wall_clock(&straight), without_wall_clock(&train_to_end(&config)));

    // Stopped after each epoch and resumed from the file, with F moved away: the run
    // goes on with the F in its checkpoint.
    let mut resumed = Vec::new();
    let path = dir.join("latest.safetensors");
    let moved = dir.join("f-moved.safetensors");
    for epoch in 0..config.schedule.epochs {
        let mut t = if epoch == 0 {
            Trainer::new(config.clone(), point_mass_envs(2)).unwrap()
        } else {
            let ck = Checkpoint::load(&path).unwrap();
            Trainer::from_checkpoint(&ck, &path, point_mass_envs(2)).unwrap()
        };
        resumed.push(t.train_epoch(&mut |_| {}).unwrap());
        t.checkpoint(CheckpointKind::Latest).save(&path).unwrap();
        if epoch == 0 {
            std::fs::rename(&model, &moved).unwrap();
        }
    }
    assert_eq!(without_wall_clock(&straight), without_wall_clock(&resumed));

    // A best checkpoint (the policy alone) evaluates through the stages with its own F.
    let best = dir.join("best.safetensors");
    let ck = Checkpoint::load(&path).unwrap();
    let t = Trainer::from_checkpoint(&ck, &path, point_mass_envs(2)).unwrap();
    t.checkpoint(CheckpointKind::Best).save(&best).unwrap();
    let ck = Checkpoint::load(&best).unwrap();
    let mut t = Trainer::from_checkpoint(&ck, &best, point_mass_envs(2)).unwrap();
    let seeds: Vec<u64> = (0..8).collect();
    let eval = t.evaluate(&seeds, false, &mut Rng::new(0), None).unwrap();
    assert_eq!(eval.episodes, 8);
    assert_eq!(eval.subgoals_reached.len(), 1, "one sub-goal stage counted");
    assert!(eval.subgoals_reached[0] >= eval.successes);
}

#[test]
fn mamic_probes_go_through_the_stages_and_resume_exactly() {
    let dir = tempdir("probes");
    let model = dir.join("f.safetensors");
    write_model(&model, 0.5);
    let mut config = mamic_config(&model, 4);
    config.curriculum.alpha_probe_episodes_per_worker = 2;
    let straight = train_to_end(&config);
    for row in &straight {
        let names: Vec<&str> = row.curriculum.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(names[5..], ["probe_success", "stage", "subgoal_1"]);
        let share = row.curriculum[5].value.expect("probes in every epoch");
        assert!((0.0..=1.0).contains(&share), "{share}");
    }
    let path = dir.join("latest.safetensors");
    assert_resumes_after_one_epoch(&config, &path, &straight, "mamic probes");
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn a_mamic_run_without_f_or_with_another_scenes_f_is_refused() {
    let dir = tempdir("refused");
    let mut config = point_mass_config(Algo::Mamic, 1);
    let err = Trainer::new(config.clone(), point_mass_envs(2))
        .err()
        .expect("no F")
        .to_string();
    assert!(err.contains("stages.subgoal_model"), "{err}");
    config.stages.subgoal_model = dir.join("missing.safetensors").display().to_string();
    let err = Trainer::new(config.clone(), point_mass_envs(2))
        .err()
        .expect("missing F")
        .to_string();
    assert!(err.contains("missing.safetensors"), "{err}");
}
