//! One test over every scene: builds, resets, steps random actions; observation shape
//! as declared; everything finite; the object never inside the table; the arm's links
//! never through the table.
use mamic_sim::{AirGoals, FetchEnv, GoalEnv, SceneConfig, SceneKind};
use mamic_util::rng::Rng;

fn configs() -> Vec<SceneConfig> {
    let mut v: Vec<SceneConfig> = SceneKind::ALL
        .iter()
        .map(|k| SceneConfig::new(*k))
        .collect();
    v.push(SceneConfig::new(SceneKind::PickAndPlace).with_air_goals(AirGoals::Always));
    v
}

#[test]
fn every_scene_steps_random_actions_sanely() {
    for config in configs() {
        let mut env = FetchEnv::new(config.clone());
        let label = config.label();
        let table = env.params().table;
        let half_height = env.params().object.map(|o| o.half_height()).unwrap_or(0.0);
        let mut rng = Rng::new(11);
        for episode in 0..3 {
            let obs = env.reset(Some(episode));
            assert_eq!(obs.observation.len(), env.observation_size(), "{label}");
            assert_eq!(
                obs.observation.len(),
                FetchEnv::observation_size_for(config.kind),
                "{label}"
            );
            for t in 0..50 {
                let a: Vec<f64> = (0..4).map(|_| rng.uniform(-1.0, 1.0)).collect();
                let step = env.step(&a).unwrap();
                let o = &step.obs;
                assert_eq!(o.observation.len(), env.observation_size(), "{label}");
                assert!(
                    o.observation
                        .iter()
                        .chain(&o.achieved_goal)
                        .chain(&o.desired_goal)
                        .all(|x| x.is_finite()),
                    "{label} t{t}: non-finite observation"
                );
                assert!(!step.terminated, "{label}: Fetch tasks never terminate");
                assert_eq!(
                    step.truncated,
                    t == 49,
                    "{label}: truncation at the 50th step only"
                );
                assert!(
                    !env.world().arm_intersects_table(),
                    "{label} episode {episode} t{t}: an arm link is inside the table"
                );
                let grip = &o.observation[0..3];
                assert!(
                    grip[2] > table.top(),
                    "{label} t{t}: grip point below the table top: {grip:?}"
                );
                if let Some(obj) = env.world().object_state() {
                    let p = obj.position;
                    let over_table = (p.x - table.center[0]).abs() < table.half_extents[0]
                        && (p.y - table.center[1]).abs() < table.half_extents[1];
                    if over_table {
                        assert!(
                            p.z > table.top() + half_height - 0.006,
                            "{label} t{t}: object sunk into the table: z {}",
                            p.z
                        );
                    }
                    assert!(p.z > 0.0, "{label}: object below the floor");
                }
            }
        }
    }
}

#[test]
fn resets_follow_the_spawn_rules() {
    for config in configs() {
        let mut env = FetchEnv::new(config.clone());
        let label = config.label();
        let g0 = env.initial_gripper_position();
        let h = env.height_offset();
        for seed in 0..200 {
            let obs = env.reset(Some(seed));
            if config.kind.has_object() {
                let obj = &obs.observation[3..6];
                assert!(
                    (obj[0] - g0[0]).hypot(obj[1] - g0[1]) >= 0.1,
                    "{label} seed {seed}: object within 10 cm of the gripper"
                );
                assert!(
                    (obj[2] - h).abs() < 1e-9,
                    "{label}: object not at its resting height"
                );
                let grip = &obs.observation[0..3];
                assert!(
                    (obj[0] - grip[0]).hypot(obj[1] - grip[1]) >= 0.1,
                    "{label} seed {seed}: object within 10 cm of the gripper"
                );
            }
            let d = mamic_sim::env::goal_distance(&obs.achieved_goal, &obs.desired_goal);
            match config.kind {
                SceneKind::PushHard => assert!(
                    d >= mamic_sim::scene::PUSH_HARD_MIN_DISTANCE,
                    "{label} seed {seed}: d {d}"
                ),
                SceneKind::SlideHard => assert!(
                    d >= mamic_sim::scene::SLIDE_HARD_MIN_DISTANCE,
                    "{label} seed {seed}: d {d}"
                ),
                _ => {}
            }
            if matches!(
                config.kind,
                SceneKind::PushHard
                    | SceneKind::SlideHard
                    | SceneKind::PushFar
                    | SceneKind::SlideFar
                    | SceneKind::Receptor
            ) {
                let r = env
                    .compute_reward(
                        &obs.achieved_goal,
                        &obs.desired_goal,
                        &receptor_info(&env, &[false]),
                    )
                    .unwrap();
                assert_eq!(
                    r,
                    vec![-1.0],
                    "{label} seed {seed}: goal already satisfied at reset"
                );
            }
            if matches!(config.kind, SceneKind::PushFar | SceneKind::SlideFar) {
                let grip = &obs.observation[0..3];
                let obj = &obs.observation[3..6];
                assert!(
                    mamic_sim::env::goal_distance(grip, obj) > 0.25,
                    "{label} seed {seed}: far start not far from the object"
                );
            }
        }
    }
}

fn receptor_info<'a>(env: &FetchEnv, flags: &'a [bool]) -> mamic_sim::RewardInfo<'a> {
    mamic_sim::RewardInfo {
        receptor_activated: (env.kind() == SceneKind::Receptor).then_some(flags),
    }
}

#[test]
fn pick_and_place_air_rules() {
    let count_air = |air: AirGoals| {
        let mut env = FetchEnv::new(SceneConfig::new(SceneKind::PickAndPlace).with_air_goals(air));
        let h = env.height_offset();
        (0..400)
            .filter(|s| env.reset(Some(*s)).desired_goal[2] > h + 1e-9)
            .count()
    };
    let half = count_air(AirGoals::Half);
    assert!(
        (150..250).contains(&half),
        "half rule: {half}/400 goals in the air"
    );
    assert_eq!(
        count_air(AirGoals::Always),
        400,
        "always rule: every goal in the air"
    );
}
