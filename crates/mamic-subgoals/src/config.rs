//! The settings of the extraction ([`ExtractionConfig`]) and of the regressor F
//! ([`RegressorConfig`]), the rule that picks a sub-goal's goal space ([`SpaceRule`]),
//! and the crate's errors ([`SubgoalError`]).
use serde::{Deserialize, Serialize};

/// What can go wrong: a setting out of range, unusable input, or a training loss that
/// turned non-finite.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SubgoalError {
    /// A setting out of its range; `field` is its name in [`ExtractionConfig`] or
    /// [`RegressorConfig`] (or a constructor argument's name).
    #[error("sub-goal config: field `{field}`: {message}")]
    Config { field: String, message: String },
    /// Input the extraction or the regressor cannot use (lengths that do not match the
    /// sizes, a NaN or infinite value, no rows, ...).
    #[error("sub-goal input: {0}")]
    Input(String),
    /// The regressor's loss was NaN or infinite at `iteration` (counted from 0 within
    /// that training call); its step was not taken, so the network holds what it held
    /// after the previous iteration.
    #[error(
        "sub-goal regressor: the loss is {value} at iteration {iteration} of {iterations} \
         (training diverged); its step was not taken"
    )]
    NonFiniteLoss {
        value: f64,
        iteration: usize,
        iterations: usize,
    },
}

pub(crate) fn config_error(field: impl Into<String>, message: String) -> SubgoalError {
    SubgoalError::Config {
        field: field.into(),
        message,
    }
}

/// Checks that `value` lies in `lo..=hi`.
fn count_in(field: &str, value: usize, lo: usize, hi: usize) -> Result<(), SubgoalError> {
    if value < lo || value > hi {
        return Err(config_error(
            field,
            format!("{value} is outside {lo}..={hi}"),
        ));
    }
    Ok(())
}

/// Checks that `value` is finite and above 0 (`strict`) or at least 0.
fn positive(field: &str, value: f64, strict: bool) -> Result<(), SubgoalError> {
    let ok = value.is_finite() && if strict { value > 0.0 } else { value >= 0.0 };
    if !ok {
        let bound = if strict { "above 0" } else { "at least 0" };
        return Err(config_error(
            field,
            format!("{value} must be a finite number {bound}"),
        ));
    }
    Ok(())
}

/// Which goal space a sub-goal lives in: the trajectory's achieved goal (the object, in
/// mamic's object scenes) or its second goal space (the gripper).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SpaceRule {
    /// The second space's value while the achieved goal has not moved yet (by more than
    /// [`ExtractionConfig::move_threshold`] from where it started, over the states before
    /// the peak), the achieved goal's value after: mamic's default, "the gripper position
    /// before the object moves, the object position after" (MAMIC_SPEC, "Macro
    /// curriculum"). Without a second space, always the achieved goal.
    #[default]
    OtherUntilAchievedMoves,
    /// Always the achieved goal (the paper's Fig. 4 caption).
    Achieved,
    /// Always the second space (an error if the trajectory has none).
    Other,
}

/// Which state a peak's values (and so its sub-goal) are read at.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ReadAt {
    /// The kink's vertex, state t - 1 for a spike of ratio(t): the state shared by the
    /// two steps the ratio compares, where the motion changed (mamic's default; on the
    /// receptor experts it finds the receptor more often than `spike`, see the crate's
    /// tests/experts.rs).
    #[default]
    Vertex,
    /// The spiking state t itself (the paper's Fig. 4 caption: "the achieved goal at
    /// time t, t being obtained by observing the peaks").
    Spike,
}

