//! The learner learns: DDPG + HER solves the point mass in seconds; plain DDPG does not.
mod common;
use common::*;
use mamic_core::{Algo, Trainer};

fn final_success(algo: Algo, seed: u64) -> Vec<f64> {
    let mut config = point_mass_config(algo, seed);
    // 16 small epochs: at 10, HER's last epoch was 0.7-0.95 over seeds 1-5 (20 test
    // episodes each, so a float rounding change moved seed 1 from 0.8 to 0.75); at 16
    // it is 0.9-1.0 for all of them, and plain DDPG 0.0-0.05 throughout.
    config.schedule.epochs = 16;
    let mut trainer = Trainer::new(config, point_mass_envs(2)).unwrap();
    while !trainer.is_finished() {
        trainer.train_epoch(&mut |_| {}).unwrap();
    }
    trainer
        .progress()
        .metrics
        .iter()
        .map(|r| r.test_success)
        .collect()
}

#[test]
fn her_solves_the_point_mass_and_plain_ddpg_does_not() {
    let her = final_success(Algo::Her, 1);
    let ddpg = final_success(Algo::Ddpg, 1);
    eprintln!("test success per epoch: HER {her:?}, DDPG {ddpg:?}");
    assert!(
        *her.last().unwrap() >= 0.8,
        "HER should solve the point mass: {her:?}"
    );
    assert!(
        ddpg.iter().all(|&s| s <= 0.3),
        "plain DDPG should stay near the floor: {ddpg:?}"
    );
}
