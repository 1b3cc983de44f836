//! The goal-env contract: determinism, compute_reward, the vectorised env, bad input.
use mamic_sim::vec_env::VecEnv;
use mamic_sim::{FetchEnv, GoalEnv, RewardInfo, SceneConfig, SceneKind, SimError};
use mamic_util::rng::{derive_seed, Rng};

/// Every observation of a random-action episode, as raw bits.
fn episode_bits(kind: SceneKind, seed: u64) -> Vec<u64> {
    let mut env = FetchEnv::new(SceneConfig::new(kind));
    let mut rng = Rng::new(seed + 100);
    let mut bits = Vec::new();
    let obs = env.reset(Some(seed));
    bits.extend(
        obs.observation
            .iter()
            .chain(&obs.desired_goal)
            .map(|x| x.to_bits()),
    );
    for _ in 0..50 {
        let a: Vec<f64> = (0..4).map(|_| rng.uniform(-1.0, 1.0)).collect();
        let s = env.step(&a).unwrap();
        bits.extend(s.obs.observation.iter().map(|x| x.to_bits()));
        bits.push(s.reward.to_bits());
    }
    bits
}

fn fingerprint(bits: &[u64]) -> u64 {
    bits.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ b).wrapping_mul(0x0100_0000_01b3)
    })
}

#[test]
fn same_seed_same_trajectory_different_seed_different() {
    for kind in [
        SceneKind::Push,
        SceneKind::PickAndPlace,
        SceneKind::SlideFar,
        SceneKind::Receptor,
    ] {
        assert_eq!(episode_bits(kind, 4), episode_bits(kind, 4), "{kind:?}");
        assert_ne!(episode_bits(kind, 4), episode_bits(kind, 5), "{kind:?}");
    }
    // A reused env gives the same episode as a fresh one: resets leave no trace.
    let mut env = FetchEnv::new(SceneConfig::new(SceneKind::Push));
    env.reset(Some(9));
    for _ in 0..20 {
        env.step(&[1.0, -1.0, 0.5, 0.0]).unwrap();
    }
    let again = env.reset(Some(4));
    let fresh = FetchEnv::new(SceneConfig::new(SceneKind::Push)).reset(Some(4));
    assert_eq!(again, fresh);
}

/// The child half of `trajectories_are_identical_across_processes`.
#[test]
#[ignore = "run by trajectories_are_identical_across_processes in a child process"]
fn print_fingerprint_child() {
    let path = std::env::var("MAMIC_FINGERPRINT_FILE").expect("set by the parent test");
    std::fs::write(
        path,
        fingerprint(&episode_bits(SceneKind::PickAndPlace, 7)).to_string(),
    )
    .unwrap();
}

#[test]
fn trajectories_are_identical_across_processes() {
    let file = std::env::temp_dir().join(format!("mamic-fingerprint-{}", std::process::id()));
    let out = std::process::Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "print_fingerprint_child",
            "--ignored",
            "--test-threads=1",
        ])
        .env("MAMIC_FINGERPRINT_FILE", &file)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "child failed: {}",
        String::from_utf8_lossy(&out.stdout)
    );
    let child: u64 = std::fs::read_to_string(&file)
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    std::fs::remove_file(&file).ok();
    assert_eq!(
        child,
        fingerprint(&episode_bits(SceneKind::PickAndPlace, 7))
    );
}

#[test]
fn step_reward_equals_compute_reward() {
    for kind in SceneKind::ALL {
        let mut env = FetchEnv::new(SceneConfig::new(kind));
        let mut expert = mamic_sim::expert::expert_for(kind);
        for seed in 0..3 {
            let t = mamic_sim::expert::run_episode(&mut env, expert.as_mut(), seed).unwrap();
            let ag: Vec<f64> = t.achieved_goals[1..].iter().flatten().copied().collect();
            let dg: Vec<f64> = t.desired_goals[1..].iter().flatten().copied().collect();
            let flags: Vec<bool> = t.observations[1..]
                .iter()
                .map(|o| o.get(28) == Some(&1.0))
                .collect();
            let info = RewardInfo {
                receptor_activated: (kind == SceneKind::Receptor).then_some(&flags[..]),
            };
            let batch = env.compute_reward(&ag, &dg, &info).unwrap();
            assert_eq!(batch, t.rewards, "{kind:?} seed {seed}");
            // Row by row gives the same as the batch.
            for i in 0..batch.len() {
                let one = env
                    .compute_reward(
                        &ag[3 * i..3 * i + 3],
                        &dg[3 * i..3 * i + 3],
                        &RewardInfo {
                            receptor_activated: info.receptor_activated.map(|f| &f[i..i + 1]),
                        },
                    )
                    .unwrap();
                assert_eq!(one, vec![batch[i]]);
            }
            assert_eq!(
                t.successes,
                t.rewards.iter().map(|r| *r == 0.0).collect::<Vec<_>>()
            );
        }
    }
}

