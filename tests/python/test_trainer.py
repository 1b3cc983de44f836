"""The Rust trainer driven from Python, and a trained policy loaded as numpy."""
import gymnasium as gym
import numpy as np
import pytest

import mamic


def test_train_writes_the_run_directory_and_load_gives_a_working_policy(tmp_path):
    out = tmp_path / "reach-run"
    # 3 epochs of 10 cycles: 2 of 5 (the budget this test had) left reach at 0.4-0.6 on
    # seeds 0-3 after the learner's float rounding changed; 3 of 10 reaches 1.0 on seed 0.
    metrics = mamic.train(
        "reach",
        epochs=3,
        seed=0,
        workers=1,
        out=out,
        overrides={"schedule.cycles_per_epoch": 10, "schedule.test_episodes_per_worker": 5},
    )
    assert [m["epoch"] for m in metrics] == [1, 2, 3]
    assert metrics[-1]["env_steps"] == 3 * 10 * 2 * 50
    for name in ["config.toml", "metrics.csv", "learning_curve.svg", "checkpoint_latest.mamic", "checkpoint_best.mamic"]:
        assert (out / name).is_file(), name
    assert max(m["test_success"] for m in metrics) >= 0.8, metrics

    policy = mamic.load(out)
    assert policy.scene == "reach"
    env = gym.make("mamic/Reach-v0")
    successes = []
    for episode in range(10):
        obs, _ = env.reset(seed=500 + episode)
        for _ in range(50):
            obs, _, _, _, info = env.step(policy.act(obs))
        successes.append(info["is_success"])
    assert np.mean(successes) >= 0.8, successes


def test_trainer_errors_are_raised_with_the_trainer_s_message(tmp_path):
    with pytest.raises(RuntimeError, match="unknown scene"):
        mamic.train("pusj", epochs=1, out=tmp_path / "never")
    with pytest.raises(RuntimeError, match="ddpg.gamma"):
        mamic.train("reach", epochs=1, out=tmp_path / "never", overrides={"ddpg.gamma": 3.0})
    with pytest.raises(FileNotFoundError, match="no checkpoint"):
        mamic.load(tmp_path)
