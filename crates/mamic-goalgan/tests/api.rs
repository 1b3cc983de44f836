//! The GAN's contract apart from what it learns (tests/distribution.rs): determinism,
//! checkpoints that continue bit for bit, goals inside the box, config errors that name
//! the field, and non-finite losses reported, not panicked on or stepped with.
use mamic_goalgan::{GoalBox, GoalGan, GoalGanConfig, GoalGanError, HiddenActivation};
use mamic_nn::Checkpoint;
use mamic_util::rng::Rng;
use std::path::Path;
use tch::Device;

fn unit_box(dim: usize) -> GoalBox {
    GoalBox::new(vec![-1.0; dim], vec![1.0; dim]).unwrap()
}

/// Pools of 3-D achieved and desired goals (two blobs).
fn pools() -> (Vec<f32>, Vec<f32>) {
    let mut rng = Rng::new(5);
    let mut blob = |centre: f64| -> Vec<f32> {
        (0..300 * 3)
            .map(|_| (centre + 0.1 * rng.normal()) as f32)
            .collect()
    };
    (blob(-0.4), blob(0.4))
}

fn gan(seed: u64) -> GoalGan {
    // One libtorch thread: the tests run side by side on few cores.
    tch::set_num_threads(1);
    GoalGan::new(&GoalGanConfig::default(), unit_box(3), seed, Device::Cpu).unwrap()
}

fn bits(values: &[f32]) -> Vec<u32> {
    values.iter().map(|v| v.to_bits()).collect()
}

#[test]
fn the_same_seed_gives_the_same_goals_and_losses_and_another_seed_others() {
    let (achieved, desired) = pools();
    // Both CPU product libraries where the `gemm` crate runs here.
    let mut libraries = vec![false];
    if mamic_nn::cpu_gemm::gemm_crate_runs_here() {
        libraries.push(true);
    }
    for gemm_crate in libraries {
        let run = |seed: u64| {
            let mut gan = gan(seed);
            gan.use_gemm_crate(gemm_crate);
            let before = gan.sample(50);
            let first = gan.train(&achieved, &desired, 0.3, 40).unwrap();
            let second = gan.train(&achieved, &desired, 0.7, 40).unwrap();
            (bits(&before), first, second, bits(&gan.sample(50)))
        };
        let (a, b, c) = (run(11), run(11), run(12));
        // Goals bit for bit, losses exactly (f64 equality).
        assert_eq!(a, b, "gemm crate: {gemm_crate}");
        assert_eq!(a.1.iterations, 40);
        assert_ne!(a.0, c.0);
        assert_ne!(a.1, c.1);
        assert_ne!(a.2, c.2);
        assert_ne!(a.3, c.3);
    }
}

#[test]
fn a_saved_gan_continues_bit_for_bit_after_loading() {
    let (achieved, desired) = pools();
    let mut original = gan(21);
    original.train(&achieved, &desired, 0.2, 60).unwrap();
    let mut checkpoint = Checkpoint::new();
    original.save_into(&mut checkpoint, "gan");
    // Through the file format (safetensors bytes, integrity-checked), not just in memory.
    let checkpoint = Checkpoint::from_bytes(&checkpoint.to_bytes()).unwrap();
    let path = Path::new("in-memory.safetensors");
    // Loaded into a GAN of another seed (other weights, other random state) ...
    let mut loaded = gan(99);
    loaded.load_from(&checkpoint, "gan", path).unwrap();
    // ... and rebuilt from the checkpoint alone.
    let mut rebuilt = GoalGan::from_checkpoint(&checkpoint, "gan", path, Device::Cpu).unwrap();
    assert_eq!(loaded.iterations_trained(), 60);
    assert_eq!(rebuilt.bounds(), original.bounds());
    let mut continued = Vec::new();
    for gan in [&mut original, &mut loaded, &mut rebuilt] {
        let samples = gan.sample(20);
        let losses = gan.train(&achieved, &desired, 0.6, 30).unwrap();
        continued.push((bits(&samples), losses, bits(&gan.sample(40))));
    }
    assert_eq!(continued[0], continued[1]);
    assert_eq!(continued[0], continued[2]);
    // The whole state agrees too (networks, Adam moments and steps, random state, box).
    let saved = |gan: &GoalGan| {
        let mut ck = Checkpoint::new();
        gan.save_into(&mut ck, "gan");
        ck
    };
    assert_eq!(saved(&original), saved(&loaded));
    assert_eq!(saved(&original), saved(&rebuilt));
}

