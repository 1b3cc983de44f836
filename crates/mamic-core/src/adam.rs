//! Adam on one flat parameter tensor, with its state kept where checkpoints can reach it
//! (tch's optimiser hides its moments). The update is TensorFlow's formulation, as the
//! baselines' MpiAdam: lr_t = lr sqrt(1 - b2^t) / (1 - b1^t), p -= lr_t m / (sqrt(v) + eps).
use crate::nets::{load_into, tensor_to_vec};
use tch::{Kind, Tensor};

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
