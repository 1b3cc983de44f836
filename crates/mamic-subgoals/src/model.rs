//! F as a file: the trained regressor and what its outputs mean (the goal space of each
//! sub-goal, the start state's layout, the extraction that made its targets, how well it
//! did on held-out demonstrations), in one [`Checkpoint`]. `mamic extract` writes it; the
//! learner reads it to set the stages' goals.
//!
//! Layout: the regressor under the prefix [`REGRESSOR_PREFIX`] (see
//! [`SubgoalRegressor::save_into`]) and a [`ModelInfo`] as the metadata entry
//! [`INFO_KEY`].
use crate::config::{ExtractionConfig, SubgoalError};
use crate::demo::start_state;
use crate::extract::SubgoalSpace;
use crate::regressor::SubgoalRegressor;
use mamic_nn::checkpoint::{Checkpoint, CheckpointError};
use serde::{Deserialize, Serialize};
use std::path::Path;
use tch::Device;

/// The name prefix of F's tensors and metadata in the file.
pub const REGRESSOR_PREFIX: &str = "f";
/// The metadata entry holding the [`ModelInfo`].
pub const INFO_KEY: &str = "subgoals";
/// [`ModelInfo::format`] of the files this version writes.
pub const MODEL_FORMAT: &str = "mamic-subgoals-1";

/// What F's outputs mean and where they came from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelInfo {
    /// [`MODEL_FORMAT`].
    pub format: String,
    /// The scene of the demonstrations, as the caller names it (e.g. "receptor").
    pub scene: String,
    /// Per sub-goal (stage order): the space F's output is in, the achieved goal's or the
    /// second space's (the one most demonstrations had at that index; the training
    /// targets were all taken in it).
    pub spaces: Vec<SubgoalSpace>,
    /// The same spaces in the caller's names (in mamic: "object" or "gripper").
    pub space_names: Vec<String>,
    /// The observation size; F's input is [`start_state`] (observation, then desired goal).
    pub observation_size: usize,
    /// The extraction settings that made the training targets (its `num_subgoals` is K).
    pub extraction: ExtractionConfig,
    /// Demonstrations read, those with all K sub-goals, and how those were split.
    pub demos: usize,
    pub complete_demos: usize,
    pub train_demos: usize,
    pub held_out_demos: usize,
    /// F's mean distance to the held-out sub-goals, per sub-goal (goal units).
    pub held_out_error: Vec<f64>,
    /// Free-form provenance written by the caller (the demo file, a cache key, ...).
    pub source: serde_json::Value,
}

/// F and its [`ModelInfo`].
pub struct SubgoalModel {
    pub regressor: SubgoalRegressor,
    pub info: ModelInfo,
}

impl SubgoalModel {
    /// Pairs a regressor with its info; an error if their sizes disagree.
    pub fn new(regressor: SubgoalRegressor, info: ModelInfo) -> Result<Self, SubgoalError> {
        check(&regressor, &info)?;
        Ok(SubgoalModel { regressor, info })
    }

    /// Writes F and its info to `path`, atomically.
    pub fn save(&self, path: &Path) -> Result<(), CheckpointError> {
        let mut checkpoint = Checkpoint::new();
        self.regressor.save_into(&mut checkpoint, REGRESSOR_PREFIX);
        checkpoint.put_meta(
            INFO_KEY,
            serde_json::to_value(&self.info).expect("the model info serialises"),
        );
        checkpoint.save(path)
    }

    /// Reads what `save` wrote; an error naming `path` for another kind of file, another
    /// format version, or sizes that disagree.
    pub fn load(path: &Path, device: Device) -> Result<Self, CheckpointError> {
        let checkpoint = Checkpoint::load(path)?;
        let info: ModelInfo = checkpoint.meta(path, INFO_KEY)?;
        let bad = |message: String| CheckpointError {
            path: path.into(),
            message,
        };
        if info.format != MODEL_FORMAT {
            return Err(bad(format!(
                "sub-goal model format `{}`; this version reads `{MODEL_FORMAT}`",
                info.format
            )));
        }
        let regressor =
            SubgoalRegressor::from_checkpoint(&checkpoint, REGRESSOR_PREFIX, path, device)?;
        check(&regressor, &info).map_err(|e| bad(e.to_string()))?;
        Ok(SubgoalModel { regressor, info })
    }

    /// K.
    pub fn num_subgoals(&self) -> usize {
        self.regressor.num_subgoals()
    }

    /// F's K sub-goals (stage order, `goal_dim` values each) for an episode's first
    /// observation and desired goal.
    pub fn subgoals(
        &self,
        observation: &[f64],
        desired: &[f64],
    ) -> Result<Vec<Vec<f64>>, SubgoalError> {
        let expected = (self.info.observation_size, self.regressor.goal_dim());
        if (observation.len(), desired.len()) != expected {
            return Err(SubgoalError::Input(format!(
                "F takes an observation of {} and a desired goal of {} values; got {} and {}",
                expected.0,
                expected.1,
                observation.len(),
                desired.len()
            )));
        }
        let flat = self.regressor.predict(&start_state(observation, desired));
        Ok(flat
            .chunks_exact(self.regressor.goal_dim())
            .map(|g| g.iter().map(|&v| v as f64).collect())
            .collect())
    }
}

fn check(regressor: &SubgoalRegressor, info: &ModelInfo) -> Result<(), SubgoalError> {
    let k = regressor.num_subgoals();
    let input = info.observation_size + regressor.goal_dim();
    if info.spaces.len() != k
        || info.space_names.len() != k
        || info.held_out_error.len() != k
        || info.extraction.num_subgoals != k
        || regressor.input_dim() != input
    {
        return Err(SubgoalError::Input(format!(
            "the model info (K = {}, {} spaces, {} names, {} errors, observation {}) does not \
             fit F (K = {k}, input {})",
            info.extraction.num_subgoals,
            info.spaces.len(),
            info.space_names.len(),
            info.held_out_error.len(),
            info.observation_size,
            regressor.input_dim()
        )));
    }
    Ok(())
}
