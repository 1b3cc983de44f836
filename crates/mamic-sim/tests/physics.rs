//! Physical behaviour: resting, tracking, grasping, sliding, the receptor.
use mamic_sim::expert::{expert_for, run_episode};
use mamic_sim::{FetchEnv, GoalEnv, SceneConfig, SceneKind};

fn env(kind: SceneKind) -> FetchEnv {
    FetchEnv::new(SceneConfig::new(kind))
}

#[test]
fn fetch_initial_positions_are_reproduced() {
    // FETCH_SPEC §1.4, measured in MuJoCo: initial_gripper_xpos and height_offset.
    let cases = [
        (SceneKind::Reach, [1.3418, 0.7491, 0.5347], None),
        (SceneKind::Push, [1.3455, 0.7490, 0.4136], Some(0.4247)),
        (SceneKind::Slide, [0.9927, 0.7490, 0.4127], Some(0.4140)),
        (
            SceneKind::PickAndPlace,
            [1.3419, 0.7491, 0.5347],
            Some(0.4247),
        ),
    ];
    for (kind, grip, height) in cases {
        let e = env(kind);
        let g = e.initial_gripper_position();
        for i in 0..3 {
            assert!(
                (g[i] - grip[i]).abs() < 0.003,
                "{kind:?}: initial grip {g:?}, Fetch {grip:?}"
            );
        }
        if let Some(h) = height {
            assert!(
                (e.height_offset() - h).abs() < 0.007,
                "{kind:?}: height offset {}, Fetch {h}",
                e.height_offset()
            );
        }
    }
}

#[test]
fn block_at_rest_stays_within_a_millimetre() {
    let mut e = env(SceneKind::Push);
    let obs = e.reset(Some(5));
    let start = obs.observation[3..6].to_vec();
    for _ in 0..100 {
        let s = e.step(&[0.0; 4]).unwrap();
        let d = mamic_sim::env::goal_distance(&s.obs.observation[3..6], &start);
        assert!(d < 0.001, "block moved {d} m while nothing touched it");
    }
}

#[test]
fn gripper_tracks_its_target_like_fetch() {
    let mut e = env(SceneKind::Reach);
    e.reset(Some(0));
    let mut prev = e.world().grip_position();
    let mut travel = Vec::new();
    for _ in 0..6 {
        e.step(&[0.0, 1.0, 0.0, 0.0]).unwrap();
        let p = e.world().grip_position();
        travel.push((p - prev).norm());
        prev = p;
    }
    // Fetch: 0.022-0.029 on the first step from rest, then 0.031-0.033 per step.
    assert!(
        (0.020..0.030).contains(&travel[0]),
        "first step {}",
        travel[0]
    );
    for d in &travel[2..] {
        assert!(
            (0.031..0.033).contains(d),
            "steady travel {d} per step ({travel:?})"
        );
    }
    // A point target is reached and held.
    let target = [1.30, 0.70, 0.60];
    drive_to(&mut e, target, 30);
    let p = e.world().grip_position();
    assert!(
        mamic_sim::env::goal_distance(p.as_slice(), &target) < 0.005,
        "gripper at {p:?}, target {target:?}"
    );
}

#[test]
fn gripper_rests_on_the_table_when_pushed_down() {
    let mut e = env(SceneKind::Push);
    e.reset(Some(1));
    for _ in 0..20 {
        e.step(&[0.0, 0.0, -1.0, 0.0]).unwrap();
    }
    let z = e.world().grip_position().z;
    // Fetch's gripper rests pressed on the table at 0.4136 (Push) / 0.4127 (Slide).
    assert!((0.410..0.418).contains(&z), "grip z {z}");
}

