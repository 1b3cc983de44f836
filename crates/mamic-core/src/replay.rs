//! Episode replay for off-policy goal-conditioned learners (baselines' `replay_buffer.py`):
//! whole episodes are stored, goals are relabelled when a batch is sampled (`batch.rs`,
//! by a `relabel::GoalRelabeler`) and rewards are recomputed by the scene's own batched `compute_reward`.
//!
//! An episode of T steps holds T+1 observations and achieved goals (index T is the state
//! after the last step), T actions, its behaviour goal (the goal it pursued) and the
//! task's desired goal (they differ under a curriculum), and, for scenes whose reward
//! needs it (receptor), T+1 activation flags (flag t+1 is the one after step t).
use crate::stages::{stage_of, EpisodeStages, GoalSpace};
use mamic_nn::checkpoint::{Array, Checkpoint};
use mamic_sim::env::ACTION_SIZE;
use mamic_util::rng::Rng;
use serde::{Deserialize, Serialize};
use std::path::Path;

pub const GOAL_SIZE: usize = 3;

/// One finished episode, as a rollout produces it.
#[derive(Clone, Debug, PartialEq)]
pub struct Episode {
    pub obs: Vec<f32>,
    pub achieved: Vec<f64>,
    /// The behaviour goal: the one the policy was conditioned on.
    pub goal: [f64; GOAL_SIZE],
    /// The task's desired goal of the episode (from its reset).
    pub desired: [f64; GOAL_SIZE],
    pub actions: Vec<f32>,
    pub activated: Option<Vec<bool>>,
    /// Success at the last step, against the behaviour goal (for the task's goal this is
    /// `is_success`; in a staged episode, against the goal of the stage it ended in).
    pub success: bool,
    /// The stages of a staged episode (`crate::stages`, MaMiC); its observations then
    /// carry the stage index as their last value. None otherwise.
    pub stages: Option<EpisodeStages>,
}

/// Read access to stored episodes, shared by the buffer and a batch of fresh episodes.
pub trait EpisodeStore {
    fn episode_count(&self) -> usize;
    /// Steps per episode (T).
    fn horizon(&self) -> usize;
    fn obs_size(&self) -> usize;
    /// Observation t in 0..=T of episode e.
    fn obs(&self, e: usize, t: usize) -> &[f32];
    fn achieved(&self, e: usize, t: usize) -> [f64; GOAL_SIZE];
    /// The behaviour goal of episode e.
    fn goal(&self, e: usize) -> [f64; GOAL_SIZE];
    /// The task's desired goal of episode e.
    fn desired(&self, e: usize) -> [f64; GOAL_SIZE];
    fn action(&self, e: usize, t: usize) -> &[f32];
    /// The activation flag after step t-1 (t in 0..=T), where the scene has one.
    fn activated(&self, e: usize, t: usize) -> Option<bool>;

    /// The sub-goal stages' goal spaces of staged episodes (`crate::stages`); empty
    /// where episodes are not staged.
    fn stage_spaces(&self) -> &[GoalSpace] {
        &[]
    }
    /// The goal episode e pursued in stage s (staged episodes only).
    fn stage_goal(&self, _e: usize, _s: usize) -> [f64; GOAL_SIZE] {
        unreachable!("stage goals are asked of staged episodes only")
    }
    /// Whether the episodes are staged.
    fn is_staged(&self) -> bool {
        !self.stage_spaces().is_empty()
    }
    /// The stage of state t of episode e (staged episodes: their observation's last value).
    fn stage(&self, e: usize, t: usize) -> usize {
        stage_of(self.obs(e, t))
    }
}

/// Which stored transition a batch row came from, and where its goal came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TransitionIndex {
    pub episode: usize,
    pub t: usize,
}

/// Where a training goal came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GoalSource {
    /// The episode's behaviour goal.
    Behaviour,
    /// The achieved goal at this index of the same episode.
    Achieved(usize),
    /// The episode's desired goal (the task's).
    Desired,
    /// A goal a curriculum generated.
    Generated,
}