#[test]
fn a_checkpoint_of_another_shape_is_refused_and_leaves_the_gan_unchanged() {
    let mut checkpoint = Checkpoint::new();
    gan(1).save_into(&mut checkpoint, "gan");
    let path = Path::new("x.safetensors");
    let mut two_d = GoalGan::new(&GoalGanConfig::default(), unit_box(2), 3, Device::Cpu).unwrap();
    let err = two_d.load_from(&checkpoint, "gan", path).unwrap_err();
    assert!(err.message.contains("3-dimensional"), "{err}");
    let narrow = GoalGanConfig {
        discriminator_hidden_units: 64,
        ..GoalGanConfig::default()
    };
    let mut other = GoalGan::new(&narrow, unit_box(3), 3, Device::Cpu).unwrap();
    let mut twin = GoalGan::new(&narrow, unit_box(3), 3, Device::Cpu).unwrap();
    let err = other.load_from(&checkpoint, "gan", path).unwrap_err();
    assert!(err.message.contains("discriminator"), "{err}");
    assert_eq!(bits(&other.sample(10)), bits(&twin.sample(10)));
    let err = other.load_from(&checkpoint, "missing", path).unwrap_err();
    assert!(err.message.contains("missing"), "{err}");
}

#[test]
fn generated_goals_stay_inside_the_box_even_when_the_targets_lie_outside() {
    // An off-centre box of very unequal widths, and desired goals two widths beyond its
    // upper corner: G is driven to saturate its tanh, where mid + half * 1 may round
    // past hi.
    let (lo, hi) = (vec![0.0f32, 10.0, -5.0], vec![0.001f32, 20.0, -4.99]);
    let bounds = GoalBox::new(lo.clone(), hi.clone()).unwrap();
    let mut gan = GoalGan::new(&GoalGanConfig::default(), bounds.clone(), 4, Device::Cpu).unwrap();
    let corner: Vec<f32> = (0..3).map(|i| hi[i] + 2.0 * (hi[i] - lo[i])).collect();
    let far = corner.repeat(10);
    let inside = |goals: &[f32]| goals.chunks_exact(3).all(|g| bounds.contains(g));
    assert!(inside(&gan.sample(500)));
    gan.train(&[], &far, 1.0, 300).unwrap();
    let goals = gan.sample(2000);
    assert!(inside(&goals));
    // It did saturate: the goals crowd the upper corner.
    let top = goals
        .chunks_exact(3)
        .filter(|g| (0..3).all(|i| g[i] > hi[i] - 0.01 * (hi[i] - lo[i])))
        .count();
    assert!(top > 1900, "{top} of 2000 goals near hi");
    let tensor = gan.sample_tensor(7);
    assert_eq!(tensor.size(), vec![7, 3]);
    assert!(gan.sample(0).is_empty());

    // With a margin G reaches beyond the box and the clamp puts its goals on the faces:
    // here, exactly on the upper corner.
    let wide = GoalGanConfig {
        margin: 0.25,
        ..GoalGanConfig::default()
    };
    let mut gan = GoalGan::new(&wide, bounds.clone(), 4, Device::Cpu).unwrap();
    assert!(inside(&gan.sample(500)));
    gan.train(&[], &far, 1.0, 300).unwrap();
    let goals = gan.sample(2000);
    assert!(inside(&goals));
    let on_corner = goals
        .chunks_exact(3)
        .filter(|g| (0..3).all(|i| g[i] == hi[i]))
        .count();
    assert!(on_corner > 1900, "{on_corner} of 2000 goals on hi");
}

#[test]
fn a_margin_widens_g_s_reach_around_the_box_s_centre() {
    // Before training, the same weights (same seed) give u = tanh(G(z)); goals are
    // mid + reach u, so those inside the box scale by 1 + margin about the centre.
    let (lo, hi) = (vec![1.0f32, 0.4, 0.42], vec![1.5f32, 1.1, 0.87]);
    let bounds = GoalBox::new(lo.clone(), hi.clone()).unwrap();
    let plain = GoalGan::new(&GoalGanConfig::default(), bounds.clone(), 8, Device::Cpu);
    let wide = GoalGanConfig {
        margin: 0.5,
        ..GoalGanConfig::default()
    };
    let wide = GoalGan::new(&wide, bounds, 8, Device::Cpu);
    let (plain, wide) = (plain.unwrap().sample(200), wide.unwrap().sample(200));
    let mut compared = 0;
    for (k, (p, w)) in plain.iter().zip(&wide).enumerate() {
        let (l, h) = (lo[k % 3], hi[k % 3]);
        let mid = (l + h) / 2.0;
        let expected = mid + 1.5 * (p - mid);
        if expected > l && expected < h {
            assert!(
                (w - expected).abs() < 1e-5 * (h - l),
                "{w} against {expected}"
            );
            compared += 1;
        } else {
            assert!(*w == l || *w == h, "{w} outside the box is clamped onto it");
        }
    }
    assert!(compared > 100, "only {compared} goals inside");
}

