//! The goal pools of the examples: 3-D goals in the box [-1, 1]^3 whose achieved goals
//! lie mostly on a face, as blocks resting on the floor of pick-and-place's goal box do.
use mamic_util::rng::Rng;

pub const DIM: usize = 3;
/// GAN iterations per training call, as the curriculum runs them.
pub const ROUND: usize = 200;

/// Achieved goals: x, y ~ N(0, 0.2^2), z on the floor (-1) for 80 % of them and uniform
/// in [-1, -0.6] for the rest.
pub fn achieved(rng: &mut Rng, n: usize) -> Vec<f32> {
    let mut goals = Vec::with_capacity(n * DIM);
    for _ in 0..n {
        goals.push((0.2 * rng.normal()).clamp(-1.0, 1.0) as f32);
        goals.push((0.2 * rng.normal()).clamp(-1.0, 1.0) as f32);
        let lifted = rng.unit() >= 0.8;
        goals.push(if lifted {
            rng.uniform(-1.0, -0.6) as f32
        } else {
            -1.0
        });
    }
    goals
}

/// Desired goals: uniform in [-0.8, 0.8]^3.
pub fn desired(rng: &mut Rng, n: usize) -> Vec<f32> {
    (0..n * DIM)
        .map(|_| rng.uniform(-0.8, 0.8) as f32)
        .collect()
}
