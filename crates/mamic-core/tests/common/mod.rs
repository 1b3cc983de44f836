//! A tiny goal environment for the learner's tests: a point mass in the cube [-1, 1]^3.
//! The action moves it by 0.2 x a[0..3] per step (a[3] is ignored); observation and
//! achieved goal are its position; the goal is a uniform point of the cube; reward 0
//! within 0.15 of the goal, else -1. Episodes last 20 steps. A random goal is almost
//! never reached by chance, so sparse-reward DDPG has nothing to learn from, while
//! HER's relabelled goals teach it to go anywhere.
#![allow(dead_code)]
use mamic_sim::env::sparse_reward;
use mamic_sim::{GoalEnv, GoalObs, RewardInfo, Step, StepInfo};
use mamic_util::rng::Rng;

pub const HORIZON: usize = 20;
pub const THRESHOLD: f64 = 0.15;

pub struct PointMass {
    position: [f64; 3],
    goal: [f64; 3],
    rng: Rng,
    steps: usize,
}

impl Default for PointMass {
    fn default() -> Self {
        PointMass {
            position: [0.0; 3],
            goal: [0.0; 3],
            rng: Rng::new(0),
            steps: 0,
        }
    }
}

impl PointMass {
    fn obs(&self) -> GoalObs {
        GoalObs {
            observation: self.position.to_vec(),
            achieved_goal: self.position,
            desired_goal: self.goal,
        }
    }
}

impl GoalEnv for PointMass {
    fn observation_size(&self) -> usize {
        3
    }
    fn max_episode_steps(&self) -> usize {
        HORIZON
    }
    fn reset(&mut self, seed: Option<u64>) -> GoalObs {
        if let Some(s) = seed {
            self.rng = Rng::new(s);
        }
        self.position = std::array::from_fn(|_| self.rng.uniform(-1.0, 1.0));
        self.goal = std::array::from_fn(|_| self.rng.uniform(-1.0, 1.0));
        self.steps = 0;
        self.obs()
    }
    fn step(&mut self, action: &[f64]) -> mamic_sim::Result<Step> {
        let a = mamic_sim::env::validate_action(action)?;
        for i in 0..3 {
            self.position[i] = (self.position[i] + 0.2 * a[i]).clamp(-1.0, 1.0);
        }
        self.steps += 1;
        let obs = self.obs();
        let reward = sparse_reward(&obs.achieved_goal, &obs.desired_goal, THRESHOLD, None);
        Ok(Step {
            obs,
            reward,
            terminated: false,
            truncated: self.steps >= HORIZON,
            info: StepInfo {
                is_success: reward == 0.0,
                receptor_activated: None,
            },
        })
    }
    fn compute_reward(
        &self,
        achieved: &[f64],
        desired: &[f64],
        info: &RewardInfo,
    ) -> mamic_sim::Result<Vec<f64>> {
        mamic_sim::env::compute_reward_batch(THRESHOLD, false, achieved, desired, info)
    }
    /// The cube: where goals are drawn and the mass can go.
    fn goal_region(&self) -> Option<mamic_sim::scene::Region> {
        Some(mamic_sim::scene::Region {
            lo: [-1.0; 3],
            hi: [1.0; 3],
        })
    }
}

/// A small, fast config for the point mass.
pub fn point_mass_config(algo: mamic_core::Algo, seed: u64) -> mamic_core::TrainConfig {
    let mut c = mamic_core::TrainConfig::default();
    c.algo = algo;
    c.run.seed = seed;
    c.run.workers = 2;
    c.ddpg.hidden_units = 64;
    c.ddpg.hidden_layers = 2;
    c.ddpg.batch_size = 128;
    c.schedule.epochs = 10;
    c.ddpg.gamma = 1.0 - 1.0 / HORIZON as f64;
    c.schedule.cycles_per_epoch = 10;
    c.schedule.updates_per_cycle = 40;
    c.schedule.test_episodes_per_worker = 10;
    c
}

pub fn point_mass_envs(n: usize) -> mamic_sim::vec_env::VecEnv<PointMass> {
    mamic_sim::vec_env::VecEnv::from_envs((0..n).map(|_| PointMass::default()).collect(), 1)
        .expect("at least one env")
}

/// A fresh, empty directory under the system's temp dir, per test binary, process and
/// `name`.
pub fn scratch_dir(prefix: &str, name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("mamic-{prefix}-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Metrics rows without their wall-clock fields: what a fixed seed makes bit-identical.
pub fn without_wall_clock(rows: &[mamic_core::metrics::MetricsRow]) -> Vec<String> {
    rows.iter()
        .map(|r| {
            let mut r = r.clone();
            (r.epoch_seconds, r.wall_seconds) = (0.0, 0.0);
            format!("{r:?}")
        })
        .collect()
}

/// A point-mass run on 2 workers trained to its end; its metrics.
pub fn train_to_end(config: &mamic_core::TrainConfig) -> Vec<mamic_core::metrics::MetricsRow> {
    let mut trainer = mamic_core::Trainer::new(config.clone(), point_mass_envs(2)).unwrap();
    while !trainer.is_finished() {
        trainer.train_epoch(&mut |_| {}).unwrap();
    }
    trainer.progress().metrics.clone()
}

/// One epoch of a point-mass run on 2 workers, its latest checkpoint saved to `path` and
/// read back, as a new process would.
pub fn checkpoint_after_one_epoch(
    config: &mamic_core::TrainConfig,
    path: &std::path::Path,
) -> mamic_nn::checkpoint::Checkpoint {
    let mut first = mamic_core::Trainer::new(config.clone(), point_mass_envs(2)).unwrap();
    first.train_epoch(&mut |_| {}).unwrap();
    first
        .checkpoint(mamic_core::trainer::CheckpointKind::Latest)
        .save(path)
        .unwrap();
    mamic_nn::checkpoint::Checkpoint::load(path).unwrap()
}

/// A fresh trainer from checkpoint `ck` (read from `path`) trained to the end; all its
/// metrics, those of the epochs before the checkpoint included.
pub fn resume_to_end(
    ck: &mamic_nn::checkpoint::Checkpoint,
    path: &std::path::Path,
) -> Vec<mamic_core::metrics::MetricsRow> {
    let mut resumed = mamic_core::Trainer::from_checkpoint(ck, path, point_mass_envs(2)).unwrap();
    while !resumed.is_finished() {
        resumed.train_epoch(&mut |_| {}).unwrap();
    }
    resumed.progress().metrics.clone()
}

/// Checks that a run stopped after one epoch (its latest checkpoint written to `path`
/// and read back) and resumed by a fresh trainer ends with the metrics of the
/// uninterrupted run `straight`; returns that checkpoint for further checks.
pub fn assert_resumes_after_one_epoch(
    config: &mamic_core::TrainConfig,
    path: &std::path::Path,
    straight: &[mamic_core::metrics::MetricsRow],
    what: &str,
) -> mamic_nn::checkpoint::Checkpoint {
    let ck = checkpoint_after_one_epoch(config, path);
    assert_eq!(
        without_wall_clock(&resume_to_end(&ck, path)),
        without_wall_clock(straight),
        "{what}: resumed after one epoch"
    );
    ck
}
