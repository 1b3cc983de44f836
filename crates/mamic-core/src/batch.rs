//! A sampled, relabelled batch of transitions, ready for the learner: transitions drawn
//! uniformly from an episode store (`replay`), their goals chosen by a
//! `relabel::GoalRelabeler`, and their rewards recomputed by the scene's batched
//! `compute_reward`.
use crate::relabel::GoalRelabeler;
use crate::replay::{EpisodeStore, GoalSource, TransitionIndex, GOAL_SIZE};
use crate::stages::stage_of;
use mamic_sim::env::ACTION_SIZE;
use mamic_util::rng::Rng;

/// A sampled, relabelled batch, ready for the learner (row-major, f64 before normalising).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TransitionBatch {
    pub obs: Vec<f64>,
    pub next_obs: Vec<f64>,
    pub goals: Vec<f64>,
    pub actions: Vec<f32>,
    pub rewards: Vec<f64>,
    pub indices: Vec<TransitionIndex>,
    pub sources: Vec<GoalSource>,
}

impl TransitionBatch {
    pub fn len(&self) -> usize {
        self.indices.len()
    }
    pub fn is_empty(&self) -> bool {
        self.indices.is_empty()
    }
}

/// The batched reward function of the scene (mamic-sim's `compute_reward`).
pub type RewardFn<'a> = dyn Fn(&[f64], &[f64], Option<&[bool]>) -> mamic_sim::Result<Vec<f64>> + 'a;

/// Samples `batch` transitions uniformly (episode, then t in 0..T), relabels their goals
/// and recomputes rewards as compute_reward(achieved[t+1], goal, activated[t+1]).
///
/// Staged episodes (`crate::stages`): a transition belongs to the stage it was acted in
/// (stage(t)), and is a transition of that stage's problem: its next observation
/// carries stage(t) too (the stage may have moved on at t+1), and its reward is judged
/// in that stage's space: the task's stage by the scene's reward as above, a sub-goal
/// stage by the same test on the position of its space, with the activation flag held
/// (a sub-goal needs none).
pub fn sample_transitions(
    store: &dyn EpisodeStore,
    batch: usize,
    relabeler: &mut dyn GoalRelabeler,
    reward: &RewardFn,
    rng: &mut Rng,
) -> mamic_sim::Result<TransitionBatch> {
    let (n, horizon, obs_size) = (store.episode_count(), store.horizon(), store.obs_size());
    assert!(n > 0, "cannot sample from an empty replay buffer");
    let indices: Vec<TransitionIndex> = (0..batch)
        .map(|_| TransitionIndex {
            episode: rng.below(n),
            t: rng.below(horizon),
        })
        .collect();
    let relabelled = relabeler.relabel(store, &indices, rng);
    let mut out = TransitionBatch {
        obs: Vec::with_capacity(batch * obs_size),
        next_obs: Vec::with_capacity(batch * obs_size),
        goals: Vec::with_capacity(batch * GOAL_SIZE),
        actions: Vec::with_capacity(batch * ACTION_SIZE),
        rewards: Vec::new(),
        indices,
        sources: Vec::with_capacity(batch),
    };
    let mut next_achieved = Vec::with_capacity(batch * GOAL_SIZE);
    let mut flags = Vec::with_capacity(batch);
    let staged = store.is_staged();
    for (ix, (goal, source)) in out.indices.iter().zip(relabelled) {
        let (e, t) = (ix.episode, ix.t);
        let obs = store.obs(e, t);
        out.obs.extend(obs.iter().map(|&x| x as f64));
        let next = store.obs(e, t + 1);
        out.next_obs.extend(next.iter().map(|&x| x as f64));
        out.actions.extend_from_slice(store.action(e, t));
        out.goals.extend_from_slice(&goal);
        out.sources.push(source);
        let sub_goal_space = if staged {
            let stage = stage_of(obs);
            *out.next_obs.last_mut().expect("a staged observation") = stage as f64;
            store.stage_spaces().get(stage).copied()
        } else {
            None
        };
        match sub_goal_space {
            Some(space) => {
                next_achieved.extend_from_slice(&space.position(next, store.achieved(e, t + 1)));
                if store.activated(e, t + 1).is_some() {
                    flags.push(true);
                }
            }
            None => {
                next_achieved.extend_from_slice(&store.achieved(e, t + 1));
                if let Some(f) = store.activated(e, t + 1) {
                    flags.push(f);
                }
            }
        }
    }
    let flags = (flags.len() == batch && batch > 0).then_some(flags.as_slice());
    out.rewards = reward(&next_achieved, &out.goals, flags)?;
    Ok(out)
}
