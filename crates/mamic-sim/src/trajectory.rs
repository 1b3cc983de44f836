//! One recorded episode as plain vectors: what a demonstration file stores.

/// A state-only demonstration (with the expert's actions kept alongside, for users
/// who want behaviour cloning). Index t runs over env steps.
#[derive(Clone, Debug, PartialEq)]
pub struct Trajectory {
    /// Scene name as accepted by `SceneKind::from_name`, e.g. "push".
    pub scene: String,
    /// The seed passed to `reset` for this episode.
    pub seed: u64,
    /// T + 1 observations (after reset, then after each step).
    pub observations: Vec<Vec<f64>>,
    /// T + 1 achieved goals, aligned with `observations`.
    pub achieved_goals: Vec<[f64; 3]>,
    /// T + 1 desired goals, aligned with `observations` (constant within a Fetch episode).
    pub desired_goals: Vec<[f64; 3]>,
    /// T + 1 dense rewards: squared distance between achieved and desired goal (negated), aligned with `observations`.
    pub dense_rewards: Vec<f64>,
    /// T actions, as applied (after clipping).
    pub actions: Vec<[f64; 4]>,
    /// T sparse rewards from `step` (0 or -1).
    pub rewards: Vec<f64>,
    /// T flags: `info.is_success` after each step.
    pub successes: Vec<bool>,
}

impl Trajectory {
    /// Number of env steps T.
    pub fn len(&self) -> usize {
        self.actions.len()
    }
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }
    /// Success at the last step: the literature's success criterion.
    pub fn succeeded(&self) -> bool {
        self.successes.last().copied().unwrap_or(false)
    }
}
