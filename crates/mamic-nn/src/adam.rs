//! Adam on one flat parameter tensor, with its state kept where checkpoints can reach it
//! (tch's optimiser hides its moments). The update is TensorFlow's formulation, as the
//! baselines' MpiAdam: lr_t = lr sqrt(1 - b2^t) / (1 - b1^t), p -= lr_t m / (sqrt(v) + eps).
use crate::checkpoint::{Array, Checkpoint, CheckpointError};
use crate::mlp::{load_into, tensor_to_vec};
use std::path::Path;
use tch::{Device, Kind, Tensor};

/// Below this a moment is set to zero (f32's smallest normal number is 1.2e-38).
const DENORMAL_FLOOR: f64 = 1e-30;
const FLUSH_EVERY: u64 = 50;

pub struct Adam {
    pub lr: f64,
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
    steps: u64,
    m: Tensor,
    v: Tensor,
}

impl Adam {
    pub fn new(params: &Tensor, lr: f64) -> Self {
        let zeros = || Tensor::zeros(params.size(), (Kind::Float, params.device()));
        Adam {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            steps: 0,
            m: zeros(),
            v: zeros(),
        }
    }

    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// One step of `params` along `grad` (both flat, the same size).
    pub fn step(&mut self, params: &mut Tensor, grad: &Tensor) {
        self.steps += 1;
        let t = self.steps as i32;
        let lr_t = self.lr * (1.0 - self.beta2.powi(t)).sqrt() / (1.0 - self.beta1.powi(t));
        // The moments of units whose gradient is exactly zero (dead ReLUs) decay into
        // the denormal range, where x86 arithmetic is many times slower; libtorch's
        // worker threads do not flush them (see nets::FlushDenormals), so do it here.
        // Every FLUSH_EVERY steps is enough: a moment just above the floor decays by
        // at most 0.9^FLUSH_EVERY before the next flush, staying far from 1.2e-38.
        let flush = self.steps % FLUSH_EVERY == 0;
        if !self.step_in_place_on_cpu(params, grad, lr_t, flush) {
            self.step_with_tensor_ops(params, grad, lr_t, flush);
        }
    }

    /// The step as one pass over the four arrays (CPU, contiguous float32): libtorch's
    /// seven element-wise operations cost 0.23 ms per step on a 140 000-parameter
    /// network. False (nothing done) for other tensors.
    fn step_in_place_on_cpu(
        &mut self,
        params: &mut Tensor,
        grad: &Tensor,
        lr_t: f64,
        flush: bool,
    ) -> bool {
        let n = params.numel();
        let usable = |t: &Tensor| {
            t.device() == Device::Cpu
                && t.kind() == Kind::Float
                && t.is_contiguous()
                && t.numel() == n
        };
        if ![&*params, grad, &self.m, &self.v].into_iter().all(usable) {
            return false;
        }
        // SAFETY: four distinct contiguous float32 CPU tensors of n elements each (the
        // moments are this optimiser's own; params and grad are the caller's, distinct
        // from them and from each other), and nothing else touches them meanwhile.
        let (p, g, m, v) = unsafe {
            (
                std::slice::from_raw_parts_mut(params.data_ptr() as *mut f32, n),
                std::slice::from_raw_parts(grad.data_ptr() as *const f32, n),
                std::slice::from_raw_parts_mut(self.m.data_ptr() as *mut f32, n),
                std::slice::from_raw_parts_mut(self.v.data_ptr() as *mut f32, n),
            )
        };
        let (b1, b2, eps, lr_t) = (
            self.beta1 as f32,
            self.beta2 as f32,
            self.eps as f32,
            lr_t as f32,
        );
        let floor = DENORMAL_FLOOR as f32;
        for i in 0..n {
            let mut mi = m[i] + (1.0 - b1) * (g[i] - m[i]);
            let mut vi = v[i] + (1.0 - b2) * (g[i] * g[i] - v[i]);
            if flush {
                if mi.abs() < floor {
                    mi = 0.0;
                }
                if vi < floor {
                    vi = 0.0;
                }
            }
            m[i] = mi;
            v[i] = vi;
            p[i] -= lr_t * mi / (vi.sqrt() + eps);
        }
        true
    }

    /// The same step in libtorch operations (any device).
    fn step_with_tensor_ops(&mut self, params: &mut Tensor, grad: &Tensor, lr_t: f64, flush: bool) {
        tch::no_grad(|| {
            // m <- b1 m + (1 - b1) g and v <- b2 v + (1 - b2) g^2, as lerps (one pass each).
            let _ = self.m.lerp_(grad, 1.0 - self.beta1);
            let _ = self.v.lerp_(&grad.square(), 1.0 - self.beta2);
            if flush {
                for moment in [&mut self.m, &mut self.v] {
                    let tiny = moment.abs().lt(DENORMAL_FLOOR);
                    let _ = moment.masked_fill_(&tiny, 0.0);
                }
            }
            let mut denominator = self.v.sqrt();
            let _ = denominator.g_add_scalar_(self.eps);
            let _ = params.addcdiv_(&(&self.m * -lr_t), &denominator);
        });
    }

