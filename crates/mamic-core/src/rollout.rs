//! Rollout workers: N environments stepped together, the actor acting on all of them in
//! one batch. Each episode's reset seed is given by the caller, so a run is reproducible
//! whatever the thread count.
use crate::ddpg::{explore, Ddpg};
use crate::goals::BehaviourGoals;
use crate::replay::{Episode, GOAL_SIZE};
use mamic_sim::env::ACTION_SIZE;
use mamic_sim::vec_env::VecEnv;
use mamic_sim::{GoalEnv, RewardInfo};
use mamic_util::rng::Rng;

/// Exploration settings of a training rollout (none: deterministic test rollouts).
#[derive(Clone, Copy, Debug)]
pub struct Exploration {
    pub noise_eps: f64,
    pub random_eps: f64,
}

/// One batch of finished episodes.
pub struct RolloutResult {
    pub episodes: Vec<Episode>,
    /// Mean Q(o, g, u) of the actions taken (test rollouts report it).
    pub mean_q: f64,
}

pub struct RolloutWorkers<E: GoalEnv> {
    envs: VecEnv<E>,
    horizon: usize,
}

impl<E: GoalEnv> RolloutWorkers<E> {
    pub fn new(envs: VecEnv<E>) -> Self {
        let horizon = envs.envs()[0].max_episode_steps();
        RolloutWorkers { envs, horizon }
    }

    pub fn len(&self) -> usize {
        self.envs.len()
    }
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }
    pub fn horizon(&self) -> usize {
        self.horizon
    }
    pub fn observation_size(&self) -> usize {
        self.envs.observation_size()
    }
    pub fn envs(&self) -> &VecEnv<E> {
        &self.envs
    }

    /// Whether the scene's reward needs activation flags (receptor): it refuses a goal
    /// row without them.
    pub fn reward_needs_flags(&self) -> bool {
        let origin = [0.0; GOAL_SIZE];
        self.compute_reward(&origin, &origin, None).is_err()
    }

    /// The scene's batched reward with flags, as the replay buffer needs it.
    pub fn compute_reward(
        &self,
        achieved: &[f64],
        desired: &[f64],
        flags: Option<&[bool]>,
    ) -> mamic_sim::Result<Vec<f64>> {
        self.envs.compute_reward(
            achieved,
            desired,
            &RewardInfo {
                receptor_activated: flags,
            },
        )
    }

    /// Runs one episode on every env (env i reset with `seeds[i]`). With `goals`, the
    /// behaviour goal is chosen by it; without, it is the task's desired goal.
    /// `with_q` also evaluates the critic on every action taken. `observe`, if given,
    /// sees the environments after the reset and after every step.
    pub fn run(
        &mut self,
        agent: &Ddpg,
        seeds: &[u64],
        goals: &mut dyn BehaviourGoals,
        exploration: Option<Exploration>,
        with_q: bool,
        rng: &mut Rng,
        mut observe: Option<&mut dyn FnMut(&VecEnv<E>)>,
    ) -> mamic_sim::Result<RolloutResult> {
        let n = self.envs.len();
        assert_eq!(seeds.len(), n, "one seed per environment");
        let obs_size = self.observation_size();
        let starts = self
            .envs
            .reset_each(&seeds.iter().map(|&s| Some(s)).collect::<Vec<_>>());
        let behaviour = goals.choose(&starts, rng);
        assert_eq!(behaviour.len(), n, "one behaviour goal per environment");
        let goal_rows: Vec<f64> = behaviour.iter().flatten().copied().collect();
        let mut episodes: Vec<Episode> = starts
            .iter()
            .zip(&behaviour)
            .map(|(s, g)| Episode {
                obs: Vec::with_capacity((self.horizon + 1) * obs_size),
                achieved: Vec::with_capacity((self.horizon + 1) * GOAL_SIZE),
                goal: *g,
                desired: s.desired_goal,
                actions: Vec::with_capacity(self.horizon * ACTION_SIZE),
                activated: None,
                success: false,
            })
            .collect();
        let mut current_obs: Vec<f64> = Vec::with_capacity(n * obs_size);
        for (ep, s) in episodes.iter_mut().zip(&starts) {
            ep.obs.extend(s.observation.iter().map(|&x| x as f32));
            ep.achieved.extend_from_slice(&s.achieved_goal);
            current_obs.extend_from_slice(&s.observation);
        }
        if let Some(f) = observe.as_deref_mut() {
            f(&self.envs);
        }
        let mut q_sum = 0.0;
        let mut flags: Vec<Vec<bool>> = vec![Vec::new(); n];
        for _ in 0..self.horizon {
            let mut actions = agent.act(&current_obs, &goal_rows);
            if let Some(x) = exploration {
                for a in actions.chunks_exact_mut(ACTION_SIZE) {
                    explore(a, x.noise_eps, x.random_eps, rng);
                }
            }
            if with_q {
                q_sum += agent
                    .q_values(&current_obs, &goal_rows, &actions)
                    .iter()
                    .map(|&q| q as f64)
                    .sum::<f64>();
            }
            let env_actions: Vec<[f64; 4]> = actions
                .chunks_exact(ACTION_SIZE)
                .map(|a| [a[0] as f64, a[1] as f64, a[2] as f64, a[3] as f64])
                .collect();
            let steps = self.envs.step(&env_actions)?;
            if let Some(f) = observe.as_deref_mut() {
                f(&self.envs);
            }
            current_obs.clear();
            for (i, (ep, step)) in episodes.iter_mut().zip(&steps).enumerate() {
                ep.actions
                    .extend_from_slice(&actions[i * ACTION_SIZE..(i + 1) * ACTION_SIZE]);
                ep.obs
                    .extend(step.obs.observation.iter().map(|&x| x as f32));
                ep.achieved.extend_from_slice(&step.obs.achieved_goal);
                current_obs.extend_from_slice(&step.obs.observation);
                if let Some(f) = step.info.receptor_activated {
                    if flags[i].is_empty() {
                        // Activation cannot hold at reset: the object starts outside the receptor.
                        flags[i].push(false);
                    }
                    flags[i].push(f);
                }
            }
        }
        // Success at the last step, judged against the behaviour goal by the scene's own
        // reward (for the task's goal this is exactly `info.is_success`).
        let last_achieved: Vec<f64> = episodes
            .iter()
            .flat_map(|e| e.achieved[self.horizon * GOAL_SIZE..].to_vec())
            .collect();
        for (ep, f) in episodes.iter_mut().zip(flags) {
            if !f.is_empty() {
                ep.activated = Some(f);
            }
        }
        let last_flags: Option<Vec<bool>> = episodes
            .iter()
            .map(|e| e.activated.as_ref().map(|f| f[self.horizon]))
            .collect();
        let rewards = self.compute_reward(&last_achieved, &goal_rows, last_flags.as_deref())?;
        for (ep, r) in episodes.iter_mut().zip(rewards) {
            ep.success = r == 0.0;
        }
        let mean_q = if with_q {
            q_sum / (n * self.horizon) as f64
        } else {
            f64::NAN
        };
        Ok(RolloutResult { episodes, mean_q })
    }
}