#[test]
fn a_checkpoint_of_another_discriminator_activation_is_refused() {
    let mut checkpoint = Checkpoint::new();
    gan(1).save_into(&mut checkpoint, "gan");
    let leaky = GoalGanConfig {
        discriminator_activation: HiddenActivation::LeakyRelu,
        ..GoalGanConfig::default()
    };
    let mut other = GoalGan::new(&leaky, unit_box(3), 3, Device::Cpu).unwrap();
    let before = bits(&other.sample(10));
    let mut other = GoalGan::new(&leaky, unit_box(3), 3, Device::Cpu).unwrap();
    let err = other
        .load_from(&checkpoint, "gan", Path::new("x.safetensors"))
        .unwrap_err();
    assert!(err.message.contains("hidden activation is relu;"), "{err}");
    assert!(err.message.contains("config has leaky_relu"), "{err}");
    assert_eq!(bits(&other.sample(10)), before);
    // A leaky GAN's own checkpoint loads.
    let mut saved = Checkpoint::new();
    other.save_into(&mut saved, "gan");
    let mut again = GoalGan::new(&leaky, unit_box(3), 4, Device::Cpu).unwrap();
    again
        .load_from(&saved, "gan", Path::new("y.safetensors"))
        .unwrap();
    assert_eq!(bits(&again.sample(10)), bits(&other.sample(10)));
}

#[test]
fn a_checkpoint_from_before_the_activation_option_loads_as_relu() {
    let mut checkpoint = Checkpoint::new();
    let saved = gan(1);
    saved.save_into(&mut checkpoint, "gan");
    let path = Path::new("old.safetensors");
    let mut meta: serde_json::Value = checkpoint.meta(path, "gan").unwrap();
    let config = meta["config"].as_object_mut().unwrap();
    assert_eq!(
        config.remove("discriminator_activation"),
        Some("relu".into())
    );
    checkpoint.put_meta("gan", meta);
    let mut loaded = gan(2);
    loaded.load_from(&checkpoint, "gan", path).unwrap();
    assert_eq!(bits(&loaded.sample(10)), bits(&gan(1).sample(10)));
}

#[test]
fn a_checkpoint_of_another_margin_is_refused() {
    let mut checkpoint = Checkpoint::new();
    gan(1).save_into(&mut checkpoint, "gan");
    let wide = GoalGanConfig {
        margin: 0.25,
        ..GoalGanConfig::default()
    };
    let mut other = GoalGan::new(&wide, unit_box(3), 3, Device::Cpu).unwrap();
    let before = bits(
        &GoalGan::new(&wide, unit_box(3), 3, Device::Cpu)
            .unwrap()
            .sample(10),
    );
    let err = other
        .load_from(&checkpoint, "gan", Path::new("x.safetensors"))
        .unwrap_err();
    // Both margins, each where it belongs ("margin 0" alone would match "margin 0.25").
    assert!(err.message.contains("trained with margin 0;"), "{err}");
    assert!(err.message.contains("this one has margin 0.25"), "{err}");
    assert_eq!(bits(&other.sample(10)), before);
}

/// The field an error names.
fn field(err: GoalGanError) -> String {
    match err {
        GoalGanError::Config { field, .. } => field,
        other => panic!("not a config error: {other}"),
    }
}

