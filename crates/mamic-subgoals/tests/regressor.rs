//! The regressor F: it fits known maps and generalises to held-out starts, more pairs
//! give smaller errors, the same seed gives the same network bit for bit, checkpoints
//! continue bit for bit, and bad input is an error, not a panic.
use mamic_nn::Checkpoint;
use mamic_subgoals::{RegressorConfig, SubgoalError, SubgoalRegressor};
use mamic_util::rng::Rng;
use std::path::Path;
use tch::Device;

/// `n` start states like a scene's: 3-D, around (1.3, 0.75, 0.42) within +-15 cm.
fn starts(n: usize, seed: u64) -> Vec<f32> {
    let mut rng = Rng::new(seed);
    let centre = [1.3, 0.75, 0.42];
    (0..n * 3)
        .map(|i| (centre[i % 3] + rng.uniform(-0.15, 0.15)) as f32)
        .collect()
}

/// A linear map of a start: a point 3 cm behind the start along a fixed direction,
/// mirrored in y and raised by a share of x (what a sub-goal near the object might be).
fn linear(s: &[f32]) -> Vec<f32> {
    let (x, y, z) = (s[0] as f64, s[1] as f64, s[2] as f64);
    vec![
        (0.8 * x + 0.2 * y - 0.03) as f32,
        (1.5 - y) as f32,
        (z + 0.3 * (x - 1.3)) as f32,
    ]
}

/// A smooth nonlinear map of a start.
fn nonlinear(s: &[f32]) -> Vec<f32> {
    let (x, y, z) = (s[0] as f64, s[1] as f64, s[2] as f64);
    vec![
        (1.3 + 0.1 * (8.0 * (x - 1.3)).sin()) as f32,
        (0.75 + 0.1 * (6.0 * (y - 0.75)).tanh() + 0.5 * (x - 1.3) * (z - 0.42) * 10.0) as f32,
        (0.42 + 2.0 * (y - 0.75).powi(2)) as f32,
    ]
}

fn targets(starts: &[f32], map: impl Fn(&[f32]) -> Vec<f32>) -> Vec<f32> {
    starts.chunks_exact(3).flat_map(map).collect()
}

fn regressor(seed: u64) -> SubgoalRegressor {
    // One libtorch thread: the tests run side by side on few cores.
    tch::set_num_threads(1);
    SubgoalRegressor::new(&RegressorConfig::default(), 3, 1, 3, seed, Device::Cpu).unwrap()
}

/// Mean distance to the targets when predicting the targets' mean (the error of a
/// network that learnt nothing but the standardisation).
fn baseline_error(targets: &[f32]) -> f64 {
    let n = targets.len() / 3;
    let mean: Vec<f64> = (0..3)
        .map(|j| {
            targets
                .iter()
                .skip(j)
                .step_by(3)
                .map(|&v| v as f64)
                .sum::<f64>()
                / n as f64
        })
        .collect();
    targets
        .chunks_exact(3)
        .map(|t| {
            t.iter()
                .zip(&mean)
                .map(|(&a, b)| (a as f64 - b).powi(2))
                .sum::<f64>()
                .sqrt()
        })
        .sum::<f64>()
        / n as f64
}

fn bits(values: &[f32]) -> Vec<u32> {
    values.iter().map(|v| v.to_bits()).collect()
}

/// Held-out mean distance after the paper's recipe (1000 iterations) on `n` pairs.
fn held_out_error(map: fn(&[f32]) -> Vec<f32>, n: usize) -> (f64, f64, f64) {
    let (train_x, test_x) = (starts(n, 1), starts(500, 2));
    let (train_y, test_y) = (targets(&train_x, map), targets(&test_x, map));
    let mut f = regressor(5);
    f.train(&train_x, &train_y).unwrap();
    let train = f.mean_distance_per_subgoal(&train_x, &train_y).unwrap();
    let test = f.mean_distance_per_subgoal(&test_x, &test_y).unwrap();
    (train[0], test[0], baseline_error(&test_y))
}

/// Measured (seed 5, 1000 pairs, 500 held out; the targets spread 14 cm and 8 cm about
/// their means): linear 6.7 mm on the training pairs, 7.0 mm held out; nonlinear 8.3
/// and 8.1 mm.
#[test]
fn f_fits_known_maps_and_generalises_to_held_out_starts() {
    for (name, map, bound) in [
        ("linear", linear as fn(&[f32]) -> Vec<f32>, 0.012),
        ("nonlinear", nonlinear, 0.015),
    ] {
        let (train, test, baseline) = held_out_error(map, 1000);
        assert!(
            test < bound && test < 0.15 * baseline,
            "{name}: held-out error {test} (bound {bound}, predicting the mean: {baseline})"
        );
        assert!(
            test < 1.3 * train + 1e-3,
            "{name}: held-out {test} against training {train}"
        );
    }
}

