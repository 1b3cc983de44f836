//! The extraction on synthetic trajectories with known kinks: the signals as defined,
//! the peak at the kink (robust to small noise), non-maximum suppression, more K than
//! kinks, and the rule that picks a sub-goal's goal space.
use mamic_subgoals::{
    choose_peaks, extract, signals, ExtractionConfig, GoalTrajectory, ReadAt, SpaceRule,
    SubgoalError, SubgoalSpace,
};
use mamic_util::rng::Rng;

/// Flat 3-D states from a function of the state index.
fn path(states: usize, at: impl Fn(usize) -> [f64; 3]) -> Vec<f64> {
    (0..states).flat_map(at).collect()
}

/// Adds N(0, sigma^2) to every value.
fn noisy(values: &[f64], sigma: f64, seed: u64) -> Vec<f64> {
    let mut rng = Rng::new(seed);
    values.iter().map(|v| v + sigma * rng.normal()).collect()
}

const DESIRED: [f64; 3] = [1.45, 0.75, 0.42];

/// A block resting at (1.15, 0.75, 0.42) until state `k - 1`, then moving towards the
/// desired goal at 1 cm per step (state `k` is the first that differs) for 20 steps,
/// stopping 10 cm short of it. (Passing through its closest point to the goal would
/// spike too: there r_grad changes sign.)
fn block_starting_at(k: usize, states: usize) -> Vec<f64> {
    path(states, |t| {
        let moved = t.saturating_sub(k - 1).min(20) as f64 * 0.01;
        [1.15 + moved, 0.75, 0.42]
    })
}

fn trajectory<'a>(achieved: &'a [f64], other: Option<&'a [f64]>) -> GoalTrajectory<'a> {
    GoalTrajectory {
        dim: 3,
        achieved,
        desired: &DESIRED,
        other,
    }
}

#[test]
fn the_signals_are_the_documented_formulas() {
    // 1-D: achieved 0, 0, 1, 3, 3 against desired 0.
    let achieved = [0.0, 0.0, 1.0, 3.0, 3.0];
    let config = ExtractionConfig::default();
    let traj = GoalTrajectory {
        dim: 1,
        achieved: &achieved,
        desired: &[0.0],
        other: None,
    };
    let e = signals(&config, &traj).unwrap();
    assert_eq!(e.r_dense, vec![0.0, 0.0, 1.0, 9.0, 9.0]);
    assert_eq!(e.r_grad, vec![0.0, 0.0, 1.0, 8.0, 0.0]);
    let eps = config.epsilon;
    let expected = [0.0, 0.0, 1.0 / eps, 8.0 / (1.0 + eps), 0.0];
    for (got, want) in e.ratio.iter().zip(expected) {
        assert!(
            (got - want).abs() <= 1e-9 * want.abs().max(1.0),
            "{got} vs {want}"
        );
    }
    // Min-max over t >= 2: the minimum is ratio(4) = 0, the maximum ratio(2).
    assert_eq!(e.p[..2], [0.0, 0.0]);
    assert_eq!(e.p[2], 1.0);
    assert!((e.p[3] - expected[3] / expected[2]).abs() < 1e-12);
    assert_eq!(e.p[4], 0.0);
    assert!(e.peaks.is_empty(), "`signals` chooses no peaks");

    // The same with one desired goal per state.
    let per_state = [0.0; 5];
    let e2 = signals(
        &config,
        &GoalTrajectory {
            desired: &per_state,
            ..traj
        },
    )
    .unwrap();
    assert_eq!(e2.ratio, e.ratio);
}

#[test]
fn a_block_that_starts_moving_gives_its_peak_at_the_start_and_only_there() {
    let config = ExtractionConfig {
        num_subgoals: 3,
        ..ExtractionConfig::default()
    };
    for k in [3, 12, 30] {
        let clean = block_starting_at(k, 51);
        // Clean, and with 20 um of jitter (r_grad's noise then stays near 2e-5, below
        // the default noise floor).
        for (sigma, seed) in [(0.0, 0), (2e-5, 1), (2e-5, 2)] {
            let achieved = noisy(&clean, sigma, seed);
            let e = extract(&config, &trajectory(&achieved, None)).unwrap();
            // The spike is the first moved state; its vertex the last at rest.
            assert_eq!(e.peak_steps(), vec![k], "k {k} sigma {sigma}");
            let peak = &e.peaks[0];
            assert_eq!((peak.state, peak.rank, peak.p), (k - 1, 0, 1.0));
            assert!(!e.is_complete(), "one kink for K = 3: one peak");
            assert_eq!(e.subgoals().len(), 3);
            // No spike anywhere else: at rest the ratio is 0, in motion near 1, where
            // the block stops below 1.
            for (t, &r) in e.ratio.iter().enumerate() {
                if t < k || t > k + 21 {
                    assert_eq!(r, 0.0, "k {k} sigma {sigma} t {t}");
                } else if t > k {
                    assert!(r < 1.5, "k {k} sigma {sigma} t {t}: ratio {r}");
                }
            }
        }
    }
}

