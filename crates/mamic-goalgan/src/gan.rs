//! The LSGAN goal generator: G maps noise z ~ U(0, 1)^noise_size to a goal in the box,
//! D scores goals; both are [`Mlp`]s with hand-written gradients (no autograd), moved by
//! their own [`Adam`], with every random draw (initial weights, noise, batch rows) from
//! the GAN's own [`Rng`], so that a seed means the same generator on every machine.
//!
//! Losses (LSGAN, targets 1 for real goals and 0 for generated ones, as in the MaMiC
//! paper; each expectation is the mean over one batch of `batch_size` rows):
//!
//! - D: (1 - alpha) mean_a (D(g_a) - 1)^2 + alpha mean_d (D(g_d) - 1)^2 + mean_z D(G(z))^2
//!   over a batch of achieved goals g_a, a batch of desired goals g_d and a batch of noise;
//! - G: mean_z (D(G(z)) - 1)^2 over a fresh batch of noise, after D's step.
//!
//! G's output y is squashed into G's reach, the box widened by the config's `margin` on
//! every side: u = tanh(y) are the reach's own coordinates ([-1, 1] per dimension), and
//! the goal is g = mid + reach u, reach = (1 + margin) half, clamped into the box [lo,
//! hi]. D scores goals in those coordinates too, real ones as u = (g - mid) / reach and
//! G's before the clamp (so that G has a gradient beyond the faces): the GAN learns the
//! same in any box, whatever its offset and scale (a scene's goals lie near x = 1.3 m in
//! a box 0.3 m wide). With margin 0 a real goal on a face is at |u| = 1, tanh's
//! asymptote; with a margin it is at 1 / (1 + margin).
use crate::config::{GoalBox, GoalGanConfig, GoalGanError};
use mamic_nn::checkpoint::{Checkpoint, CheckpointError};
use mamic_nn::{Adam, Mlp};
use mamic_util::rng::Rng;
use serde::{Deserialize, Serialize};
use std::path::Path;
use tch::{Device, Kind, Tensor};

/// The mean losses of one [`GoalGan::train`] call.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GanLosses {
    /// D's loss, averaged over the iterations.
    pub discriminator: f64,
    /// G's loss, averaged over the iterations.
    pub generator: f64,
    /// The iterations run (each one D step and one G step).
    pub iterations: usize,
}

impl GanLosses {
    /// Whether both losses are finite (`train` returns an error before they are not).
    pub fn are_finite(&self) -> bool {
        self.discriminator.is_finite() && self.generator.is_finite()
    }
}

/// D's batch layout for one alpha (see `GoalGan::discriminator_rows`).
struct DiscriminatorRows {
    /// Whether the batch has achieved rows, then desired rows (before the generated).
    achieved: bool,
    desired: bool,
    /// [rows, 1] each: every row's weight and target.
    weights: Tensor,
    targets: Tensor,
}

/// The metadata entry of a saved GAN.
#[derive(Serialize, Deserialize)]
struct SavedMeta {
    config: GoalGanConfig,
    bounds: GoalBox,
    rng: [u64; 4],
}

/// The goal generator of the micro curriculum: an LSGAN whose generated goals move from
/// the achieved-goal distribution (alpha = 0) to the desired one (alpha = 1).
pub struct GoalGan {
    config: GoalGanConfig,
    bounds: GoalBox,
    device: Device,
    generator: Mlp,
    discriminator: Mlp,
    generator_adam: Adam,
    discriminator_adam: Adam,
    /// Noise, batch rows (and, at construction, the initial weights).
    rng: Rng,
    /// [1, goal_dim] each: the box's centre, G's reach (half-widths widened by the
    /// margin), and the box's bounds.
    mid: Tensor,
    reach: Tensor,
    lo: Tensor,
    hi: Tensor,
    gemm_crate: bool,
}

