//! The goal GAN's settings ([`GoalGanConfig`]), the box its goals lie in ([`GoalBox`]),
//! and its errors ([`GoalGanError`]).
use serde::{Deserialize, Serialize};

/// What can go wrong with a goal GAN: a setting or box out of range, unusable training
/// input, or a loss that turned non-finite (NaN or infinite goals, or divergence).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GoalGanError {
    /// A setting out of its range; `field` is its name in [`GoalGanConfig`] (or the
    /// box's `lo[i]` / `hi[i]`).
    #[error("goal GAN config: field `{field}`: {message}")]
    Config { field: String, message: String },
    /// Training input the GAN cannot use (a pool whose length is no multiple of the
    /// goal size, an empty pool that alpha gives weight, alpha outside [0, 1], ...).
    #[error("goal GAN training input: {0}")]
    Input(String),
    /// A loss was NaN or infinite at `iteration` (counted from 0 within that `train`
    /// call); the step it belonged to was not taken, so the networks hold what they held
    /// after the previous iteration. A run should stop here.
    #[error(
        "goal GAN: the {network} loss is {value} at iteration {iteration} of {iterations} \
         (non-finite goals in the pools, or training diverged); its step was not taken"
    )]
    NonFiniteLoss {
        /// "discriminator" or "generator".
        network: &'static str,
        value: f64,
        iteration: usize,
        iterations: usize,
    },
}

fn config_error(field: impl Into<String>, message: String) -> GoalGanError {
    GoalGanError::Config {
        field: field.into(),
        message,
    }
}

/// The widest [`GoalGanConfig::margin`]: beyond it more than half of G's range along
/// each axis lies outside the box, where its goals are clamped onto the faces.
pub const MAX_MARGIN: f64 = 1.0;

/// The negative slope of [`HiddenActivation::LeakyRelu`]: TensorFlow's default for
/// `tf.nn.leaky_relu`, the activation of GoalGAN's discriminator (Florensa et al. 2018,
/// code florensacc/rllab-curriculum) and of DCGAN's.
pub const LEAKY_RELU_SLOPE: f32 = 0.2;

/// The activation of a network's hidden layers.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HiddenActivation {
    /// max(v, 0): the MaMiC paper's (it names no other).
    #[default]
    Relu,
    /// max(v, [`LEAKY_RELU_SLOPE`] v).
    LeakyRelu,
}

impl HiddenActivation {
    /// The slope for negative inputs, as [`mamic_nn::Mlp::with_negative_slope`] takes it.
    pub fn negative_slope(self) -> f32 {
        match self {
            HiddenActivation::Relu => 0.0,
            HiddenActivation::LeakyRelu => LEAKY_RELU_SLOPE,
        }
    }

    /// The name a config spells it with.
    pub fn name(self) -> &'static str {
        match self {
            HiddenActivation::Relu => "relu",
            HiddenActivation::LeakyRelu => "leaky_relu",
        }
    }
}

/// The goal GAN's settings: the `[curriculum]` section of a training config can carry
/// them. Defaults are the MaMiC paper's: G two hidden layers of 128, D two of 256
/// (ReLU), Adam with learning rate 0.001, batch 64, noise size 4; the paper leaves
/// Adam's beta1 open (see [`GoalGanConfig::adam_beta1`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GoalGanConfig {
    /// Size of the noise z ~ U(0, 1)^noise_size fed to G.
    pub noise_size: usize,
    pub generator_hidden_layers: usize,
    pub generator_hidden_units: usize,
    pub discriminator_hidden_layers: usize,
    pub discriminator_hidden_units: usize,
    /// Adam's learning rate, for both networks.
    pub learning_rate: f64,
    /// Adam's first-moment decay, for both networks. 0 (no momentum: RMSProp with
    /// Adam's bias correction, as GoalGAN's reference code uses RMSProp): with the usual
    /// 0.9 the two networks chase each other and the generated goals circle around the
    /// target (measured on 3-D goals, alpha 0, every 250 of 3 000 iterations: energy
    /// distance to the target 0.09-0.62 at 0.9, 0.06-0.29 at 0.5, 0.004-0.03 at 0,
    /// against 3.0 between achieved and desired goals).
    pub adam_beta1: f64,
    /// Rows of each batch: achieved goals, desired goals, and noise draws each.
    pub batch_size: usize,
    /// How far G reaches beyond the box, as a share of each half-width: G's output is
    /// squashed into the box widened by this on every side (g = mid + (1 + margin) half
    /// tanh(y)), then clamped into the box. 0 (the paper's squash into the box itself)
    /// puts a goal on a face, such as a block resting on the floor of pick-and-place's
    /// box, at tanh's asymptote, which G only reaches as y goes to infinity, so it
    /// saturates there and hardly moves when alpha rises (docs/benchmarks.md, "the goal
    /// generator's tanh saturates"); with a margin a face is at |tanh| = 1 / (1 +
    /// margin), reached at a finite y.
    pub margin: f64,
    /// D's hidden activation. With ReLU (the default) a unit whose input is negative for
    /// every goal gets no gradient and never comes back; in a long run D's units can
    /// die one by one until, for every goal G or the pools hold, none is on: D is then
    /// the constant its bias holds and G gets no gradient at all (measured in MaMiC's
    /// last stage on receptor: docs/benchmarks.md, "the discriminator dies"). A leaky
    /// ReLU's unit keeps a gradient. Configs and checkpoints written before the option
    /// read as ReLU.
    pub discriminator_activation: HiddenActivation,
}

