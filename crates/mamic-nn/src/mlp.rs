//! The actor and critic MLPs, with all parameters of a network in one flat tensor, and
//! their gradients computed by hand instead of by autograd.
//!
//! One flat tensor per network makes the optimiser step, the Polyak update and a
//! checkpoint a handful of tensor operations instead of one per layer; each layer's
//! weight and bias are views of it. The backward pass is written out (a ReLU MLP's is
//! three GEMMs and a mask per layer): autograd's graph building and bookkeeping cost as
//! much as a third of a DDPG update at these sizes, and by hand a pass computes only
//! what is asked for, e.g. the critic's input gradient without its weight gradients
//! for the actor's step. Weights are Xavier-uniform (as the baselines'
//! `tf.contrib.layers.xavier_initializer`), biases zero, drawn from our own random number generator so
//! that a seed means the same network whatever libtorch's random numbers do.
use crate::checkpoint::{Array, Checkpoint, CheckpointError};
use crate::cpu_gemm;
use mamic_util::rng::Rng;
use std::path::Path;
use tch::{Device, Kind, Tensor};

pub struct Mlp {
    /// All parameters.
    params: Tensor,
    /// Per layer: weight [out, in] and bias [out], views of `params`.
    views: Vec<(Tensor, Tensor)>,
    /// Per layer: offsets of the weight and of the bias in `params`.
    offsets: Vec<(i64, i64)>,
    /// (inputs, outputs) of each layer.
    layers: Vec<(i64, i64)>,
    /// The kind the layers compute in (Float, or BFloat16 with float32 parameters).
    compute: Kind,
    /// Float32 products by the `gemm` crate instead of libtorch (`cpu_gemm`).
    gemm_crate: bool,
    /// The hidden layers' activation, max(v, slope v): 0 is ReLU (the default).
    negative_slope: f32,
}

/// What a forward pass keeps for the backward pass: each layer's input and the weights
/// it was multiplied with (in the compute kind).
pub struct Tape {
    inputs: Vec<Tensor>,
    weights: Vec<Tensor>,
}

impl Mlp {
    /// A ReLU MLP with layer sizes `sizes` (input, hidden..., output); the output is linear.
    pub fn new(sizes: &[usize], rng: &mut Rng, device: Device) -> Self {
        let layers: Vec<(i64, i64)> = sizes
            .windows(2)
            .map(|w| (w[0] as i64, w[1] as i64))
            .collect();
        let mut values: Vec<f32> = Vec::new();
        for &(n_in, n_out) in &layers {
            let bound = (6.0 / (n_in + n_out) as f64).sqrt();
            values.extend((0..n_in * n_out).map(|_| rng.uniform(-bound, bound) as f32));
            values.extend(std::iter::repeat_n(0.0f32, n_out as usize));
        }
        let params = Tensor::from_slice(&values).to_device(device);
        let mut views = Vec::with_capacity(layers.len());
        let mut offsets = Vec::with_capacity(layers.len());
        let mut offset = 0i64;
        for &(n_in, n_out) in &layers {
            let w = params.narrow(0, offset, n_in * n_out).view([n_out, n_in]);
            let b = params.narrow(0, offset + n_in * n_out, n_out);
            offsets.push((offset, offset + n_in * n_out));
            offset += n_in * n_out + n_out;
            views.push((w, b));
        }
        Mlp {
            params,
            views,
            offsets,
            layers,
            compute: Kind::Float,
            gemm_crate: false,
            negative_slope: 0.0,
        }
    }

    /// Makes the hidden layers leaky ReLUs, max(v, `slope` v) with 0 <= slope < 1 (0:
    /// ReLU). A ReLU unit whose input is negative for every row of the data gets no
    /// gradient and stays off for good; a leaky one keeps a gradient of `slope` there.
    pub fn with_negative_slope(mut self, slope: f32) -> Self {
        assert!(
            (0.0..1.0).contains(&slope),
            "a leaky ReLU's negative slope lies in [0, 1), not {slope}"
        );
        self.negative_slope = slope;
        self
    }

    /// Computes the layers in bfloat16 (the parameters, their gradients and the output
    /// stay float32).
    pub fn with_bf16_matmuls(mut self, bf16: bool) -> Self {
        self.compute = if bf16 { Kind::BFloat16 } else { Kind::Float };
        self
    }

