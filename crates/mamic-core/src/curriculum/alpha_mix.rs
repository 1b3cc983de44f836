//! alpha-mix, the GAN-free control of the micro curriculum: each training episode
//! pursues, with probability 1 - alpha, a final achieved goal drawn uniformly from the
//! pool of recent episodes (clamped into the feasible region, where the GAN's goals lie
//! too), and with probability alpha its task's desired goal; alpha follows the same
//! schedule, and batches are relabelled by HER. It says whether the GAN itself matters.
use super::book::GoalBook;
use super::Curriculum;
use crate::error::Result;
use crate::goals::BehaviourGoals;
use crate::metrics::MetricValue;
use crate::relabel::{GoalRelabeler, HerRelabeler};
use crate::replay::{Episode, EpisodeStore, GoalSource, TransitionIndex, GOAL_SIZE};
use mamic_nn::checkpoint::Checkpoint;
use mamic_sim::GoalObs;
use mamic_util::rng::Rng;
use std::path::Path;

pub struct AlphaMix {
    pub book: GoalBook,
    pub relabeler: HerRelabeler,
}

impl BehaviourGoals for AlphaMix {
    /// Before the pool holds anything (the first round), the task's goals.
    fn choose(&mut self, starts: &[GoalObs], rng: &mut Rng) -> Vec<[f64; GOAL_SIZE]> {
        let pool = &self.book.pools.achieved;
        if pool.is_empty() {
            return starts.iter().map(|s| s.desired_goal).collect();
        }
        let alpha = self.book.schedule.alpha();
        starts
            .iter()
            .map(|s| {
                if rng.unit() < alpha {
                    s.desired_goal
                } else {
                    self.book.region.clamp(pool.get(rng.below(pool.len())))
                }
            })
            .collect()
    }
}

impl GoalRelabeler for AlphaMix {
    fn relabel(
        &mut self,
        store: &dyn EpisodeStore,
        indices: &[TransitionIndex],
        rng: &mut Rng,
    ) -> Vec<([f64; GOAL_SIZE], GoalSource)> {
        self.relabeler.relabel(store, indices, rng)
    }
}

impl Curriculum for AlphaMix {
    /// Every episode's goal counts as generated: the mixture is this curriculum's
    /// generator (the first round's task goals included).
    fn observe(&mut self, episodes: &[Episode]) {
        self.book.observe(episodes, true);
    }

    fn probe_goals(&mut self) -> Option<&mut dyn BehaviourGoals> {
        self.book.judges_probes().then_some(self as &mut dyn BehaviourGoals)
    }

    fn observe_probes(&mut self, episodes: &[Episode]) {
        self.book.observe_probes(episodes, true);
    }

    fn end_epoch(&mut self) -> Vec<MetricValue> {
        self.book.end_epoch()
    }

    fn alpha(&self) -> Option<f64> {
        Some(self.book.schedule.alpha())
    }

    fn goals_to_draw(&self) -> Option<&super::book::GoalPicture> {
        self.book.picture()
    }

    fn save_into(&self, checkpoint: &mut Checkpoint, prefix: &str) {
        self.book.save_into(checkpoint, prefix);
    }

    fn load_from(&mut self, checkpoint: &Checkpoint, prefix: &str, path: &Path) -> Result<()> {
        self.book.load_from(checkpoint, prefix, path)
    }
}
