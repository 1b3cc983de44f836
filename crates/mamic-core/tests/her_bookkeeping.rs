//! HER's bookkeeping: where relabelled goals come from, and that recomputed rewards are
//! the environment's own.
mod common;
use mamic_core::batch::sample_transitions;
use mamic_core::config::ReplayStrategy;
use mamic_core::ddpg::Ddpg;
use mamic_core::goals::TaskGoals;
use mamic_core::relabel::HerRelabeler;
use mamic_core::replay::{Episode, EpisodeStore, GoalSource, ReplayBuffer};
use mamic_core::rollout::{Exploration, RolloutWorkers};
use mamic_core::TrainConfig;
use mamic_sim::expert::expert_for;
use mamic_sim::vec_env::VecEnv;
use mamic_sim::{FetchEnv, GoalEnv, SceneConfig, SceneKind};
use mamic_util::rng::Rng;

const T: usize = 10;

/// Episode e whose achieved goal at t is (e, t, 0), so a goal tells where it came from.
fn labelled_episode(e: usize) -> Episode {
    Episode {
        obs: (0..=T).flat_map(|t| [e as f32, t as f32]).collect(),
        achieved: (0..=T).flat_map(|t| [e as f64, t as f64, 0.0]).collect(),
        goal: [e as f64, -1.0, 0.0],
        desired: [e as f64, -2.0, 0.0],
        actions: vec![0.0; T * 4],
        activated: None,
        success: false,
        stages: None,
    }
}

fn labelled_buffer(episodes: usize) -> ReplayBuffer {
    let mut buffer = ReplayBuffer::new(episodes * T, T, 2);
    let eps: Vec<Episode> = (0..episodes).map(labelled_episode).collect();
    buffer.store(&eps, &mut Rng::new(0));
    buffer
}

fn no_reward(a: &[f64], _d: &[f64], _f: Option<&[bool]>) -> mamic_sim::Result<Vec<f64>> {
    Ok(vec![-1.0; a.len() / 3])
}

#[test]
fn future_goals_come_from_later_in_the_same_episode() {
    let buffer = labelled_buffer(7);
    let mut relabeler = HerRelabeler {
        strategy: ReplayStrategy::Future,
        probability: 1.0,
    };
    let mut rng = Rng::new(3);
    let batch = sample_transitions(&buffer, 20_000, &mut relabeler, &no_reward, &mut rng).unwrap();
    let mut seen = vec![vec![0usize; T + 1]; T];
    for (i, ix) in batch.indices.iter().enumerate() {
        let goal = &batch.goals[3 * i..3 * i + 3];
        let GoalSource::Achieved(source) = batch.sources[i] else {
            panic!("probability 1 must relabel")
        };
        assert_eq!(goal[0] as usize, ix.episode, "goal from another episode");
        assert_eq!(goal[1] as usize, source);
        assert!(
            source > ix.t && source <= T,
            "t {} relabelled from {source}: future means t+1..=T",
            ix.t
        );
        // The stored observation pair is (t, t+1) of the same episode.
        assert_eq!(batch.obs[2 * i + 1] as usize, ix.t);
        assert_eq!(batch.next_obs[2 * i + 1] as usize, ix.t + 1);
        seen[ix.t][source] += 1;
    }
    // At the episode's end the only future goal is the final one; at its start all are drawn.
    assert!(seen[T - 1][..T].iter().all(|&c| c == 0) && seen[T - 1][T] > 0);
    assert!(
        seen[0][1..=T].iter().all(|&c| c > 0),
        "t = 0 draws every future index: {:?}",
        seen[0]
    );
}