#[test]
fn larger_noise_needs_a_higher_floor_and_then_the_kink_is_still_found() {
    let clean = block_starting_at(20, 51);
    // 1 mm of jitter: |r_grad| noise about 2 * 0.3 * 1.4e-3 = 8e-4 at rest.
    let achieved = noisy(&clean, 1e-3, 7);
    let loud = ExtractionConfig {
        num_subgoals: 3,
        ..ExtractionConfig::default()
    };
    let quiet = ExtractionConfig {
        noise_floor: 4e-3,
        ..loud.clone()
    };
    let e = extract(&loud, &trajectory(&achieved, None)).unwrap();
    assert!(
        e.peaks.len() > 1,
        "with the default floor the jitter at rest makes spikes: {:?}",
        e.peak_steps()
    );
    let e = extract(&quiet, &trajectory(&achieved, None)).unwrap();
    let top = e.peaks.iter().find(|p| p.rank == 0).unwrap();
    assert!(
        top.step.abs_diff(20) <= 1,
        "the highest peak {} is within one step of the kink",
        top.step
    );
}

#[test]
fn a_speed_up_and_a_turn_are_found_at_their_vertex() {
    let config = ExtractionConfig::default();
    // Moving away from the desired goal at 5 mm per step, then at 15 mm from state 25.
    let k = 25;
    let speed_up = path(51, |t| {
        let x = if t <= k {
            0.005 * t as f64
        } else {
            0.005 * k as f64 + 0.015 * (t - k) as f64
        };
        [DESIRED[0] + 0.1 + x, DESIRED[1], DESIRED[2]]
    });
    // Moving sideways (away from the goal) at 5 mm per step, then turning straight
    // towards it at 1 cm per step at state 20.
    let k2 = 20;
    let turn = path(41, |t| {
        let side = 0.02 + 0.005 * t.min(k2) as f64;
        let towards = 0.01 * t.saturating_sub(k2) as f64;
        [DESIRED[0] - 0.3 + towards, DESIRED[1] + side, DESIRED[2]]
    });
    for (name, achieved, kink) in [("speed-up", speed_up, k), ("turn", turn, k2)] {
        let e = extract(&config, &trajectory(&achieved, None)).unwrap();
        assert_eq!(e.peaks.len(), 1, "{name}: {:?}", e.peak_steps());
        assert_eq!(e.peaks[0].state, kink, "{name}");
        assert_eq!(e.peaks[0].step, kink + 1, "{name}");
        assert_eq!(
            e.peaks[0].achieved,
            achieved[3 * kink..3 * kink + 3],
            "{name}"
        );
        // Read at the spike instead: one state later.
        let at_spike = ExtractionConfig {
            read_at: ReadAt::Spike,
            ..config.clone()
        };
        let e = extract(&at_spike, &trajectory(&achieved, None)).unwrap();
        assert_eq!(e.peaks[0].state, kink + 1, "{name}");
    }
}

#[test]
fn non_maximum_suppression_keeps_peaks_apart_and_takes_the_highest_first() {
    // Local maxima at 4 (5.0), 6 (4.5), 12 (3.0), 14 (9.0); 5 is no local maximum.
    let mut ratio = vec![0.0; 20];
    for (t, r) in [
        (4, 5.0),
        (5, 4.0),
        (6, 4.5),
        (12, 3.0),
        (14, 9.0),
        (15, 1.0),
    ] {
        ratio[t] = r;
    }
    assert_eq!(choose_peaks(&ratio, 2.0, 1, 10), vec![14, 4, 6, 12]);
    assert_eq!(choose_peaks(&ratio, 2.0, 3, 10), vec![14, 4]);
    assert_eq!(choose_peaks(&ratio, 2.0, 2, 10), vec![14, 4, 6, 12]);
    assert_eq!(choose_peaks(&ratio, 2.0, 3, 1), vec![14]);
    assert_eq!(choose_peaks(&ratio, 4.6, 1, 10), vec![14, 4]);
    // Equal heights: the earlier step first.
    let flat = [0.0, 0.0, 3.0, 0.0, 3.0, 0.0];
    assert_eq!(choose_peaks(&flat, 2.0, 1, 1), vec![2]);

    // On random ratios: at most K, pairwise apart, each a local maximum above the
    // threshold, and none left out that NMS would have let in.
    let mut rng = Rng::new(3);
    for trial in 0..200 {
        let n = 2 + rng.below(80);
        let ratio: Vec<f64> = (0..n)
            .map(|_| {
                if rng.unit() < 0.3 {
                    0.0
                } else {
                    10.0 * rng.unit()
                }
            })
            .collect();
        let (sep, k) = (1 + rng.below(8), 1 + rng.below(6));
        let chosen = choose_peaks(&ratio, 2.0, sep, k);
        assert!(chosen.len() <= k, "trial {trial}");
        for (i, &a) in chosen.iter().enumerate() {
            assert!(ratio[a] >= 2.0 && ratio[a] > ratio[a - 1]);
            assert!(a + 1 == n || ratio[a] >= ratio[a + 1]);
            for &b in &chosen[i + 1..] {
                assert!(a.abs_diff(b) >= sep, "trial {trial}: {chosen:?} sep {sep}");
                assert!(ratio[a] >= ratio[b], "trial {trial}: highest first");
            }
        }
        if chosen.len() < k {
            let all = choose_peaks(&ratio, 2.0, 1, n);
            for t in all {
                assert!(
                    chosen.iter().any(|&c| c.abs_diff(t) < sep),
                    "trial {trial}: peak {t} was free but left out of {chosen:?}"
                );
            }
        }
    }
}

