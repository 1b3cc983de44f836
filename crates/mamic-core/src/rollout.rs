//! Rollout workers: N environments stepped together, the actor acting on all of them in
//! one batch. Each episode's reset seed is given by the caller, so a run is reproducible
//! whatever the thread count.
use crate::ddpg::{explore, Ddpg};
use crate::goals::BehaviourGoals;
use crate::replay::{Episode, GOAL_SIZE};
use crate::stages::{EpisodeStages, GoalSpace, StagePlan, STAGE_FEATURE};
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
    /// Whether episodes run in stages (`crate::stages`): the policy's observations then
    /// end with the stage index, and every round must come with a stage plan.
    staged: bool,
}

impl<E: GoalEnv> RolloutWorkers<E> {
    pub fn new(envs: VecEnv<E>) -> Self {
        let horizon = envs.envs()[0].max_episode_steps();
        RolloutWorkers {
            envs,
            horizon,
            staged: false,
        }
    }

    /// Episodes in stages from now on (see the field).
    pub fn set_staged(&mut self, staged: bool) {
        self.staged = staged;
    }

    /// The size of the policy's observations: the scene's, and the stage index where
    /// episodes are staged.
    pub fn policy_observation_size(&self) -> usize {
        self.observation_size() + if self.staged { STAGE_FEATURE } else { 0 }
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
    /// behaviour goal is chosen by it; without, it is the task's desired goal. Where
    /// episodes are staged, `goals` gives the stage plan and each episode moves to its
    /// next stage when it reaches the current one's goal (`crate::stages`).
    /// `with_q` also evaluates the critic on every action taken. `observe`, if given,
    /// sees the environments after the reset and after every step.
    #[allow(clippy::too_many_arguments)]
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
        let obs_size = self.policy_observation_size();
        let starts = self
            .envs
            .reset_each(&seeds.iter().map(|&s| Some(s)).collect::<Vec<_>>());
        let plan = if self.staged {
            let plan = goals
                .plan(&starts, rng)
                .expect("staged episodes come with a stage plan");
            assert_eq!(plan.goals.len(), n, "one stage plan per environment");
            Some(plan)
        } else {
            None
        };
        let behaviour = match &plan {
            Some(plan) => plan.goals.iter().map(|g| g[0]).collect(),
            None => goals.choose(&starts, rng),
        };
        assert_eq!(behaviour.len(), n, "one behaviour goal per environment");
        let mut goal_rows: Vec<f64> = behaviour.iter().flatten().copied().collect();
        let mut stage = vec![0usize; n];
        let mut episodes: Vec<Episode> = starts
            .iter()
            .zip(&behaviour)
            .enumerate()
            .map(|(i, (s, g))| Episode {
                obs: Vec::with_capacity((self.horizon + 1) * obs_size),
                achieved: Vec::with_capacity((self.horizon + 1) * GOAL_SIZE),
                goal: *g,
                desired: s.desired_goal,
                actions: Vec::with_capacity(self.horizon * ACTION_SIZE),
                activated: None,
                success: false,
                stages: plan.as_ref().map(|p| EpisodeStages {
                    goals: p.goals[i].clone(),
                    spaces: p.spaces.clone(),
                    reached: 0,
                }),
            })
            .collect();
        let mut current_obs: Vec<f64> = Vec::with_capacity(n * obs_size);
        for (ep, s) in episodes.iter_mut().zip(&starts) {
            ep.obs.extend(s.observation.iter().map(|&x| x as f32));
            ep.achieved.extend_from_slice(&s.achieved_goal);
            current_obs.extend_from_slice(&s.observation);
            if self.staged {
                ep.obs.push(0.0);
                current_obs.push(0.0);
            }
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
            if let Some(plan) = &plan {
                // The stage an episode is in after this step: the next one where the
                // step reached the current stage's goal (one stage per step at most).
                let states: Vec<(&[f64], [f64; GOAL_SIZE])> = steps
                    .iter()
                    .map(|s| (&s.obs.observation[..], s.obs.achieved_goal))
                    .collect();
                let reached = self.stage_goals_reached(plan, &stage, &states)?;
                for i in 0..n {
                    if reached[i] && stage[i] < plan.last[i] {
                        stage[i] += 1;
                        goal_rows[i * GOAL_SIZE..(i + 1) * GOAL_SIZE]
                            .copy_from_slice(&plan.goals[i][stage[i]]);
                    }
                    episodes[i].obs.push(stage[i] as f32);
                    // The stage value of env i ends its observation row in current_obs.
                    let row_end = (i + 1) * obs_size;
                    current_obs.insert(row_end - 1, stage[i] as f64);
                }
            }
        }
        // Success at the last step, judged against the behaviour goal by the scene's own
        // reward (for the task's goal this is exactly `info.is_success`); in a staged
        // episode against the goal of the stage it ended in, in that stage's space.
        for (ep, f) in episodes.iter_mut().zip(flags) {
            if !f.is_empty() {
                ep.activated = Some(f);
            }
        }
        let horizon = self.horizon;
        let last_state = |ep: &Episode| -> ([f64; GOAL_SIZE], Option<bool>) {
            let a = &ep.achieved[horizon * GOAL_SIZE..];
            (
                [a[0], a[1], a[2]],
                ep.activated.as_ref().map(|f| f[horizon]),
            )
        };
        let successes = match &plan {
            Some(plan) => {
                let states: Vec<(Vec<f64>, [f64; GOAL_SIZE])> = episodes
                    .iter()
                    .map(|ep| {
                        let obs = &ep.obs[horizon * obs_size..(horizon + 1) * obs_size];
                        (obs.iter().map(|&x| x as f64).collect(), last_state(ep).0)
                    })
                    .collect();
                let states: Vec<(&[f64], [f64; GOAL_SIZE])> =
                    states.iter().map(|(o, a)| (&o[..], *a)).collect();
                let last_flags: Option<Vec<bool>> =
                    episodes.iter().map(|e| last_state(e).1).collect();
                self.stage_goals_reached_with(plan, &stage, &states, last_flags.as_deref())?
            }
            None => {
                let last_achieved: Vec<f64> = episodes
                    .iter()
                    .flat_map(|e| last_state(e).0)
                    .collect();
                let last_flags: Option<Vec<bool>> =
                    episodes.iter().map(|e| last_state(e).1).collect();
                self.compute_reward(&last_achieved, &goal_rows, last_flags.as_deref())?
                    .into_iter()
                    .map(|r| r == 0.0)
                    .collect()
            }
        };
        for (i, (ep, success)) in episodes.iter_mut().zip(successes).enumerate() {
            ep.success = success;
            if let Some(stages) = &mut ep.stages {
                stages.reached = stage[i];
                ep.goal = stages.goals[stage[i]];
            }
        }
        let mean_q = if with_q {
            q_sum / (n * self.horizon) as f64
        } else {
            f64::NAN
        };
        Ok(RolloutResult { episodes, mean_q })
    }

