//! Who chooses each training episode's behaviour goal: the plug-in point for the
//! curricula (GAN goals, sub-goal stages). The default is the task's own desired goal.
use crate::replay::{Episode, GOAL_SIZE};
use mamic_sim::GoalObs;
use mamic_util::rng::Rng;

pub trait BehaviourGoals: Send {
    /// The goal a new training episode pursues, from its first observation.
    fn choose(&mut self, start: &GoalObs, rng: &mut Rng) -> [f64; GOAL_SIZE];
    /// The finished training episodes of a cycle (a goal generator learns from them).
    fn observe(&mut self, _episodes: &[Episode]) {}
}

/// HER's behaviour: pursue the task's desired goal.
#[derive(Clone, Copy, Debug, Default)]
pub struct TaskGoals;

impl BehaviourGoals for TaskGoals {
    fn choose(&mut self, start: &GoalObs, _rng: &mut Rng) -> [f64; GOAL_SIZE] {
        start.desired_goal
    }
}