    /// (steps, first moments, second moments) for checkpoints.
    pub fn state(&self) -> (u64, Vec<f32>, Vec<f32>) {
        (self.steps, tensor_to_vec(&self.m), tensor_to_vec(&self.v))
    }

    /// Restores `state()`; false if the sizes differ.
    pub fn restore(&mut self, steps: u64, m: &[f32], v: &[f32]) -> bool {
        self.steps = steps;
        load_into(&mut self.m, m) && load_into(&mut self.v, v)
    }

    /// Saves the moments as `{prefix}.m` and `{prefix}.v` (flat, in the parameters'
    /// order) and the step count as the metadata `{prefix}`.
    pub fn save_into(&self, checkpoint: &mut Checkpoint, prefix: &str) {
        let (steps, m, v) = self.state();
        checkpoint.put_flat(&format!("{prefix}.m"), Array::F32(m));
        checkpoint.put_flat(&format!("{prefix}.v"), Array::F32(v));
        checkpoint.put_meta(prefix, serde_json::json!({ "steps": steps, "lr": self.lr }));
    }

    /// Loads what `save_into` saved (the learning rate stays this optimiser's).
    pub fn load_from(
        &mut self,
        checkpoint: &Checkpoint,
        prefix: &str,
        path: &Path,
    ) -> Result<(), CheckpointError> {
        #[derive(serde::Deserialize)]
        struct Meta {
            steps: u64,
        }
        let meta: Meta = checkpoint.meta(path, prefix)?;
        let size = [self.m.numel()];
        for part in ["m", "v"] {
            let name = format!("{prefix}.{part}");
            checkpoint.check_shape(path, &name, &size, "the config's network")?;
        }
        let m = checkpoint.f32(path, &format!("{prefix}.m"))?;
        let v = checkpoint.f32(path, &format!("{prefix}.v"))?;
        assert!(self.restore(meta.steps, m, v), "the sizes were checked");
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The one-pass CPU step and the libtorch-operations step agree (to float32
    /// rounding), flushes included, over many steps.
    #[test]
    fn the_cpu_pass_equals_the_tensor_operations() {
        let n = 1000i64;
        let start = Tensor::randn([n], (Kind::Float, Device::Cpu));
        let (mut p_fast, mut p_ref) = (start.copy(), start.copy());
        let (mut fast, mut reference) = (Adam::new(&start, 1e-3), Adam::new(&start, 1e-3));
        // Moments just above the floor: where the gradient is zero (odd units, as a dead
        // ReLU's) they decay below it before the flush at step FLUSH_EVERY.
        // (v decays by 0.999 a step: 1.01e-30 is below the 1e-30 floor after 50 steps.)
        let (tiny_m, tiny_v) = (vec![2e-30f32; n as usize], vec![1.01e-30f32; n as usize]);
        assert!(fast.restore(0, &tiny_m, &tiny_v) && reference.restore(0, &tiny_m, &tiny_v));
        let even_units = (Tensor::arange(n, (Kind::Float, Device::Cpu)).fmod(2) - 1.0).abs();
        for _ in 0..120 {
            let grad = Tensor::randn([n], (Kind::Float, Device::Cpu)) * &even_units;
            fast.steps += 1;
            reference.steps += 1;
            let t = fast.steps as i32;
            let lr_t = 1e-3 * (1.0 - 0.999f64.powi(t)).sqrt() / (1.0 - 0.9f64.powi(t));
            let flush = fast.steps % FLUSH_EVERY == 0;
            assert!(fast.step_in_place_on_cpu(&mut p_fast, &grad, lr_t, flush));
            reference.step_with_tensor_ops(&mut p_ref, &grad, lr_t, flush);
        }
        let diff = f64::try_from((&p_fast - &p_ref).abs().max()).unwrap();
        assert!(diff < 1e-5, "parameters differ by {diff}");
        let moments = |a: &Adam| (tensor_to_vec(&a.m), tensor_to_vec(&a.v));
        let ((m1, v1), (m2, v2)) = (moments(&fast), moments(&reference));
        for (a, b) in m1.iter().zip(&m2).chain(v1.iter().zip(&v2)) {
            assert!(
                (a - b).abs() <= 1e-4 * b.abs().max(1e-3),
                "moment {a} against {b}"
            );
        }
        for (i, moments) in [&m1, &v1, &m2, &v2].iter().enumerate() {
            assert!(
                moments.iter().skip(1).step_by(2).all(|&x| x == 0.0),
                "moment set {i}: odd units not flushed"
            );
            assert!(
                moments.iter().step_by(2).all(|&x| x != 0.0),
                "moment set {i}: an even unit flushed"
            );
        }
    }
}
