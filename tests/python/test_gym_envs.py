"""mamic's Python module: the gymnasium goal environments and their vector form."""
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import mamic

ALL_IDS = sorted(mamic.ENV_IDS)


@pytest.mark.parametrize("env_id", ALL_IDS)
def test_check_env_passes(env_id):
    env = gym.make(env_id, render_mode="rgb_array", width=64, height=48).unwrapped
    check_env(env, skip_render_check=False)
    frame = env.render()
    assert frame.shape == (48, 64, 3) and frame.dtype == np.uint8 and frame.std() > 0


def test_the_ids_are_the_readme_s_one_per_rust_scene():
    readme_ids = {"Reach", "Push", "Slide", "PickAndPlace", "PickAndPlaceUniform", "PushHard", "SlideHard", "PushFar", "SlideFar", "Receptor"}
    assert set(mamic.ENV_IDS) == {f"mamic/{name}-v0" for name in readme_ids}
    assert {scene for scene, _ in mamic.ENV_IDS.values()} == set(mamic.scene_names())
    assert mamic.ENV_IDS["mamic/PickAndPlaceUniform-v0"] == ("pick_and_place", "always")


def test_every_scene_is_registered_and_truncates_at_50():
    for env_id in ALL_IDS:
        env = gym.make(env_id)
        obs, info = env.reset(seed=1)
        assert set(obs) == {"observation", "achieved_goal", "desired_goal"}
        for t in range(50):
            obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
            assert not terminated
            assert truncated == (t == 49)
            assert info["is_success"] in (0.0, 1.0)
    assert "mamic/Receptor-v0" in gym.registry


def _episode(env_id, seed, steps=50):
    env = gym.make(env_id)
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    out = [obs["observation"].copy()]
    for _ in range(steps):
        obs, *_ = env.step(env.action_space.sample())
        out.append(obs["observation"].copy())
    return np.array(out)


def test_seeding_gives_identical_episodes():
    a, b, c = _episode("mamic/Push-v0", 3), _episode("mamic/Push-v0", 3), _episode("mamic/Push-v0", 4)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


@pytest.mark.parametrize("env_id", ["mamic/Push-v0", "mamic/Reach-v0", "mamic/Receptor-v0"])
def test_step_reward_equals_compute_reward_single_and_batched(env_id):
    env = gym.make(env_id)
    obs, _ = env.reset(seed=0)
    achieved, desired, infos, rewards = [], [], [], []
    for _ in range(50):
        obs, reward, _, _, info = env.step(env.action_space.sample())
        assert env.unwrapped.compute_reward(obs["achieved_goal"], obs["desired_goal"], info) == reward
        achieved.append(obs["achieved_goal"])
        desired.append(obs["desired_goal"])
        infos.append(info)
        rewards.append(reward)
    # SB3's HerReplayBuffer calls it with (N, 3) arrays and an array of info dicts.
    # Relabel half the rows to their own achieved goal to get successes too.
    achieved, desired = np.array(achieved), np.array(desired)
    desired[::2] = achieved[::2]
    batched = env.unwrapped.compute_reward(achieved, desired, np.array(infos))
    rows = [env.unwrapped.compute_reward(a, d, i) for a, d, i in zip(achieved, desired, infos)]
    assert batched.shape == (50,)
    assert np.array_equal(batched, np.array(rows))
    if env_id != "mamic/Receptor-v0":
        assert (batched[::2] == 0).all()


def test_receptor_reward_needs_the_activation_flag():
    env = gym.make("mamic/Receptor-v0").unwrapped
    goal = np.array([1.3, 0.75, 0.6])
    assert env.compute_reward(goal, goal, {"receptor_activated": False}) == -1.0
    assert env.compute_reward(goal, goal, {"receptor_activated": True}) == 0.0
    with pytest.raises(ValueError, match="receptor_activated"):
        env.compute_reward(goal, goal, {})


