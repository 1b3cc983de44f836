//! Adam on one flat parameter tensor, with its state kept where checkpoints can reach it
//! (tch's optimiser hides its moments). The update is TensorFlow's formulation, as the
//! baselines' MpiAdam: lr_t = lr sqrt(1 - b2^t) / (1 - b1^t), p -= lr_t m / (sqrt(v) + eps).
use crate::nets::{load_into, tensor_to_vec};
use tch::{Kind, Tensor};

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
        Adam { lr, beta1: 0.9, beta2: 0.999, eps: 1e-8, steps: 0, m: zeros(), v: zeros() }
    }

    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// One step of `params` along `grad` (both flat, the same size).
    pub fn step(&mut self, params: &mut Tensor, grad: &Tensor) {
        self.steps += 1;
        let t = self.steps as i32;
        let lr_t = self.lr * (1.0 - self.beta2.powi(t)).sqrt() / (1.0 - self.beta1.powi(t));
        tch::no_grad(|| {
            // m <- b1 m + (1 - b1) g and v <- b2 v + (1 - b2) g^2, as lerps (one pass each).
            let _ = self.m.lerp_(grad, 1.0 - self.beta1);
            let _ = self.v.lerp_(&grad.square(), 1.0 - self.beta2);
            // The moments of units whose gradient is exactly zero (dead ReLUs) decay into
            // the denormal range, where x86 arithmetic is many times slower; libtorch's
            // worker threads do not flush them (see nets::FlushDenormals), so do it here.
            // Every FLUSH_EVERY steps is enough: a moment just above the floor decays by
            // at most 0.9^FLUSH_EVERY before the next flush, staying far from 1.2e-38.
            if self.steps % FLUSH_EVERY == 0 {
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
}