#[test]
fn stop_and_go_strokes_give_one_peak_per_stroke_apart_by_the_separation() {
    // The block moves for 4 steps from states 5, 11, 17, 23, 29 (strokes 6 apart).
    let starts = [5usize, 11, 17, 23, 29];
    let achieved = path(51, |t| {
        let moved: usize = starts.iter().map(|&s| t.saturating_sub(s - 1).min(4)).sum();
        [1.0 + 0.01 * moved as f64, 0.75, 0.42]
    });
    let config = |k: usize, sep: usize| ExtractionConfig {
        num_subgoals: k,
        min_separation: sep,
        ..ExtractionConfig::default()
    };
    let e = extract(&config(5, 3), &trajectory(&achieved, None)).unwrap();
    assert_eq!(e.peak_steps(), starts.to_vec());
    assert!(e.is_complete());
    // Ranks follow the heights: the block nears the goal, so later strokes change the
    // distance less and spike lower.
    let ranks: Vec<usize> = e.peaks.iter().map(|p| p.rank).collect();
    assert_eq!(ranks, vec![0, 1, 2, 3, 4]);
    // A separation of 7 lets only every other stroke in.
    let e = extract(&config(5, 7), &trajectory(&achieved, None)).unwrap();
    assert_eq!(e.peak_steps(), vec![5, 17, 29]);
    // More K than strokes: the five, no more, and no panic.
    let e = extract(&config(12, 1), &trajectory(&achieved, None)).unwrap();
    assert_eq!(e.peak_steps(), starts.to_vec());
    assert!(!e.is_complete());
}

#[test]
fn trajectories_without_kinks_or_too_short_give_no_peaks() {
    let config = ExtractionConfig {
        num_subgoals: 4,
        ..ExtractionConfig::default()
    };
    let still = path(51, |_| [1.2, 0.7, 0.42]);
    let steady = path(51, |t| [1.2 + 0.002 * t as f64, 0.7, 0.42]);
    let short = path(2, |t| [1.2 + 0.1 * t as f64, 0.7, 0.42]);
    for (name, achieved) in [("still", &still), ("steady", &steady), ("short", &short)] {
        let e = extract(&config, &trajectory(achieved, None)).unwrap();
        assert!(e.peaks.is_empty(), "{name}: {:?}", e.peak_steps());
        assert!(e.subgoals().is_empty());
        assert!(e.p.iter().all(|p| (0.0..=1.0).contains(p)), "{name}");
    }
    assert!(extract(&config, &trajectory(&still, None))
        .unwrap()
        .p
        .iter()
        .all(|&p| p == 0.0));
}

/// A gripper that travels to the block at (1.2, 0.75, 0.42) from 20 cm behind it (1 cm
/// per step), pushes it along x from state `contact` (the block's first moved state),
/// and after state `turn` pushes it along -y, towards the goal (1.4, 0.3).
fn push_with_turn(contact: usize, turn: usize) -> (Vec<f64>, Vec<f64>) {
    let block_x =
        |t: usize| 1.2 + 0.01 * t.saturating_sub(contact - 1).min(turn - contact + 1) as f64;
    let block_y = |t: usize| 0.75 - 0.01 * t.saturating_sub(turn) as f64;
    let achieved = path(51, |t| [block_x(t), block_y(t), 0.42]);
    let gripper = path(51, |t| {
        if t < contact {
            [1.2 - 0.03 - 0.01 * (contact - 1 - t) as f64, 0.75, 0.42]
        } else {
            [block_x(t) - 0.03, block_y(t), 0.42]
        }
    });
    (achieved, gripper)
}