/// Fresh episodes viewed as a store (the normaliser samples from them).
pub struct EpisodeSlice<'a> {
    episodes: &'a [Episode],
    horizon: usize,
    obs_size: usize,
}

impl<'a> EpisodeSlice<'a> {
    pub fn new(episodes: &'a [Episode]) -> Self {
        let first = &episodes[0];
        let horizon = first.actions.len() / ACTION_SIZE;
        EpisodeSlice {
            episodes,
            horizon,
            obs_size: first.obs.len() / (horizon + 1),
        }
    }
}

impl EpisodeStore for EpisodeSlice<'_> {
    fn episode_count(&self) -> usize {
        self.episodes.len()
    }
    fn horizon(&self) -> usize {
        self.horizon
    }
    fn obs_size(&self) -> usize {
        self.obs_size
    }
    fn obs(&self, e: usize, t: usize) -> &[f32] {
        &self.episodes[e].obs[t * self.obs_size..(t + 1) * self.obs_size]
    }
    fn achieved(&self, e: usize, t: usize) -> [f64; GOAL_SIZE] {
        let a = &self.episodes[e].achieved[t * GOAL_SIZE..];
        [a[0], a[1], a[2]]
    }
    fn goal(&self, e: usize) -> [f64; GOAL_SIZE] {
        self.episodes[e].goal
    }
    fn desired(&self, e: usize) -> [f64; GOAL_SIZE] {
        self.episodes[e].desired
    }
    fn action(&self, e: usize, t: usize) -> &[f32] {
        &self.episodes[e].actions[t * ACTION_SIZE..(t + 1) * ACTION_SIZE]
    }
    fn activated(&self, e: usize, t: usize) -> Option<bool> {
        self.episodes[e].activated.as_ref().map(|f| f[t])
    }
    fn stage_spaces(&self) -> &[GoalSpace] {
        self.episodes[0]
            .stages
            .as_ref()
            .map_or(&[], |s| &s.spaces[..])
    }
    fn stage_goal(&self, e: usize, s: usize) -> [f64; GOAL_SIZE] {
        self.episodes[e].stages.as_ref().expect("a staged episode").goals[s]
    }
}

/// The buffer's sizes and counters (its arrays travel separately, in binary).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct BufferMeta {
    capacity: usize,
    horizon: usize,
    obs_size: usize,
    has_flags: bool,
    len: usize,
    /// Episodes ever stored (including replaced ones).
    stored_total: u64,
    /// Stage goals per episode (K + 1) where episodes are staged; 0 otherwise.
    #[serde(default)]
    stages: usize,
}

/// The replay buffer: fixed-size arrays of episodes; sequential until full, then random
/// replacement of stored episodes (baselines, not FIFO).
#[derive(Clone, Debug, PartialEq)]
pub struct ReplayBuffer {
    meta: BufferMeta,
    obs: Vec<f32>,
    achieved: Vec<f64>,
    goals: Vec<f64>,
    desired: Vec<f64>,
    actions: Vec<f32>,
    flags: Vec<bool>,
    /// Staged episodes: their stage goals [episodes, K + 1, 3], and the sub-goal
    /// stages' spaces (from the run's config, not stored per episode).
    stage_goals: Vec<f64>,
    stage_spaces: Vec<GoalSpace>,
}

impl ReplayBuffer {
    /// Room for `transitions / horizon` episodes (at least one). Whether episodes carry
    /// activation flags is learnt from the first one stored.
    pub fn new(transitions: usize, horizon: usize, obs_size: usize) -> Self {
        ReplayBuffer {
            meta: BufferMeta {
                capacity: (transitions / horizon).max(1),
                horizon,
                obs_size,
                has_flags: false,
                len: 0,
                stored_total: 0,
                stages: 0,
            },
            obs: Vec::new(),
            achieved: Vec::new(),
            goals: Vec::new(),
            desired: Vec::new(),
            actions: Vec::new(),
            flags: Vec::new(),
            stage_goals: Vec::new(),
            stage_spaces: Vec::new(),
        }
    }