/// Measured held-out errors (linear map): 16.1 mm from 20 pairs, 8.9 mm from 200, 7.0
/// mm from 1000.
#[test]
fn more_training_pairs_give_a_smaller_held_out_error() {
    let errors: Vec<f64> = [20, 200, 1000]
        .iter()
        .map(|&n| held_out_error(linear, n).1)
        .collect();
    assert!(
        errors[0] > 1.5 * errors[2] && errors[0] > errors[1] && errors[1] > errors[2],
        "held-out errors from 20, 200, 1000 pairs: {errors:?}"
    );
}

#[test]
fn the_same_seed_gives_the_same_predictions_and_another_seed_others() {
    let x = starts(300, 8);
    let y = targets(&x, nonlinear);
    let probe = starts(20, 9);
    let run = |seed: u64| {
        let mut f = regressor(seed);
        let before = f.predict_batch(&probe);
        let report = f.train_for(&x, &y, 200).unwrap();
        (bits(&before), report, bits(&f.predict_batch(&probe)))
    };
    let (a, b, c) = (run(3), run(3), run(4));
    assert_eq!(a, b);
    assert_eq!(a.1.iterations, 200);
    assert_ne!(a.0, c.0);
    assert_ne!(a.1, c.1);
    assert_ne!(a.2, c.2);
    // One start, or many: the same numbers.
    let mut f = regressor(3);
    f.train_for(&x, &y, 200).unwrap();
    assert_eq!(bits(&f.predict(&probe[..3])), a.2[..3]);
}

#[test]
fn a_saved_regressor_predicts_and_continues_bit_for_bit_after_loading() {
    let x = starts(300, 10);
    let y = targets(&x, linear);
    let mut original = regressor(21);
    original.train_for(&x, &y, 150).unwrap();
    let mut checkpoint = Checkpoint::new();
    original.save_into(&mut checkpoint, "subgoals");
    // Through the file format (safetensors bytes, integrity-checked).
    let checkpoint = Checkpoint::from_bytes(&checkpoint.to_bytes()).unwrap();
    let path = Path::new("in-memory.safetensors");
    let mut loaded = regressor(99);
    loaded.load_from(&checkpoint, "subgoals", path).unwrap();
    let mut rebuilt =
        SubgoalRegressor::from_checkpoint(&checkpoint, "subgoals", path, Device::Cpu).unwrap();
    let probe = starts(50, 11);
    let expected = bits(&original.predict_batch(&probe));
    for f in [&loaded, &rebuilt] {
        assert_eq!(bits(&f.predict_batch(&probe)), expected);
        assert_eq!(f.iterations_trained(), 150);
        assert!(f.is_fitted());
        assert_eq!(f.standardisation(), original.standardisation());
    }
    // Training continues the same: Adam's moments and the batch draws were saved too,
    // and the standardisation stays the saved one (fitted on the first pairs).
    let (x2, y2) = (starts(100, 12), targets(&starts(100, 12), linear));
    let continued: Vec<_> = [&mut original, &mut loaded, &mut rebuilt]
        .into_iter()
        .map(|f| {
            let report = f.train_for(&x2, &y2, 100).unwrap();
            (report, bits(&f.predict_batch(&probe)))
        })
        .collect();
    assert_eq!(continued[0], continued[1]);
    assert_eq!(continued[0], continued[2]);

    // A fresh (unfitted) regressor saves and loads too.
    let fresh = regressor(5);
    let mut checkpoint = Checkpoint::new();
    fresh.save_into(&mut checkpoint, "f");
    let back = SubgoalRegressor::from_checkpoint(&checkpoint, "f", path, Device::Cpu).unwrap();
    assert!(!back.is_fitted());
    assert_eq!(
        bits(&back.predict_batch(&probe)),
        bits(&fresh.predict_batch(&probe))
    );

    // Sizes that differ are refused, and the regressor is left as it was.
    let mut other =
        SubgoalRegressor::new(&RegressorConfig::default(), 3, 2, 3, 0, Device::Cpu).unwrap();
    let before = bits(&other.predict_batch(&probe));
    let err = other.load_from(&checkpoint, "f", path).unwrap_err();
    assert!(err.message.contains("(3, 1, 3)"), "{err}");
    assert_eq!(bits(&other.predict_batch(&probe)), before);
}

