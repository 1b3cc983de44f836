//! The micro curriculum in the learner (issue 14): the relabelling mixtures, behaviour
//! goals from the GAN, runs that repeat with their seed and resume exactly with the GAN
//! in the loop, a diverging GAN that stops the run, HER checkpoints of before episodes
//! kept their desired goals, and config errors that name the field.
mod common;
use common::*;
use mamic_core::batch::sample_transitions;
use mamic_core::config::{CurriculumConfig, ReplayStrategy};
use mamic_core::curriculum::micro::{Micro, MicroGoals};
use mamic_core::curriculum::region::FeasibleRegion;
use mamic_core::replay::{Episode, EpisodeStore, GoalSource, ReplayBuffer};
use mamic_core::trainer::CheckpointKind;
use mamic_core::{Algo, TrainConfig, Trainer};
use mamic_nn::checkpoint::Checkpoint;
use mamic_sim::scene::Region;
use mamic_util::rng::Rng;

/// A small point-mass run whose GAN trains twice per epoch (80 updates) and whose alpha
/// rises after every epoch with generated goals.
fn micro_config(algo: Algo, seed: u64) -> TrainConfig {
    let mut c = point_mass_config(algo, seed);
    c.schedule.epochs = 3;
    c.schedule.cycles_per_epoch = 2;
    c.curriculum.gan_every_updates = 30;
    c.curriculum.gan_iterations = 20;
    c.curriculum.alpha_threshold = 0.0;
    c.curriculum.alpha_epochs = 1;
    c
}

fn tempdir(name: &str) -> std::path::PathBuf {
    scratch_dir("micro", name)
}