    /// The same empty buffer for staged episodes whose sub-goal stages are in `spaces`
    /// (K of them; each episode keeps K + 1 stage goals).
    pub fn staged(mut self, spaces: Vec<GoalSpace>) -> Self {
        self.meta.stages = spaces.len() + 1;
        self.stage_spaces = spaces;
        self
    }

    pub fn capacity_episodes(&self) -> usize {
        self.meta.capacity
    }
    pub fn len(&self) -> usize {
        self.meta.len
    }
    pub fn is_empty(&self) -> bool {
        self.meta.len == 0
    }
    pub fn transitions(&self) -> usize {
        self.meta.len * self.meta.horizon
    }
    pub fn stored_total(&self) -> u64 {
        self.meta.stored_total
    }

    /// Stores episodes; once full, each replaces a uniformly chosen stored one.
    pub fn store(&mut self, episodes: &[Episode], rng: &mut Rng) {
        for ep in episodes {
            assert_eq!(
                ep.actions.len(),
                self.meta.horizon * ACTION_SIZE,
                "episode length differs from the buffer's horizon"
            );
            assert_eq!(
                ep.obs.len(),
                (self.meta.horizon + 1) * self.meta.obs_size,
                "observation size differs from the buffer's"
            );
            if self.meta.stored_total == 0 {
                self.meta.has_flags = ep.activated.is_some();
            }
            assert_eq!(
                ep.activated.is_some(),
                self.meta.has_flags,
                "activation flags present in some episodes only"
            );
            assert_eq!(
                ep.stages.as_ref().map_or(0, |s| s.goals.len()),
                self.meta.stages,
                "stage goals differ from the buffer's stages"
            );
            let slot = if self.meta.len < self.meta.capacity {
                self.meta.len += 1;
                self.push_slot();
                self.meta.len - 1
            } else {
                rng.below(self.meta.capacity)
            };
            self.write_slot(slot, ep);
            self.meta.stored_total += 1;
        }
    }

    fn push_slot(&mut self) {
        let (h, o) = (self.meta.horizon, self.meta.obs_size);
        self.obs.resize(self.obs.len() + (h + 1) * o, 0.0);
        self.achieved
            .resize(self.achieved.len() + (h + 1) * GOAL_SIZE, 0.0);
        self.goals.resize(self.goals.len() + GOAL_SIZE, 0.0);
        self.desired.resize(self.desired.len() + GOAL_SIZE, 0.0);
        self.actions
            .resize(self.actions.len() + h * ACTION_SIZE, 0.0);
        if self.meta.has_flags {
            self.flags.resize(self.flags.len() + h + 1, false);
        }
        self.stage_goals
            .resize(self.stage_goals.len() + self.meta.stages * GOAL_SIZE, 0.0);
    }

    fn write_slot(&mut self, slot: usize, ep: &Episode) {
        let (h, o) = (self.meta.horizon, self.meta.obs_size);
        self.obs[slot * (h + 1) * o..(slot + 1) * (h + 1) * o].copy_from_slice(&ep.obs);
        self.achieved[slot * (h + 1) * GOAL_SIZE..(slot + 1) * (h + 1) * GOAL_SIZE]
            .copy_from_slice(&ep.achieved);
        self.goals[slot * GOAL_SIZE..(slot + 1) * GOAL_SIZE].copy_from_slice(&ep.goal);
        self.desired[slot * GOAL_SIZE..(slot + 1) * GOAL_SIZE].copy_from_slice(&ep.desired);
        self.actions[slot * h * ACTION_SIZE..(slot + 1) * h * ACTION_SIZE]
            .copy_from_slice(&ep.actions);
        if let Some(f) = &ep.activated {
            self.flags[slot * (h + 1)..(slot + 1) * (h + 1)].copy_from_slice(f);
        }
        if let Some(stages) = &ep.stages {
            let row = self.meta.stages * GOAL_SIZE;
            let goals: Vec<f64> = stages.goals.iter().flatten().copied().collect();
            self.stage_goals[slot * row..(slot + 1) * row].copy_from_slice(&goals);
        }
    }
}

