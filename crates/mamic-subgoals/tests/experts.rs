//! The extraction and F on mamic-sim's scripted experts (a dev-dependency: the crate
//! itself knows nothing of robots). Observations: 0..3 the gripper, 3..6 the object,
//! 25..28 the receptor (receptor scene); achieved goal = the object.
//!
//! Measured figures are in each test's doc; each test prints its own.
use mamic_sim::{expert::expert_for, run_episode, FetchEnv, SceneConfig, SceneKind, Trajectory};
use mamic_subgoals::{
    extract, Demonstration, Extraction, ExtractionConfig, RegressorConfig, SubgoalRegressor,
    SubgoalSpace,
};
use tch::Device;

fn episodes(kind: SceneKind, seeds: std::ops::Range<u64>) -> Vec<Trajectory> {
    let mut env = FetchEnv::new(SceneConfig::new(kind));
    let mut expert = expert_for(kind);
    seeds
        .map(|seed| run_episode(&mut env, expert.as_mut(), seed).unwrap())
        .collect()
}

fn distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}

/// One episode as the extraction reads it, with the gripper (observation 0..3) as the
/// second goal space.
fn demonstration(t: &Trajectory) -> Demonstration {
    Demonstration::from_rows(
        &t.observations,
        &t.achieved_goals,
        &t.desired_goals,
        Some(0..3),
    )
    .unwrap()
}

/// The extraction of one episode.
fn extract_episode(config: &ExtractionConfig, t: &Trajectory) -> Extraction {
    extract(config, &demonstration(t).trajectory()).unwrap()
}

/// The first state where the object is more than 1 mm from its start, if any.
fn onset(t: &Trajectory) -> Option<usize> {
    let start = t.achieved_goals[0];
    t.achieved_goals
        .iter()
        .position(|g| distance(g, &start) > 1e-3)
}

/// How the first peak (in time) of each of 50 episodes of a scene relates to the
/// object's first move, with three sub-goals and default settings otherwise.
struct FirstSpikes {
    /// Episodes where the object moves (more than 1 mm).
    moving: usize,
    /// ... whose first peak is within one step of that move, with its sub-goal within 7
    /// cm of the object's start.
    at_contact: usize,
    /// ... of which the sub-goal is the gripper's value (the object had not moved).
    gripper_space: usize,
    /// ... whose highest peak is that first peak.
    highest_first: usize,
    /// The largest distance from the object's start to the gripper at the first peak's
    /// vertex (its sub-goal) and at the spike one state later, over `at_contact`.
    worst_vertex: f64,
    worst_spike: f64,
    /// Episodes whose object never moves and which have no peak.
    still_without_peaks: usize,
}

fn first_spikes(kind: SceneKind) -> FirstSpikes {
    let config = ExtractionConfig {
        num_subgoals: 3,
        ..ExtractionConfig::default()
    };
    let mut r = FirstSpikes {
        moving: 0,
        at_contact: 0,
        gripper_space: 0,
        highest_first: 0,
        worst_vertex: 0.0,
        worst_spike: 0.0,
        still_without_peaks: 0,
    };
    for t in episodes(kind, 0..50) {
        let e = extract_episode(&config, &t);
        let Some(k) = onset(&t) else {
            if e.peaks.is_empty() {
                r.still_without_peaks += 1;
            }
            continue;
        };
        r.moving += 1;
        let Some(first) = e.peaks.first() else {
            println!(
                "{kind:?} seed {}: the object moves from state {k}, no peak",
                t.seed
            );
            continue;
        };
        let start = &t.achieved_goals[0];
        // The sub-goal is the gripper at the vertex, the last state before the object
        // moves; the spike is one state later.
        let at_vertex = distance(&first.subgoal, start);
        let at_spike = distance(&t.observations[first.step][0..3], start);
        if first.step.abs_diff(k) <= 1 && at_vertex < 0.07 {
            r.at_contact += 1;
            if first.space == SubgoalSpace::Other {
                r.gripper_space += 1;
            }
            r.worst_vertex = r.worst_vertex.max(at_vertex);
            r.worst_spike = r.worst_spike.max(at_spike);
        } else {
            println!(
                "{kind:?} seed {}: the object moves from state {k}; {first:?}",
                t.seed
            );
        }
        if first.rank == 0 {
            r.highest_first += 1;
        }
    }
    println!(
        "{kind:?}: the first peak is at the contact in {} of {} episodes where the object \
         moves ({} in the gripper's space); sub-goal to the object's start at most {:.4} m \
         (at the vertex), gripper to it at the spike at most {:.4} m; the highest peak is \
         the first in {}; {} still episodes without peaks",
        r.at_contact,
        r.moving,
        r.gripper_space,
        r.worst_vertex,
        r.worst_spike,
        r.highest_first,
        r.still_without_peaks
    );
    r
}

