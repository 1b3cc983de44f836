//! mamic-goalgan: the goal generator of the micro curriculum (MaMiC, section "Micro
//! curriculum" of `shared/reference/MAMIC_SPEC.md`), an LSGAN over goal vectors.
//!
//! - [`GoalGan`]: generator G and discriminator D ([`mamic_nn::Mlp`], gradients by
//!   hand), each with its [`mamic_nn::Adam`], and the GAN's own seeded
//!   [`mamic_util::Rng`] for noise and batches. D minimises
//!   E[(1 - alpha) (D(g_achieved) - 1)^2 + alpha (D(g_desired) - 1)^2] + E_z[D(G(z))^2],
//!   G minimises E_z[(D(G(z)) - 1)^2], z ~ U(0, 1)^noise_size; G's output is squashed
//!   into the caller's [`GoalBox`] widened by a margin (g = mid + (1 + margin) half
//!   tanh(y)), then clamped into the box. alpha = 0 imitates the achieved goals,
//!   alpha = 1 the desired ones. Training that meets a non-finite loss stops before the
//!   step and says so ([`GoalGanError::NonFiniteLoss`]);
//! - [`GoalGanConfig`]: the networks' sizes, learning rate, batch, noise size, margin and
//!   D's hidden activation ([`HiddenActivation`]; serde, defaults = the paper's), with
//!   [`GoalGanConfig::validate`];
//! - [`omega_alpha`]: OMEGA's automatic alpha (Pitis et al. 2020) from achieved and
//!   desired goal samples, a density ratio by Gaussian kernel density estimates;
//! - checkpoints of the whole state (both networks, both optimisers, the random state,
//!   the box) through [`mamic_nn::Checkpoint`].
//!
//! Same seed, same inputs, same device: bit-identical samples and training (CPU).
//!
//! It knows nothing of robots, environments, scenes or training runs: goals are plain
//! float vectors in a box, and when to train, with which alpha, is the learner's
//! (mamic-core's) business. Of mamic's crates it depends on mamic-nn and mamic-util
//! only (besides tch, serde and thiserror), and no crate but the learner's should
//! depend on it.
pub mod config;
pub mod gan;
pub mod omega;

pub use config::{GoalBox, GoalGanConfig, GoalGanError, HiddenActivation, LEAKY_RELU_SLOPE};
pub use gan::{energy_distance, GanLosses, GoalGan};
pub use omega::omega_alpha;
