//! Does G follow alpha when most achieved goals lie on a face of the box, as blocks
//! resting on the floor of pick-and-place's goal box do? A measurement for the margin
//! (`GoalGanConfig::margin`), printed, not asserted:
//!
//!     cargo run --release -p mamic-goalgan --example face_pool [ITERATIONS_AT_ALPHA_0]
//!
//! Box [-1, 1]^3. Achieved goals: x, y ~ N(0, 0.2^2), z on the floor (-1) for 80 % of
//! them and uniform in [-1, -0.6] for the rest; desired goals uniform in [-0.8, 0.8]^3.
//! Per margin and GAN seed: train at alpha 0 (default 20 000 iterations, in rounds of
//! 200 as the curriculum does), then 2 000 at alpha 0.5 and 2 000 at alpha 1, and print
//! the energy distance of 1 000 generated goals to 1 000 fresh goals of each target
//! (the achieved goals, the equal mixture, the desired goals) and the share of
//! generated goals within 1e-3 of the floor.
mod pools;

use mamic_goalgan::{energy_distance, GoalBox, GoalGan, GoalGanConfig};
use mamic_util::rng::Rng;
use pools::{achieved, desired, DIM, ROUND};
use tch::Device;

fn train(gan: &mut GoalGan, achieved: &[f32], desired: &[f32], alpha: f64, iterations: usize) {
    for _ in 0..iterations / ROUND {
        gan.train(achieved, desired, alpha, ROUND)
            .expect("finite pools train");
    }
}

fn main() {
    let at_zero: usize = match std::env::args().nth(1) {
        None => 20_000,
        Some(text) => text.parse().unwrap_or_else(|_| {
            eprintln!("ITERATIONS_AT_ALPHA_0 must be a whole number, not {text:?}");
            std::process::exit(2)
        }),
    };
    tch::set_num_threads(1);
    for margin in [0.0, 0.25] {
        for seed in [1u64, 2] {
            let mut data = Rng::new(2024);
            let (pool_a, pool_d) = (achieved(&mut data, 2000), desired(&mut data, 2000));
            let (ref_a, ref_d) = (achieved(&mut data, 1000), desired(&mut data, 1000));
            let mixture: Vec<f32> = ref_a[..1500]
                .iter()
                .chain(&ref_d[..1500])
                .copied()
                .collect();
            let bounds = GoalBox::new(vec![-1.0; DIM], vec![1.0; DIM]).expect("a box");
            let config = GoalGanConfig {
                margin,
                ..GoalGanConfig::default()
            };
            let mut gan = GoalGan::new(&config, bounds, seed, Device::Cpu).expect("valid");
            train(&mut gan, &pool_a, &pool_d, 0.0, at_zero);
            let generated = gan.sample(1000);
            let on_floor = generated
                .chunks_exact(DIM)
                .filter(|g| g[2] < -0.999)
                .count();
            let to_achieved = energy_distance(&generated, &ref_a, DIM);
            train(&mut gan, &pool_a, &pool_d, 0.5, 2000);
            let to_mixture = energy_distance(&gan.sample(1000), &mixture, DIM);
            train(&mut gan, &pool_a, &pool_d, 1.0, 2000);
            let to_desired = energy_distance(&gan.sample(1000), &ref_d, DIM);
            println!(
                "margin {margin} seed {seed}: after {at_zero} at alpha 0, energy distance to \
                 the achieved goals {to_achieved:.4}, {:.2} on the floor (of the target 0.80); \
                 then at alpha 0.5 to the mixture {to_mixture:.4}; at alpha 1 to the \
                 desired goals {to_desired:.4}",
                on_floor as f64 / 1000.0
            );
        }
    }
}