impl GoalGan {
    /// A fresh GAN over goals of `bounds.dim()` dimensions, inside `bounds`. The
    /// networks' initial weights and every later random draw come from `seed`.
    pub fn new(
        config: &GoalGanConfig,
        bounds: GoalBox,
        seed: u64,
        device: Device,
    ) -> Result<Self, GoalGanError> {
        config.validate()?;
        let dim = bounds.dim();
        let mut rng = Rng::new(seed);
        let generator = Mlp::new(&config.generator_sizes(dim), &mut rng, device);
        let discriminator = Mlp::new(&config.discriminator_sizes(dim), &mut rng, device)
            .with_negative_slope(config.discriminator_activation.negative_slope());
        let (mid, reach, lo, hi) = box_tensors(&bounds, config.margin, device);
        let adam = |net: &Mlp| {
            let mut adam = Adam::new(net.params(), config.learning_rate);
            adam.beta1 = config.adam_beta1;
            adam
        };
        Ok(GoalGan {
            generator_adam: adam(&generator),
            discriminator_adam: adam(&discriminator),
            config: config.clone(),
            bounds,
            device,
            generator,
            discriminator,
            rng,
            mid,
            reach,
            lo,
            hi,
            gemm_crate: false,
        })
    }

    pub fn config(&self) -> &GoalGanConfig {
        &self.config
    }

    pub fn bounds(&self) -> &GoalBox {
        &self.bounds
    }

    pub fn goal_dim(&self) -> usize {
        self.bounds.dim()
    }

    pub fn device(&self) -> Device {
        self.device
    }

    /// The generator's steps taken so far (one per training iteration completed).
    pub fn iterations_trained(&self) -> u64 {
        self.generator_adam.steps()
    }

    /// Computes both networks' float32 products with the `gemm` crate (CPU only; see
    /// `mamic_nn::cpu_gemm` for when that is the faster library). Off by default.
    pub fn use_gemm_crate(&mut self, on: bool) {
        let on = on && self.device == Device::Cpu;
        self.gemm_crate = on;
        self.generator.use_gemm_crate(on);
        self.discriminator.use_gemm_crate(on);
    }

    /// `n` generated goals, [n, goal_dim] on the GAN's device, each inside the box.
    pub fn sample_tensor(&mut self, n: usize) -> Tensor {
        tch::no_grad(|| {
            let z = self.noise(n);
            self.generate(&z)
        })
    }

    /// `n` generated goals, flat row-major (n * goal_dim values), each inside the box.
    pub fn sample(&mut self, n: usize) -> Vec<f32> {
        if n == 0 {
            return Vec::new();
        }
        mamic_nn::tensor_to_vec(&self.sample_tensor(n))
    }

    /// For goals (flat row-major, inside the box or not), the mean number of D's units
    /// that are on (input above 0) per goal, per hidden layer. A ReLU unit that is off
    /// for every goal D sees gets no gradient and stays off; with none on in a layer, D
    /// is a constant and G gets no gradient (docs/benchmarks.md, "the discriminator
    /// dies").
    pub fn discriminator_units_on(&self, goals: &[f32]) -> Vec<f64> {
        let dim = self.goal_dim() as i64;
        let rows = goals.len() as i64 / dim;
        if rows == 0 {
            return Vec::new();
        }
        let goals = Tensor::from_slice(&goals[..(rows * dim) as usize])
            .view([rows, dim])
            .to_device(self.device);
        self.discriminator
            .hidden_outputs(&self.to_reach_coordinates(&goals))
            .iter()
            .map(|h| {
                let on =
                    h.gt(0.0)
                        .to_kind(Kind::Float)
                        .sum_dim_intlist(&[1i64][..], false, Kind::Float);
                f64::try_from(on.mean(Kind::Float)).unwrap_or(f64::NAN)
            })
            .collect()
    }