#[test]
fn final_and_episode_strategies_and_the_relabelled_share() {
    let buffer = labelled_buffer(5);
    let mut rng = Rng::new(4);
    let mut final_ = HerRelabeler {
        strategy: ReplayStrategy::Final,
        probability: 1.0,
    };
    let b = sample_transitions(&buffer, 2000, &mut final_, &no_reward, &mut rng).unwrap();
    assert!(b.sources.iter().all(|s| *s == GoalSource::Achieved(T)));
    let mut episode = HerRelabeler {
        strategy: ReplayStrategy::Episode,
        probability: 1.0,
    };
    let b = sample_transitions(&buffer, 5000, &mut episode, &no_reward, &mut rng).unwrap();
    let sources: Vec<usize> = b
        .sources
        .iter()
        .map(|s| {
            if let GoalSource::Achieved(k) = s {
                *k
            } else {
                panic!()
            }
        })
        .collect();
    assert!(sources.iter().all(|&k| k <= T) && sources.contains(&0) && sources.contains(&T));
    let mut her = HerRelabeler::future(4.0);
    let b = sample_transitions(&buffer, 20_000, &mut her, &no_reward, &mut rng).unwrap();
    let share = b
        .sources
        .iter()
        .filter(|s| matches!(s, GoalSource::Achieved(_)))
        .count() as f64
        / 20_000.0;
    assert!(
        (share - 0.8).abs() < 0.015,
        "k = 4 relabels 0.8 of a batch, got {share}"
    );
    for (i, s) in b.sources.iter().enumerate() {
        if *s == GoalSource::Behaviour {
            assert_eq!(
                &b.goals[3 * i..3 * i + 3],
                &buffer.goal(b.indices[i].episode)
            );
        }
    }
}

#[test]
fn buffer_replaces_randomly_once_full() {
    let mut buffer = ReplayBuffer::new(3 * T, T, 2);
    let mut rng = Rng::new(5);
    buffer.store(&(0..3).map(labelled_episode).collect::<Vec<_>>(), &mut rng);
    assert_eq!(buffer.len(), 3);
    buffer.store(&[labelled_episode(9), labelled_episode(8)], &mut rng);
    assert_eq!(buffer.len(), 3, "capacity is 3 episodes");
    let ids: Vec<usize> = (0..3).map(|e| buffer.achieved(e, 0)[0] as usize).collect();
    assert!(
        ids.contains(&9) || ids.contains(&8),
        "new episodes are stored: {ids:?}"
    );
    assert_eq!(buffer.stored_total(), 5);
}

/// Rollout episodes through the real rollout code, then replayed action by action on a
/// fresh env: every recomputed reward (behaviour goal, t -> t+1) equals the env's reward.
#[test]
fn recomputed_rewards_equal_the_environment_s() {
    let scene = SceneConfig::new(SceneKind::Push);
    let config = TrainConfig::for_scene("push");
    let mut workers = RolloutWorkers::new(VecEnv::new(&scene, 2, 1));
    let mut rng = Rng::new(11);
    let agent = Ddpg::new(
        &config.ddpg,
        &config.normalizer,
        workers.observation_size(),
        &mut rng,
        tch::Device::Cpu,
    );
    let seeds = [21, 22];
    let exploration = Exploration {
        noise_eps: 0.2,
        random_eps: 1.0,
    };
    let episodes = workers
        .run(
            &agent,
            &seeds,
            &mut TaskGoals,
            Some(exploration),
            false,
            &mut rng,
            None,
        )
        .unwrap()
        .episodes;
    let horizon = workers.horizon();
    let mut buffer = ReplayBuffer::new(100 * horizon, horizon, workers.observation_size());
    buffer.store(&episodes, &mut rng);
    let mut env = FetchEnv::new(scene);
    for (e, seed) in seeds.iter().enumerate() {
        env.reset(Some(*seed));
        for t in 0..horizon {
            let action: Vec<f64> = buffer.action(e, t).iter().map(|&a| a as f64).collect();
            let step = env.step(&action).unwrap();
            let r = workers
                .compute_reward(&buffer.achieved(e, t + 1), &buffer.goal(e), None)
                .unwrap()[0];
            assert_eq!(r, step.reward, "episode {e} step {t}");
            assert_eq!(buffer.achieved(e, t + 1), step.obs.achieved_goal);
        }
    }
    // The same through the sampler with relabelling off.
    let reward = |a: &[f64], d: &[f64], f: Option<&[bool]>| workers.compute_reward(a, d, f);
    let mut none = HerRelabeler {
        strategy: ReplayStrategy::None,
        probability: 0.0,
    };
    let batch = sample_transitions(&buffer, 500, &mut none, &reward, &mut rng).unwrap();
    for (i, ix) in batch.indices.iter().enumerate() {
        let expected = workers
            .compute_reward(
                &buffer.achieved(ix.episode, ix.t + 1),
                &buffer.goal(ix.episode),
                None,
            )
            .unwrap()[0];
        assert_eq!(batch.rewards[i], expected);
    }
}