#[test]
fn the_sub_goal_is_the_gripper_before_the_block_moves_and_the_block_after() {
    let (contact, turn) = (15, 30);
    let (achieved, gripper) = push_with_turn(contact, turn);
    let config = ExtractionConfig {
        num_subgoals: 2,
        ..ExtractionConfig::default()
    };
    let traj = GoalTrajectory {
        dim: 3,
        achieved: &achieved,
        desired: &[1.4, 0.3, 0.42],
        other: Some(&gripper),
    };
    let e = extract(&config, &traj).unwrap();
    assert_eq!(e.peak_steps(), vec![contact, turn + 1]);
    let (first, second) = (&e.peaks[0], &e.peaks[1]);
    let row = |values: &[f64], t: usize| values[3 * t..3 * t + 3].to_vec();
    // At contact the block has not moved yet (its vertex is its last state at rest):
    // the gripper's value, 3 cm behind the block's centre.
    assert!(!first.achieved_moved);
    assert_eq!(first.space, SubgoalSpace::Other);
    assert_eq!(first.subgoal, row(&gripper, contact - 1));
    assert_eq!(first.other.as_ref().unwrap(), &first.subgoal);
    assert_eq!(first.achieved, row(&achieved, contact - 1));
    // At the turn the block has moved: the block's value.
    assert!(second.achieved_moved);
    assert_eq!(second.space, SubgoalSpace::Achieved);
    assert_eq!(second.subgoal, row(&achieved, turn));
    assert_eq!(
        e.subgoals(),
        [first.subgoal.clone(), second.subgoal.clone()].concat()
    );

    // The fixed rules, and the rule without a second space.
    for (rule, space) in [
        (SpaceRule::Achieved, SubgoalSpace::Achieved),
        (SpaceRule::Other, SubgoalSpace::Other),
    ] {
        let fixed = ExtractionConfig {
            space_rule: rule,
            ..config.clone()
        };
        let e = extract(&fixed, &traj).unwrap();
        assert!(e.peaks.iter().all(|p| p.space == space), "{rule:?}");
    }
    let alone = GoalTrajectory {
        other: None,
        ..traj
    };
    let e = extract(&config, &alone).unwrap();
    assert!(e.peaks.iter().all(|p| p.space == SubgoalSpace::Achieved));
    assert!(e.peaks.iter().all(|p| p.other.is_none()));
    let other_rule = ExtractionConfig {
        space_rule: SpaceRule::Other,
        ..config.clone()
    };
    assert!(matches!(
        extract(&other_rule, &alone),
        Err(SubgoalError::Input(m)) if m.contains("second goal space")
    ));

    // A move below the threshold does not count: with a 50 cm threshold the block has
    // not "moved" at the turn either (it is 16 cm from its start there).
    let lenient = ExtractionConfig {
        move_threshold: 0.5,
        ..config.clone()
    };
    let e = extract(&lenient, &traj).unwrap();
    assert!(e.peaks.iter().all(|p| p.space == SubgoalSpace::Other));
}

#[test]
fn unusable_input_is_an_error_that_says_what() {
    let config = ExtractionConfig::default();
    let good = block_starting_at(5, 11);
    let input_error = |traj: GoalTrajectory| match extract(&config, &traj) {
        Err(SubgoalError::Input(message)) => message,
        other => panic!("expected an input error, got {other:?}"),
    };
    let m = input_error(GoalTrajectory {
        achieved: &good[..10],
        ..trajectory(&good, None)
    });
    assert!(m.contains("achieved") && m.contains("10 values"), "{m}");
    let m = input_error(GoalTrajectory {
        desired: &[1.0, 2.0],
        ..trajectory(&good, None)
    });
    assert!(m.contains("desired"), "{m}");
    let short_other = vec![0.0; 9];
    let m = input_error(trajectory(&good, Some(&short_other)));
    assert!(m.contains("other"), "{m}");
    let mut bad = good.clone();
    bad[3 * 4 + 1] = f64::NAN;
    let m = input_error(trajectory(&bad, None));
    assert!(m.contains("value 1 of state 4") && m.contains("NaN"), "{m}");
    let m = input_error(GoalTrajectory {
        dim: 0,
        ..trajectory(&good, None)
    });
    assert!(m.contains("dim"), "{m}");
    // A config out of range is the config's error.
    let bad_config = ExtractionConfig {
        epsilon: 0.0,
        ..config.clone()
    };
    assert!(matches!(
        extract(&bad_config, &trajectory(&good, None)),
        Err(SubgoalError::Config { field, .. }) if field == "epsilon"
    ));
}