#[test]
fn config_errors_name_the_field_and_its_value() {
    assert!(GoalGanConfig::default().validate().is_ok());
    let defaults = GoalGanConfig::default();
    let cases: Vec<(GoalGanConfig, &str, &str)> = vec![
        (
            GoalGanConfig {
                batch_size: 0,
                ..defaults.clone()
            },
            "batch_size",
            "0",
        ),
        (
            GoalGanConfig {
                noise_size: 0,
                ..defaults.clone()
            },
            "noise_size",
            "0",
        ),
        (
            GoalGanConfig {
                generator_hidden_units: 0,
                ..defaults.clone()
            },
            "generator_hidden_units",
            "0",
        ),
        (
            GoalGanConfig {
                discriminator_hidden_units: 0,
                ..defaults.clone()
            },
            "discriminator_hidden_units",
            "0",
        ),
        (
            GoalGanConfig {
                generator_hidden_layers: 0,
                ..defaults.clone()
            },
            "generator_hidden_layers",
            "0",
        ),
        (
            GoalGanConfig {
                discriminator_hidden_layers: 65,
                ..defaults.clone()
            },
            "discriminator_hidden_layers",
            "65",
        ),
        (
            GoalGanConfig {
                learning_rate: 0.0,
                ..defaults.clone()
            },
            "learning_rate",
            "0",
        ),
        (
            GoalGanConfig {
                learning_rate: -1e-3,
                ..defaults.clone()
            },
            "learning_rate",
            "-0.001",
        ),
        (
            GoalGanConfig {
                learning_rate: f64::NAN,
                ..defaults.clone()
            },
            "learning_rate",
            "NaN",
        ),
        (
            GoalGanConfig {
                learning_rate: f64::INFINITY,
                ..defaults.clone()
            },
            "learning_rate",
            "inf",
        ),
        (
            GoalGanConfig {
                adam_beta1: 1.0,
                ..defaults.clone()
            },
            "adam_beta1",
            "1",
        ),
        (
            GoalGanConfig {
                margin: -0.1,
                ..defaults.clone()
            },
            "margin",
            "-0.1",
        ),
        (
            GoalGanConfig {
                margin: 1.5,
                ..defaults.clone()
            },
            "margin",
            "1.5",
        ),
        (
            GoalGanConfig {
                margin: f64::NAN,
                ..defaults.clone()
            },
            "margin",
            "NaN",
        ),
    ];
    for (config, name, value) in cases {
        let err = config.validate().unwrap_err();
        let text = err.to_string();
        assert!(
            text.contains(&format!("`{name}`")) && text.contains(value),
            "{text}"
        );
        assert_eq!(field(err), name);
        // GoalGan::new refuses it the same way.
        let err = GoalGan::new(&config, unit_box(3), 0, Device::Cpu)
            .err()
            .unwrap();
        assert_eq!(field(err), name);
    }
    let boxes: [(Vec<f32>, Vec<f32>, &str); 5] = [
        (vec![0.0, 1.0], vec![1.0, 1.0], "lo[1]"),
        (vec![0.0, 2.0], vec![1.0, 1.0], "lo[1]"),
        (vec![f32::NAN], vec![1.0], "lo[0]"),
        (vec![0.0], vec![f32::INFINITY], "hi[0]"),
        (vec![0.0, 0.0], vec![1.0], "hi"),
    ];
    for (lo, hi, name) in boxes {
        let err = GoalBox::new(lo, hi).unwrap_err();
        assert!(err.to_string().contains(&format!("`{name}`")), "{err}");
        assert_eq!(field(err), name);
    }
    assert_eq!(field(GoalBox::new(vec![], vec![]).unwrap_err()), "lo");
}