/// Where the sub-goals of one trajectory are (see `extract`): the spikes of the ratio of
/// consecutive gradients of the dense signal r(t) = ||achieved(t) - desired||^2.
/// Defaults: one sub-goal per trajectory, peaks at least 3 steps apart, and noise guards
/// chosen on mamic's scripted experts (goal units: metres; see each field).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExtractionConfig {
    /// K: the sub-goals taken per trajectory (the paper's `num_subgoals`); fewer come
    /// back where the trajectory has fewer peaks.
    pub num_subgoals: usize,
    /// Non-maximum suppression: two chosen peaks are at least this many steps apart
    /// (1: any two distinct steps).
    pub min_separation: usize,
    /// eps of ratio(t) = |r_grad(t)| / (|r_grad(t - 1)| + eps), in the dense signal's
    /// units (squared goal units). It bounds the spike of a start from rest: there the
    /// ratio is about |r_grad(t)| / eps (10^2 to 10^4 on mamic's experts at 1e-6).
    pub epsilon: f64,
    /// Where both |r_grad(t)| and |r_grad(t - 1)| are below this (squared goal units),
    /// ratio(t) is 0: a goal at rest gives no spikes from its jitter. Default 1e-4 m^2:
    /// above the nudges a block gets while the gripper closes on it (|r_grad| 3e-5 to
    /// 1e-4 on the pick-and-place experts; float jitter at rest is below 1e-6), below a
    /// push of the block towards a goal 1 cm away at 1 cm per step (2e-4).
    pub noise_floor: f64,
    /// A peak's ratio must be at least this (a plain number: a gradient growing by this
    /// factor from one step to the next); steady motion has ratios near 1.
    pub min_ratio: f64,
    /// The distance (goal units) the achieved goal must have moved from its first value,
    /// in some state before the spiking one, for [`SpaceRule::OtherUntilAchievedMoves`]
    /// to take the achieved goal's value. Default 5 mm.
    pub move_threshold: f64,
    /// Which goal space each sub-goal's value is taken from.
    pub space_rule: SpaceRule,
    /// Which state a peak's values are read at.
    pub read_at: ReadAt,
}

impl Default for ExtractionConfig {
    fn default() -> Self {
        ExtractionConfig {
            num_subgoals: 1,
            min_separation: 3,
            epsilon: 1e-6,
            noise_floor: 1e-4,
            min_ratio: 2.0,
            move_threshold: 0.005,
            space_rule: SpaceRule::OtherUntilAchievedMoves,
            read_at: ReadAt::Vertex,
        }
    }
}

impl ExtractionConfig {
    /// Range checks serde cannot express; the error names the first field out of range
    /// and its value.
    pub fn validate(&self) -> Result<(), SubgoalError> {
        count_in("num_subgoals", self.num_subgoals, 1, 1 << 10)?;
        count_in("min_separation", self.min_separation, 1, 1 << 20)?;
        positive("epsilon", self.epsilon, true)?;
        positive("noise_floor", self.noise_floor, false)?;
        positive("min_ratio", self.min_ratio, false)?;
        positive("move_threshold", self.move_threshold, false)?;
        Ok(())
    }
}

/// The regressor F's settings. Defaults are the MaMiC paper's ("sub-goal Extractor"):
/// two hidden layers of 16 (ReLU), Adam with learning rate 0.001, batch 64, 1000
/// iterations; the paper leaves the normalisation open (see
/// [`RegressorConfig::min_std`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RegressorConfig {
    pub hidden_layers: usize,
    pub hidden_units: usize,
    /// Adam's learning rate.
    pub learning_rate: f64,
    /// Rows of each batch, drawn uniformly with replacement from the training pairs.
    pub batch_size: usize,
    /// The iterations (one Adam step each) of one `train` call.
    pub iterations: usize,
    /// Inputs and outputs are standardised with the training set's mean and standard
    /// deviation; a deviation below this is replaced by it, so a (nearly) constant
    /// component is centred but not blown up. In the data's units.
    pub min_std: f64,
}

impl Default for RegressorConfig {
    fn default() -> Self {
        RegressorConfig {
            hidden_layers: 2,
            hidden_units: 16,
            learning_rate: 1e-3,
            batch_size: 64,
            iterations: 1000,
            min_std: 1e-3,
        }
    }
}

impl RegressorConfig {
    /// Range checks serde cannot express; the error names the first field out of range
    /// and its value.
    pub fn validate(&self) -> Result<(), SubgoalError> {
        count_in("hidden_layers", self.hidden_layers, 1, 64)?;
        count_in("hidden_units", self.hidden_units, 1, 1 << 16)?;
        positive("learning_rate", self.learning_rate, true)?;
        count_in("batch_size", self.batch_size, 1, 1 << 24)?;
        count_in("iterations", self.iterations, 1, 1 << 30)?;
        positive("min_std", self.min_std, true)?;
        Ok(())
    }

    /// F's layer sizes: input, hidden..., output.
    pub(crate) fn sizes(&self, input_dim: usize, output_dim: usize) -> Vec<usize> {
        let hidden = vec![self.hidden_units; self.hidden_layers];
        [vec![input_dim], hidden, vec![output_dim]].concat()
    }
}