    /// Trains for `iterations` iterations (one D step, then one G step each) on pools
    /// of achieved and desired goals (flat row-major, `goal_dim` values per goal), with
    /// D's real term weighted (1 - alpha) on achieved and alpha on desired goals. Each
    /// iteration draws `batch_size` goals from each pool, uniformly with replacement,
    /// and two batches of noise. A pool may be empty only where alpha gives it no
    /// weight (alpha = 1 for achieved, 0 for desired); such a pool is not read.
    ///
    /// Returns the mean losses, or [`GoalGanError::NonFiniteLoss`] at the first loss
    /// that is NaN or infinite (e.g. a NaN in a pool): that step is not taken, so the
    /// networks are left finite; the run should stop.
    pub fn train(
        &mut self,
        achieved: &[f32],
        desired: &[f32],
        alpha: f64,
        iterations: usize,
    ) -> Result<GanLosses, GoalGanError> {
        let dim = self.goal_dim();
        if !(0.0..=1.0).contains(&alpha) {
            return Err(GoalGanError::Input(format!(
                "alpha {alpha} is outside [0, 1]"
            )));
        }
        if iterations == 0 {
            return Err(GoalGanError::Input("0 iterations asked for".into()));
        }
        let (w_achieved, w_desired) = (1.0 - alpha, alpha);
        for (name, pool, weight) in [
            ("achieved", achieved, w_achieved),
            ("desired", desired, w_desired),
        ] {
            if pool.len() % dim != 0 {
                return Err(GoalGanError::Input(format!(
                    "the {name} pool has {} values, not a multiple of the goal size {dim}",
                    pool.len()
                )));
            }
            if pool.is_empty() && weight > 0.0 {
                return Err(GoalGanError::Input(format!(
                    "the {name} pool is empty but alpha = {alpha} gives it weight {weight}"
                )));
            }
        }
        let _ftz = mamic_nn::FlushDenormals::new();
        tch::no_grad(|| {
            let rows = self.config.batch_size;
            let d_rows = self.discriminator_rows(alpha, rows);
            let mut pools: Vec<&[f32]> = Vec::new();
            if d_rows.achieved {
                pools.push(achieved);
            }
            if d_rows.desired {
                pools.push(desired);
            }
            let (mut d_sum, mut g_sum) = (0.0, 0.0);
            for iteration in 0..iterations {
                let non_finite = |network, value| GoalGanError::NonFiniteLoss {
                    network,
                    value,
                    iteration,
                    iterations,
                };
                // Discriminator step: real batches, then goals generated from fresh noise.
                let mut parts: Vec<Tensor> = pools
                    .iter()
                    .map(|pool| {
                        let goals = self.batch(pool, rows);
                        self.to_reach_coordinates(&goals)
                    })
                    .collect();
                let z = self.noise(rows);
                parts.push(self.generator.forward(&z).tanh());
                let (d_loss, d_grad) =
                    self.discriminator_gradient(&Tensor::cat(&parts, 0), &d_rows);
                let d_loss = f64::try_from(d_loss).unwrap_or(f64::NAN);
                if !d_loss.is_finite() {
                    return Err(non_finite("discriminator", d_loss));
                }
                let mut d_params = self.discriminator.params().shallow_clone();
                self.discriminator_adam.step(&mut d_params, &d_grad);

                // Generator step, on fresh noise, through the updated D.
                let z = self.noise(rows);
                let (g_loss, g_grad) = self.generator_gradient(&z);
                let g_loss = f64::try_from(g_loss).unwrap_or(f64::NAN);
                if !g_loss.is_finite() {
                    return Err(non_finite("generator", g_loss));
                }
                let mut g_params = self.generator.params().shallow_clone();
                self.generator_adam.step(&mut g_params, &g_grad);

                d_sum += d_loss;
                g_sum += g_loss;
            }
            Ok(GanLosses {
                discriminator: d_sum / iterations as f64,
                generator: g_sum / iterations as f64,
                iterations,
            })
        })
    }

    /// The layout of D's batch for `alpha`, `rows` per part: achieved rows (if alpha < 1),
    /// desired rows (if alpha > 0), generated rows, with each row's target and weight.
    ///
    /// The alpha weighting is the formula's own: each real batch's squared errors are
    /// averaged and weighted, (1 - alpha) mean_a (D - 1)^2 + alpha mean_d (D - 1)^2, as
    /// per-row weights (1 - alpha) / B and alpha / B; it is not obtained by mixing
    /// achieved and desired samples in proportion. A part of weight 0 is left out (its
    /// term is absent from the loss, and its pool is not read).
    fn discriminator_rows(&self, alpha: f64, rows: usize) -> DiscriminatorRows {
        let per_row = 1.0 / rows as f64;
        let (achieved, desired) = (alpha < 1.0, alpha > 0.0);
        let (mut weights, mut targets) = (Vec::new(), Vec::new());
        for (used, weight) in [(achieved, 1.0 - alpha), (desired, alpha)] {
            if used {
                weights.extend(std::iter::repeat_n((weight * per_row) as f32, rows));
                targets.extend(std::iter::repeat_n(1.0f32, rows));
            }
        }
        weights.extend(std::iter::repeat_n(per_row as f32, rows));
        targets.extend(std::iter::repeat_n(0.0f32, rows));
        let column = |v: &[f32]| {
            Tensor::from_slice(v)
                .view([v.len() as i64, 1])
                .to_device(self.device)
        };
        DiscriminatorRows {
            achieved,
            desired,
            weights: column(&weights),
            targets: column(&targets),
        }
    }

