//! `mamic bench sim`: env steps/s with random actions, one thread and N threads.
use crate::{random_steps_per_second, vec_steps_per_second};
use anyhow::Result;
use mamic_sim::vec_env::VecEnv;
use mamic_sim::expert::{expert_for, run_episode};
use mamic_sim::{AirGoals, FetchEnv, SceneConfig, SceneKind};

/// Environments per thread in the vectorised measurement, so that the cost of handing
/// work to threads is spread over several env steps (as a rollout worker would).
const ENVS_PER_THREAD: usize = 4;

fn median(mut xs: Vec<f64>) -> f64 {
    xs.sort_by(f64::total_cmp);
    xs[xs.len() / 2]
}

pub fn sim(config: &SceneConfig, seconds: f64, repeats: usize, threads: usize) -> Result<()> {
    let repeats = repeats.max(1);
    let mut env = FetchEnv::new(config.clone());
    let single: Vec<f64> = (0..repeats).map(|r| random_steps_per_second(&mut env, seconds, r as u64)).collect::<Result<_>>()?;
    let mut envs = VecEnv::new(config, threads * ENVS_PER_THREAD, threads);
    let multi: Vec<f64> = (0..repeats).map(|r| vec_steps_per_second(&mut envs, seconds, r as u64)).collect::<Result<_>>()?;
    let (one, many) = (median(single), median(multi));
    println!("scene {}: random actions, {repeats} x {seconds} s, median", config.label());
    println!("  1 thread : {one:9.0} env steps/s");
    println!("  {threads} threads: {many:9.0} env steps/s ({} envs; {:.2}x one thread)", threads * ENVS_PER_THREAD, many / one);
    Ok(())
}

/// Every scene, with pick-and-place under both air-goal rules.
fn all_scene_configs() -> Vec<SceneConfig> {
    let mut configs = Vec::new();
    for kind in SceneKind::ALL {
        configs.push(SceneConfig::new(kind));
        if kind == SceneKind::PickAndPlace {
            configs.push(SceneConfig::new(kind).with_air_goals(AirGoals::Always));
        }
    }
    configs
}

pub fn experts(episodes: u64) -> Result<()> {
    anyhow::ensure!(episodes > 0, "--episodes must be at least 1");
    println!("| scene | expert success ({episodes} episodes, seeds 0..{episodes}) |");
    println!("|---|---|");
    for config in all_scene_configs() {
        let mut env = FetchEnv::new(config.clone());
        let mut expert = expert_for(config.kind);
        let mut successes = 0u64;
        for seed in 0..episodes {
            successes += run_episode(&mut env, expert.as_mut(), seed)?.succeeded() as u64;
        }
        println!("| {} | {:.3} |", config.label(), successes as f64 / episodes as f64);
    }
    Ok(())
}
