//! N environments stepped together, on threads.
//!
//! Each environment is seeded from one seed (`derive_seed(seed, i)`), so a vectorised
//! run is reproducible whatever the thread count: each env's trajectory depends only
//! on its own seed and actions.
//!
//! The threads are a persistent pool ([`SpinPool`]) owned by the vectorised env; the
//! calling thread is one of them. Spawning threads for every step, as this did first,
//! cost tens of microseconds per thread per step, a tenth of a step's work; a rayon
//! pool lost about as much to waking its sleeping threads (see `spin_pool`).
use crate::env::{FetchEnv, GoalEnv, GoalObs, RewardInfo, Step};
use crate::error::{Result, SimError};
use crate::scene::SceneConfig;
use mamic_util::rng::derive_seed;
use mamic_util::spin_pool::SpinPool;
use std::sync::Mutex;

/// Any goal env can be vectorised; the Fetch-like env is the default.
pub struct VecEnv<E: GoalEnv = FetchEnv> {
    envs: Vec<E>,
    /// None when everything runs on the caller's thread.
    pool: Option<SpinPool>,
}

/// A pool of `threads` threads for `n` envs, or None when one thread would do. If the
/// OS refuses the threads, the envs run on the caller's thread: same results, slower.
fn pool_for(n: usize, threads: usize) -> Option<SpinPool> {
    let threads = threads.min(n);
    if threads <= 1 {
        return None;
    }
    SpinPool::new(threads)
}

impl VecEnv<FetchEnv> {
    /// `n` copies of a scene, stepped on `threads` threads (at least 1).
    pub fn new(config: &SceneConfig, n: usize, threads: usize) -> Self {
        let arm = std::sync::Arc::new(crate::arm_model::ArmModel::fetch());
        let envs = (0..n)
            .map(|_| FetchEnv::with_arm(config.clone(), arm.clone()))
            .collect();
        VecEnv {
            pool: pool_for(n, threads),
            envs,
        }
    }
}

impl<E: GoalEnv> VecEnv<E> {
    /// Vectorises given environments (at least one), stepped on `threads` threads.
    pub fn from_envs(envs: Vec<E>, threads: usize) -> Result<Self> {
        if envs.is_empty() {
            return Err(SimError::Invalid(
                "a vectorised env needs at least one environment".into(),
            ));
        }
        Ok(VecEnv {
            pool: pool_for(envs.len(), threads),
            envs,
        })
    }

    pub fn observation_size(&self) -> usize {
        self.envs[0].observation_size()
    }

    /// The scene's batched reward (every env runs the same scene).
    pub fn compute_reward(
        &self,
        achieved: &[f64],
        desired: &[f64],
        info: &RewardInfo,
    ) -> Result<Vec<f64>> {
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
    /// Threads the envs are stepped on.
    pub fn threads(&self) -> usize {
        self.pool.as_ref().map_or(1, SpinPool::threads)
    }

    /// Applies `f` to every env and its input, on the pool's threads: one contiguous
    /// chunk of envs per thread (tried: one env at a time to whichever thread is free,
    /// which balances better but moves envs between cores; 1.66-1.70x against 1.71-1.75x
    /// on push with 4 envs per thread). Results in env order.
    fn map_envs<I: Sync, T: Send>(
        &mut self,
        inputs: &[I],
        f: impl Fn(&mut E, &I) -> T + Sync,
    ) -> Vec<T> {
        let Some(pool) = &self.pool else {
            return self
                .envs
                .iter_mut()
                .zip(inputs)
                .map(|(e, x)| f(e, x))
                .collect();
        };
        // One slot per chunk, each taken by exactly one task: the mutexes are never
        // contended, they only let the tasks share the slots safely.
        let chunk = self.envs.len().div_ceil(pool.threads());
        let slots: Vec<Mutex<(&mut [E], &[I], Vec<T>)>> = self
            .envs
            .chunks_mut(chunk)
            .zip(inputs.chunks(chunk))
            .map(|(e, x)| Mutex::new((e, x, Vec::new())))
            .collect();
        pool.run(slots.len(), &|i| {
            let mut slot = slots[i].lock().unwrap_or_else(|e| e.into_inner());
            let (envs, xs, out) = &mut *slot;
            *out = envs
                .iter_mut()
                .zip(xs.iter())
                .map(|(e, x)| f(e, x))
                .collect();
        });
        slots
            .into_iter()
            .flat_map(|slot| slot.into_inner().unwrap_or_else(|e| e.into_inner()).2)
            .collect()
    }

    /// Resets every env; with Some(seed), env i is reseeded with `derive_seed(seed, i)`.
    pub fn reset(&mut self, seed: Option<u64>) -> Vec<GoalObs> {
        let seeds: Vec<Option<u64>> = (0..self.envs.len())
            .map(|i| seed.map(|s| derive_seed(s, i as u64)))
            .collect();
        self.reset_each(&seeds)
    }

    /// Resets env i with `seeds[i]` (None: continue its own random number generator), on the threads
    /// (a reset rebuilds the env's physics world; about a tenth of a step's cost).
    pub fn reset_each(&mut self, seeds: &[Option<u64>]) -> Vec<GoalObs> {
        assert_eq!(seeds.len(), self.envs.len(), "one seed per environment");
        self.map_envs(seeds, |e, &seed| e.reset(seed))
    }

    /// Resets, on the threads, the envs whose `mask` entry is true, each continuing its
    /// own random number generator (a gymnasium-style autoreset after truncation); returns their new
    /// observations, None for the envs left as they were. A reset rebuilds the env's
    /// physics world: one at a time on the calling thread, the resets after each
    /// truncation kept the other threads waiting (`bench sim`, 8 envs on 2 threads: 1.88x
    /// one thread that way on pick_and_place, 1.91x this way).
    pub fn reset_where(&mut self, mask: &[bool]) -> Vec<Option<GoalObs>> {
        assert_eq!(
            mask.len(),
            self.envs.len(),
            "one mask entry per environment"
        );
        self.map_envs(mask, |e, &reset| reset.then(|| e.reset(None)))
    }

    /// Steps env i with `actions[i]`. Envs that truncate are not reset automatically:
    /// call `reset_one` (gymnasium's autoreset is a front end's choice).
    pub fn step(&mut self, actions: &[[f64; 4]]) -> Result<Vec<Step>> {
        if actions.len() != self.envs.len() {
            return Err(SimError::Invalid(format!(
                "got {} actions for {} environments",
                actions.len(),
                self.envs.len()
            )));
        }
        self.map_envs(actions, |e, a| e.step(a))
            .into_iter()
            .collect()
    }

    pub fn reset_one(&mut self, index: usize, seed: Option<u64>) -> GoalObs {
        self.envs[index].reset(seed)
    }
}