    /// D's loss sum_i w_i (D(u_i) - t_i)^2 (a scalar tensor) and its gradient (flat, like
    /// D's parameters), for inputs in the reach's coordinates laid out as `rows` says.
    fn discriminator_gradient(
        &self,
        inputs: &Tensor,
        rows: &DiscriminatorRows,
    ) -> (Tensor, Tensor) {
        let (score, tape) = self.discriminator.forward_taped(inputs);
        let error = score - &rows.targets;
        let weighted = &error * &rows.weights;
        let loss = (&weighted * &error).sum(Kind::Float);
        let mut grad = self.discriminator.zero_grad();
        self.discriminator
            .backward(&tape, &(weighted * 2.0), Some(&mut grad), false);
        (loss, grad)
    }

    /// G's loss mean_z (D(tanh(G(z))) - 1)^2 (a scalar tensor) and its gradient (flat):
    /// dL/du from D's input gradient, then through u = tanh(y), then G's backward.
    fn generator_gradient(&self, z: &Tensor) -> (Tensor, Tensor) {
        let rows = z.size()[0];
        let (y, g_tape) = self.generator.forward_taped(z);
        let squashed = y.tanh();
        let (score, d_tape) = self.discriminator.forward_taped(&squashed);
        let error = score - 1.0;
        let loss = error.square().mean(Kind::Float);
        let d_squashed = self
            .discriminator
            .backward(&d_tape, &(error * (2.0 / rows as f64)), None, true)
            .expect("input gradient asked for");
        let d_y = Tensor::tanh_backward(&d_squashed, &squashed);
        let mut grad = self.generator.zero_grad();
        self.generator
            .backward(&g_tape, &d_y, Some(&mut grad), false);
        (loss, grad)
    }

    /// [rows, noise_size] uniform noise in [0, 1) from the GAN's random state.
    fn noise(&mut self, rows: usize) -> Tensor {
        let width = self.config.noise_size;
        let values: Vec<f32> = (0..rows * width).map(|_| self.rng.unit() as f32).collect();
        Tensor::from_slice(&values)
            .view([rows as i64, width as i64])
            .to_device(self.device)
    }

    /// `rows` goals drawn uniformly with replacement from a flat pool, [rows, goal_dim].
    fn batch(&mut self, pool: &[f32], rows: usize) -> Tensor {
        let dim = self.goal_dim();
        let goals = pool.len() / dim;
        let mut values = Vec::with_capacity(rows * dim);
        for _ in 0..rows {
            let at = self.rng.below(goals) * dim;
            values.extend_from_slice(&pool[at..at + dim]);
        }
        Tensor::from_slice(&values)
            .view([rows as i64, dim as i64])
            .to_device(self.device)
    }

    /// Goals [rows, goal_dim] in the reach's coordinates (g - mid) / reach.
    fn to_reach_coordinates(&self, goals: &Tensor) -> Tensor {
        (goals - &self.mid) / &self.reach
    }

    /// G's goals for noise `z`: mid + reach tanh(G(z)), clamped into the box.
    fn generate(&self, z: &Tensor) -> Tensor {
        let y = self.generator.forward(z);
        (y.tanh() * &self.reach + &self.mid)
            .maximum(&self.lo)
            .minimum(&self.hi)
    }

    /// Saves the whole state: G as `{prefix}.generator.*`, D as
    /// `{prefix}.discriminator.*`, their optimisers as `{prefix}.generator_adam` and
    /// `{prefix}.discriminator_adam`, and the config, box and random state as the
    /// metadata `{prefix}`.
    pub fn save_into(&self, checkpoint: &mut Checkpoint, prefix: &str) {
        self.generator
            .save_into(checkpoint, &format!("{prefix}.generator"));
        self.discriminator
            .save_into(checkpoint, &format!("{prefix}.discriminator"));
        self.generator_adam
            .save_into(checkpoint, &format!("{prefix}.generator_adam"));
        self.discriminator_adam
            .save_into(checkpoint, &format!("{prefix}.discriminator_adam"));
        let meta = SavedMeta {
            config: self.config.clone(),
            bounds: self.bounds.clone(),
            rng: self.rng.state(),
        };
        checkpoint.put_meta(
            prefix,
            serde_json::to_value(meta).expect("the GAN's metadata serialises"),
        );
    }

