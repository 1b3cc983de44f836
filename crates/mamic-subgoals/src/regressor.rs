//! The sub-goal regressor F (the paper's "sub-goal extractor"): a start state (any size)
//! to its K sub-goals (K x goal_dim, flat), an [`Mlp`] with hand-written gradients moved
//! by [`Adam`] on the mean squared error, every random draw (initial weights, batch
//! rows) from F's own [`Rng`].
//!
//! Inputs and outputs are standardised: the first `train` call computes each
//! component's mean and standard deviation (population, floored at
//! [`RegressorConfig::min_std`]) over its training pairs and F keeps them (and saves
//! them) from then on, so that later calls continue training the same function. The
//! network sees (x - mean_x) / std_x and is trained to output (y - mean_y) / std_y;
//! `predict` returns mean_y + std_y * output. Before any training the standardisation is
//! the identity (mean 0, deviation 1).
use crate::config::{config_error, RegressorConfig, SubgoalError};
use mamic_nn::checkpoint::{Array, Checkpoint, CheckpointError};
use mamic_nn::{Adam, Mlp};
use mamic_util::rng::Rng;
use serde::{Deserialize, Serialize};
use std::path::Path;
use tch::{Device, Kind, Tensor};

/// What one [`SubgoalRegressor::train`] call did. Losses are mean squared errors in
/// standardised units (0 is perfect; predicting the training mean gives about 1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrainReport {
    /// The iterations run (one Adam step each).
    pub iterations: usize,
    /// The batch loss averaged over the iterations.
    pub mean_loss: f64,
    /// The last iteration's batch loss.
    pub last_loss: f64,
}

/// F's standardisation: per component, the mean and (floored) deviation of the inputs
/// and outputs of its first training set (0 and 1 before any training).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Standardisation<'a> {
    pub input_mean: &'a [f32],
    pub input_std: &'a [f32],
    pub output_mean: &'a [f32],
    pub output_std: &'a [f32],
}

/// Per-component mean and deviation of a training set, as plain numbers and as [1, n]
/// tensors.
struct Standardiser {
    mean: Vec<f32>,
    std: Vec<f32>,
    mean_t: Tensor,
    std_t: Tensor,
}

impl Standardiser {
    fn new(mean: Vec<f32>, std: Vec<f32>, device: Device) -> Self {
        let row = |v: &[f32]| {
            Tensor::from_slice(v)
                .view([1, v.len() as i64])
                .to_device(device)
        };
        Standardiser {
            mean_t: row(&mean),
            std_t: row(&std),
            mean,
            std,
        }
    }

    fn identity(n: usize, device: Device) -> Self {
        Self::new(vec![0.0; n], vec![1.0; n], device)
    }

    /// The mean and population deviation (in f64, floored at `min_std`) of each of the
    /// `n` components of flat rows.
    fn fit(values: &[f32], n: usize, min_std: f64, device: Device) -> Self {
        let rows = (values.len() / n) as f64;
        let mut mean = vec![0.0f64; n];
        for row in values.chunks_exact(n) {
            for (m, &v) in mean.iter_mut().zip(row) {
                *m += v as f64;
            }
        }
        mean.iter_mut().for_each(|m| *m /= rows);
        let mut var = vec![0.0f64; n];
        for row in values.chunks_exact(n) {
            for ((s, &v), m) in var.iter_mut().zip(row).zip(&mean) {
                *s += (v as f64 - m).powi(2);
            }
        }
        let std = var
            .iter()
            .map(|s| (s / rows).sqrt().max(min_std) as f32)
            .collect();
        Self::new(mean.iter().map(|&m| m as f32).collect(), std, device)
    }

    fn apply(&self, x: &Tensor) -> Tensor {
        (x - &self.mean_t) / &self.std_t
    }

    fn invert(&self, y: &Tensor) -> Tensor {
        y * &self.std_t + &self.mean_t
    }
}

/// The metadata entry of a saved regressor.
#[derive(Serialize, Deserialize)]
struct SavedMeta {
    config: RegressorConfig,
    input_dim: usize,
    num_subgoals: usize,
    goal_dim: usize,
    rng: [u64; 4],
    /// Whether the standardisation was fitted (its tensors are saved only then).
    fitted: bool,
}

/// F: start state -> K sub-goals.
pub struct SubgoalRegressor {
    config: RegressorConfig,
    input_dim: usize,
    num_subgoals: usize,
    goal_dim: usize,
    device: Device,
    net: Mlp,
    adam: Adam,
    /// Batch rows (and, at construction, the initial weights).
    rng: Rng,
    inputs: Standardiser,
    outputs: Standardiser,
    fitted: bool,
}

