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
    for name in ["config.toml", "metrics.csv", "learning_curve.svg", "checkpoint_latest.safetensors", "checkpoint_best.safetensors"]:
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

    # The Rust evaluator (the trainer's test phase, `mamic eval`) on the same checkpoint.
    result = mamic.evaluate(out, episodes=20, seed=7)
    assert (result["scene"], result["episodes"], result["seed"]) == ("reach", 20, 7)
    assert result["success_rate"] == result["successes"] / 20 >= 0.8, result
    assert mamic.evaluate(out, episodes=20, seed=7) == result, "same seed, same evaluation"

    # The checkpoint is a safetensors file any reader opens, with named, shaped tensors.
    from safetensors.numpy import load_file

    tensors = load_file(str(out / "checkpoint_best.safetensors"))
    assert tensors["agent.actor.0.weight"].shape == (256, 10 + 3)
    assert tensors["agent.actor.3.bias"].shape == (4,)
    # A damaged or truncated copy is refused, naming the file.
    data = (out / "checkpoint_best.safetensors").read_bytes()
    for name, damaged in [("flipped", data[:-100] + bytes([data[-100] ^ 1]) + data[-99:]), ("truncated", data[: len(data) // 2])]:
        copy = tmp_path / f"{name}.safetensors"
        copy.write_bytes(damaged)
        with pytest.raises(ValueError, match=f"{name}.safetensors.*(sha256 mismatch|truncated)"):
            mamic.load(copy)


def test_trainer_errors_are_raised_with_the_trainer_s_message(tmp_path):
    with pytest.raises(RuntimeError, match="unknown scene"):
        mamic.train("pusj", epochs=1, out=tmp_path / "never")
    with pytest.raises(RuntimeError, match="ddpg.gamma"):
        mamic.train("reach", epochs=1, out=tmp_path / "never", overrides={"ddpg.gamma": 3.0})
    with pytest.raises(FileNotFoundError, match="no checkpoint"):
        mamic.load(tmp_path)
    with pytest.raises(RuntimeError, match="no checkpoint"):
        mamic.evaluate(tmp_path)