#[test]
fn the_config_reads_from_partial_text_and_refuses_unknown_fields() {
    let config: GoalGanConfig = serde_json::from_str(r#"{"batch_size": 32}"#).unwrap();
    assert_eq!(
        config,
        GoalGanConfig {
            batch_size: 32,
            ..GoalGanConfig::default()
        }
    );
    let text = serde_json::to_string(&GoalGanConfig::default()).unwrap();
    let back: GoalGanConfig = serde_json::from_str(&text).unwrap();
    assert_eq!(back, GoalGanConfig::default());
    let err = serde_json::from_str::<GoalGanConfig>(r#"{"batch": 32}"#).unwrap_err();
    assert!(err.to_string().contains("batch"), "{err}");
    // The paper's values.
    let d = GoalGanConfig::default();
    assert_eq!(
        (
            d.noise_size,
            d.generator_hidden_layers,
            d.generator_hidden_units,
            d.discriminator_hidden_layers,
            d.discriminator_hidden_units,
            d.learning_rate,
            d.batch_size
        ),
        (4, 2, 128, 2, 256, 1e-3, 64)
    );
}

#[test]
fn a_non_finite_goal_gives_a_non_finite_loss_that_train_reports_without_stepping() {
    let (mut achieved, desired) = pools();
    for goal in achieved.chunks_exact_mut(3).step_by(2) {
        goal[1] = f32::NAN;
    }
    let mut gan = gan(8);
    gan.train(&pools().0, &desired, 0.0, 5).unwrap();
    match gan.train(&achieved, &desired, 0.0, 10) {
        Err(GoalGanError::NonFiniteLoss {
            network,
            value,
            iteration,
            iterations,
        }) => {
            assert_eq!(network, "discriminator");
            assert!(value.is_nan());
            assert_eq!((iteration, iterations), (0, 10));
        }
        other => panic!("expected a non-finite loss, got {other:?}"),
    }
    // No step was taken with the non-finite gradient: the networks stay finite and
    // training on clean goals goes on.
    assert_eq!(gan.iterations_trained(), 5);
    assert!(gan.sample(100).iter().all(|g| g.is_finite()));
    assert!(gan
        .train(&pools().0, &desired, 0.0, 5)
        .unwrap()
        .are_finite());
    // An infinite desired goal, with the weight alpha = 1 puts on it.
    let infinite = [f32::INFINITY, 0.0, 0.0].repeat(4);
    let err = gan.train(&[], &infinite, 1.0, 3).unwrap_err();
    assert!(
        matches!(
            err,
            GoalGanError::NonFiniteLoss {
                network: "discriminator",
                ..
            }
        ),
        "{err}"
    );
    assert!(err.to_string().contains("discriminator loss is"), "{err}");
    // ... and none where alpha gives the pool no weight: it is not read.
    assert!(gan.train(&pools().0, &infinite, 0.0, 3).is_ok());
}

#[test]
fn unusable_training_input_is_an_error() {
    let (achieved, desired) = pools();
    let mut gan = gan(2);
    let input_error = |result: Result<_, GoalGanError>| match result {
        Err(GoalGanError::Input(message)) => message,
        other => panic!("expected an input error, got {other:?}"),
    };
    let m = input_error(gan.train(&achieved, &desired, 1.5, 1));
    assert!(m.contains("alpha 1.5"), "{m}");
    assert!(input_error(gan.train(&achieved, &desired, f64::NAN, 1)).contains("alpha"));
    let m = input_error(gan.train(&achieved[..4], &desired, 0.5, 1));
    assert!(m.contains("achieved pool has 4 values"), "{m}");
    let m = input_error(gan.train(&achieved, &[], 0.5, 1));
    assert!(m.contains("desired pool is empty"), "{m}");
    assert!(input_error(gan.train(&achieved, &desired, 0.5, 0)).contains("0 iterations"));
    assert_eq!(gan.iterations_trained(), 0);
    // Empty pools are fine where alpha gives them no weight.
    assert!(gan.train(&achieved, &[], 0.0, 2).is_ok());
    assert!(gan.train(&[], &desired, 1.0, 2).is_ok());
}

#[test]
fn the_gan_learns_the_same_in_any_box() {
    // A scene-like box (metres, off the origin, unequal widths) and the unit box, with
    // the same pools mapped between them: the GANs agree up to float rounding, because
    // D sees goals in the box's own coordinates. Rounding differences grow as the two
    // train (the GAN's dynamics amplify them: measured 2e-7 of the box's width after 30
    // iterations, 8e-6 after 60, 4e-3 after 100), so compare after 50.
    const ITERS: usize = 50;
    let (lo, hi) = ([1.05f32, 0.4, 0.42], [1.55f32, 1.1, 0.9]);
    let scene = GoalBox::new(lo.to_vec(), hi.to_vec()).unwrap();
    let to_scene = |u: &[f32]| -> Vec<f32> {
        u.iter()
            .enumerate()
            .map(|(k, &v)| {
                let (l, h) = (lo[k % 3], hi[k % 3]);
                (l + h) / 2.0 + (h - l) / 2.0 * v
            })
            .collect()
    };
    let (achieved, desired) = pools();
    let mut unit = gan(31);
    let mut placed = GoalGan::new(&GoalGanConfig::default(), scene, 31, Device::Cpu).unwrap();
    let a = unit.train(&achieved, &desired, 0.4, ITERS).unwrap();
    let b = placed
        .train(&to_scene(&achieved), &to_scene(&desired), 0.4, ITERS)
        .unwrap();
    let expected = to_scene(&unit.sample(500));
    let got = placed.sample(500);
    let worst = expected
        .iter()
        .zip(&got)
        .enumerate()
        .map(|(k, (e, g))| ((e - g) / (hi[k % 3] - lo[k % 3])).abs())
        .fold(0.0f32, f32::max);
    println!("losses {a:?} and {b:?}; worst difference {worst} of the box's width");
    assert!(worst < 1e-4, "{worst}");
    assert!((a.discriminator - b.discriminator).abs() < 1e-4);
    assert!((a.generator - b.generator).abs() < 1e-4);
}