    /// Computes the float32 products with the `gemm` crate (CPU tensors only; which
    /// library to use is `cpu_gemm::use_gemm_crate`'s choice). bfloat16 products stay
    /// libtorch's.
    pub fn use_gemm_crate(&mut self, on: bool) {
        self.gemm_crate = on;
    }

    /// Whether this network's products run on the `gemm` crate.
    pub fn uses_gemm_crate(&self) -> bool {
        self.gemm_crate && self.compute == Kind::Float
    }

    /// The flat parameter vector.
    pub fn params(&self) -> &Tensor {
        &self.params
    }

    /// A zero tensor the size of the flat parameters, for gradients.
    pub fn zero_grad(&self) -> Tensor {
        self.params.zeros_like()
    }

    pub fn parameter_count(&self) -> i64 {
        self.layers.iter().map(|(i, o)| i * o + o).sum()
    }

    pub fn layer_sizes(&self) -> &[(i64, i64)] {
        &self.layers
    }

    fn in_compute_kind(&self, t: &Tensor) -> Tensor {
        if self.compute == Kind::Float {
            t.shallow_clone()
        } else {
            t.to_kind(self.compute)
        }
    }

    pub fn forward(&self, x: &Tensor) -> Tensor {
        tch::no_grad(|| self.forward_taped(x).0)
    }

    /// The forward pass, and what its backward pass needs.
    pub fn forward_taped(&self, x: &Tensor) -> (Tensor, Tape) {
        let mut tape = Tape {
            inputs: Vec::with_capacity(self.views.len()),
            weights: Vec::with_capacity(self.views.len()),
        };
        let mut h = self.in_compute_kind(x);
        let last = self.views.len() - 1;
        for (i, (w, b)) in self.views.iter().enumerate() {
            let w = self.in_compute_kind(w);
            let hidden = i < last;
            let next = if self.uses_gemm_crate() {
                cpu_gemm::linear(&h, &w, b, hidden.then_some(self.negative_slope))
            } else {
                let mut next = self.in_compute_kind(b).addmm(&h, &w.tr());
                if hidden && self.negative_slope == 0.0 {
                    let _ = next.relu_();
                } else if hidden {
                    next = next.maximum(&(&next * self.negative_slope as f64));
                }
                next
            };
            tape.inputs.push(h);
            tape.weights.push(w);
            h = next;
        }
        (h.to_kind(Kind::Float), tape)
    }

    /// Each hidden layer's output for inputs `x` (after its activation), first layer
    /// first: where a unit's output is above 0 its input was, so it is on.
    pub fn hidden_outputs(&self, x: &Tensor) -> Vec<Tensor> {
        let (_, tape) = tch::no_grad(|| self.forward_taped(x));
        tape.inputs.into_iter().skip(1).collect()
    }

    /// Back-propagates `grad_out` (dL/d output, [rows, outputs]) through the pass that
    /// recorded `tape`. Writes dL/d parameters into `weight_grad` (flat, the parameters'
    /// size) if given; returns dL/d input if `input_grad`.
    pub fn backward(
        &self,
        tape: &Tape,
        grad_out: &Tensor,
        mut weight_grad: Option<&mut Tensor>,
        input_grad: bool,
    ) -> Option<Tensor> {
        let mut g = self.in_compute_kind(grad_out);
        for layer in (0..self.views.len()).rev() {
            let input = &tape.inputs[layer];
            if let Some(flat) = weight_grad.as_deref_mut() {
                let (n_in, n_out) = self.layers[layer];
                let (w_at, b_at) = self.offsets[layer];
                let (mut w_grad, mut b_grad) = (
                    flat.narrow(0, w_at, n_in * n_out).view([n_out, n_in]),
                    flat.narrow(0, b_at, n_out),
                );
                if self.compute == Kind::Float {
                    // Straight into the flat gradient: no temporary, no copy.
                    if self.uses_gemm_crate() {
                        cpu_gemm::matmul_into(&mut w_grad, &g.tr(), input, false);
                    } else {
                        let _ = g.tr().mm_out(&w_grad, input);
                    }
                    let _ = g.sum_intlist_out(&b_grad, &[0i64][..], false, Kind::Float);
                } else {
                    let _ = w_grad.copy_(&g.tr().mm(input));
                    let _ = b_grad.copy_(&g.sum_dim_intlist(&[0i64][..], false, self.compute));
                }
            }
            if layer == 0 && !input_grad {
                return None;
            }
            let through = if self.uses_gemm_crate() {
                cpu_gemm::matmul(&g, &tape.weights[layer])
            } else {
                g.mm(&tape.weights[layer])
            };
            // The layer's input is the previous layer's activation output: a ReLU passes no
            // gradient where it is 0, a leaky one `slope` of it where it is negative.
            g = if layer == 0 {
                through
            } else if self.negative_slope == 0.0 {
                input.threshold_backward(&through, 0.0)
            } else {
                input.leaky_relu_backward(&through, self.negative_slope as f64, true)
            };
        }
        Some(g.to_kind(Kind::Float))
    }

