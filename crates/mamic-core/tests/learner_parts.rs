//! The learner's parts: Polyak averaging, target clipping, checkpoints, config errors,
//! and that a run resumed from a checkpoint equals one that never stopped.
mod common;
use common::*;
use mamic_core::batch::TransitionBatch;
use mamic_core::ddpg::Ddpg;
use mamic_core::replay::{GoalSource, TransitionIndex};
use mamic_core::trainer::CheckpointKind;
use mamic_core::{Algo, TrainConfig, Trainer};
use mamic_nn::checkpoint::{Array, Checkpoint};
use mamic_nn::mlp::Mlp;
use mamic_util::rng::Rng;

fn tempdir(name: &str) -> std::path::PathBuf {
    scratch_dir("core", name)
}

#[test]
fn polyak_moves_targets_a_twentieth_of_the_way() {
    let mut rng = Rng::new(1);
    let main = Mlp::new(&[3, 8, 2], &mut rng, tch::Device::Cpu);
    let mut target = Mlp::new(&[3, 8, 2], &mut rng, tch::Device::Cpu);
    let (m, t0) = (main.to_vec(), target.to_vec());
    target.polyak_towards(&main, 0.95);
    for ((after, before), m) in target.to_vec().iter().zip(&t0).zip(&m) {
        let expected = 0.95 * before + 0.05 * m;
        assert!((after - expected).abs() < 1e-6, "{after} vs {expected}");
    }
}

fn batch_of(rewards: f64, rows: usize, obs_size: usize) -> TransitionBatch {
    TransitionBatch {
        obs: vec![0.1; rows * obs_size],
        next_obs: vec![0.2; rows * obs_size],
        goals: vec![0.3; rows * 3],
        actions: vec![0.0; rows * 4],
        rewards: vec![rewards; rows],
        indices: vec![TransitionIndex { episode: 0, t: 0 }; rows],
        sources: vec![GoalSource::Behaviour; rows],
    }
}

#[test]
fn critic_targets_are_clipped_to_minus_fifty_and_zero() {
    let config = TrainConfig::default();
    let mut agent = Ddpg::new(
        &config.ddpg,
        &config.normalizer,
        3,
        &mut Rng::new(2),
        tch::Device::Cpu,
    );
    assert!(
        (agent.return_floor() + 50.0).abs() < 1e-9,
        "floor {}",
        agent.return_floor()
    );
    // Push the target critic's output bias far up, then far down.
    let mut params = agent.critic_target.to_vec();
    let last = params.len() - 1;
    for (bias, reward, expected) in [(1000.0, 0.0, 0.0), (-1000.0, -1.0, -50.0)] {
        params[last] = bias;
        assert!(agent.critic_target.load(&params));
        let y = agent.targets(&batch_of(reward, 16, 3));
        assert!(
            y.iter().all(|&v| (v as f64 - expected).abs() < 1e-4),
            "bias {bias}: targets {:?}",
            &y[..4]
        );
    }
    // In range, y = r + gamma Q'.
    params[last] = -10.0;
    assert!(agent.critic_target.load(&params));
    let y = agent.targets(&batch_of(-1.0, 4, 3));
    assert!(y.iter().all(|&v| v < -1.0 && v > -50.0));
}

#[test]
fn checkpoint_files_round_trip_and_detect_damage() {
    let dir = tempdir("ckpt");
    let path = dir.join("a.safetensors");
    let mut ck = Checkpoint::new();
    ck.put_meta("part", serde_json::json!({"x": 1.5}));
    ck.put_flat("f", Array::F32(vec![1.0, -2.5, f32::MIN_POSITIVE]));
    ck.put_flat("d", Array::F64(vec![std::f64::consts::PI]));
    ck.put("b", &[1, 2], Array::Bool(vec![true, false]));
    ck.save(&path).unwrap();
    let back = Checkpoint::load(&path).unwrap();
    assert_eq!(back, ck);
    let bytes = std::fs::read(&path).unwrap();
    // A flipped bit in the data is caught by the digest, one in the header by the parser.
    for (at, says) in [
        (bytes.len() - 1, "sha256 mismatch"),
        (bytes.len() / 2, "corrupt"),
    ] {
        let mut damaged = bytes.clone();
        damaged[at] ^= 0x40;
        std::fs::write(&path, &damaged).unwrap();
        let err = Checkpoint::load(&path).unwrap_err().to_string();
        assert!(
            err.contains("a.safetensors") && err.contains(says),
            "byte {at}: {err}"
        );
    }
    std::fs::write(&path, &bytes[..bytes.len() / 3]).unwrap();
    let err = Checkpoint::load(&path).unwrap_err().to_string();
    assert!(
        err.contains("a.safetensors") && err.contains("truncated"),
        "{err}"
    );
    let err = Checkpoint::load(&dir.join("missing.safetensors"))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("missing.safetensors") && err.contains("no such file"),
        "{err}"
    );
    std::fs::write(&path, b"not a checkpoint at all, just text").unwrap();
    assert!(Checkpoint::load(&path)
        .unwrap_err()
        .to_string()
        .contains("not a safetensors file"));
}

