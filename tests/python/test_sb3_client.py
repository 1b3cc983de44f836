"""A real client: Stable-Baselines3 SAC + HerReplayBuffer learns mamic/Reach-v0.

Set up as the RL Zoo sets up Fetch Reach (HER 'future' k = 4, gamma 0.95, observation
normalisation with VecNormalize), with a budget small enough for CI."""
import gymnasium as gym
import numpy as np
import pytest

import mamic  # noqa: F401  (registers the environments)

sb3 = pytest.importorskip("stable_baselines3")
torch = pytest.importorskip("torch")

STEPS = 5000


def test_sb3_sac_her_learns_reach():
    from stable_baselines3 import SAC, HerReplayBuffer
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    torch.set_num_threads(1)
    env = VecNormalize(DummyVecEnv([lambda: gym.make("mamic/Reach-v0")]), norm_obs=True, norm_reward=False, clip_obs=5.0)
    model = SAC(
        "MultiInputPolicy",
        env,
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs=dict(n_sampled_goal=4, goal_selection_strategy="future"),
        learning_starts=300,
        batch_size=128,
        gamma=0.95,
        learning_rate=1e-3,
        policy_kwargs=dict(net_arch=[64, 64]),
        seed=0,
        verbose=0,
    )
    model.learn(total_timesteps=STEPS)
    env.training = False
    env.seed(1000)
    obs = env.reset()
    successes = []
    while len(successes) < 20:
        action, _ = model.predict(obs, deterministic=True)
        obs, _, done, info = env.step(action)
        if done[0]:
            successes.append(info[0]["is_success"])
    rate = float(np.mean(successes))
    print(f"SB3 SAC+HER on mamic/Reach-v0 after {STEPS} steps: test success {rate:.2f}")
    assert rate >= 0.9, rate
