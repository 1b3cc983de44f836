//! How a sampled batch's goals are relabelled: the plug-in point for the curricula's
//! goal-sampling strategies. HER (Andrychowicz et al. 2017) is the default.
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

    /// The achieved-goal index a relabelled goal of step t comes from.
    fn source_index(&self, t: usize, horizon: usize, rng: &mut Rng) -> usize {
        match self.strategy {
            // t + 1 + floor(U * (T - t)): uniform over t+1..=T.
            ReplayStrategy::Future => t + 1 + rng.below(horizon - t),
            ReplayStrategy::Final => horizon,
            ReplayStrategy::Episode => rng.below(horizon + 1),
            ReplayStrategy::None => unreachable!("no relabelling"),
        }
    }
}

impl GoalRelabeler for HerRelabeler {
    fn relabel(
        &mut self,
        store: &dyn EpisodeStore,
        indices: &[TransitionIndex],
        rng: &mut Rng,
    ) -> Vec<([f64; GOAL_SIZE], GoalSource)> {
        let horizon = store.horizon();
        indices
            .iter()
            .map(|ix| {
                // One coin per row, drawn even when the strategy is None, keeps the
                // random stream independent of the strategy.
                let coin = rng.unit();
                if self.strategy != ReplayStrategy::None && coin < self.probability {
                    let source = self.source_index(ix.t, horizon, rng);
                    (
                        store.achieved(ix.episode, source),
                        GoalSource::Achieved(source),
                    )
                } else {
                    (store.goal(ix.episode), GoalSource::Behaviour)
                }
            })
            .collect()
    }
}
