//! `mamic bench sim`: env steps/s with random actions, one thread and N threads.
use crate::{random_steps_per_second, vec_steps_per_second};
use anyhow::{Context, Result};
use mamic_sim::expert::{expert_for, run_episode};
use mamic_sim::vec_env::VecEnv;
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
    let single: Vec<f64> = (0..repeats)
        .map(|r| random_steps_per_second(&mut env, seconds, r as u64))
        .collect::<Result<_>>()?;
    let mut envs = VecEnv::new(config, threads * ENVS_PER_THREAD, threads);
    let multi: Vec<f64> = (0..repeats)
        .map(|r| vec_steps_per_second(&mut envs, seconds, r as u64))
        .collect::<Result<_>>()?;
    let (one, many) = (median(single), median(multi));
    println!(
        "scene {}: random actions, {repeats} x {seconds} s, median",
        config.label()
    );
    println!("  1 thread : {one:9.0} env steps/s");
    println!(
        "  {threads} threads: {many:9.0} env steps/s ({} envs; {:.2}x one thread)",
        threads * ENVS_PER_THREAD,
        many / one
    );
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

pub fn experts(episodes: u64, first_seed: u64) -> Result<()> {
    anyhow::ensure!(episodes > 0, "--episodes must be at least 1");
    let seeds = first_seed
        ..first_seed
            .checked_add(episodes)
            .context("--first-seed + --episodes overflows u64")?;
    println!(
        "| scene | expert success ({episodes} episodes, seeds {}-{}) |",
        seeds.start,
        seeds.end - 1
    );
    println!("|---|---|");
    for config in all_scene_configs() {
        let mut env = FetchEnv::new(config.clone());
        let mut expert = expert_for(config.kind);
        let mut successes = 0u64;
        for seed in seeds.clone() {
            successes += run_episode(&mut env, expert.as_mut(), seed)?.succeeded() as u64;
        }
        println!(
            "| {} | {:.3} |",
            config.label(),
            successes as f64 / episodes as f64
        );
    }
    Ok(())
}

/// `mamic bench soak`: one table row per scene; an error if any promise broke.
pub fn soak(steps: u64, seed: u64) -> Result<()> {
    anyhow::ensure!(steps > 0, "--steps must be at least 1");
    println!("| scene | steps | episodes | steps/s | max object speed (m/s) | max spin (rad/s) | max gripper speed (m/s) | max sink (mm) | steps object off table | replay | violation |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    let mut broken = Vec::new();
    for (i, config) in all_scene_configs().into_iter().enumerate() {
        let r = mamic_sim::soak::soak(&config, steps, mamic_util::derive_seed(seed, i as u64))?;
        println!(
            "| {} | {} | {} | {:.0} | {:.3} | {:.2} | {:.3} | {:.2} | {} | {} | {} |",
            r.scene,
            r.steps,
            r.episodes,
            r.steps as f64 / r.seconds,
            r.max_object_speed,
            r.max_object_spin,
            r.max_gripper_speed,
            1000.0 * r.max_sink,
            r.steps_object_off_table,
            if r.replay_identical {
                "identical"
            } else {
                "DIFFERS"
            },
            r.violation.as_deref().unwrap_or("none")
        );
        if r.violation.is_some() || !r.replay_identical {
            broken.push(r.scene);
        }
    }
    anyhow::ensure!(
        broken.is_empty(),
        "the soak found broken promises in: {}",
        broken.join(", ")
    );
    Ok(())
}

#[derive(clap::Args)]
pub struct LearnerArgs {
    /// Scene whose observation size the networks get, and that the training run uses.
    #[arg(default_value = "push")]
    scene: String,
    /// Seconds per update and matrix-multiply measurement.
    #[arg(long, default_value_t = 5.0)]
    seconds: f64,
    /// Cycles of the end-to-end training measurement (2 episodes per worker and
    /// 40 updates per worker each: the baselines' 40 updates per 100 env steps).
    #[arg(long, default_value_t = 25)]
    cycles: usize,
    /// Rollout workers of the training measurement.
    #[arg(long, default_value_t = 1)]
    workers: usize,
    /// libtorch threads.
    #[arg(long, default_value_t = 1)]
    torch_threads: usize,
    /// Override a config field, e.g. --set ddpg.batch_size=2048 (repeatable).
    #[arg(long = "set", value_name = "SECTION.FIELD=VALUE")]
    set: Vec<String>,
}

/// `mamic bench learner`.
pub fn learner(args: LearnerArgs) -> Result<()> {
    let mut config = mamic_core::TrainConfig::for_scene(&args.scene);
    config.validate("command line")?;
    config.run.torch_threads = args.torch_threads;
    config.run.workers = args.workers;
    for assignment in &args.set {
        config.set(assignment)?;
    }
    let obs_size = FetchEnv::observation_size_for(config.scene_config().kind);
    let u = mamic_core::bench::measure_updates(&config, obs_size, args.seconds);
    println!(
        "updates (batch {}, {:?} matmuls by {}, {} torch thread(s), {}): {:.1} updates/s = {:.1} GFLOP/s of matmul work ({:.0} MFLOP per update)",
        u.batch,
        u.precision,
        u.update_library,
        u.threads,
        args.scene,
        u.updates_per_second,
        u.update_gflops,
        u.flops_per_update / 1e6
    );
    println!(
        "plain matmul of the same shapes (the best of libtorch and the gemm crate, one stream on all threads or two on half each): {:.1} GFLOP/s by {}  -> updates reach {:.0} % of it",
        u.matmul_gflops,
        u.limit_library,
        100.0 * u.update_gflops / u.matmul_gflops
    );
    config.schedule.updates_per_cycle = 40 * args.workers;
    let envs = mamic_core::run::scene_envs(&config)?;
    let t = mamic_core::bench::measure_training(config, envs, args.cycles)?;
    println!(
        "training {} ({} worker(s), 40 updates per 100 env steps): {:.1} env steps/s, {:.1} updates/s ({} steps, {} updates in {:.1} s)",
        args.scene,
        t.workers,
        t.env_steps_per_second(),
        t.updates_per_second(),
        t.env_steps,
        t.updates,
        t.seconds
    );
    Ok(())
}