impl SubgoalRegressor {
    /// A fresh regressor from start states of `input_dim` values to `num_subgoals`
    /// sub-goals of `goal_dim` values each. Its initial weights and every later random
    /// draw come from `seed`.
    pub fn new(
        config: &RegressorConfig,
        input_dim: usize,
        num_subgoals: usize,
        goal_dim: usize,
        seed: u64,
        device: Device,
    ) -> Result<Self, SubgoalError> {
        config.validate()?;
        for (field, value) in [
            ("input_dim", input_dim),
            ("num_subgoals", num_subgoals),
            ("goal_dim", goal_dim),
        ] {
            if value == 0 || value > 1 << 16 {
                return Err(config_error(
                    field,
                    format!("{value} is outside 1..={}", 1 << 16),
                ));
            }
        }
        let output_dim = num_subgoals * goal_dim;
        let mut rng = Rng::new(seed);
        let net = Mlp::new(&config.sizes(input_dim, output_dim), &mut rng, device);
        let adam = Adam::new(net.params(), config.learning_rate);
        Ok(SubgoalRegressor {
            config: config.clone(),
            input_dim,
            num_subgoals,
            goal_dim,
            device,
            net,
            adam,
            rng,
            inputs: Standardiser::identity(input_dim, device),
            outputs: Standardiser::identity(output_dim, device),
            fitted: false,
        })
    }

    pub fn config(&self) -> &RegressorConfig {
        &self.config
    }

    pub fn input_dim(&self) -> usize {
        self.input_dim
    }

    pub fn num_subgoals(&self) -> usize {
        self.num_subgoals
    }

    pub fn goal_dim(&self) -> usize {
        self.goal_dim
    }

    /// K * goal_dim: the length of one prediction.
    pub fn output_dim(&self) -> usize {
        self.num_subgoals * self.goal_dim
    }

    pub fn device(&self) -> Device {
        self.device
    }

    /// The Adam steps taken so far.
    pub fn iterations_trained(&self) -> u64 {
        self.adam.steps()
    }

    /// Whether the standardisation has been fitted (by the first `train` call).
    pub fn is_fitted(&self) -> bool {
        self.fitted
    }