impl ReplayBuffer {
    /// Saves the stored episodes as `{prefix}.obs` [episodes, T+1, obs], `.achieved`
    /// [episodes, T+1, 3], `.goals` (behaviour) and `.desired` [episodes, 3], `.actions`
    /// [episodes, T, 4] and `.flags` [episodes, T+1] (empty where the scene has none),
    /// and the buffer's bookkeeping as the metadata `{prefix}`.
    pub fn save_into(&self, checkpoint: &mut Checkpoint, prefix: &str) {
        let (n, h, o) = (self.meta.len, self.meta.horizon, self.meta.obs_size);
        let flag_rows = if self.meta.has_flags { n } else { 0 };
        let name = |part: &str| format!("{prefix}.{part}");
        checkpoint.put(&name("obs"), &[n, h + 1, o], Array::F32(self.obs.clone()));
        checkpoint.put(
            &name("achieved"),
            &[n, h + 1, GOAL_SIZE],
            Array::F64(self.achieved.clone()),
        );
        checkpoint.put(
            &name("goals"),
            &[n, GOAL_SIZE],
            Array::F64(self.goals.clone()),
        );
        checkpoint.put(
            &name("desired"),
            &[n, GOAL_SIZE],
            Array::F64(self.desired.clone()),
        );
        checkpoint.put(
            &name("actions"),
            &[n, h, ACTION_SIZE],
            Array::F32(self.actions.clone()),
        );
        checkpoint.put(
            &name("flags"),
            &[flag_rows, h + 1],
            Array::Bool(self.flags.clone()),
        );
        if self.meta.stages > 0 {
            checkpoint.put(
                &name("stage_goals"),
                &[n, self.meta.stages, GOAL_SIZE],
                Array::F64(self.stage_goals.clone()),
            );
        }
        checkpoint.put_meta(
            prefix,
            serde_json::to_value(self.meta).expect("buffer metadata serialises"),
        );
    }

    /// Rebuilds a buffer saved by `save_into` into one like `fresh` (the empty buffer the
    /// config and the scene make): its capacity, horizon and observation size must be
    /// the file's, and every array must have the shape they and the stored episode count
    /// give. `flags_needed`: whether the scene's reward needs activation flags. A file
    /// whose arrays disagree with its own config is refused here, naming what differs.
    ///
    /// `behaviour_is_desired`: whether the run's behaviour goals are the task's (HER,
    /// DDPG); only then may `.desired` be absent (a checkpoint written before episodes
    /// kept their desired goal), and it is the behaviour goals.
    pub fn load_from(
        checkpoint: &Checkpoint,
        prefix: &str,
        fresh: &ReplayBuffer,
        flags_needed: bool,
        behaviour_is_desired: bool,
        path: &Path,
    ) -> crate::error::Result<Self> {
        let name = |part: &str| format!("{prefix}.{part}");
        let meta: BufferMeta = checkpoint.meta(path, prefix)?;
        let bad = |message: String| crate::error::CoreError::Checkpoint {
            path: path.into(),
            message: format!("metadata `{prefix}`: {message}"),
        };
        let want = fresh.meta;
        if meta.obs_size != want.obs_size {
            return Err(bad(format!(
                "observations of {} values; the config's scene needs {}",
                meta.obs_size, want.obs_size
            )));
        }
        if meta.horizon != want.horizon {
            return Err(bad(format!(
                "episodes of {} steps; the config's scene has {}",
                meta.horizon, want.horizon
            )));
        }
        if meta.capacity != want.capacity {
            return Err(bad(format!(
                "room for {} episodes; the config's replay.buffer_size gives {}",
                meta.capacity, want.capacity
            )));
        }
        if meta.stages != want.stages {
            return Err(bad(format!(
                "episodes of {} stage goals; the config's curriculum gives {}",
                meta.stages, want.stages
            )));
        }
        if meta.len > meta.capacity || (meta.len as u64) > meta.stored_total {
            return Err(bad(format!(
                "{} episodes held, {} ever stored, room for {}",
                meta.len, meta.stored_total, meta.capacity
            )));
        }
        if meta.stored_total > 0 && meta.has_flags != flags_needed {
            return Err(bad(if flags_needed {
                "episodes without activation flags; the config's scene needs them".into()
            } else {
                "episodes with activation flags; the config's scene has none".into()
            }));
        }
        let (n, h, o) = (meta.len, meta.horizon, meta.obs_size);
        let flag_rows = if meta.has_flags { n } else { 0 };
        let needs = format!("storing {n} episodes of the config's scene");
        let old_without_desired =
            behaviour_is_desired && checkpoint.tensor(&name("desired")).is_none();
        for (part, shape) in [
            ("obs", vec![n, h + 1, o]),
            ("achieved", vec![n, h + 1, GOAL_SIZE]),
            ("goals", vec![n, GOAL_SIZE]),
            ("desired", vec![n, GOAL_SIZE]),
            ("actions", vec![n, h, ACTION_SIZE]),
            ("flags", vec![flag_rows, h + 1]),
        ] {
            if part == "desired" && old_without_desired {
                continue;
            }
            checkpoint.check_shape(path, &name(part), &shape, &needs)?;
        }
        let stage_goals = if meta.stages > 0 {
            let shape = [n, meta.stages, GOAL_SIZE];
            checkpoint.check_shape(path, &name("stage_goals"), &shape, &needs)?;
            checkpoint.f64(path, &name("stage_goals"))?.to_vec()
        } else {
            Vec::new()
        };
        let goals = checkpoint.f64(path, &name("goals"))?.to_vec();
        let desired = if old_without_desired {
            goals.clone()
        } else {
            checkpoint.f64(path, &name("desired"))?.to_vec()
        };
        Ok(ReplayBuffer {
            meta,
            obs: checkpoint.f32(path, &name("obs"))?.to_vec(),
            achieved: checkpoint.f64(path, &name("achieved"))?.to_vec(),
            goals,
            desired,
            actions: checkpoint.f32(path, &name("actions"))?.to_vec(),
            flags: checkpoint.bools(path, &name("flags"))?.to_vec(),
            stage_goals,
            stage_spaces: fresh.stage_spaces.clone(),
        })
    }
}

