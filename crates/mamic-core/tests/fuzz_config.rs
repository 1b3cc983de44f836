//! Property tests of the config parsers (issue 17's fuzzing): any TOML text and any
//! `--set` assignment gives a config that validates or an error naming its origin, never a
//! panic. 512 cases each (a few seconds), the same every run (proptest's fixed seed
//! unless PROPTEST_RNG_SEED is set).
use mamic_core::TrainConfig;
use proptest::prelude::*;

/// Every field of the config tree, and paths that are not fields.
const PATHS: &[&str] = &[
    "scene.name",
    "scene.air_goals",
    "algo",
    "ddpg.hidden_layers",
    "ddpg.hidden_units",
    "ddpg.actor_lr",
    "ddpg.critic_lr",
    "ddpg.gamma",
    "ddpg.polyak",
    "ddpg.action_l2",
    "ddpg.batch_size",
    "ddpg.clip_return",
    "ddpg.matmul_precision",
    "ddpg.cpu_matmul",
    "replay.buffer_size",
    "replay.strategy",
    "replay.k",
    "normalizer.clip_obs",
    "normalizer.eps",
    "normalizer.clip",
    "exploration.random_eps",
    "exploration.noise_eps",
    "schedule.epochs",
    "schedule.cycles_per_epoch",
    "schedule.episodes_per_worker",
    "schedule.updates_per_cycle",
    "schedule.test_episodes_per_worker",
    "curriculum.relabel_share",
    "curriculum.her_share",
    "curriculum.pool_size",
    "curriculum.gan_every_updates",
    "curriculum.gan_iterations",
    "curriculum.alpha_start",
    "curriculum.alpha_step",
    "curriculum.alpha_threshold",
    "curriculum.alpha_epochs",
    "curriculum.alpha_probe_episodes_per_worker",
    "curriculum.alpha",
    "curriculum.omega_beta",
    "curriculum.omega_bandwidth",
    "curriculum.omega_goals",
    "curriculum.drop_off_region_goals",
    "curriculum.gan.noise_size",
    "curriculum.gan.generator_hidden_layers",
    "curriculum.gan.generator_hidden_units",
    "curriculum.gan.discriminator_hidden_layers",
    "curriculum.gan.discriminator_hidden_units",
    "curriculum.gan.learning_rate",
    "curriculum.gan.adam_beta1",
    "curriculum.gan.batch_size",
    "curriculum.gan.margin",
    "curriculum.gan.discriminator_activation",
    "run.seed",
    "run.workers",
    "run.torch_threads",
    "run.device",
    "ddpg",
    "run.seed.low",
    "nope.field",
    "",
    ".",
    "ddpg..gamma",
];

fn value() -> impl Strategy<Value = String> {
    prop_oneof![
        any::<i64>().prop_map(|v| v.to_string()),
        any::<u64>().prop_map(|v| v.to_string()),
        any::<f64>().prop_map(|v| format!("{v:?}")),
        prop::sample::select(vec![
            "nan",
            "inf",
            "-inf",
            "-0.0",
            "1e308",
            "1e-320",
            "true",
            "[1, 2]",
            "{ a = 1 }",
            "\"reach\"",
            "cuda:99999999999999999999",
            ""
        ])
        .prop_map(String::from),
        "[a-z_:]{0,10}",
        any::<String>(),
    ]
}

/// The cases are the same every run (CI repeatable); PROPTEST_RNG_SEED=N explores others.
fn seed() -> proptest::test_runner::RngSeed {
    let n = std::env::var("PROPTEST_RNG_SEED")
        .ok()
        .and_then(|s| s.parse().ok());
    proptest::test_runner::RngSeed::Fixed(n.unwrap_or(17))
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, rng_seed: seed(), failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn set_gives_a_valid_config_or_an_error_naming_the_assignment(
        assignments in prop::collection::vec((prop::sample::select(PATHS), value()), 1..4)
    ) {
        let mut config = TrainConfig::default();
        for (path, value) in assignments {
            let assignment = format!("{path}={value}");
            match config.set(&assignment) {
                Ok(()) => prop_assert!(config.validate("after set").is_ok(), "{assignment}: {config:?}"),
                Err(e) => {
                    let text = e.to_string();
                    prop_assert!(text.contains("--set"), "{assignment}: {text}");
                }
            }
        }
    }

    #[test]
    fn any_toml_text_parses_or_names_the_file(text in any::<String>()) {
        if let Err(e) = TrainConfig::from_toml(&text, "fuzz.toml") {
            prop_assert!(e.to_string().contains("fuzz.toml"), "{e}");
        }
    }

    #[test]
    fn toml_sections_of_random_fields_parse_or_name_the_file(
        fields in prop::collection::vec((prop::sample::select(PATHS), value()), 0..6)
    ) {
        let mut text = String::new();
        for (path, value) in fields {
            match path.rsplit_once('.') {
                Some((section, field)) => text += &format!("[{section}]\n{field} = {value}\n"),
                None => text += &format!("{path} = {value}\n"),
            }
        }
        match TrainConfig::from_toml(&text, "fuzz.toml") {
            // Parsing checks types; ranges are validate's, which must not panic either.
            Ok(config) => { let _ = config.validate("fuzz.toml"); }
            Err(e) => prop_assert!(e.to_string().contains("fuzz.toml"), "{e}"),
        }
    }
}