#[test]
fn compute_reward_threshold_and_shapes() {
    let env = FetchEnv::new(SceneConfig::new(SceneKind::Push));
    let none = RewardInfo::default();
    let r = env
        .compute_reward(
            &[0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            &[0.049, 0.0, 0.0, 0.05, 0.0, 0.0],
            &none,
        )
        .unwrap();
    assert_eq!(r, vec![0.0, -1.0], "d < 0.05 succeeds; d = 0.05 does not");
    assert!(matches!(
        env.compute_reward(&[0.0; 4], &[0.0; 4], &none),
        Err(SimError::GoalShape { .. })
    ));
    assert!(env.compute_reward(&[0.0; 3], &[0.0; 6], &none).is_err());
    let receptor = FetchEnv::new(SceneConfig::new(SceneKind::Receptor));
    assert!(
        receptor
            .compute_reward(&[0.0; 3], &[0.0; 3], &none)
            .is_err(),
        "receptor reward needs the flag"
    );
    let on = RewardInfo {
        receptor_activated: Some(&[true, false]),
    };
    assert_eq!(
        receptor.compute_reward(&[0.0; 6], &[0.0; 6], &on).unwrap(),
        vec![0.0, -1.0]
    );
}

#[test]
fn bad_input_gives_clear_errors() {
    let mut env = FetchEnv::new(SceneConfig::new(SceneKind::Reach));
    assert!(matches!(env.step(&[0.0; 4]), Err(SimError::NotReset)));
    env.reset(Some(0));
    let e = env.step(&[0.0, f64::NAN, 0.0, 0.0]).unwrap_err();
    assert!(
        e.to_string().contains("component 1") && e.to_string().contains("NaN"),
        "{e}"
    );
    let e = env.step(&[0.0; 3]).unwrap_err();
    assert!(
        e.to_string().contains("3 components") && e.to_string().contains("expected 4"),
        "{e}"
    );
    let e = SceneConfig::from_name("pusj").unwrap_err().to_string();
    for kind in SceneKind::ALL {
        assert!(e.contains(kind.name()), "{e}");
    }
    assert!(e.contains("pusj"));
    // Out-of-range actions are clipped, not rejected.
    assert!(env.step(&[5.0, -7.0, 0.0, 2.0]).is_ok());
}

#[test]
fn bad_urdf_names_the_file_and_element() {
    use mamic_sim::arm_model::ArmModel;
    use std::path::Path;
    let missing = ArmModel::from_urdf_file(Path::new("/nonexistent/arm.urdf"))
        .unwrap_err()
        .to_string();
    assert!(missing.contains("/nonexistent/arm.urdf"), "{missing}");
    let p = Path::new("broken.urdf");
    let malformed = ArmModel::from_urdf_str("<robot name='x'><link name='a'>", p)
        .unwrap_err()
        .to_string();
    assert!(malformed.starts_with("broken.urdf"), "{malformed}");
    let no_gripper = mamic_sim::arm_model::DEFAULT_URDF.replace("gripper_link", "hand_link");
    let e = ArmModel::from_urdf_str(&no_gripper, p)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("broken.urdf") && e.contains("gripper_link"),
        "{e}"
    );
    let bad_limit = mamic_sim::arm_model::DEFAULT_URDF.replace(
        "lower=\"-2.251\" upper=\"2.251\"",
        "lower=\"2.251\" upper=\"-2.251\"",
    );
    let e = ArmModel::from_urdf_str(&bad_limit, p)
        .unwrap_err()
        .to_string();
    assert!(e.contains("elbow_flex_joint") && e.contains("limit"), "{e}");
    // The shipped file parses, as a file too.
    let arm = ArmModel::from_urdf_file(&mamic_sim::arm_model::default_urdf_path()).unwrap();
    assert_eq!(arm.dof(), 7);
}

#[test]
fn vec_env_is_the_same_on_any_thread_count() {
    let config = SceneConfig::new(SceneKind::Push);
    let run = |threads: usize| {
        let mut v = VecEnv::new(&config, 4, threads);
        let mut out = vec![v.reset(Some(3))];
        let mut rng = Rng::new(1);
        for _ in 0..10 {
            let actions: Vec<[f64; 4]> = (0..4)
                .map(|_| std::array::from_fn(|_| rng.uniform(-1.0, 1.0)))
                .collect();
            out.push(
                v.step(&actions)
                    .unwrap()
                    .into_iter()
                    .map(|s| s.obs)
                    .collect(),
            );
        }
        out
    };
    let one = run(1);
    assert_eq!(one, run(2));
    assert_eq!(one, run(3));
    assert_eq!(one, run(4));
    // More threads than envs: one per env.
    assert_eq!(VecEnv::new(&config, 4, 8).threads(), 4);
    assert_eq!(VecEnv::new(&config, 4, 1).threads(), 1);
    // Resetting each env with its own seed on the threads = resetting them one by one.
    let seeds = [Some(7), None, Some(9), Some(7)];
    let mut v = VecEnv::new(&config, 4, 2);
    v.reset(Some(3));
    let each = v.reset_each(&seeds);
    let mut w = VecEnv::new(&config, 4, 1);
    w.reset(Some(3));
    let by_one: Vec<_> = seeds
        .iter()
        .enumerate()
        .map(|(i, &s)| w.reset_one(i, s))
        .collect();
    assert_eq!(each, by_one);
    assert_eq!(each[0], each[3]);
    // Resetting the masked envs on the threads = resetting them one by one; the others
    // are left untouched (their next reset is the same in both).
    let mask = [true, false, false, true];
    let masked = v.reset_where(&mask);
    let by_one: Vec<_> = mask
        .iter()
        .enumerate()
        .map(|(i, &m)| m.then(|| w.reset_one(i, None)))
        .collect();
    assert_eq!(masked, by_one);
    assert!(masked[0].is_some() && masked[1].is_none());
    assert_eq!(v.reset_each(&[None; 4]), w.reset_each(&[None; 4]));
    // Env i is seeded with derive_seed(seed, i).
    let mut single = FetchEnv::new(config.clone());
    assert_eq!(single.reset(Some(derive_seed(3, 2))), one[0][2]);
    assert_ne!(one[0][0], one[0][1]);
}
