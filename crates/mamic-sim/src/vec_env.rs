//! N environments stepped together, on threads.
//!
//! Each environment is seeded from one seed (`derive_seed(seed, i)`), so a vectorised
//! run is reproducible whatever the thread count: each env's trajectory depends only
//! on its own seed and actions.
use crate::env::{FetchEnv, GoalEnv, GoalObs, RewardInfo, Step};
use crate::error::Result;
use crate::rng::derive_seed;
use crate::scene::SceneConfig;

/// Any goal env can be vectorised; the Fetch-like env is the default.
pub struct VecEnv<E: GoalEnv = FetchEnv> {
    envs: Vec<E>,
    threads: usize,
}

impl VecEnv<FetchEnv> {
    /// `n` copies of a scene, stepped on `threads` threads (at least 1).
    pub fn new(config: &SceneConfig, n: usize, threads: usize) -> Self {
        let arm = std::sync::Arc::new(crate::arm_model::ArmModel::fetch());
        let envs = (0..n).map(|_| FetchEnv::with_arm(config.clone(), arm.clone())).collect();
        VecEnv { envs, threads: threads.max(1) }
    }
}

impl<E: GoalEnv> VecEnv<E> {
    /// Vectorises given environments (at least one), stepped on `threads` threads.
    pub fn from_envs(envs: Vec<E>, threads: usize) -> Result<Self> {
        if envs.is_empty() {
            return Err(crate::error::SimError::Invalid("a vectorised env needs at least one environment".into()));
        }
        Ok(VecEnv { envs, threads: threads.max(1) })
    }

    pub fn observation_size(&self) -> usize {
        self.envs[0].observation_size()
    }

    /// The scene's batched reward (every env runs the same scene).
    pub fn compute_reward(&self, achieved: &[f64], desired: &[f64], info: &RewardInfo) -> Result<Vec<f64>> {
        self.envs[0].compute_reward(achieved, desired, info)
    }

    pub fn len(&self) -> usize {
        self.envs.len()
    }
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }
    pub fn envs(&self) -> &[E] {
        &self.envs
    }
    pub fn envs_mut(&mut self) -> &mut [E] {
        &mut self.envs
    }

    /// Resets every env; with Some(seed), env i is reseeded with `derive_seed(seed, i)`.
    pub fn reset(&mut self, seed: Option<u64>) -> Vec<GoalObs> {
        self.envs.iter_mut().enumerate().map(|(i, e)| e.reset(seed.map(|s| derive_seed(s, i as u64)))).collect()
    }

    /// Steps env i with `actions[i]`. Envs that truncate are not reset automatically:
    /// call `reset_one` (gymnasium's autoreset is a front end's choice).
    pub fn step(&mut self, actions: &[[f64; 4]]) -> Result<Vec<Step>> {
        if actions.len() != self.envs.len() {
            return Err(crate::error::SimError::Invalid(format!(
                "got {} actions for {} environments",
                actions.len(),
                self.envs.len()
            )));
        }
        let chunk = self.envs.len().div_ceil(self.threads).max(1);
        if self.threads == 1 || self.envs.len() == 1 {
            return self.envs.iter_mut().zip(actions).map(|(e, a)| e.step(a)).collect();
        }
        std::thread::scope(|scope| {
            let handles: Vec<_> = self
                .envs
                .chunks_mut(chunk)
                .zip(actions.chunks(chunk))
                .map(|(envs, acts)| scope.spawn(move || envs.iter_mut().zip(acts).map(|(e, a)| e.step(a)).collect::<Vec<_>>()))
                .collect();
            handles.into_iter().flat_map(|h| h.join().expect("env thread panicked")).collect()
        })
    }

    pub fn reset_one(&mut self, index: usize, seed: Option<u64>) -> GoalObs {
        self.envs[index].reset(seed)
    }
}
