//! N environments stepped together, on threads.
//!
//! Each environment is seeded from one seed (`derive_seed(seed, i)`), so a vectorised
//! run is reproducible whatever the thread count: each env's trajectory depends only
//! on its own seed and actions.
use crate::env::{FetchEnv, GoalEnv, GoalObs, Step};
use crate::error::Result;
use crate::rng::derive_seed;
use crate::scene::SceneConfig;

pub struct VecEnv {
    envs: Vec<FetchEnv>,
    threads: usize,
}

impl VecEnv {
    /// `n` copies of a scene, stepped on `threads` threads (at least 1).
    pub fn new(config: &SceneConfig, n: usize, threads: usize) -> Self {
        let arm = std::sync::Arc::new(crate::arm_model::ArmModel::fetch());
        let envs = (0..n).map(|_| FetchEnv::with_arm(config.clone(), arm.clone())).collect();
        VecEnv { envs, threads: threads.max(1) }
    }

    pub fn len(&self) -> usize {
        self.envs.len()
    }
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }
    pub fn envs(&self) -> &[FetchEnv] {
        &self.envs
    }
    pub fn envs_mut(&mut self) -> &mut [FetchEnv] {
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
