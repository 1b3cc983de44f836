//! Regression (issue 17, item 1): the latest checkpoint was written before the best-so-far
//! value was updated, so a run killed right after a new best resumed with the previous
//! best, and a later, worse epoch then replaced checkpoint_best. A resumed run must end
//! with the same best checkpoint and summary as a run that never stopped.
mod common;
use common::*;
use mamic_core::run::{self, RunDir, RunEvent, BEST_CHECKPOINT};
use mamic_core::{Algo, Trainer};
use mamic_nn::checkpoint::Checkpoint;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("mamic-best-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// What identifies the best checkpoint: its epoch and its policy's parameters.
fn best_of(dir: &Path) -> (usize, Vec<f32>) {
    let path = dir.join(BEST_CHECKPOINT);
    let ck = Checkpoint::load(&path).unwrap();
    #[derive(serde::Deserialize)]
    struct Progress {
        epochs_done: usize,
    }
    #[derive(serde::Deserialize)]
    struct TrainerMeta {
        progress: Progress,
    }
    let meta: TrainerMeta = ck.meta(&path, "trainer").unwrap();
    let actor = ck.f32(&path, "agent.actor.0.weight").unwrap().to_vec();
    (meta.progress.epochs_done, actor)
}

/// The first epoch k that is a new best and after which a worse epoch would, with the
/// old bug, have been taken for a new best (its success at least the best before k).
fn new_best_then_worse(successes: &[f64]) -> Option<usize> {
    let mut best_before = f64::NEG_INFINITY;
    for k in 0..successes.len() {
        let s = successes[k];
        if s >= best_before {
            let later_fooled = successes[k + 1..]
                .iter()
                .take_while(|&&x| x < s)
                .any(|&x| x >= best_before);
            if later_fooled {
                return Some(k + 1);
            }
            best_before = s;
        }
    }
    None
}

#[test]
fn a_kill_right_after_a_new_best_resumes_to_the_same_best_checkpoint() {
    let mut tried = Vec::new();
    for seed in 0..8 {
        let mut config = point_mass_config(Algo::Her, seed);
        config.schedule.epochs = 10;
        config.schedule.cycles_per_epoch = 3;
        config.schedule.test_episodes_per_worker = 3;
        let straight = scratch(&format!("straight-{seed}"));
        let mut trainer = Trainer::new(config.clone(), point_mass_envs(2)).unwrap();
        run::train(
            &mut trainer,
            &RunDir::create(&straight).unwrap(),
            &mut |_| {},
        )
        .unwrap();
        let successes: Vec<f64> = trainer
            .progress()
            .metrics
            .iter()
            .map(|r| r.test_success)
            .collect();
        let Some(kill_after) = new_best_then_worse(&successes) else {
            tried.push(successes);
            continue;
        };
        // The same run, "killed" right after the files of epoch `kill_after` are written.
        let killed = scratch(&format!("killed-{seed}"));
        let mut first = Trainer::new(config.clone(), point_mass_envs(2)).unwrap();
        let dir = RunDir::create(&killed).unwrap();
        let died = catch_unwind(AssertUnwindSafe(|| {
            run::train(&mut first, &dir, &mut |event| {
                if let RunEvent::Epoch(row) = event {
                    assert!(row.epoch != kill_after, "killed after epoch {kill_after}");
                }
            })
        }));
        assert!(died.is_err(), "the run stopped at epoch {kill_after}");
        drop(first);
        let run::Resume::Checkpoint(resume_config, ck, path) =
            run::open_for_resume(&killed).unwrap()
        else {
            panic!("the killed run has a latest checkpoint");
        };
        assert_eq!(resume_config, config);
        let mut resumed = Trainer::from_checkpoint(&ck, &path, point_mass_envs(2)).unwrap();
        run::train(&mut resumed, &dir, &mut |_| {}).unwrap();
        assert_eq!(
            resumed.progress().best_test_success,
            trainer.progress().best_test_success,
            "seed {seed}, successes {successes:?}: the summary's best"
        );
        assert_eq!(
            best_of(&killed),
            best_of(&straight),
            "seed {seed}, successes {successes:?}, killed after epoch {kill_after}: checkpoint_best"
        );
        std::fs::remove_dir_all(straight).ok();
        std::fs::remove_dir_all(killed).ok();
        return;
    }
    panic!("no seed gave a new best followed by a worse epoch: {tried:?}");
}
