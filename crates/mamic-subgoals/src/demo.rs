//! One demonstration as the extraction and F read it: the achieved goals, the desired
//! goal, optionally a second goal space taken from columns of the observations, and the
//! start state F maps to the sub-goals. Plain vectors: the caller says which columns of
//! its observations hold the second space (in mamic: the gripper, observation 0..3).
use crate::config::SubgoalError;
use crate::extract::GoalTrajectory;
use std::ops::Range;

/// F's input for an episode: its first observation followed by its desired goal, in
/// f32. The learner builds the same vector from a test episode's reset, so that F sees
/// at deployment exactly what it was trained on.
pub fn start_state(observation: &[f64], desired: &[f64]) -> Vec<f32> {
    observation
        .iter()
        .chain(desired)
        .map(|&v| v as f32)
        .collect()
}

/// A demonstration's goal-space rows (flat) and its start state.
#[derive(Clone, Debug, PartialEq)]
pub struct Demonstration {
    dim: usize,
    achieved: Vec<f64>,
    desired: Vec<f64>,
    other: Option<Vec<f64>>,
    start: Vec<f32>,
}

impl Demonstration {
    /// From T + 1 observations, achieved goals and desired goals (one row per state);
    /// `other_columns`: the observation columns of the second goal space (as many as the
    /// goal has values), or None. The desired goal of state 0 is the episode's. An error
    /// for rows of unequal counts or sizes, or columns outside the observations.
    pub fn from_rows<O, G>(
        observations: &[O],
        achieved: &[G],
        desired: &[G],
        other_columns: Option<Range<usize>>,
    ) -> Result<Self, SubgoalError>
    where
        O: AsRef<[f64]>,
        G: AsRef<[f64]>,
    {
        let states = observations.len();
        if states == 0 || achieved.len() != states || desired.len() != states {
            return Err(SubgoalError::Input(format!(
                "a demonstration has {states} observations, {} achieved and {} desired \
                 goals; it needs the same positive number of each",
                achieved.len(),
                desired.len()
            )));
        }
        let dim = achieved[0].as_ref().len();
        let observation_size = observations[0].as_ref().len();
        let rows_ok = |rows: &[&[f64]], n: usize| rows.iter().all(|r| r.len() == n);
        let achieved_rows: Vec<&[f64]> = achieved.iter().map(AsRef::as_ref).collect();
        let desired_rows: Vec<&[f64]> = desired.iter().map(AsRef::as_ref).collect();
        let observation_rows: Vec<&[f64]> = observations.iter().map(AsRef::as_ref).collect();
        if dim == 0 || !rows_ok(&achieved_rows, dim) || !rows_ok(&desired_rows, dim) {
            return Err(SubgoalError::Input(
                "a demonstration's goals are not all of one positive size".into(),
            ));
        }
        if !rows_ok(&observation_rows, observation_size) {
            return Err(SubgoalError::Input(
                "a demonstration's observations are not all of one size".into(),
            ));
        }
        let other = match other_columns {
            None => None,
            Some(columns) => {
                if columns.len() != dim || columns.end > observation_size {
                    return Err(SubgoalError::Input(format!(
                        "second goal space in observation columns {columns:?}: the goal \
                         has {dim} values and the observation {observation_size}"
                    )));
                }
                Some(
                    observation_rows
                        .iter()
                        .flat_map(|o| o[columns.clone()].iter().copied())
                        .collect(),
                )
            }
        };
        Ok(Demonstration {
            dim,
            achieved: achieved_rows.concat(),
            desired: desired_rows[0].to_vec(),
            other,
            start: start_state(observation_rows[0], desired_rows[0]),
        })
    }

    /// What [`crate::extract()`] reads.
    pub fn trajectory(&self) -> GoalTrajectory<'_> {
        GoalTrajectory {
            dim: self.dim,
            achieved: &self.achieved,
            desired: &self.desired,
            other: self.other.as_deref(),
        }
    }

    /// F's input: [`start_state`] of the first observation and the desired goal.
    pub fn start_state(&self) -> &[f32] {
        &self.start
    }

    /// The number of states, T + 1.
    pub fn states(&self) -> usize {
        self.achieved.len() / self.dim
    }
}