def test_bad_input_raises_value_error_naming_the_problem():
    env = gym.make("mamic/Push-v0").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(4,\)"):
        env.step(np.zeros(3, dtype=np.float32))
    with pytest.raises(ValueError, match=r"shape \(4,\)"):
        env.step(np.zeros((2, 4)))
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([0.0, np.nan, 0.0, 0.0]))
    with pytest.raises(ValueError, match=r"float32 or float64 array of shape \(4,\)"):
        env.step(np.array(["a", "b", "c", "d"]))
    with pytest.raises(ValueError, match="slide_far"):
        mamic.MamicEnv("pusj")
    with pytest.raises(ValueError, match="shape"):
        env.compute_reward(np.zeros((5, 3)), np.zeros((4, 3)), None)


def test_importing_mamic_needs_no_torch():
    code = (
        "import sys; sys.modules['torch'] = None\n"
        "import gymnasium as gym, mamic, numpy as np\n"
        "env = gym.make('mamic/PickAndPlace-v0'); env.reset(seed=0)\n"
        "env.step(np.zeros(4, dtype=np.float32)); print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr


def test_vector_env_steps_in_batch_and_autoresets():
    n = 3
    venv = mamic.make_vec("push", n, threads=2)
    obs, _ = venv.reset(seed=5)
    assert obs["observation"].shape == (n, 25) and venv.action_space.shape == (n, 4)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, size=(51, n, 4)).astype(np.float32)
    first = obs["observation"].copy()
    assert not np.array_equal(first[0], first[1]), "each env has its own seed"
    for t in range(50):
        obs, reward, terminated, truncated, info = venv.step(actions[t])
        assert reward.shape == (n,) and info["is_success"].shape == (n,)
    assert truncated.all()
    obs, reward, terminated, truncated, info = venv.step(actions[50])
    assert not truncated.any() and (reward == 0).all(), "the step after truncation resets"
    assert not np.array_equal(obs["observation"], first)
    # A seeded vector env is reproducible.
    again = mamic.make_vec("push", n, threads=1)
    obs2, _ = again.reset(seed=5)
    assert np.array_equal(obs2["observation"], first)


def test_a_bad_seed_is_gymnasium_s_error_in_the_single_and_the_vector_env():
    # The vector env raised OverflowError for -1 (and took 1.5 as 1); the single env
    # raises gymnasium's error, as gymnasium's own seeding (np_random) does.
    for env in (gym.make("mamic/Push-v0"), mamic.make_vec("push", 2, threads=1)):
        for seed, message in [
            (-1, "greater or equal to zero, actual value: -1"),
            (1.5, "must be a python integer"),
            (2**64, r"below 2\*\*64"),
        ]:
            with pytest.raises(gym.error.Error, match=message):
                env.reset(seed=seed)
        env.reset(seed=2**64 - 1)  # the largest seed is taken
    with pytest.raises(gym.error.Error, match="greater or equal to zero"):
        mamic.make_vec("push", 2, threads=1, seed=-3).reset()


def test_complex_actions_are_refused_naming_the_action():
    # numpy complex arrays were cast to float, dropping their imaginary parts unseen.
    env = gym.make("mamic/Push-v0").unwrapped
    env.reset(seed=0)
    for action, got in [
        (np.array([0.1j, 0, 0, 0]), "complex128"),
        (np.zeros(4, dtype=np.complex64), "complex64"),
        ([0.0, np.complex128(0.5), 0.0, 0.0], "an element of type complex128"),
        ([0.0, 0.5j, 0.0, 0.0], "an element of type complex"),
        (np.array([0.0, np.complex64(1), 0.0, 0.0], dtype=object), "an element of type complex64"),
    ]:
        with pytest.raises(ValueError, match=rf"action must be real: a float32 or float64 array of shape \(4,\); got {got}$"):
            env.step(action)
    env.step(np.zeros(4, dtype=np.float32))  # still steps
    n = 2
    venv = mamic.make_vec("push", n, threads=1)
    venv.reset(seed=0)
    for actions, got in [
        (np.zeros((n, 4), dtype=np.complex128), "complex128"),
        (np.array([[0, 0, 0, 0], [0, 1j, 0, 0]], dtype=object), "an element of type complex"),
    ]:
        with pytest.raises(ValueError, match=rf"actions must be real: a float32 or float64 array of shape \(2, 4\); got {got}$"):
            venv.step(actions)
    venv.step(np.zeros((n, 4), dtype=np.float32))
