//! The plain curriculum: HER (and DDPG, whose relabelling probability is 0). Behaviour
//! goals are the task's, batches are relabelled by `replay.strategy`; it learns nothing
//! from episodes, has no epoch step, no metrics columns and no checkpoint part, so a HER
//! run draws exactly the random numbers it drew before curricula existed.
use super::Curriculum;
use crate::goals::{BehaviourGoals, TaskGoals};
use crate::relabel::{GoalRelabeler, HerRelabeler};
use crate::replay::{EpisodeStore, GoalSource, TransitionIndex, GOAL_SIZE};
use mamic_sim::GoalObs;
use mamic_util::rng::Rng;

pub struct Her {
    pub relabeler: HerRelabeler,
}

impl BehaviourGoals for Her {
    fn choose(&mut self, starts: &[GoalObs], rng: &mut Rng) -> Vec<[f64; GOAL_SIZE]> {
        TaskGoals.choose(starts, rng)
    }
}

impl GoalRelabeler for Her {
    fn relabel(
        &mut self,
        store: &dyn EpisodeStore,
        indices: &[TransitionIndex],
        rng: &mut Rng,
    ) -> Vec<([f64; GOAL_SIZE], GoalSource)> {
        self.relabeler.relabel(store, indices, rng)
    }
}

impl Curriculum for Her {}
