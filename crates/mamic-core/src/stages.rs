//! Episodes in stages (the macro curriculum of MaMiC, `--algo mamic`): an episode
//! pursues the goals of stages 0..=K in order, K sub-goals and then the task's goal; when
//! the current stage's goal is reached (by the scene's own success test, in the stage's
//! goal space) the next stage's goal takes over in the same episode, up to a last stage
//! the episode may enter (the curriculum's current training stage; the task's stage in
//! test episodes).
//!
//! The policy is one network conditioned on the current stage's goal and the stage
//! index: the index is appended to the observation as one more value (`STAGE_FEATURE`),
//! so that a goal vector means "gripper here" in a gripper stage and "object here" in an
//! object stage, and a receptor episode knows whether it is still on its way to the
//! receptor. The stage of a stored transition is read back from that value.
use crate::replay::GOAL_SIZE;
use serde::{Deserialize, Serialize};

/// Where in the observation the gripper's position is (Fetch's `grip_pos`, 0..3).
pub const GRIPPER_POSITION: std::ops::Range<usize> = 0..3;

/// The goal space a sub-goal stage is judged in; the task's stage is always the scene's
/// own achieved goal with the scene's own reward (the receptor flag included).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GoalSpace {
    /// The gripper's position (observation 0..3).
    Gripper,
    /// The scene's achieved goal (the object's position).
    Object,
}

impl GoalSpace {
    /// The position this space measures in a state (its observation, without the stage
    /// feature, and its achieved goal).
    pub fn position<T: Copy + Into<f64>>(
        self,
        observation: &[T],
        achieved: [f64; GOAL_SIZE],
    ) -> [f64; GOAL_SIZE] {
        match self {
            GoalSpace::Object => achieved,
            GoalSpace::Gripper => {
                let g = &observation[GRIPPER_POSITION];
                [g[0].into(), g[1].into(), g[2].into()]
            }
        }
    }
}

/// The stages of a round of episodes, one row per environment.
#[derive(Clone, Debug, PartialEq)]
pub struct StagePlan {
    /// The goal space of each sub-goal stage 0..K (the task's stage K is not listed).
    pub spaces: Vec<GoalSpace>,
    /// Per episode: the K + 1 stage goals (K sub-goals, then the task's goal).
    pub goals: Vec<Vec<[f64; GOAL_SIZE]>>,
    /// Per episode: the last stage it may enter (0..=K): it stays there once reached.
    pub last: Vec<usize>,
}

impl StagePlan {
    /// K, the number of sub-goal stages.
    pub fn subgoals(&self) -> usize {
        self.spaces.len()
    }

    /// The space stage `s` is judged in: None for the task's stage.
    pub fn space(&self, s: usize) -> Option<GoalSpace> {
        self.spaces.get(s).copied()
    }
}

/// What a staged episode keeps of its stages.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeStages {
    /// The K + 1 goals it pursued, stage by stage (the last entered stage's goal may be
    /// the curriculum's generated goal).
    pub goals: Vec<[f64; GOAL_SIZE]>,
    pub spaces: Vec<GoalSpace>,
    /// The stage it was in at the end (after its last step).
    pub reached: usize,
}

/// The observation value that carries the stage index (appended last).
pub const STAGE_FEATURE: usize = 1;

/// The stage index stored in an observation with the stage feature.
pub fn stage_of(observation: &[f32]) -> usize {
    observation[observation.len() - 1] as usize
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_space_reads_its_own_position() {
        let obs = [1.0f32, 2.0, 3.0, 9.0, 2.0];
        let achieved = [0.5, 0.6, 0.7];
        assert_eq!(GoalSpace::Gripper.position(&obs, achieved), [1.0, 2.0, 3.0]);
        assert_eq!(GoalSpace::Object.position(&obs, achieved), achieved);
        assert_eq!(stage_of(&obs), 2);
    }
}