/// Grasps the object with a scripted sequence, lifts it by 15 cm, and checks it stays
/// in the fingers for 50 more steps.
#[test]
fn grasped_block_is_lifted_and_held() {
    let mut e = env(SceneKind::PickAndPlace);
    let obs = e.reset(Some(3));
    let obj0 = obs.observation[3..6].to_vec();
    let act = |e: &mut FetchEnv, target: [f64; 3], grip: f64, steps: usize| {
        for _ in 0..steps {
            let p = e.world().grip_position();
            let a: Vec<f64> = (0..3)
                .map(|i| ((target[i] - p[i]) * 20.0).clamp(-1.0, 1.0))
                .chain([grip])
                .collect();
            e.step(&a).unwrap();
        }
    };
    act(&mut e, [obj0[0], obj0[1], obj0[2] + 0.05], 1.0, 15);
    act(&mut e, [obj0[0], obj0[1], obj0[2]], 1.0, 6);
    act(&mut e, [obj0[0], obj0[1], obj0[2]], -1.0, 4);
    let lifted = [obj0[0], obj0[1], obj0[2] + 0.15];
    act(&mut e, lifted, -1.0, 15);
    for t in 0..50 {
        act(&mut e, lifted, -1.0, 1);
        let o = e.observe().observation;
        let offset = mamic_sim::env::goal_distance(&o[0..3], &o[3..6]);
        assert!(
            offset < 0.02,
            "t{t}: block {offset} m from the grip point: dropped"
        );
        assert!(
            o[5] > obj0[2] + 0.13,
            "t{t}: block at z {}, not lifted",
            o[5]
        );
    }
}

/// Pushes the object with the same gripper motion in push (block, friction 1) and in
/// slide (puck, friction 0.1), then lets it go.
fn push_travel(kind: SceneKind) -> f64 {
    let mut e = env(kind);
    let obs = e.reset(Some(2));
    let obj = obs.observation[3..6].to_vec();
    drive_to(&mut e, [obj[0] - 0.10, obj[1], obj[2] + 0.08], 20);
    drive_to(&mut e, [obj[0] - 0.10, obj[1], obj[2] - 0.01], 8);
    let start = e.observe().observation[3..6].to_vec();
    // Full speed along +x for 4 steps, then stop dead.
    for _ in 0..4 {
        e.step(&[1.0, 0.0, 0.0, 0.0]).unwrap();
    }
    for _ in 0..30 {
        e.step(&[0.0, 0.0, 1.0, 0.0]).unwrap();
    }
    mamic_sim::env::goal_distance(&e.observe().observation[3..6], &start)
}

#[test]
fn puck_slides_further_than_block() {
    let block = push_travel(SceneKind::Push);
    let puck = push_travel(SceneKind::Slide);
    assert!(
        puck > 3.0 * block && puck > 0.1,
        "puck {puck} m, block {block} m"
    );
}

/// Drives the grip point towards `target` with a proportional action for `steps` steps.
fn drive_to(e: &mut FetchEnv, target: [f64; 3], steps: usize) {
    for _ in 0..steps {
        let p = e.world().grip_position();
        let a: Vec<f64> = (0..3)
            .map(|i| ((target[i] - p[i]) * 20.0).clamp(-1.0, 1.0))
            .chain([0.0])
            .collect();
        e.step(&a).unwrap();
    }
}

/// Puck speeds (m/s) over `steps` steps after a full-speed stroke of 5 steps from 10 cm
/// behind it (the fidelity suite's slide probe), and the gripper's peak speed.
fn slide_stroke(steps: usize) -> (Vec<f64>, f64) {
    let mut e = env(SceneKind::Slide);
    let obs = e.reset(Some(1000));
    let puck = obs.observation[3..6].to_vec();
    let low = obs.observation[2];
    drive_to(&mut e, [puck[0] - 0.10, puck[1], low + 0.08], 25);
    drive_to(&mut e, [puck[0] - 0.10, puck[1], low], 15);
    let (mut speeds, mut grip_peak) = (Vec::new(), 0.0f64);
    let mut previous = e.observe().observation;
    for t in 0..steps {
        let a = if t < 5 {
            [1.0, 0.0, 0.0, 0.0]
        } else {
            [0.0; 4]
        };
        let o = e.step(&a).unwrap().obs.observation;
        let speed =
            |from: usize| (o[from] - previous[from]).hypot(o[from + 1] - previous[from + 1]) / 0.04;
        grip_peak = grip_peak.max(speed(0));
        speeds.push(speed(3));
        previous = o;
    }
    (speeds, grip_peak)
}

