//! How a sampled batch's goals are relabelled: one half of a curriculum
//! (`crate::curriculum`; the other half is `goals::BehaviourGoals`). HER (Andrychowicz et
//! al. 2017) is the default, and the curricula's mixtures use its goals too
//! ([`hindsight_goal`]).
//!
//! 'future' convention (baselines' `her_sampler.py`, the same set as SB3's): for a
//! transition at t, the new goal is the achieved goal at t' uniform in t+1..=T, i.e.
//! one of the goals achieved *after* the action at t, the final one included.
use crate::config::ReplayStrategy;
use crate::replay::{EpisodeStore, GoalSource, TransitionIndex, GOAL_SIZE};
use mamic_util::rng::Rng;

/// Chooses the training goal of each sampled transition.
pub trait GoalRelabeler: Send {
    /// One goal (and where it came from) per index, in order.
    fn relabel(
        &mut self,
        store: &dyn EpisodeStore,
        indices: &[TransitionIndex],
        rng: &mut Rng,
    ) -> Vec<([f64; GOAL_SIZE], GoalSource)>;
}

/// Hindsight relabelling with probability `probability` by one of HER's strategies.
#[derive(Clone, Copy, Debug)]
pub struct HerRelabeler {
    pub strategy: ReplayStrategy,
    pub probability: f64,
}

impl HerRelabeler {
    /// 'future' with k = 4 (probability 0.8), as the baselines.
    pub fn future(k: f64) -> Self {
        HerRelabeler {
            strategy: ReplayStrategy::Future,
            probability: 1.0 - 1.0 / (1.0 + k),
        }
    }
}

/// The hindsight goal of transition `ix` by `strategy` (an achieved goal of the same
/// episode), or None for `ReplayStrategy::None`.
pub fn hindsight_goal(
    strategy: ReplayStrategy,
    store: &dyn EpisodeStore,
    ix: &TransitionIndex,
    rng: &mut Rng,
) -> Option<([f64; GOAL_SIZE], GoalSource)> {
    let (t, horizon) = (ix.t, store.horizon());
    let source = match strategy {
        // t + 1 + floor(U * (T - t)): uniform over t+1..=T.
        ReplayStrategy::Future => t + 1 + rng.below(horizon - t),
        ReplayStrategy::Final => horizon,
        ReplayStrategy::Episode => rng.below(horizon + 1),
        ReplayStrategy::None => return None,
    };
    Some((
        store.achieved(ix.episode, source),
        GoalSource::Achieved(source),
    ))
}

impl GoalRelabeler for HerRelabeler {
    fn relabel(
        &mut self,
        store: &dyn EpisodeStore,
        indices: &[TransitionIndex],
        rng: &mut Rng,
    ) -> Vec<([f64; GOAL_SIZE], GoalSource)> {
        indices
            .iter()
            .map(|ix| {
                // One coin per row, drawn even when the strategy is None, keeps the
                // random stream independent of the strategy.
                let coin = rng.unit();
                (coin < self.probability)
                    .then(|| hindsight_goal(self.strategy, store, ix, rng))
                    .flatten()
                    .unwrap_or((store.goal(ix.episode), GoalSource::Behaviour))
            })
            .collect()
    }
}