    /// Copies another network's parameters (same shape) into this one.
    pub fn copy_from(&mut self, other: &Mlp) {
        tch::no_grad(|| self.params.copy_(&other.params));
    }

    /// target <- polyak * target + (1 - polyak) * main.
    pub fn polyak_towards(&mut self, main: &Mlp, polyak: f64) {
        tch::no_grad(|| {
            let _ = self.params.g_mul_scalar_(polyak);
            let _ = self.params.g_add_(&(&main.params * (1.0 - polyak)));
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

    /// Saves the network as `{prefix}.{i}.weight` [out, in] and `{prefix}.{i}.bias`
    /// [out] per layer i (the layout any reader expects).
    pub fn save_into(&self, checkpoint: &mut Checkpoint, prefix: &str) {
        let values = self.to_vec();
        let mut offset = 0;
        for (i, &(n_in, n_out)) in self.layers.iter().enumerate() {
            let (n_in, n_out) = (n_in as usize, n_out as usize);
            let weight = values[offset..offset + n_in * n_out].to_vec();
            offset += n_in * n_out;
            let bias = values[offset..offset + n_out].to_vec();
            offset += n_out;
            checkpoint.put(
                &format!("{prefix}.{i}.weight"),
                &[n_out, n_in],
                Array::F32(weight),
            );
            checkpoint.put(&format!("{prefix}.{i}.bias"), &[n_out], Array::F32(bias));
        }
    }

    /// Loads what `save_into` saved; the layers' shapes must be this network's.
    pub fn load_from(
        &mut self,
        checkpoint: &Checkpoint,
        prefix: &str,
        path: &Path,
    ) -> Result<(), CheckpointError> {
        let mut values = Vec::with_capacity(self.parameter_count() as usize);
        for (i, &(n_in, n_out)) in self.layers.iter().enumerate() {
            for (part, shape) in [
                ("weight", vec![n_out as usize, n_in as usize]),
                ("bias", vec![n_out as usize]),
            ] {
                let name = format!("{prefix}.{i}.{part}");
                checkpoint.check_shape(path, &name, &shape, "the config's network")?;
                values.extend_from_slice(checkpoint.f32(path, &name)?);
            }
        }
        assert!(self.load(&values), "the shapes were checked");
        Ok(())
    }
}

/// A 1-D f32 tensor's values.
pub fn tensor_to_vec(t: &Tensor) -> Vec<f32> {
    let t = t
        .detach()
        .to_device(Device::Cpu)
        .to_kind(Kind::Float)
        .contiguous();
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

/// Makes glibc's malloc keep freed memory for reuse instead of handing it back to the
/// kernel, once per process. Every pass of an update allocates fresh activation and
/// gradient tensors of 256 KB; by default glibc serves some of those with mmap and
/// trims the heap after frees, so each update page-faulted its memory in anew (about
/// 1 600 minor faults per update; measured 8 % of a one-thread update). With a 32 MiB
/// mmap threshold and a large trim threshold they come back from the heap warm.
pub fn keep_freed_memory_for_reuse() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        static ONCE: std::sync::Once = std::sync::Once::new();
        ONCE.call_once(|| {
            // glibc's malloc.h: M_TRIM_THRESHOLD -1, M_TOP_PAD -2, M_MMAP_THRESHOLD -3.
            unsafe extern "C" {
                fn mallopt(param: std::ffi::c_int, value: std::ffi::c_int) -> std::ffi::c_int;
            }
            // SAFETY: mallopt only changes allocator settings; it is thread-safe in glibc.
            unsafe {
                mallopt(-3, 32 << 20);
                mallopt(-1, 1 << 30);
                mallopt(-2, 64 << 20);
            }
        });
    }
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