#[test]
fn a_stroke_launches_the_puck_faster_than_the_pusher_and_it_creeps_instead_of_stopping() {
    // MuJoCo Fetch (docs/fidelity.md): launch 1.10 m/s from a gripper at 0.83, 0.89 m/s^2
    // above 0.3 m/s, 0.15 m/s^2 below 0.25 m/s, still creeping at 0.045 m/s at step 100.
    let (speeds, grip_peak) = slide_stroke(100);
    let launch = speeds.iter().cloned().fold(0.0, f64::max);
    assert!(
        launch > 1.2 * grip_peak,
        "launch {launch} m/s, gripper {grip_peak} m/s"
    );
    let creep = speeds[90..].iter().sum::<f64>() / 10.0;
    assert!(creep > 0.02 && creep < 0.07, "creep {creep} m/s");
    // Braking while fast is Coulomb friction (mu about 0.09); while slow much weaker.
    let fast: Vec<usize> = (5..speeds.len())
        .filter(|&i| speeds[i] > 0.4 && speeds[i] < 0.9)
        .collect();
    let slow: Vec<usize> = (5..speeds.len())
        .filter(|&i| speeds[i] > 0.08 && speeds[i] < 0.2)
        .collect();
    let rate = |idx: &[usize]| {
        let (a, b) = (idx[0], idx[idx.len() - 1]);
        (speeds[a] - speeds[b]) / ((b - a) as f64 * 0.04)
    };
    let (fast_rate, slow_rate) = (rate(&fast), rate(&slow));
    assert!(
        (0.75..1.05).contains(&fast_rate),
        "fast braking {fast_rate} m/s^2"
    );
    assert!(
        (0.1..0.2).contains(&slow_rate),
        "slow braking {slow_rate} m/s^2"
    );
}

/// The block's yaw (rad) and its slide along the pusher (m) after 15 steps of pushing
/// along +x at half speed with the pusher `offset` m to the block's +y side.
fn off_centre_push(offset: f64) -> (f64, f64) {
    let mut e = env(SceneKind::Push);
    let obs = e.reset(Some(2));
    let block = obs.observation[3..6].to_vec();
    let low = obs.observation[2];
    let start = [block[0] - 0.07, block[1] + offset, low];
    drive_to(&mut e, [start[0], start[1], low + 0.08], 25);
    drive_to(&mut e, start, 15);
    let before = e.observe().observation;
    for _ in 0..15 {
        e.step(&[0.5, 0.0, 0.0, 0.0]).unwrap();
    }
    let after = e.observe().observation;
    let yaw = after[13] - before[13];
    let slide = (after[4] - after[1]) - (before[4] - before[1]);
    (yaw, slide)
}

#[test]
fn a_block_pushed_off_centre_turns_and_slides_along_the_pusher() {
    // MuJoCo Fetch at 2 cm: yaw -1.02 rad, 3.2 cm along the pusher (docs/fidelity.md);
    // with Rapier's default friction model it yawed 0.04 rad and stuck to the pusher.
    let (yaw, slide) = off_centre_push(0.02);
    assert!(yaw < -0.5, "yaw {yaw} rad");
    assert!(slide.abs() > 0.01, "slide along the pusher {slide} m");
    let (centred_yaw, _) = off_centre_push(0.0);
    assert!(
        centred_yaw.abs() < 0.05,
        "a centred push turned the block by {centred_yaw} rad"
    );
}