/// Push, 50 seeds: in every episode where the block moves (49), the first peak in time
/// is at the step the block starts moving (exactly: the spike is its first moved
/// state), its sub-goal is the gripper's position at the vertex (the block had not
/// moved yet), at most 6.6 cm from the block's start (half-width 2.5 cm plus up to one
/// step of travel); at the spike the gripper is at most 4.0 cm from it. Seed 20 starts
/// within 5 mm of its goal: the block never moves and there is no peak. With one
/// sub-goal (K = 1) the single peak is the first contact in only 39 of 49 episodes: the
/// expert pushes in strokes, and a later stroke from rest can spike higher.
#[test]
fn on_push_the_first_spike_is_where_the_gripper_meets_the_block() {
    let r = first_spikes(SceneKind::Push);
    assert_eq!((r.at_contact, r.gripper_space, r.moving), (49, 49, 49));
    assert!(r.worst_vertex < 0.07 && r.worst_spike < 0.045);
    assert_eq!(r.highest_first, 39);
    assert_eq!(r.still_without_peaks, 1);
}

/// The same on the other object scenes. Measured: slide 49 of 50 (seed 17's puck
/// creeps off at 1 mm per step, its gradient below the noise floor: no peak; the slide
/// expert comes down onto the puck from above, its sub-goal at most 6.6 cm from the
/// puck's centre); pick-and-place 46 of 50 and receptor 49 of 50 (sub-goals within 1.3
/// cm of the block's start: the gripper holds it; the misses: a nudge while the fingers
/// close, 2-3 steps before the lift, or a lift that barely changes the distance to the
/// goal, so that the spike comes when the block is carried off; in 14 of the 46
/// pick-and-place hits the spike comes one step into the lift, so that the sub-goal is
/// the block's position, 1.3 cm above its start).
#[test]
fn on_slide_pick_and_place_and_receptor_the_first_spike_is_mostly_the_first_contact() {
    for (kind, at_least) in [
        (SceneKind::Slide, 49),
        (SceneKind::PickAndPlace, 46),
        (SceneKind::Receptor, 49),
    ] {
        let r = first_spikes(kind);
        assert!(
            r.at_contact >= at_least,
            "{kind:?}: {} of {}",
            r.at_contact,
            r.moving
        );
    }
}