    /// Loads what `save_into` saved: networks, optimiser moments and steps, box and
    /// random state, so that sampling and training continue as the saved GAN's would.
    /// The networks' shapes, the goal size and the margin must be this GAN's; its
    /// learning rate and batch size stay this GAN's config's. On an error this GAN is
    /// unchanged.
    pub fn load_from(
        &mut self,
        checkpoint: &Checkpoint,
        prefix: &str,
        path: &Path,
    ) -> Result<(), CheckpointError> {
        let meta: SavedMeta = checkpoint.meta(path, prefix)?;
        if meta.bounds.dim() != self.goal_dim() {
            return Err(CheckpointError {
                path: path.into(),
                message: format!(
                    "`{prefix}` holds a GAN over {}-dimensional goals; this one has {}",
                    meta.bounds.dim(),
                    self.goal_dim()
                ),
            });
        }
        // G's coordinates are those of its reach: a GAN saved with another margin would
        // mean other goals here.
        if meta.config.margin != self.config.margin {
            return Err(CheckpointError {
                path: path.into(),
                message: format!(
                    "`{prefix}` holds a GAN trained with margin {}; this one has margin {}",
                    meta.config.margin, self.config.margin
                ),
            });
        }
        // D's weights were trained for its activation: under another they score otherwise.
        if meta.config.discriminator_activation != self.config.discriminator_activation {
            return Err(CheckpointError {
                path: path.into(),
                message: format!(
                    "`{prefix}` holds a GAN whose discriminator's hidden activation is {}; \
                     this one's config has {} (`discriminator_activation`)",
                    meta.config.discriminator_activation.name(),
                    self.config.discriminator_activation.name()
                ),
            });
        }
        // Load into a fresh GAN, so that a failure halfway leaves this one as it was.
        let mut loaded = GoalGan::new(&self.config, meta.bounds, 0, self.device)
            .expect("this GAN's config was validated");
        loaded.use_gemm_crate(self.gemm_crate);
        loaded.load_parts(checkpoint, prefix, path)?;
        loaded.rng = Rng::from_state(meta.rng);
        *self = loaded;
        Ok(())
    }

    /// A GAN rebuilt from a checkpoint with the config saved in it.
    pub fn from_checkpoint(
        checkpoint: &Checkpoint,
        prefix: &str,
        path: &Path,
        device: Device,
    ) -> Result<Self, CheckpointError> {
        let meta: SavedMeta = checkpoint.meta(path, prefix)?;
        let mut gan =
            GoalGan::new(&meta.config, meta.bounds, 0, device).map_err(|e| CheckpointError {
                path: path.into(),
                message: format!("`{prefix}`: {e}"),
            })?;
        gan.load_parts(checkpoint, prefix, path)?;
        gan.rng = Rng::from_state(meta.rng);
        Ok(gan)
    }

    fn load_parts(
        &mut self,
        checkpoint: &Checkpoint,
        prefix: &str,
        path: &Path,
    ) -> Result<(), CheckpointError> {
        self.generator
            .load_from(checkpoint, &format!("{prefix}.generator"), path)?;
        self.discriminator
            .load_from(checkpoint, &format!("{prefix}.discriminator"), path)?;
        self.generator_adam
            .load_from(checkpoint, &format!("{prefix}.generator_adam"), path)?;
        self.discriminator_adam
            .load_from(checkpoint, &format!("{prefix}.discriminator_adam"), path)
    }
}

/// [1, dim] tensors of the box's centre, G's reach (its half-widths times 1 + margin),
/// and its lower and upper bounds.
fn box_tensors(bounds: &GoalBox, margin: f64, device: Device) -> (Tensor, Tensor, Tensor, Tensor) {
    let row = |values: Vec<f32>| {
        Tensor::from_slice(&values)
            .view([1, values.len() as i64])
            .to_device(device)
    };
    let pairs = bounds.lo().iter().zip(bounds.hi());
    let mid = pairs
        .clone()
        .map(|(&l, &h)| ((l as f64 + h as f64) / 2.0) as f32)
        .collect();
    let reach = pairs
        .map(|(&l, &h)| ((h as f64 - l as f64) / 2.0 * (1.0 + margin)) as f32)
        .collect();
    (
        row(mid),
        row(reach),
        row(bounds.lo().to_vec()),
        row(bounds.hi().to_vec()),
    )
}

