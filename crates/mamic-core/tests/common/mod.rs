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