impl EpisodeStore for ReplayBuffer {
    fn episode_count(&self) -> usize {
        self.meta.len
    }
    fn horizon(&self) -> usize {
        self.meta.horizon
    }
    fn obs_size(&self) -> usize {
        self.meta.obs_size
    }
    fn obs(&self, e: usize, t: usize) -> &[f32] {
        let start = (e * (self.meta.horizon + 1) + t) * self.meta.obs_size;
        &self.obs[start..start + self.meta.obs_size]
    }
    fn achieved(&self, e: usize, t: usize) -> [f64; GOAL_SIZE] {
        let s = (e * (self.meta.horizon + 1) + t) * GOAL_SIZE;
        [self.achieved[s], self.achieved[s + 1], self.achieved[s + 2]]
    }
    fn goal(&self, e: usize) -> [f64; GOAL_SIZE] {
        [
            self.goals[e * GOAL_SIZE],
            self.goals[e * GOAL_SIZE + 1],
            self.goals[e * GOAL_SIZE + 2],
        ]
    }
    fn desired(&self, e: usize) -> [f64; GOAL_SIZE] {
        [
            self.desired[e * GOAL_SIZE],
            self.desired[e * GOAL_SIZE + 1],
            self.desired[e * GOAL_SIZE + 2],
        ]
    }
    fn action(&self, e: usize, t: usize) -> &[f32] {
        let s = (e * self.meta.horizon + t) * ACTION_SIZE;
        &self.actions[s..s + ACTION_SIZE]
    }
    fn activated(&self, e: usize, t: usize) -> Option<bool> {
        self.meta
            .has_flags
            .then(|| self.flags[e * (self.meta.horizon + 1) + t])
    }
    fn stage_spaces(&self) -> &[GoalSpace] {
        &self.stage_spaces
    }
    fn stage_goal(&self, e: usize, s: usize) -> [f64; GOAL_SIZE] {
        let i = (e * self.meta.stages + s) * GOAL_SIZE;
        [self.stage_goals[i], self.stage_goals[i + 1], self.stage_goals[i + 2]]
    }
}
