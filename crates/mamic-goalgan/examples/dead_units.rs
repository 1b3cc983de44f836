//! Do D's ReLU units die over a long run, and does a leaky ReLU keep them? A
//! measurement for `GoalGanConfig::discriminator_activation`, printed, not asserted:
//!
//!     cargo run --release -p mamic-goalgan --example dead_units [EPOCHS]
//!
//! The pools of `face_pool` (box [-1, 1]^3; achieved goals around the floor's centre,
//! 80 % on the floor; desired goals uniform in [-0.8, 0.8]^3) and the curriculum's
//! rhythm on receptor: 4 000 iterations an epoch (2 000 DDPG updates, 200 GAN iterations
//! after every 100), alpha 0 for the first 30 epochs, then up by 0.1 every 3 epochs to
//! 1 (default 75 epochs). Per activation (GAN seed 1), every 5 epochs: the mean number of
//! D's units on per generated goal and per desired goal in each hidden layer (of 256),
//! and the energy distance of 1 000 generated goals to 1 000 fresh goals of the current
//! target (the (1 - alpha, alpha) mixture).
mod pools;

use mamic_goalgan::{energy_distance, GoalBox, GoalGan, GoalGanConfig, HiddenActivation};
use mamic_util::rng::Rng;
use pools::{achieved, desired, DIM, ROUND};
use tch::Device;

const EPOCH: usize = 4000;

/// alpha in epoch `epoch` (from 1): 0 to epoch 30, then 0.1 more every 3 epochs.
fn alpha_at(epoch: usize) -> f64 {
    (epoch.saturating_sub(31) / 3 + usize::from(epoch > 30)).min(10) as f64 / 10.0
}

fn main() {
    let epochs: usize = match std::env::args().nth(1) {
        None => 75,
        Some(text) => text.parse().unwrap_or_else(|_| {
            eprintln!("EPOCHS must be a whole number, not {text:?}");
            std::process::exit(2)
        }),
    };
    tch::set_num_threads(1);
    for activation in [HiddenActivation::Relu, HiddenActivation::LeakyRelu] {
        for seed in [1u64] {
            let mut data = Rng::new(2024);
            let (pool_a, pool_d) = (achieved(&mut data, 2000), desired(&mut data, 2000));
            let (ref_a, ref_d) = (achieved(&mut data, 1000), desired(&mut data, 1000));
            let bounds = GoalBox::new(vec![-1.0; DIM], vec![1.0; DIM]).expect("a box");
            let config = GoalGanConfig {
                discriminator_activation: activation,
                ..GoalGanConfig::default()
            };
            let mut gan = GoalGan::new(&config, bounds, seed, Device::Cpu).expect("valid");
            // As the curriculum computes it where the `gemm` crate is the faster library.
            gan.use_gemm_crate(mamic_nn::cpu_gemm::gemm_crate_runs_here());
            for epoch in 1..=epochs {
                let alpha = alpha_at(epoch);
                for _ in 0..EPOCH / ROUND {
                    gan.train(&pool_a, &pool_d, alpha, ROUND)
                        .expect("finite pools train");
                }
                if epoch % 5 != 0 {
                    continue;
                }
                let generated = gan.sample(1000);
                let share_desired = (alpha * 1000.0).round() as usize;
                let target: Vec<f32> = ref_a[..(1000 - share_desired) * DIM]
                    .iter()
                    .chain(&ref_d[..share_desired * DIM])
                    .copied()
                    .collect();
                let on = gan.discriminator_units_on(&generated);
                let on_desired = gan.discriminator_units_on(&ref_d);
                println!(
                    "{:<10} seed {seed} epoch {epoch:>3} alpha {alpha:.1}: D units on per \
                     generated goal {:>5.1} / {:>5.1}, per desired goal {:>5.1} / {:>5.1}; \
                     energy distance to the target {:.4}",
                    activation.name(),
                    on[0],
                    on[1],
                    on_desired[0],
                    on_desired[1],
                    energy_distance(&generated, &target, DIM)
                );
            }
        }
    }
}