#[test]
fn config_errors_name_the_field() {
    let err = TrainConfig::from_toml("[ddpg]\nbatch_sise = 3\n", "my.toml")
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("my.toml") && err.contains("batch_sise"),
        "{err}"
    );
    let err = TrainConfig::from_toml("[ddpg]\nbatch_size = \"big\"\n", "my.toml")
        .unwrap_err()
        .to_string();
    assert!(err.contains("batch_size"), "{err}");
    let err = TrainConfig::from_toml("[ddpg]\ngamma = 1.5\n", "my.toml")
        .unwrap_err()
        .to_string();
    assert!(err.contains("ddpg.gamma") && err.contains("1.5"), "{err}");
    let mut c = TrainConfig::default();
    let err = c.set("ddpg.nope=1").unwrap_err().to_string();
    assert!(err.contains("ddpg.nope"), "{err}");
    let err = c.set("ddpg.batch_size=-4").unwrap_err().to_string();
    assert!(err.contains("ddpg.batch_size"), "{err}");
    c.set("ddpg.batch_size=512").unwrap();
    c.set("algo=ddpg").unwrap();
    assert_eq!((c.ddpg.batch_size, c.algo), (512, Algo::Ddpg));
    // A written config reads back as the same config.
    assert_eq!(
        TrainConfig::from_toml(&c.to_toml(), "round trip").unwrap(),
        c
    );
}

#[test]
fn same_seed_same_metrics_and_resume_equals_uninterrupted() {
    let mut config = point_mass_config(Algo::Her, 5);
    config.schedule.epochs = 3;
    config.schedule.cycles_per_epoch = 4;
    let run = |config: &TrainConfig| without_wall_clock(&train_to_end(config));
    let straight = run(&config);
    assert_eq!(straight, run(&config), "same seed, same metrics");
    // Two torch threads: the update's critic and actor halves at once, one libtorch
    // thread each, i.e. the very arithmetic of one thread.
    let mut two_threads = config.clone();
    two_threads.run.torch_threads = 2;
    assert_eq!(
        straight,
        run(&two_threads),
        "2 torch threads, same metrics as 1"
    );
    let mut other = config.clone();
    other.run.seed = 6;
    assert_ne!(straight, run(&other), "another seed, other metrics");

    // One epoch, checkpoint to disk, a new process's worth of state from the file, the rest.
    let dir = tempdir("resume");
    let path = dir.join("latest.safetensors");
    let ck = checkpoint_after_one_epoch(&config, &path);
    assert_eq!(without_wall_clock(&resume_to_end(&ck, &path)), straight);
}

#[test]
fn a_non_finite_loss_stops_training_and_keeps_the_last_good_checkpoint() {
    let dir = tempdir("nonfinite");
    let run_dir = mamic_core::run::RunDir::create(&dir).unwrap();
    let mut config = point_mass_config(Algo::Her, 9);
    config.schedule.epochs = 3;
    config.schedule.cycles_per_epoch = 2;
    let mut trainer = Trainer::new(config, point_mass_envs(2)).unwrap();
    trainer.train_epoch(&mut |_| {}).unwrap();
    trainer
        .checkpoint(CheckpointKind::Latest)
        .save(&run_dir.file(mamic_core::run::LATEST_CHECKPOINT))
        .unwrap();
    let good = std::fs::read(run_dir.file(mamic_core::run::LATEST_CHECKPOINT)).unwrap();
    // Poison the critic: every parameter NaN, so the next loss is NaN.
    let poisoned = vec![f32::NAN; trainer.agent().critic.to_vec().len()];
    trainer.agent_mut().critic.load(&poisoned);
    let err = mamic_core::run::train(&mut trainer, &run_dir, &mut |_| {})
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("not finite")
            && err.contains("epoch 2")
            && err.contains("last good checkpoint"),
        "{err}"
    );
    assert_eq!(
        std::fs::read(run_dir.file(mamic_core::run::LATEST_CHECKPOINT)).unwrap(),
        good,
        "the checkpoint of epoch 1 is untouched"
    );
}

/// `bench learner`'s training measurement: the cycles asked for, timed without the
/// epoch's test episodes (a config must ask for at least one per worker).
#[test]
fn the_training_measurement_times_the_cycles_asked_for() {
    let config = point_mass_config(Algo::Her, 2);
    let episodes_per_cycle = (config.schedule.episodes_per_worker * 2) as u64;
    let figures = mamic_core::bench::measure_training(config.clone(), point_mass_envs(2), 3)
        .expect("the measurement runs");
    assert_eq!(figures.workers, 2);
    assert_eq!(figures.updates, 3 * config.schedule.updates_per_cycle as u64);
    // The training episodes' steps, none of the test episodes'.
    assert_eq!(figures.env_steps, 3 * episodes_per_cycle * HORIZON as u64);
    assert!(figures.seconds > 0.0 && figures.seconds.is_finite());
}