/// The receptor scene: flags travel with the episode and gate relabelled rewards.
#[test]
fn receptor_rewards_use_the_activation_flag_after_the_step() {
    let scene = SceneConfig::new(SceneKind::Receptor);
    let mut env = FetchEnv::new(scene.clone());
    let mut expert = expert_for(SceneKind::Receptor);
    let (mut episodes, mut env_rewards) = (Vec::new(), Vec::new());
    for seed in 0..4u64 {
        expert.reset();
        let mut obs = env.reset(Some(seed));
        let mut ep = Episode {
            obs: vec![],
            achieved: obs.achieved_goal.to_vec(),
            goal: obs.desired_goal,
            desired: obs.desired_goal,
            actions: vec![],
            activated: Some(vec![false]),
            success: false,
            stages: None,
        };
        ep.obs.extend(obs.observation.iter().map(|&x| x as f32));
        let mut rewards = Vec::new();
        loop {
            let a = expert.act(&obs);
            let step = env.step(&a).unwrap();
            ep.actions.extend(a.iter().map(|&x| x as f32));
            ep.obs
                .extend(step.obs.observation.iter().map(|&x| x as f32));
            ep.achieved.extend_from_slice(&step.obs.achieved_goal);
            ep.activated
                .as_mut()
                .unwrap()
                .push(step.info.receptor_activated.unwrap());
            rewards.push(step.reward);
            if step.truncated {
                ep.success = step.info.is_success;
                break;
            }
            obs = step.obs;
        }
        episodes.push(ep);
        env_rewards.push(rewards);
    }
    assert!(
        episodes.iter().any(|e| e.activated.as_ref().unwrap()[50]),
        "the expert activates the receptor"
    );
    let mut buffer = ReplayBuffer::new(100 * 50, 50, env.observation_size());
    let mut rng = Rng::new(1);
    buffer.store(&episodes, &mut rng);
    let reward = |a: &[f64], d: &[f64], f: Option<&[bool]>| {
        env.compute_reward(
            a,
            d,
            &mamic_sim::RewardInfo {
                receptor_activated: f,
            },
        )
    };
    let mut none = HerRelabeler {
        strategy: ReplayStrategy::None,
        probability: 0.0,
    };
    let batch = sample_transitions(&buffer, 2000, &mut none, &reward, &mut rng).unwrap();
    for (i, ix) in batch.indices.iter().enumerate() {
        assert_eq!(
            batch.rewards[i], env_rewards[ix.episode][ix.t],
            "episode {} step {}",
            ix.episode, ix.t
        );
    }
    // Relabelled to the object's own later position: reward 0 only once activated.
    let mut future = HerRelabeler {
        strategy: ReplayStrategy::Future,
        probability: 1.0,
    };
    let batch = sample_transitions(&buffer, 2000, &mut future, &reward, &mut rng).unwrap();
    for (i, ix) in batch.indices.iter().enumerate() {
        if batch.rewards[i] == 0.0 {
            assert_eq!(buffer.activated(ix.episode, ix.t + 1), Some(true));
        }
    }
    assert!(
        batch.rewards.contains(&0.0),
        "relabelling finds successes once activated"
    );
}
