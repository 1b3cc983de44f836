//! mamic-nn: the small networks mamic's learners are made of, on tch (libtorch).
//!
//! - [`Mlp`]: a ReLU MLP with all parameters in one flat tensor and its backward pass
//!   written out (no autograd), Xavier-initialised from a seeded [`mamic_util::Rng`];
//! - [`Adam`]: Adam (TensorFlow's formulation) over one flat parameter tensor, with its
//!   moments where a checkpoint can reach them;
//! - [`checkpoint`]: named tensors and per-component metadata in safetensors files,
//!   with a SHA-256 integrity entry;
//! - [`cpu_gemm`]: float32 products by the `gemm` crate where it beats libtorch's BLAS,
//!   and the choice between the two ([`CpuMatmul`]);
//! - [`reference`]: the MLP in autograd operations, for the tests of hand-written
//!   gradients.
//!
//! The DDPG learner (mamic-core), the goal GAN and the sub-goal regressor all build on
//! it. It knows nothing of robots, environments or training runs: it depends on tch and
//! mamic-util only.
pub mod adam;
pub mod checkpoint;
pub mod cpu_gemm;
pub mod mlp;
pub mod reference;

pub use adam::Adam;
pub use checkpoint::{Array, Checkpoint, CheckpointError};
pub use cpu_gemm::CpuMatmul;
pub use mlp::{keep_freed_memory_for_reuse, load_into, tensor_to_vec, FlushDenormals, Mlp, Tape};