    /// The standardisation's means and deviations.
    pub fn standardisation(&self) -> Standardisation<'_> {
        Standardisation {
            input_mean: &self.inputs.mean,
            input_std: &self.inputs.std,
            output_mean: &self.outputs.mean,
            output_std: &self.outputs.std,
        }
    }

    /// Checks `starts` (rows of `input_dim`) and `targets` (as many rows of K *
    /// goal_dim); returns the number of rows.
    fn check_pairs(&self, starts: &[f32], targets: &[f32]) -> Result<usize, SubgoalError> {
        let (n_in, n_out) = (self.input_dim, self.output_dim());
        if starts.is_empty() || starts.len() % n_in != 0 {
            return Err(SubgoalError::Input(format!(
                "`starts` has {} values, not a positive multiple of the input size {n_in}",
                starts.len()
            )));
        }
        let rows = starts.len() / n_in;
        if targets.len() != rows * n_out {
            return Err(SubgoalError::Input(format!(
                "`targets` has {} values; {rows} rows of {} sub-goals of {} need {}",
                targets.len(),
                self.num_subgoals,
                self.goal_dim,
                rows * n_out
            )));
        }
        for (name, values, width) in [("starts", starts, n_in), ("targets", targets, n_out)] {
            if let Some(i) = values.iter().position(|v| !v.is_finite()) {
                return Err(SubgoalError::Input(format!(
                    "`{name}` value {} of row {} is {}",
                    i % width,
                    i / width,
                    values[i]
                )));
            }
        }
        Ok(rows)
    }

    fn matrix(&self, values: &[f32], width: usize) -> Tensor {
        Tensor::from_slice(values)
            .view([(values.len() / width) as i64, width as i64])
            .to_device(self.device)
    }

    /// Trains for the config's `iterations` on pairs of start states (flat rows of
    /// `input_dim`) and their sub-goals (as many flat rows of K * goal_dim, sub-goals in
    /// stage order); see [`SubgoalRegressor::train_for`].
    pub fn train(&mut self, starts: &[f32], targets: &[f32]) -> Result<TrainReport, SubgoalError> {
        self.train_for(starts, targets, self.config.iterations)
    }

    /// Trains for `iterations` Adam steps on the mean squared error (standardised
    /// units) of batches of `batch_size` pairs drawn uniformly with replacement. The
    /// first call fits the standardisation to these pairs. Returns the losses, or
    /// [`SubgoalError::NonFiniteLoss`] at the first non-finite one (that step is not
    /// taken).
    pub fn train_for(
        &mut self,
        starts: &[f32],
        targets: &[f32],
        iterations: usize,
    ) -> Result<TrainReport, SubgoalError> {
        let rows = self.check_pairs(starts, targets)?;
        if iterations == 0 {
            return Err(SubgoalError::Input("0 iterations asked for".into()));
        }
        let (n_in, n_out) = (self.input_dim, self.output_dim());
        if !self.fitted {
            self.inputs = Standardiser::fit(starts, n_in, self.config.min_std, self.device);
            self.outputs = Standardiser::fit(targets, n_out, self.config.min_std, self.device);
            self.fitted = true;
        }
        let _ftz = mamic_nn::FlushDenormals::new();
        tch::no_grad(|| {
            let x_all = self.inputs.apply(&self.matrix(starts, n_in));
            let y_all = self.outputs.apply(&self.matrix(targets, n_out));
            let batch = self.config.batch_size;
            let scale = 2.0 / (batch * n_out) as f64;
            let (mut sum, mut last) = (0.0, 0.0);
            for iteration in 0..iterations {
                let picks: Vec<i64> = (0..batch).map(|_| self.rng.below(rows) as i64).collect();
                let picks = Tensor::from_slice(&picks).to_device(self.device);
                let (x, y) = (x_all.index_select(0, &picks), y_all.index_select(0, &picks));
                let (out, tape) = self.net.forward_taped(&x);
                let error = out - y;
                let loss = f64::try_from(error.square().mean(Kind::Float)).unwrap_or(f64::NAN);
                if !loss.is_finite() {
                    return Err(SubgoalError::NonFiniteLoss {
                        value: loss,
                        iteration,
                        iterations,
                    });
                }
                let mut grad = self.net.zero_grad();
                self.net
                    .backward(&tape, &(error * scale), Some(&mut grad), false);
                let mut params = self.net.params().shallow_clone();
                self.adam.step(&mut params, &grad);
                sum += loss;
                last = loss;
            }
            Ok(TrainReport {
                iterations,
                mean_loss: sum / iterations as f64,
                last_loss: last,
            })
        })
    }

    /// F(start): the K sub-goals (K * goal_dim values, in stage order) for one start
    /// state of `input_dim` values. Panics on a start of another length.
    pub fn predict(&self, start: &[f32]) -> Vec<f32> {
        assert_eq!(
            start.len(),
            self.input_dim,
            "SubgoalRegressor::predict: a start state of {} values for input size {}",
            start.len(),
            self.input_dim
        );
        self.predict_batch(start)
    }

    /// F of many start states (flat rows of `input_dim`): their sub-goals, flat rows of
    /// K * goal_dim. Panics if the length is no multiple of `input_dim`.
    pub fn predict_batch(&self, starts: &[f32]) -> Vec<f32> {
        assert!(
            starts.len() % self.input_dim == 0,
            "SubgoalRegressor::predict_batch: {} values, not a multiple of the input size {}",
            starts.len(),
            self.input_dim
        );
        if starts.is_empty() {
            return Vec::new();
        }
        let _ftz = mamic_nn::FlushDenormals::new();
        tch::no_grad(|| {
            let x = self.inputs.apply(&self.matrix(starts, self.input_dim));
            let y = self.outputs.invert(&self.net.forward(&x));
            mamic_nn::tensor_to_vec(&y.view([-1]))
        })
    }

    /// The mean Euclidean distance between F's sub-goals and `targets`, per sub-goal
    /// (K values, in stage order), over pairs of start states and sub-goals laid out as
    /// for `train` (e.g. held-out demonstrations).
    pub fn mean_distance_per_subgoal(
        &self,
        starts: &[f32],
        targets: &[f32],
    ) -> Result<Vec<f64>, SubgoalError> {
        let rows = self.check_pairs(starts, targets)?;
        let predicted = self.predict_batch(starts);
        let mut total = vec![0.0f64; self.num_subgoals];
        let pairs = predicted
            .chunks_exact(self.goal_dim)
            .zip(targets.chunks_exact(self.goal_dim));
        for (i, (p, t)) in pairs.enumerate() {
            let squared: f64 = p
                .iter()
                .zip(t)
                .map(|(&a, &b)| (a as f64 - b as f64).powi(2))
                .sum();
            total[i % self.num_subgoals] += squared.sqrt();
        }
        Ok(total.into_iter().map(|s| s / rows as f64).collect())
    }

    /// Saves the whole state: the network as `{prefix}.net.*`, its optimiser as
    /// `{prefix}.adam`, the standardisation (once fitted) as `{prefix}.input_mean`,
    /// `{prefix}.input_std`, `{prefix}.output_mean`, `{prefix}.output_std`, and the
    /// config, sizes and random state as the metadata `{prefix}`.
    pub fn save_into(&self, checkpoint: &mut Checkpoint, prefix: &str) {
        self.net.save_into(checkpoint, &format!("{prefix}.net"));
        self.adam.save_into(checkpoint, &format!("{prefix}.adam"));
        if self.fitted {
            for (name, values) in [
                ("input_mean", &self.inputs.mean),
                ("input_std", &self.inputs.std),
                ("output_mean", &self.outputs.mean),
                ("output_std", &self.outputs.std),
            ] {
                checkpoint.put_flat(&format!("{prefix}.{name}"), Array::F32(values.clone()));
            }
        }
        let meta = SavedMeta {
            config: self.config.clone(),
            input_dim: self.input_dim,
            num_subgoals: self.num_subgoals,
            goal_dim: self.goal_dim,
            rng: self.rng.state(),
            fitted: self.fitted,
        };
        checkpoint.put_meta(
            prefix,
            serde_json::to_value(meta).expect("the regressor's metadata serialises"),
        );
    }

    /// Loads what `save_into` saved (network, optimiser moments and steps,
    /// standardisation, random state), so that predictions and training continue as the
    /// saved regressor's would. The sizes and the network's shape must be this
    /// regressor's; its learning rate, batch size and iterations stay this regressor's
    /// config's. On an error this regressor is unchanged.
    pub fn load_from(
        &mut self,
        checkpoint: &Checkpoint,
        prefix: &str,
        path: &Path,
    ) -> Result<(), CheckpointError> {
        let meta: SavedMeta = checkpoint.meta(path, prefix)?;
        let saved = (meta.input_dim, meta.num_subgoals, meta.goal_dim);
        let ours = (self.input_dim, self.num_subgoals, self.goal_dim);
        if saved != ours {
            return Err(CheckpointError {
                path: path.into(),
                message: format!(
                    "`{prefix}` holds a regressor of (input, sub-goals, goal size) {saved:?}; \
                     this one has {ours:?}"
                ),
            });
        }
        let mut loaded =
            SubgoalRegressor::new(&self.config, ours.0, ours.1, ours.2, 0, self.device)
                .expect("this regressor's config was validated");
        loaded.load_parts(checkpoint, prefix, path, &meta)?;
        *self = loaded;
        Ok(())
    }

    /// A regressor rebuilt from a checkpoint with the config and sizes saved in it.
    pub fn from_checkpoint(
        checkpoint: &Checkpoint,
        prefix: &str,
        path: &Path,
        device: Device,
    ) -> Result<Self, CheckpointError> {
        let meta: SavedMeta = checkpoint.meta(path, prefix)?;
        let mut regressor = SubgoalRegressor::new(
            &meta.config,
            meta.input_dim,
            meta.num_subgoals,
            meta.goal_dim,
            0,
            device,
        )
        .map_err(|e| CheckpointError {
            path: path.into(),
            message: format!("`{prefix}`: {e}"),
        })?;
        regressor.load_parts(checkpoint, prefix, path, &meta)?;
        Ok(regressor)
    }

    fn load_parts(
        &mut self,
        checkpoint: &Checkpoint,
        prefix: &str,
        path: &Path,
        meta: &SavedMeta,
    ) -> Result<(), CheckpointError> {
        self.net
            .load_from(checkpoint, &format!("{prefix}.net"), path)?;
        self.adam
            .load_from(checkpoint, &format!("{prefix}.adam"), path)?;
        if meta.fitted {
            let read = |name: &str, n: usize| -> Result<Vec<f32>, CheckpointError> {
                let name = format!("{prefix}.{name}");
                checkpoint.check_shape(path, &name, &[n], "the regressor's sizes")?;
                Ok(checkpoint.f32(path, &name)?.to_vec())
            };
            let (n_in, n_out) = (self.input_dim, self.output_dim());
            let (in_mean, in_std) = (read("input_mean", n_in)?, read("input_std", n_in)?);
            let (out_mean, out_std) = (read("output_mean", n_out)?, read("output_std", n_out)?);
            self.inputs = Standardiser::new(in_mean, in_std, self.device);
            self.outputs = Standardiser::new(out_mean, out_std, self.device);
        }
        self.fitted = meta.fitted;
        self.rng = Rng::from_state(meta.rng);
        Ok(())
    }
}