#[test]
fn several_sub_goals_per_start_have_their_own_errors() {
    // K = 2: sub-goal 1 the linear map, sub-goal 2 the nonlinear one.
    let (x, x_test) = (starts(1000, 13), starts(300, 14));
    let both = |s: &[f32]| [linear(s), nonlinear(s)].concat();
    let (y, y_test) = (targets(&x, both), targets(&x_test, both));
    tch::set_num_threads(1);
    let mut f =
        SubgoalRegressor::new(&RegressorConfig::default(), 3, 2, 3, 1, Device::Cpu).unwrap();
    assert_eq!(f.output_dim(), 6);
    f.train(&x, &y).unwrap();
    assert_eq!(f.predict(&x_test[..3]).len(), 6);
    let errors = f.mean_distance_per_subgoal(&x_test, &y_test).unwrap();
    assert_eq!(errors.len(), 2);
    assert!(errors.iter().all(|&e| e < 0.02), "{errors:?}");
    // Each entry is its own sub-goal's mean distance.
    let predicted = f.predict_batch(&x_test);
    let second: f64 = predicted
        .chunks_exact(6)
        .zip(y_test.chunks_exact(6))
        .map(|(p, t)| {
            p[3..]
                .iter()
                .zip(&t[3..])
                .map(|(&a, &b)| (a as f64 - b as f64).powi(2))
                .sum::<f64>()
                .sqrt()
        })
        .sum::<f64>()
        / 300.0;
    assert!((errors[1] - second).abs() < 1e-9);
}

#[test]
fn the_standardisation_is_the_first_training_set_s_and_floored() {
    let mut f = regressor(2);
    assert!(!f.is_fitted());
    // Before training: the identity, and predictions are finite.
    assert!(f.predict(&[1.3, 0.75, 0.42]).iter().all(|v| v.is_finite()));
    // Starts whose z is constant: its deviation is floored at min_std.
    let x: Vec<f32> = [[1.0f32, 2.0, 0.5], [3.0, 6.0, 0.5]].concat();
    let y: Vec<f32> = [[0.0f32, 1.0, 2.0], [2.0, 1.0, 4.0]].concat();
    f.train_for(&x, &y, 5).unwrap();
    let st = f.standardisation();
    assert_eq!(st.input_mean, [2.0, 4.0, 0.5]);
    assert_eq!(st.input_std, [1.0, 2.0, 1e-3]);
    assert_eq!(st.output_mean, [1.0, 1.0, 3.0]);
    assert_eq!(st.output_std, [1.0, 1e-3, 1.0]);
    // A later call keeps them.
    f.train_for(&starts(10, 1), &targets(&starts(10, 1), linear), 5)
        .unwrap();
    assert_eq!(f.standardisation().input_mean, [2.0, 4.0, 0.5]);
}

#[test]
fn bad_input_is_an_error_and_divergence_is_reported() {
    let mut f = regressor(1);
    fn input_error<T: std::fmt::Debug>(r: Result<T, SubgoalError>) -> String {
        match r {
            Err(SubgoalError::Input(m)) => m,
            other => panic!("expected an input error, got {other:?}"),
        }
    }
    let m = input_error(f.train(&[1.0, 2.0], &[0.0, 0.0, 0.0]));
    assert!(m.contains("starts") && m.contains("input size 3"), "{m}");
    let m = input_error(f.train(&[], &[]));
    assert!(m.contains("starts"), "{m}");
    let m = input_error(f.train(&[1.0, 2.0, 3.0], &[0.0, 0.0]));
    assert!(m.contains("targets") && m.contains("need 3"), "{m}");
    let m = input_error(f.train(&[1.0, f32::NAN, 3.0], &[0.0, 0.0, 0.0]));
    assert!(m.contains("`starts` value 1 of row 0 is NaN"), "{m}");
    let m = input_error(f.train(&[1.0, 2.0, 3.0], &[0.0, f32::INFINITY, 0.0]));
    assert!(m.contains("targets"), "{m}");
    let m = input_error(f.train_for(&[1.0, 2.0, 3.0], &[0.0, 0.0, 0.0], 0));
    assert!(m.contains("0 iterations"), "{m}");
    let m = input_error(f.mean_distance_per_subgoal(&[1.0, 2.0, 3.0], &[0.0]));
    assert!(m.contains("targets"), "{m}");
    assert!(!f.is_fitted(), "failed calls fit nothing");

    // A learning rate that blows the network up: the first non-finite loss stops it.
    let config = RegressorConfig {
        learning_rate: 1e30,
        ..RegressorConfig::default()
    };
    let mut wild = SubgoalRegressor::new(&config, 3, 1, 3, 0, Device::Cpu).unwrap();
    let x = starts(100, 3);
    match wild.train_for(&x, &targets(&x, linear), 1000) {
        Err(SubgoalError::NonFiniteLoss {
            iteration,
            iterations: 1000,
            ..
        }) => assert_eq!(wild.iterations_trained(), iteration as u64),
        other => panic!("expected a non-finite loss, got {other:?}"),
    }
}

#[test]
#[should_panic(expected = "a start state of 2 values for input size 3")]
fn predict_panics_on_a_start_of_the_wrong_size() {
    regressor(0).predict(&[1.0, 2.0]);
}