    /// Whether each env's state reached the goal of the stage it is in, for the envs that
    /// may still move on, during an episode (no flags: a sub-goal stage needs none, and
    /// the task's stage is never left).
    fn stage_goals_reached(
        &self,
        plan: &StagePlan,
        stage: &[usize],
        states: &[(&[f64], [f64; GOAL_SIZE])],
    ) -> mamic_sim::Result<Vec<bool>> {
        let open: Vec<usize> = (0..stage.len())
            .filter(|&i| stage[i] < plan.last[i])
            .collect();
        let mut reached = vec![false; stage.len()];
        if open.is_empty() {
            return Ok(reached);
        }
        let (mut positions, mut goals) = (Vec::new(), Vec::new());
        for &i in &open {
            let space = plan.space(stage[i]).expect("a stage below the last is a sub-goal's");
            let (obs, achieved) = states[i];
            positions.extend(space.position(obs, achieved));
            goals.extend(plan.goals[i][stage[i]]);
        }
        let held = self.reward_needs_flags().then(|| vec![true; open.len()]);
        let rewards = self.compute_reward(&positions, &goals, held.as_deref())?;
        for (&i, r) in open.iter().zip(rewards) {
            reached[i] = r == 0.0;
        }
        Ok(reached)
    }

    /// Whether each env's state reached the goal of the stage it is in, every env: a
    /// sub-goal stage in its space (flag held), the task's stage by the scene's reward
    /// with the episode's flags.
    fn stage_goals_reached_with(
        &self,
        plan: &StagePlan,
        stage: &[usize],
        states: &[(&[f64], [f64; GOAL_SIZE])],
        flags: Option<&[bool]>,
    ) -> mamic_sim::Result<Vec<bool>> {
        let (mut positions, mut goals, mut held) = (Vec::new(), Vec::new(), Vec::new());
        for (i, &(obs, achieved)) in states.iter().enumerate() {
            let space = plan.space(stage[i]);
            positions.extend(space.unwrap_or(GoalSpace::Object).position(obs, achieved));
            goals.extend(plan.goals[i][stage[i]]);
            if let Some(f) = flags {
                held.push(space.is_some() || f[i]);
            }
        }
        let held = flags.map(|_| held);
        Ok(self
            .compute_reward(&positions, &goals, held.as_deref())?
            .into_iter()
            .map(|r| r == 0.0)
            .collect())
    }
}