/// Receptor, 50 seeds: the share of episodes in which one of the K peaks has its
/// sub-goal (the object's position at the peak's vertex) within 5 cm of the receptor
/// (observation 25..28, the receptor's centre at the resting object's height), and the
/// share in which it lies inside the receptor's activation region (within its 5 cm
/// radius, below 5 cm above it).
///
/// Measured (default settings, the receptor expert of 2026-12-17: it carries the block at
/// a constant clearance, brings it to the receptor's centre and holds it there 2 steps):
/// K = 2: 48/50 within 5 cm and inside; K = 3 and 4: 50/50. The goal (90 % within
/// 5 cm) is met from K = 2. The first peak is always the lift (ratio 10^2-10^3, a start
/// from rest), the second the restart from the receptor. With the earlier expert (it
/// turned for the goal as the block entered the receptor's rim, and carried it in a
/// staircase of sags and lifts whose gradient spiked as high as the turn) the shares were
/// 23/50, 32/50 and 33/50.
#[test]
fn receptor_spikes_near_the_receptor() {
    let demos = episodes(SceneKind::Receptor, 0..50);
    for k in [2usize, 3, 4] {
        let config = ExtractionConfig {
            num_subgoals: k,
            ..ExtractionConfig::default()
        };
        let (mut near, mut inside, mut any_state_near) = (0, 0, 0);
        for t in &demos {
            let receptor = &t.observations[0][25..28];
            let e = extract_episode(&config, t);
            if e.peaks
                .iter()
                .any(|p| distance(&p.subgoal, receptor) < 0.05)
            {
                near += 1;
            }
            if e.peaks.iter().any(|p| {
                let s = &p.subgoal;
                distance(&s[..2], &receptor[..2]) < 0.05 && s[2] - receptor[2] < 0.05
            }) {
                inside += 1;
            }
            if t.achieved_goals
                .iter()
                .any(|g| distance(g, receptor) < 0.05)
            {
                any_state_near += 1;
            }
        }
        println!(
            "receptor, K = {k}: a sub-goal within 5 cm of the receptor in {near}/50, inside \
             its activation region in {inside}/50 (the object comes within 5 cm at all in \
             {any_state_near}/50)"
        );
        // What was measured, as a floor for changes to the extraction.
        let (near_floor, inside_floor) = match k {
            2 => (48, 48),
            _ => (50, 50),
        };
        assert!(near >= near_floor && inside >= inside_floor, "K = {k}");
        assert_eq!(any_state_near, 50);
    }
}

/// F on push demonstrations: start state (the first observation and the desired goal,
/// 28 values) -> the first sub-goal (the gripper where it meets the block), with the
/// paper's recipe (2 x 16, Adam 1e-3, batch 64, 1000 iterations), 100 demonstrations
/// held out. Measured: 3.1 cm held-out error from 50 demonstrations, 1.9 cm from 298;
/// with 1000 episodes (200 held out; 12 s, so not run here): 2.9 cm from 50, 2.0 cm
/// from 200, 1.5 cm from 791.
#[test]
fn f_learns_the_push_contact_point_from_the_start_state() {
    let t0 = std::time::Instant::now();
    let demos = episodes(SceneKind::Push, 0..400);
    println!("400 push episodes in {:?}", t0.elapsed());
    let config = ExtractionConfig {
        num_subgoals: 3,
        ..ExtractionConfig::default()
    };
    let (mut starts, mut subgoals) = (Vec::new(), Vec::new());
    for t in &demos {
        let e = extract_episode(&config, t);
        if let Some(first) = e.peaks.first() {
            starts.extend_from_slice(demonstration(t).start_state());
            subgoals.extend(first.subgoal.iter().map(|&v| v as f32));
        }
    }
    let input = 25 + 3;
    let n = starts.len() / input;
    println!("{n} demonstrations with a sub-goal");
    let held = 100;
    let (train_x, test_x) = starts.split_at((n - held) * input);
    let (train_y, test_y) = subgoals.split_at((n - held) * 3);
    tch::set_num_threads(1);
    let mut errors = Vec::new();
    for size in [50usize, n - held] {
        let mut f = SubgoalRegressor::new(&RegressorConfig::default(), input, 1, 3, 7, Device::Cpu)
            .unwrap();
        f.train(&train_x[..size * input], &train_y[..size * 3])
            .unwrap();
        let error = f.mean_distance_per_subgoal(test_x, test_y).unwrap();
        println!(
            "F from {size} demonstrations: held-out error {:.4} m",
            error[0]
        );
        errors.push(error[0]);
    }
    assert!(errors[1] < 0.03 && errors[1] < errors[0], "{errors:?}");
}