#[test]
fn curriculum_runs_repeat_with_their_seed_and_resume_exactly() {
    let dir = tempdir("resume");
    for algo in [Algo::MicroG, Algo::MicroSg, Algo::AlphaMix] {
        let config = micro_config(algo, 4);
        let straight = train_to_end(&config);
        let columns: Vec<&str> = straight[0]
            .curriculum
            .iter()
            .map(|c| c.name.as_str())
            .collect();
        assert_eq!(
            columns,
            [
                "alpha",
                "gen_success",
                "gen_feasible",
                "gen_to_desired",
                "gen_to_achieved"
            ],
            "{algo:?}"
        );
        let alphas: Vec<Option<f64>> = straight.iter().map(|r| r.curriculum[0].value).collect();
        assert_eq!(alphas, [Some(0.0), Some(0.1), Some(0.2)], "{algo:?}");
        for row in &straight {
            assert_eq!(row.curriculum[2].value, Some(1.0), "{algo:?}: all feasible");
        }
        assert_eq!(
            without_wall_clock(&straight),
            without_wall_clock(&train_to_end(&config)),
            "{algo:?}: same seed, same metrics"
        );
        let mut other = config.clone();
        other.run.seed = 5;
        assert_ne!(
            without_wall_clock(&straight),
            without_wall_clock(&train_to_end(&other)),
            "{algo:?}: another seed, other metrics"
        );

        // One epoch, the latest checkpoint to disk, a fresh trainer from it, the rest.
        let path = dir.join(format!("{}.safetensors", algo.name()));
        let ck = assert_resumes_after_one_epoch(&config, &path, &straight, &format!("{algo:?}"));
        assert!(ck.tensor("curriculum.pools.achieved").is_some());
        assert_eq!(
            ck.tensor("curriculum.gan.generator.0.weight").is_some(),
            algo != Algo::AlphaMix,
            "{algo:?}: the GAN is in the checkpoint"
        );
    }
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn a_margin_with_off_region_goals_dropped_changes_the_run_and_still_resumes_exactly() {
    let dir = tempdir("margin");
    let plain = micro_config(Algo::MicroG, 4);
    let mut config = plain.clone();
    config.curriculum.gan.margin = 0.25;
    config.curriculum.drop_off_region_goals = true;
    let straight = train_to_end(&config);
    for row in &straight {
        assert_eq!(row.curriculum[2].value, Some(1.0), "all feasible");
    }
    assert_ne!(
        without_wall_clock(&straight),
        without_wall_clock(&train_to_end(&plain)),
        "the margin moves the generated goals"
    );
    let path = dir.join("micro-g-margin.safetensors");
    assert_resumes_after_one_epoch(&config, &path, &straight, "margin 0.25, drop on");
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn a_leaky_discriminator_changes_the_run_and_still_resumes_exactly() {
    let dir = tempdir("leaky");
    let plain = micro_config(Algo::MicroG, 4);
    let mut config = plain.clone();
    config
        .set("curriculum.gan.discriminator_activation=leaky_relu")
        .unwrap();
    let straight = train_to_end(&config);
    assert_ne!(
        without_wall_clock(&straight),
        without_wall_clock(&train_to_end(&plain)),
        "D's activation moves the generated goals"
    );
    assert_eq!(
        without_wall_clock(&straight),
        without_wall_clock(&train_to_end(&config)),
        "same seed, same metrics"
    );
    let path = dir.join("micro-g-leaky.safetensors");
    let ck = assert_resumes_after_one_epoch(&config, &path, &straight, "leaky D");
    let trainer: serde_json::Value = ck.meta(&path, "trainer").unwrap();
    assert_eq!(
        trainer["config"]["curriculum"]["gan"]["discriminator_activation"],
        "leaky_relu",
        "the checkpoint's config names D's activation"
    );
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn probes_judge_alpha_and_the_runs_still_repeat_and_resume_exactly() {
    let dir = tempdir("probes");
    // Low enough that a probe round of these barely trained policies can pass it.
    let threshold = 0.1;
    let mut told_apart = 0;
    for algo in [Algo::MicroG, Algo::AlphaMix] {
        let plain = micro_config(algo, 4);
        let mut config = plain.clone();
        config.curriculum.alpha_probe_episodes_per_worker = 3;
        config.curriculum.alpha_threshold = threshold;
        let straight = train_to_end(&config);
        for row in &straight {
            let probe = &row.curriculum[5];
            assert_eq!(probe.name, "probe_success", "{algo:?}");
            let share = probe.value.expect("every epoch probes generated goals");
            // 3 rounds of 2 workers: sixths.
            assert!((share * 6.0 - (share * 6.0).round()).abs() < 1e-9, "{algo:?}: {share}");
        }
        // alpha steps (alpha_epochs 1) exactly after the epochs whose probes reach the
        // threshold, whatever the training episodes' gen_success says.
        for pair in straight.windows(2) {
            let rose = pair[1].curriculum[0].value.unwrap() > pair[0].curriculum[0].value.unwrap();
            let judged = pair[0].curriculum[5].value.unwrap() >= threshold;
            assert_eq!(rose, judged, "{algo:?}: epoch {}", pair[0].epoch);
            told_apart += (judged != (pair[0].curriculum[1].value.unwrap() >= threshold)) as usize;
        }
        // The probes teach nothing and take no draw from the run's other streams: the
        // training of the first epoch (before any alpha can differ) is the plain run's.
        let plain_run = train_to_end(&plain);
        assert_eq!(straight[0].env_steps, plain_run[0].env_steps, "{algo:?}: not counted");
        assert_eq!(straight[0].critic_loss, plain_run[0].critic_loss, "{algo:?}");
        assert_eq!(straight[0].test_success, plain_run[0].test_success, "{algo:?}");
        assert_eq!(
            without_wall_clock(&straight),
            without_wall_clock(&train_to_end(&config)),
            "{algo:?}: same seed, same metrics"
        );
        let path = dir.join(format!("{}-probes.safetensors", algo.name()));
        assert_resumes_after_one_epoch(&config, &path, &straight, &format!("{algo:?} probes"));
    }
    assert!(told_apart > 0, "no epoch where probes and training episodes judge apart");
    // Probes judge the threshold schedule only: asked of OMEGA, the config is refused.
    let mut config = TrainConfig::default();
    config.set("curriculum.alpha=omega").unwrap();
    let err = config
        .set("curriculum.alpha_probe_episodes_per_worker=2")
        .unwrap_err()
        .to_string();
    for part in ["curriculum.alpha_probe_episodes_per_worker", "omega"] {
        assert!(err.contains(part), "{part}: {err}");
    }
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn micro_g_episodes_pursue_generated_goals_and_keep_their_desired_goals() {
    let mut trainer = Trainer::new(micro_config(Algo::MicroG, 2), point_mass_envs(2)).unwrap();
    trainer.train_epoch(&mut |_| {}).unwrap();
    let buffer = trainer.buffer();
    let n = buffer.episode_count();
    // 2 cycles x 2 episodes x 2 workers; the GAN first trains at update 30 (cycle 1).
    assert_eq!(n, 8);
    for e in 0..n {
        let (goal, desired) = (buffer.goal(e), buffer.desired(e));
        if e < 4 {
            assert_eq!(
                goal, desired,
                "episode {e}: the task's goal before the GAN trained"
            );
        } else {
            assert_ne!(goal, desired, "episode {e}: a generated goal");
            assert!(goal.iter().all(|x| (-1.0..=1.0).contains(x)), "{goal:?}");
        }
    }
    // The HER run of the same seed chooses the task's goals throughout.
    let mut her = Trainer::new(micro_config(Algo::Her, 2), point_mass_envs(2)).unwrap();
    her.train_epoch(&mut |_| {}).unwrap();
    let b = her.buffer();
    assert!((0..b.episode_count()).all(|e| b.goal(e) == b.desired(e)));
    assert!(
        her.progress().metrics[0].curriculum.is_empty(),
        "HER has no curriculum columns"
    );
}

const T: usize = 10;

/// Episodes whose achieved goals are (e, t, 0) / 100, behaviour goal (e, -1, 0) / 100 and
/// desired goal (e, -2, 0) / 100: a goal tells where it came from.
fn labelled_buffer(episodes: usize) -> ReplayBuffer {
    let mut buffer = ReplayBuffer::new(episodes * T, T, 1);
    let eps: Vec<Episode> = (0..episodes)
        .map(|e| Episode {
            obs: vec![0.0; T + 1],
            achieved: (0..=T)
                .flat_map(|t| [e as f64 / 100.0, t as f64 / 100.0, 0.0])
                .collect(),
            goal: [e as f64 / 100.0, -0.01, 0.0],
            desired: [e as f64 / 100.0, -0.02, 0.0],
            actions: vec![0.0; T * 4],
            activated: None,
            success: false,
            stages: None,
        })
        .collect();
    buffer.store(&eps, &mut Rng::new(0));
    buffer
}

#[test]
fn micro_relabelling_mixes_her_goals_with_generated_or_desired_goals() {
    let buffer = labelled_buffer(6);
    let region = Region {
        lo: [0.5, 0.5, 0.0],
        hi: [0.9, 0.9, 0.0],
    };
    let no_reward = |a: &[f64], _: &[f64], _: Option<&[bool]>| Ok(vec![-1.0; a.len() / 3]);
    let rows = 20_000;
    for others in [MicroGoals::Generated, MicroGoals::Desired] {
        let mut micro = Micro::new(
            &CurriculumConfig::default(),
            ReplayStrategy::Future,
            others,
            FeasibleRegion::new(region).unwrap(),
            7,
            tch::Device::Cpu,
        )
        .unwrap();
        let batch =
            sample_transitions(&buffer, rows, &mut micro, &no_reward, &mut Rng::new(3)).unwrap();
        let (mut her, mut other, mut behaviour) = (0, 0, 0);
        for (i, (ix, source)) in batch.indices.iter().zip(&batch.sources).enumerate() {
            let goal = &batch.goals[3 * i..3 * i + 3];
            match *source {
                GoalSource::Achieved(t) => {
                    assert!(t > ix.t && t <= T, "future goal");
                    assert_eq!(goal, buffer.achieved(ix.episode, t));
                    her += 1;
                }
                GoalSource::Generated => {
                    assert_eq!(others, MicroGoals::Generated);
                    assert!(
                        (0.5..=0.9).contains(&goal[0]) && (0.5..=0.9).contains(&goal[1]),
                        "{goal:?} in the region"
                    );
                    assert_eq!(goal[2], 0.0, "the flat dimension takes the region's value");
                    other += 1;
                }
                GoalSource::Desired => {
                    assert_eq!(others, MicroGoals::Desired);
                    assert_eq!(goal, buffer.desired(ix.episode));
                    other += 1;
                }
                GoalSource::Behaviour => {
                    assert_eq!(goal, buffer.goal(ix.episode));
                    behaviour += 1;
                }
            }
        }
        // 0.4 / 0.4 / 0.2 of the rows; 5 sigma of a binomial share of 20 000 is 0.017.
        for (what, count, share) in [
            ("HER", her, 0.4),
            ("other", other, 0.4),
            ("behaviour", behaviour, 0.2),
        ] {
            let got = count as f64 / rows as f64;
            assert!((got - share).abs() < 0.017, "{others:?} {what}: {got}");
        }
    }
}

#[test]
fn a_diverging_gan_stops_the_run_and_keeps_the_last_good_checkpoint() {
    let dir = tempdir("gan-nan");
    let run_dir = mamic_core::run::RunDir::create(&dir).unwrap();
    let mut config = micro_config(Algo::MicroG, 9);
    // 80 updates an epoch: the GAN's first training (update 100) is in epoch 2, where a
    // learning rate of 1e30 overflows its losses at once.
    config.curriculum.gan_every_updates = 100;
    config.curriculum.gan.learning_rate = 1e30;
    let mut trainer = Trainer::new(config, point_mass_envs(2)).unwrap();
    trainer.train_epoch(&mut |_| {}).unwrap();
    let latest = run_dir.file(mamic_core::run::LATEST_CHECKPOINT);
    trainer
        .checkpoint(CheckpointKind::Latest)
        .save(&latest)
        .unwrap();
    let good = std::fs::read(&latest).unwrap();
    let err = mamic_core::run::train(&mut trainer, &run_dir, &mut |_| {})
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("epoch 2, update 100")
            && err.contains("goal GAN")
            && err.contains("not finite")
            && err.contains("last good checkpoint"),
        "{err}"
    );
    assert_eq!(
        std::fs::read(&latest).unwrap(),
        good,
        "epoch 1's checkpoint is untouched"
    );
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn a_her_checkpoint_without_desired_goals_loads_them_from_the_behaviour_goals() {
    let dir = tempdir("old-her");
    let path = dir.join("latest.safetensors");
    for algo in [Algo::Her, Algo::MicroG] {
        let mut config = micro_config(algo, 1);
        config.schedule.epochs = 1;
        let mut trainer = Trainer::new(config, point_mass_envs(2)).unwrap();
        trainer.train_epoch(&mut |_| {}).unwrap();
        let mut ck = trainer.checkpoint(CheckpointKind::Latest);
        ck.remove("replay.desired").unwrap();
        ck.save(&path).unwrap();
        let ck = Checkpoint::load(&path).unwrap();
        match Trainer::from_checkpoint(&ck, &path, point_mass_envs(2)) {
            Ok(loaded) => {
                assert_eq!(algo, Algo::Her);
                assert_eq!(loaded.buffer(), trainer.buffer());
            }
            Err(e) => {
                assert_eq!(algo, Algo::MicroG, "{e}");
                assert!(e.to_string().contains("replay.desired"), "{e}");
            }
        }
    }
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn curriculum_config_errors_name_the_field() {
    let err = TrainConfig::from_toml("[curriculum]\nalpha_stepp = 0.1\n", "c.toml")
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("c.toml") && err.contains("alpha_stepp"),
        "{err}"
    );
    let err = TrainConfig::from_toml("algo = \"micro-x\"\n", "c.toml")
        .unwrap_err()
        .to_string();
    assert!(err.contains("micro-x") && err.contains("micro-g"), "{err}");
    let mut config = TrainConfig::for_scene("push_hard");
    for (assignment, field) in [
        ("curriculum.alpha_step=2", "curriculum.alpha_step"),
        ("curriculum.relabel_share=-0.1", "curriculum.relabel_share"),
        ("curriculum.pool_size=0", "curriculum.pool_size"),
        ("curriculum.gan_iterations=0", "curriculum.gan_iterations"),
        ("curriculum.gan.batch_size=0", "curriculum.gan.batch_size"),
        (
            "curriculum.gan.learning_rate=nan",
            "curriculum.gan.learning_rate",
        ),
        ("curriculum.gan.hidden=3", "curriculum.gan.hidden"),
        ("curriculum.gan.margin=2", "curriculum.gan.margin"),
        (
            "curriculum.gan.discriminator_activation=tanh",
            "curriculum.gan.discriminator_activation",
        ),
        (
            "curriculum.drop_off_region_goals=3",
            "curriculum.drop_off_region_goals",
        ),
    ] {
        let err = config.set(assignment).unwrap_err().to_string();
        assert!(err.contains(field), "{assignment}: {err}");
    }
    config.set("algo=alpha-mix").unwrap();
    assert_eq!(config.algo, Algo::AlphaMix);
    assert_eq!(Algo::from_name("micro-sg"), Ok(Algo::MicroSg));
}

#[test]
fn the_alpha_schedule_is_threshold_unless_omega_is_asked_for() {
    use mamic_core::config::AlphaRule;
    // A config of before `curriculum.alpha` keeps the threshold schedule.
    let old = TrainConfig::from_toml(
        "algo = \"micro-g\"\n[curriculum]\nalpha_step = 0.2\n",
        "old.toml",
    )
    .unwrap();
    assert_eq!(old.curriculum.alpha, AlphaRule::Threshold);
    let omega = TrainConfig::from_toml("[curriculum]\nalpha = \"omega\"\n", "o.toml").unwrap();
    assert_eq!(omega.curriculum.alpha, AlphaRule::Omega);
    assert_eq!(
        TrainConfig::from_toml(&omega.to_toml(), "round trip").unwrap(),
        omega
    );
    // An unknown value names the field and the valid values, from a file and from --set.
    let err = TrainConfig::from_toml("[curriculum]\nalpha = \"omaga\"\n", "c.toml")
        .unwrap_err()
        .to_string();
    for part in ["c.toml", "curriculum.alpha", "omaga", "threshold, omega"] {
        assert!(err.contains(part), "{part}: {err}");
    }
    let mut config = TrainConfig::default();
    let err = config.set("curriculum.alpha=auto").unwrap_err().to_string();
    for part in ["--set", "curriculum.alpha", "auto", "threshold, omega"] {
        assert!(err.contains(part), "{part}: {err}");
    }
    config.set("curriculum.alpha=omega").unwrap();
    assert_eq!(config.curriculum.alpha, AlphaRule::Omega);
    for (assignment, field) in [
        ("curriculum.omega_bandwidth=0", "curriculum.omega_bandwidth"),
        ("curriculum.omega_beta=nan", "curriculum.omega_beta"),
        ("curriculum.omega_goals=0", "curriculum.omega_goals"),
    ] {
        let err = config.set(assignment).unwrap_err().to_string();
        assert!(err.contains(field), "{assignment}: {err}");
    }
}

#[test]
fn omega_runs_repeat_with_their_seed_and_resume_exactly() {
    use mamic_core::config::AlphaRule;
    let dir = tempdir("omega");
    for algo in [Algo::MicroG, Algo::AlphaMix] {
        let mut config = micro_config(algo, 4);
        config.curriculum.alpha = AlphaRule::Omega;
        let straight = train_to_end(&config);
        let alphas: Vec<f64> = straight
            .iter()
            .map(|r| r.curriculum[0].value.unwrap())
            .collect();
        assert_eq!(
            alphas[0], 0.0,
            "{algo:?}: alpha_start until the first epoch's end"
        );
        for &alpha in &alphas[1..] {
            assert!(alpha > 0.0 && alpha <= 1.0, "{algo:?}: {alphas:?}");
        }
        assert_ne!(
            alphas[1..],
            [0.1, 0.2],
            "{algo:?}: not the threshold schedule's"
        );
        assert_eq!(
            without_wall_clock(&straight),
            without_wall_clock(&train_to_end(&config)),
            "{algo:?}: same seed, same metrics"
        );
        let path = dir.join(format!("{}.safetensors", algo.name()));
        assert_resumes_after_one_epoch(&config, &path, &straight, &format!("{algo:?}"));
    }
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn curricula_give_their_last_epochs_goals_to_draw_and_her_none() {
    for algo in [Algo::Her, Algo::MicroG, Algo::MicroSg, Algo::AlphaMix] {
        let mut trainer = Trainer::new(micro_config(algo, 3), point_mass_envs(2)).unwrap();
        assert!(
            trainer.curriculum().goals_to_draw().is_none(),
            "{algo:?}: before an epoch"
        );
        let row = trainer.train_epoch(&mut |_| {}).unwrap();
        let Some(goals) = trainer.curriculum().goals_to_draw() else {
            assert_eq!(algo, Algo::Her);
            continue;
        };
        assert_ne!(algo, Algo::Her);
        // 2 cycles x 2 episodes x 2 workers went to the pools.
        assert_eq!(
            (goals.desired.len(), goals.achieved.len()),
            (8, 8),
            "{algo:?}"
        );
        // micro: the GAN first trains at update 30 (cycle 1): cycle 2's 4 episodes.
        let generated = if algo == Algo::AlphaMix { 8 } else { 4 };
        assert_eq!(goals.generated.len(), generated, "{algo:?}");
        assert_eq!(Some(goals.alpha), row.curriculum[0].value, "{algo:?}");
        assert_eq!(
            goals.region,
            Region {
                lo: [-1.0; 3],
                hi: [1.0; 3]
            }
        );
        let buffer = trainer.buffer();
        let behaviour: Vec<[f64; 3]> = (0..buffer.episode_count())
            .map(|e| buffer.goal(e))
            .collect();
        assert!(
            goals.generated.iter().all(|g| behaviour.contains(g)),
            "{algo:?}: the goals drawn are the epoch's own behaviour goals"
        );
    }
}