impl Default for GoalGanConfig {
    fn default() -> Self {
        GoalGanConfig {
            noise_size: 4,
            generator_hidden_layers: 2,
            generator_hidden_units: 128,
            discriminator_hidden_layers: 2,
            discriminator_hidden_units: 256,
            learning_rate: 1e-3,
            adam_beta1: 0.0,
            batch_size: 64,
            margin: 0.0,
            discriminator_activation: HiddenActivation::Relu,
        }
    }
}

impl GoalGanConfig {
    /// Range checks serde cannot express; the error names the first field out of range
    /// and its value.
    pub fn validate(&self) -> Result<(), GoalGanError> {
        let counts: [(&str, usize, usize, usize); 6] = [
            ("noise_size", self.noise_size, 1, 1 << 12),
            (
                "generator_hidden_layers",
                self.generator_hidden_layers,
                1,
                64,
            ),
            (
                "generator_hidden_units",
                self.generator_hidden_units,
                1,
                1 << 16,
            ),
            (
                "discriminator_hidden_layers",
                self.discriminator_hidden_layers,
                1,
                64,
            ),
            (
                "discriminator_hidden_units",
                self.discriminator_hidden_units,
                1,
                1 << 16,
            ),
            ("batch_size", self.batch_size, 1, 1 << 24),
        ];
        for (field, value, lo, hi) in counts {
            if value < lo || value > hi {
                return Err(config_error(
                    field,
                    format!("{value} is outside {lo}..={hi}"),
                ));
            }
        }
        let lr = self.learning_rate;
        if !(lr.is_finite() && lr > 0.0) {
            return Err(config_error(
                "learning_rate",
                format!("{lr} must be a finite number above 0"),
            ));
        }
        let beta1 = self.adam_beta1;
        if !(0.0..1.0).contains(&beta1) {
            return Err(config_error(
                "adam_beta1",
                format!("{beta1} is outside [0, 1)"),
            ));
        }
        let margin = self.margin;
        if !(0.0..=MAX_MARGIN).contains(&margin) {
            return Err(config_error(
                "margin",
                format!("{margin} is outside [0, {MAX_MARGIN}]"),
            ));
        }
        Ok(())
    }

    /// G's layer sizes: noise, hidden..., goal.
    pub(crate) fn generator_sizes(&self, goal_dim: usize) -> Vec<usize> {
        let hidden = vec![self.generator_hidden_units; self.generator_hidden_layers];
        [vec![self.noise_size], hidden, vec![goal_dim]].concat()
    }

    /// D's layer sizes: goal, hidden..., one score.
    pub(crate) fn discriminator_sizes(&self, goal_dim: usize) -> Vec<usize> {
        let hidden = vec![self.discriminator_hidden_units; self.discriminator_hidden_layers];
        [vec![goal_dim], hidden, vec![1]].concat()
    }
}

/// The box generated goals lie in: per dimension, `lo[i] < hi[i]`, both finite (e.g. a
/// scene's feasible goal region). G's output is squashed into it (widened by the
/// config's margin) and clamped into it, so every generated goal g has
/// `lo[i] <= g[i] <= hi[i]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "BoxBounds", into = "BoxBounds")]
pub struct GoalBox {
    lo: Vec<f32>,
    hi: Vec<f32>,
}

/// A box as written in checkpoints, checked by `GoalBox::new` when read.
#[derive(Clone, Serialize, Deserialize)]
struct BoxBounds {
    lo: Vec<f32>,
    hi: Vec<f32>,
}

impl TryFrom<BoxBounds> for GoalBox {
    type Error = GoalGanError;
    fn try_from(b: BoxBounds) -> Result<Self, Self::Error> {
        GoalBox::new(b.lo, b.hi)
    }
}

impl From<GoalBox> for BoxBounds {
    fn from(b: GoalBox) -> Self {
        BoxBounds { lo: b.lo, hi: b.hi }
    }
}

impl GoalBox {
    /// The box `[lo[i], hi[i]]` per dimension; at least one dimension, both bounds finite
    /// and `lo[i] < hi[i]`.
    pub fn new(lo: Vec<f32>, hi: Vec<f32>) -> Result<Self, GoalGanError> {
        if lo.is_empty() {
            return Err(config_error(
                "lo",
                "the box needs at least one dimension".into(),
            ));
        }
        if lo.len() != hi.len() {
            return Err(config_error(
                "hi",
                format!(
                    "{} bounds for the {} dimensions of `lo`",
                    hi.len(),
                    lo.len()
                ),
            ));
        }
        for (i, (&l, &h)) in lo.iter().zip(&hi).enumerate() {
            if !l.is_finite() {
                return Err(config_error(
                    format!("lo[{i}]"),
                    format!("{l} is not finite"),
                ));
            }
            if !h.is_finite() {
                return Err(config_error(
                    format!("hi[{i}]"),
                    format!("{h} is not finite"),
                ));
            }
            if l >= h {
                return Err(config_error(
                    format!("lo[{i}]"),
                    format!("{l} is not below hi[{i}] = {h}"),
                ));
            }
        }
        Ok(GoalBox { lo, hi })
    }

    /// The number of goal dimensions.
    pub fn dim(&self) -> usize {
        self.lo.len()
    }

    pub fn lo(&self) -> &[f32] {
        &self.lo
    }

    pub fn hi(&self) -> &[f32] {
        &self.hi
    }

    /// Whether a goal (of this box's dimension) lies inside, bounds included.
    pub fn contains(&self, goal: &[f32]) -> bool {
        goal.len() == self.dim()
            && goal
                .iter()
                .zip(self.lo.iter().zip(&self.hi))
                .all(|(g, (l, h))| l <= g && g <= h)
    }
}