/// The energy distance between two samples of `dim`-dimensional points (flat,
/// row-major): 2 E|X - Y| - E|X - X'| - E|Y - Y'| with Euclidean norms, as the
/// V-statistic (every pair, a point with itself included), i.e. the energy distance
/// between the two empirical distributions: never negative, 0 only for samples of the
/// same points in the same proportions, and for two independent samples of n points of
/// one distribution about 2 E|X - X'| / n (the noise floor). O(n m) distances: meant for
/// diagnostics and tests of a few thousand points.
// `is_multiple_of` needs Rust 1.87; the workspace's rust-version is 1.86.
#[allow(clippy::manual_is_multiple_of)]
pub fn energy_distance(a: &[f32], b: &[f32], dim: usize) -> f64 {
    assert!(
        dim > 0 && a.len() % dim == 0 && b.len() % dim == 0 && !a.is_empty() && !b.is_empty(),
        "energy_distance: two non-empty samples of {dim}-dimensional points"
    );
    let mean_distance = |x: &[f32], y: &[f32]| {
        let mut total = 0.0f64;
        for p in x.chunks_exact(dim) {
            for q in y.chunks_exact(dim) {
                let squared: f64 = p
                    .iter()
                    .zip(q)
                    .map(|(&u, &v)| (u as f64 - v as f64).powi(2))
                    .sum();
                total += squared.sqrt();
            }
        }
        total / ((x.len() / dim) * (y.len() / dim)) as f64
    };
    2.0 * mean_distance(a, b) - mean_distance(a, a) - mean_distance(b, b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::HiddenActivation;
    use mamic_nn::reference::{assert_close, autograd_leaky_mlp, autograd_mlp};

    /// The hand-written gradients equal autograd's of the losses written from the
    /// paper's formulas, in an off-centre box (so that the box coordinates count),
    /// for alpha strictly inside (0, 1) and at both ends (where a part is left out),
    /// with D's hidden layers ReLUs and leaky ReLUs.
    #[test]
    fn hand_written_gradients_equal_autograd_of_the_formulas() {
        for activation in [HiddenActivation::Relu, HiddenActivation::LeakyRelu] {
            gradients_equal_autograd(activation);
        }
    }

    fn gradients_equal_autograd(activation: HiddenActivation) {
        let bounds = GoalBox::new(vec![1.0, 0.4, 0.42], vec![1.6, 1.1, 0.9]).unwrap();
        let config = GoalGanConfig {
            generator_hidden_units: 32,
            discriminator_hidden_units: 48,
            batch_size: 16,
            discriminator_activation: activation,
            ..GoalGanConfig::default()
        };
        let slope = activation.negative_slope() as f64;
        let mut gan = GoalGan::new(&config, bounds.clone(), 3, Device::Cpu).unwrap();
        let rows = config.batch_size;
        let mut data = Rng::new(9);
        // Goals around the box's centre, some outside it.
        let centre: Vec<f64> = (0..3)
            .map(|i| (bounds.lo()[i] as f64 + bounds.hi()[i] as f64) / 2.0)
            .collect();
        let mut goals = |n: usize| -> Vec<f32> {
            (0..n * 3)
                .map(|k| (centre[k % 3] + 0.2 * data.normal()) as f32)
                .collect()
        };
        let (achieved, desired) = (goals(100), goals(100));
        for alpha in [0.3, 0.0, 1.0] {
            let d_rows = gan.discriminator_rows(alpha, rows);
            let (g_a, g_d) = (gan.batch(&achieved, rows), gan.batch(&desired, rows));
            let (u_a, u_d) = (gan.to_reach_coordinates(&g_a), gan.to_reach_coordinates(&g_d));
            let z = gan.noise(rows);
            let u_f = gan.generator.forward(&z).tanh();
            let mut parts = Vec::new();
            if d_rows.achieved {
                parts.push(u_a.shallow_clone());
            }
            if d_rows.desired {
                parts.push(u_d.shallow_clone());
            }
            parts.push(u_f.shallow_clone());
            let (d_loss, d_grad) =
                tch::no_grad(|| gan.discriminator_gradient(&Tensor::cat(&parts, 0), &d_rows));

            let d_params = gan
                .discriminator
                .params()
                .detach()
                .copy()
                .set_requires_grad(true);
            let d_layers = gan.discriminator.layer_sizes().to_vec();
            let d = |u: &Tensor| autograd_leaky_mlp(&d_params, &d_layers, u, slope);
            let real = |u: &Tensor| (d(u) - 1.0).square().mean(Kind::Float);
            let reference = real(&u_a) * (1.0 - alpha)
                + real(&u_d) * alpha
                + d(&u_f).square().mean(Kind::Float);
            reference.backward();
            assert_close(
                &d_grad,
                &d_params.grad(),
                1e-4,
                &format!("{activation:?} D gradient"),
            );
            let (ours, theirs) = (
                f64::try_from(&d_loss).unwrap(),
                f64::try_from(&reference).unwrap(),
            );
            assert!(
                (ours - theirs).abs() < 1e-5 * theirs.abs().max(1.0),
                "{ours} vs {theirs}"
            );

            let (g_loss, g_grad) = tch::no_grad(|| gan.generator_gradient(&z));
            let g_params = gan
                .generator
                .params()
                .detach()
                .copy()
                .set_requires_grad(true);
            let frozen_d = gan.discriminator.params().detach();
            let u = autograd_mlp(&g_params, gan.generator.layer_sizes(), &z).tanh();
            let reference = (autograd_leaky_mlp(&frozen_d, &d_layers, &u, slope) - 1.0)
                .square()
                .mean(Kind::Float);
            reference.backward();
            assert_close(
                &g_grad,
                &g_params.grad(),
                1e-4,
                &format!("{activation:?} G gradient"),
            );
            let (ours, theirs) = (
                f64::try_from(&g_loss).unwrap(),
                f64::try_from(&reference).unwrap(),
            );
            assert!(
                (ours - theirs).abs() < 1e-5 * theirs.abs().max(1.0),
                "{ours} vs {theirs}"
            );
        }
    }

    /// The units counted on are those whose input is above 0, computed here from D's
    /// weights directly (first layer) and from the ReLU's output (second).
    #[test]
    fn discriminator_units_on_count_the_units_whose_input_is_positive() {
        let bounds = GoalBox::new(vec![1.0, 0.4], vec![1.6, 1.1]).unwrap();
        let config = GoalGanConfig {
            discriminator_hidden_units: 8,
            ..GoalGanConfig::default()
        };
        let gan = GoalGan::new(&config, bounds, 7, Device::Cpu).unwrap();
        let goals: Vec<f32> = (0..50)
            .flat_map(|i| [1.0 + 0.012 * i as f32, 1.1 - 0.014 * i as f32])
            .collect();
        let on = gan.discriminator_units_on(&goals);
        assert_eq!(on.len(), 2, "one count per hidden layer");
        let u = gan.to_reach_coordinates(&Tensor::from_slice(&goals).view([50, 2]));
        let params = gan.discriminator.params();
        let (w, b) = (
            params.narrow(0, 0, 16).view([8, 2]),
            params.narrow(0, 16, 8),
        );
        let first = b.addmm(&u, &w.tr());
        let expected =
            f64::try_from(first.gt(0.0).to_kind(Kind::Float).sum(Kind::Float)).unwrap() / 50.0;
        assert!((on[0] - expected).abs() < 1e-6, "{} vs {expected}", on[0]);
        assert!(
            on[0] > 0.0 && on[0] < 8.0,
            "a fresh D has some units on, not all: {on:?}"
        );
        assert!(on[1] >= 0.0 && on[1] <= 8.0, "{on:?}");
        assert!(gan.discriminator_units_on(&[]).is_empty());
    }

    #[test]
    fn energy_distance_of_known_samples() {
        let a = [0.0f32, 0.0, 1.0, 0.0];
        assert_eq!(energy_distance(&a, &a, 2), 0.0);
        // Point masses at 0 and 3 (1-D): 2 * 3 - 0 - 0.
        assert!((energy_distance(&[0.0], &[3.0], 1) - 6.0).abs() < 1e-12);
        // {0, 1} against {0}: 2 * 0.5 - 0.5 (pairs of {0, 1}: 0, 1, 1, 0) - 0.
        assert!((energy_distance(&[0.0, 1.0], &[0.0], 1) - 0.5).abs() < 1e-12);
        let (x, y) = ([0.0f32, 2.0, 5.0], [1.0f32, 1.5]);
        assert!((energy_distance(&x, &y, 1) - energy_distance(&y, &x, 1)).abs() < 1e-12);
    }
}
