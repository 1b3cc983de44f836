//! The actor and critic MLPs, with all parameters of a network in one flat tensor.
//!
//! One flat tensor per network makes the optimiser step, the Polyak update and a
//! checkpoint a handful of tensor operations instead of one per layer. Autograd sees
//! each layer's weight and bias as its own leaf, a detached view sharing the flat
//! storage: had the forward pass sliced the flat tensor itself, every backward pass
//! would build and sum one network-sized gradient per slice (measured: 30 % slower). Weights are Xavier-uniform (as the baselines'
//! `tf.contrib.layers.xavier_initializer`), biases zero, drawn from our own generator so
//! that a seed means the same network whatever libtorch's generator does.
use mamic_sim::rng::Rng;
use tch::{Device, Kind, Tensor};

pub struct Mlp {
    /// All parameters (no autograd history of its own).
    params: Tensor,
    /// Per layer: weight [out, in] and bias [out], views of `params`, autograd leaves.
    leaves: Vec<(Tensor, Tensor)>,
    /// (inputs, outputs) of each layer.
    layers: Vec<(i64, i64)>,
    /// The kind the layers compute in (Float, or BFloat16 with float32 parameters).
    compute: Kind,
}

impl Mlp {
    /// A ReLU MLP with layer sizes `sizes` (input, hidden..., output); the output is linear.
    pub fn new(sizes: &[usize], rng: &mut Rng, device: Device) -> Self {
        let layers: Vec<(i64, i64)> = sizes.windows(2).map(|w| (w[0] as i64, w[1] as i64)).collect();
        let mut values: Vec<f32> = Vec::new();
        for &(n_in, n_out) in &layers {
            let bound = (6.0 / (n_in + n_out) as f64).sqrt();
            values.extend((0..n_in * n_out).map(|_| rng.uniform(-bound, bound) as f32));
            values.extend(std::iter::repeat_n(0.0f32, n_out as usize));
        }
        let params = Tensor::from_slice(&values).to_device(device);
        let mut leaves = Vec::with_capacity(layers.len());
        let mut offset = 0i64;
        for &(n_in, n_out) in &layers {
            let w = params.narrow(0, offset, n_in * n_out).view([n_out, n_in]).detach().set_requires_grad(true);
            offset += n_in * n_out;
            let b = params.narrow(0, offset, n_out).detach().set_requires_grad(true);
            offset += n_out;
            leaves.push((w, b));
        }
        Mlp { params, leaves, layers, compute: Kind::Float }
    }

    /// Computes the layers in bfloat16 (the parameters, their gradients and the output
    /// stay float32).
    pub fn with_bf16_matmuls(mut self, bf16: bool) -> Self {
        self.compute = if bf16 { Kind::BFloat16 } else { Kind::Float };
        self
    }

    /// The flat parameter vector.
    pub fn params(&self) -> &Tensor {
        &self.params
    }

    /// The gradient accumulated in the layers' leaves, as one flat tensor (zeros where
    /// no gradient arrived); the leaves' gradients are then reset to zero.
    pub fn take_flat_grad(&mut self) -> Tensor {
        let parts: Vec<Tensor> = self
            .leaves
            .iter()
            .flat_map(|(w, b)| [w, b])
            .map(|t| {
                let g = t.grad();
                if g.defined() {
                    g.view([-1])
                } else {
                    Tensor::zeros([t.numel() as i64], (Kind::Float, t.device()))
                }
            })
            .collect();
        let flat = Tensor::cat(&parts, 0);
        for (w, b) in &mut self.leaves {
            w.zero_grad();
            b.zero_grad();
        }
        flat
    }

    pub fn parameter_count(&self) -> i64 {
        self.layers.iter().map(|(i, o)| i * o + o).sum()
    }

    pub fn layer_sizes(&self) -> &[(i64, i64)] {
        &self.layers
    }

    pub fn forward(&self, x: &Tensor) -> Tensor {
        let low = self.compute != Kind::Float;
        let mut h = if low { x.to_kind(self.compute) } else { x.shallow_clone() };
        let last = self.leaves.len() - 1;
        for (i, (w, b)) in self.leaves.iter().enumerate() {
            h = if low { h.linear(&w.to_kind(self.compute), Some(&b.to_kind(self.compute))) } else { h.linear(w, Some(b)) };
            if i < last {
                h = h.relu();
            }
        }
        if low {
            h.to_kind(Kind::Float)
        } else {
            h
        }
    }

    /// Copies another network's parameters (same shape) into this one.
    pub fn copy_from(&mut self, other: &Mlp) {
        tch::no_grad(|| self.params.copy_(&other.params));
    }

    /// target <- polyak * target + (1 - polyak) * main.
    pub fn polyak_towards(&mut self, main: &Mlp, polyak: f64) {
        tch::no_grad(|| {
            let _ = self.params.g_mul_scalar_(polyak);
            let _ = self.params.g_add_(&(main.params.detach() * (1.0 - polyak)));
        });
    }

    /// The parameters as plain numbers (for checkpoints).
    pub fn to_vec(&self) -> Vec<f32> {
        tensor_to_vec(&self.params)
    }

    /// Overwrites the parameters from plain numbers; false if the length differs.
    pub fn load(&mut self, values: &[f32]) -> bool {
        load_into(&mut self.params, values)
    }

    /// Stops (or restarts) gradients into these parameters.
    pub fn set_trainable(&mut self, trainable: bool) {
        for (w, b) in &self.leaves {
            let _ = w.set_requires_grad(trainable);
            let _ = b.set_requires_grad(trainable);
        }
    }
}

/// A 1-D f32 tensor's values.
pub fn tensor_to_vec(t: &Tensor) -> Vec<f32> {
    let t = t.detach().to_device(Device::Cpu).to_kind(Kind::Float).contiguous();
    Vec::<f32>::try_from(&t.flatten(0, -1)).expect("a float tensor converts")
}

/// Copies values into a tensor of the same number of elements; false if it differs.
pub fn load_into(t: &mut Tensor, values: &[f32]) -> bool {
    if t.numel() != values.len() {
        return false;
    }
    let src = Tensor::from_slice(values).to_device(t.device()).view_as(t);
    tch::no_grad(|| t.copy_(&src));
    true
}

/// Flushes denormal floats to zero on this thread while it lives (x86: MXCSR FTZ + DAZ),
/// restoring the previous mode on drop. Adam's moments of dead ReLU units decay into the
/// denormal range, where x86 arithmetic is many times slower (measured: an Adam step 3x
/// slower). Scoped to the learner's work, so that physics on this thread is unaffected.
pub struct FlushDenormals {
    #[cfg(target_arch = "x86_64")]
    saved: u32,
}

impl FlushDenormals {
    #[allow(deprecated)] // _mm_getcsr/_mm_setcsr: the direct way to set FTZ/DAZ.
    pub fn new() -> Self {
        #[cfg(target_arch = "x86_64")]
        unsafe {
            use std::arch::x86_64::{_mm_getcsr, _mm_setcsr};
            let saved = _mm_getcsr();
            _mm_setcsr(saved | 0x8040);
            FlushDenormals { saved }
        }
        #[cfg(not(target_arch = "x86_64"))]
        FlushDenormals {}
    }
}

impl Default for FlushDenormals {
    fn default() -> Self {
        Self::new()
    }
}

impl Drop for FlushDenormals {
    #[allow(deprecated)]
    fn drop(&mut self) {
        #[cfg(target_arch = "x86_64")]
        unsafe {
            std::arch::x86_64::_mm_setcsr(self.saved);
        }
    }
}