#[test]
fn receptor_activates_only_when_the_object_passes_through() {
    let mut e = env(SceneKind::Receptor);
    // Doing nothing never activates it.
    e.reset(Some(0));
    for _ in 0..50 {
        let s = e.step(&[0.0; 4]).unwrap();
        assert_eq!(s.info.receptor_activated, Some(false));
        assert_eq!(s.obs.observation[28], 0.0);
    }
    let spec = e.params().receptor.unwrap();
    let h = e.height_offset();
    let inside = |o: &[f64], margin: f64| {
        (o[3] - o[25]).hypot(o[4] - o[26]) < spec.radius + margin && o[5] < h + spec.height + margin
    };
    // The receptor expert carries the object through; the pick-and-place expert goes
    // straight to the target. Whatever happens, the flag turns on exactly when the
    // object has been inside the site, and then stays on.
    let mut activated_episodes = 0;
    let mut direct_unrewarded = 0;
    for (expert_kind, seeds) in [
        (SceneKind::Receptor, 0..10),
        (SceneKind::PickAndPlace, 0..10),
    ] {
        let mut expert = expert_for(expert_kind);
        for seed in seeds {
            let t = run_episode(&mut e, expert.as_mut(), seed).unwrap();
            let mut on = false;
            for (i, o) in t.observations.iter().enumerate() {
                let flag = o[28] == 1.0;
                if on {
                    assert!(flag, "seed {seed}: the flag turned off again");
                } else if flag {
                    assert!(
                        inside(o, 0.03),
                        "seed {seed} step {i}: activated while the object is outside the receptor"
                    );
                }
                if inside(o, 0.0) && i > 0 {
                    assert!(
                        flag,
                        "seed {seed} step {i}: object inside the receptor but not activated"
                    );
                }
                on = flag;
            }
            activated_episodes += on as usize;
            for (i, o) in t.observations.iter().enumerate().skip(1) {
                let close =
                    mamic_sim::env::goal_distance(&t.achieved_goals[i], &t.desired_goals[i]) < 0.05;
                if close && o[28] == 0.0 {
                    assert_eq!(
                        t.rewards[i - 1],
                        -1.0,
                        "rewarded at the target without passing the receptor"
                    );
                    direct_unrewarded += 1;
                }
            }
        }
    }
    assert!(
        activated_episodes >= 5,
        "the receptor expert activated the receptor in {activated_episodes} episodes"
    );
    assert!(
        direct_unrewarded > 0,
        "no episode reached the target without the receptor: the check was not exercised"
    );
}

/// The reach of Fetch (docs/fidelity.md, "3. Reach"): driven along +x at table height,
/// MuJoCo's gripper gets to x 1.743 on the push table and 1.389 on the slide table; a
/// gripper held vertical stopped at 1.503 and 1.150 here. It now tilts at the edge of
/// the arm's reach, and the arm's links stay on it there.
#[test]
fn the_gripper_tilts_to_reach_as_far_as_fetchs() {
    for (kind, fetch_reach) in [(SceneKind::Push, 1.743), (SceneKind::Slide, 1.389)] {
        let mut e = env(kind);
        let obs = e.reset(Some(0));
        let low = obs.observation[2];
        drive_to(&mut e, [2.0, 0.75, low], 40);
        let x = e.world().grip_position().x;
        assert!(
            (x - fetch_reach).abs() < 0.02,
            "{kind:?}: reach x {x:.3}, Fetch {fetch_reach}"
        );
        let link_error = e.world().arm_link_error();
        assert!(
            link_error < 0.005,
            "{kind:?}: the arm is {link_error} m off the gripper"
        );
    }
}

/// Fetch's finger actuator (docs/fidelity.md, "5. Fingers"): MuJoCo's fingers open in 2
/// steps and close in 3 (95 % of the way), and the finger-velocity observation while
/// opening peaks at 0.14 m/step (r + l). Ours opened in 3 with a peak of 0.04 before
/// they followed the actuator's response.
#[test]
fn the_fingers_open_in_two_steps_and_close_in_three_like_fetchs() {
    let mut e = env(SceneKind::PickAndPlace);
    let obs = e.reset(Some(0));
    let hold = obs.observation[..3].to_vec();
    let step = |e: &mut FetchEnv, fingers: f64| {
        let p = e.world().grip_position();
        let a: Vec<f64> = (0..3)
            .map(|i| ((hold[i] - p[i]) * 20.0).clamp(-1.0, 1.0))
            .chain([fingers])
            .collect();
        e.step(&a).unwrap().obs.observation
    };
    for _ in 0..6 {
        step(&mut e, -1.0);
    }
    for (fingers, steps_wanted) in [(1.0, 2), (-1.0, 3)] {
        let o = e.observe().observation;
        let mut widths = vec![o[9] + o[10]];
        let mut peak: f64 = 0.0;
        for _ in 0..10 {
            let o = step(&mut e, fingers);
            widths.push(o[9] + o[10]);
            peak = peak.max((o[23] + o[24]).abs());
        }
        let goal = widths[0] + 0.95 * (widths[10] - widths[0]);
        let steps = (1..=10)
            .find(|&i| (widths[i] - goal) * fingers >= 0.0)
            .unwrap();
        assert_eq!(steps, steps_wanted, "a3 = {fingers}: widths {widths:?}");
        if fingers > 0.0 {
            assert!(
                (peak / 0.1408 - 1.0).abs() < 0.2,
                "velocity obs peak {peak}"
            );
        }
    }
}
