//! Who chooses each training episode's behaviour goal: one half of a curriculum
//! (`crate::curriculum`; the other half is `relabel::GoalRelabeler`). The default is the
//! task's own desired goal.
use crate::replay::GOAL_SIZE;
use crate::stages::StagePlan;
use mamic_sim::GoalObs;
use mamic_util::rng::Rng;

pub trait BehaviourGoals: Send {
    /// The goals a round of new training episodes pursue, one per first observation, in
    /// order.
    fn choose(&mut self, starts: &[GoalObs], rng: &mut Rng) -> Vec<[f64; GOAL_SIZE]>;

    /// The stages of a round of episodes (`crate::stages`), for a curriculum whose
    /// episodes run in stages (MaMiC); None (the default) for one goal per episode, then
    /// `choose` gives it.
    fn plan(&mut self, _starts: &[GoalObs], _rng: &mut Rng) -> Option<StagePlan> {
        None
    }
}

/// HER's behaviour: pursue the task's desired goal.
#[derive(Clone, Copy, Debug, Default)]
pub struct TaskGoals;

impl BehaviourGoals for TaskGoals {
    fn choose(&mut self, starts: &[GoalObs], _rng: &mut Rng) -> Vec<[f64; GOAL_SIZE]> {
        starts.iter().map(|s| s.desired_goal).collect()
    }
}
