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


def test_train_runs_the_micro_curriculum_like_the_cli(tmp_path):
    out = tmp_path / "push-hard-micro"
    # A tiny budget: 2 epochs of 3 cycles, the GAN training 10 iterations every 30 updates.
    metrics = mamic.train(
        "push_hard",
        algo="micro-g",
        epochs=2,
        seed=1,
        workers=1,
        out=out,
        overrides={
            "schedule.cycles_per_epoch": 3,
            "schedule.test_episodes_per_worker": 2,
            "curriculum.gan_every_updates": 30,
            "curriculum.gan_iterations": 10,
        },
    )
    assert [m["epoch"] for m in metrics] == [1, 2]
    for m in metrics:
        assert m["alpha"] == 0, m
        assert m["gen_feasible"] == 1, m
        assert 0 <= m["gen_success"] <= 1 and m["gen_to_desired"] > 0 and m["gen_to_achieved"] >= 0, m
    assert mamic.load(out).scene == "push_hard"
    with pytest.raises(RuntimeError, match="micro-x"):
        mamic.train("push_hard", algo="micro-x", epochs=1, out=tmp_path / "never")


def test_train_receptor_runs_mamic_like_the_cli(tmp_path):
    out = tmp_path / "receptor-mamic"
    # The preset's algorithm (MaMiC) with F from 30 cached demonstrations, 2 epochs of 2
    # cycles, the first stage handed on after one epoch.
    overrides = {
        "schedule.cycles_per_epoch": 2,
        "schedule.test_episodes_per_worker": 2,
        "stages.demos": 30,
        "stages.cache_dir": str(tmp_path / "cache"),
        "stages.advance_success": 0.0,
        "stages.advance_epochs": 1,
        "curriculum.gan_every_updates": 30,
        "curriculum.gan_iterations": 10,
    }
    metrics = mamic.train("receptor", epochs=2, seed=1, workers=1, out=out, overrides=overrides)
    assert [m["stage"] for m in metrics] == [1, 2], metrics
    assert all(0 <= m["subgoal_1"] <= 1 and 0 <= m["subgoal_2"] <= 1 for m in metrics), metrics
    assert 'algo = "mamic"' in (out / "config.toml").read_text()
    result = mamic.evaluate(out, episodes=2, seed=3)
    assert result["episodes"] == 2 and 0 <= result["success_rate"] <= 1, result
    # A staged policy is not a plain observation -> action map: load says so.
    with pytest.raises(ValueError, match="MaMiC policy"):
        mamic.load(out)


def test_trainer_errors_are_raised_with_the_trainer_s_message(tmp_path):
    with pytest.raises(RuntimeError, match="unknown scene"):
        mamic.train("pusj", epochs=1, out=tmp_path / "never")
    with pytest.raises(RuntimeError, match="ddpg.gamma"):
        mamic.train("reach", epochs=1, out=tmp_path / "never", overrides={"ddpg.gamma": 3.0})
    with pytest.raises(FileNotFoundError, match="no checkpoint"):
        mamic.load(tmp_path)
    with pytest.raises(RuntimeError, match="no checkpoint"):
        mamic.evaluate(tmp_path)


def test_resume_extends_a_finished_run_to_the_run_started_with_the_longer_budget(tmp_path):
    tiny = {"schedule.cycles_per_epoch": 2, "schedule.test_episodes_per_worker": 2}

    def without_clock(rows):
        return [{k: v for k, v in row.items() if k not in ("epoch_seconds", "wall_seconds")} for row in rows]

    straight = mamic.train("reach", epochs=2, seed=4, workers=1, out=tmp_path / "straight", overrides=tiny)
    short = tmp_path / "short"
    assert len(mamic.train("reach", epochs=1, seed=4, workers=1, out=short, overrides=tiny)) == 1
    assert without_clock(mamic.resume(short)) == without_clock(straight[:1]), "a finished run resumed: nothing more"
    assert without_clock(mamic.resume(short, epochs=2)) == without_clock(straight)
    assert (short / "config.toml").read_text() == (tmp_path / "straight" / "config.toml").read_text()
    with pytest.raises(RuntimeError, match="below the 2 epochs"):
        mamic.resume(short, epochs=1)
    with pytest.raises(RuntimeError, match="no such run directory"):
        mamic.resume(tmp_path / "never")


def _rewrite_checkpoint(path, change):
    """Rewrites a checkpoint after `change(meta, tensors)` edits its parsed metadata and
    its arrays, with a valid sha256 entry, computed as the Rust writer does: every
    other metadata entry in key order (key, NUL, value, NUL), then every tensor in name
    order (name, NUL, its raw little-endian data)."""
    import hashlib
    import json

    import safetensors
    import safetensors.numpy

    data = path.read_bytes()
    tensors = dict(safetensors.numpy.load(data))
    with safetensors.safe_open(str(path), framework="np") as f:
        raw = dict(f.metadata())
    meta = {key: json.loads(value) for key, value in raw.items() if key not in ("format", "sha256")}
    change(meta, tensors)
    metadata = {key: json.dumps(value) for key, value in meta.items()}
    metadata["format"] = raw["format"]
    digest = hashlib.sha256()
    for key in sorted(metadata):
        digest.update(key.encode() + b"\0" + metadata[key].encode() + b"\0")
    for name in sorted(tensors):
        digest.update(name.encode() + b"\0" + np.ascontiguousarray(tensors[name]).tobytes())
    metadata["sha256"] = digest.hexdigest()
    path.write_bytes(safetensors.numpy.save(tensors, metadata=metadata))


def test_a_checkpoint_whose_arrays_disagree_with_its_config_is_refused_naming_the_array(tmp_path):
    out = tmp_path / "run"
    mamic.train("reach", epochs=1, seed=1, workers=1, out=out, overrides={"schedule.cycles_per_epoch": 1, "schedule.test_episodes_per_worker": 1})
    best = out / "checkpoint_best.safetensors"
    original = best.read_bytes()
    mamic.load(out)  # the real file loads

    def longer_mean(meta, tensors):  # push's 25 observation values where reach has 10
        tensors["agent.obs_normalizer.mean"] = np.resize(tensors["agent.obs_normalizer.mean"], 25)

    def wider_actor(meta, tensors):
        tensors["agent.actor.0.weight"] = tensors["agent.actor.0.weight"].reshape(128, 26)

    def another_clip(meta, tensors):
        meta["agent.goal_normalizer"]["clip_obs"] = 5.0

    def one_layer_more(meta, tensors):
        tensors["agent.actor.4.weight"] = np.zeros((4, 4), dtype=np.float32)

    for change, message in [
        (longer_mean, "tensor `agent.obs_normalizer.mean` has 25 values; the config's scene needs 10"),
        (wider_actor, r"tensor `agent.actor.0.weight` has shape \[128, 26\] \(3328 values\); the config's network needs \[256, 13\]"),
        (another_clip, "metadata `agent.goal_normalizer`: clip_obs 5.0, but the config's normalizer.clip_obs is 200.0"),
        (one_layer_more, r"tensor `agent.actor.4.weight` is one layer more than the config's network has \(3 hidden\)"),
    ]:
        best.write_bytes(original)
        _rewrite_checkpoint(best, change)
        with pytest.raises(ValueError, match="checkpoint_best.safetensors: " + message):
            mamic.load(out)
    # The Rust reader (`mamic eval`, through mamic.evaluate) refuses the same file.
    best.write_bytes(original)
    _rewrite_checkpoint(best, longer_mean)
    with pytest.raises(RuntimeError, match="checkpoint_best.safetensors: tensor `agent.obs_normalizer.mean` has 25 values; the config's scene needs 10"):
        mamic.evaluate(out, episodes=1)


def test_a_failing_trainer_raises_its_error_not_its_last_stderr_line(tmp_path, monkeypatch):
    # Inputs the binary refuses: its argument parser's error (its last stderr line is
    # "For more information, try '--help'."), and a config value out of range.
    for kwargs, message in [
        ({"seed": -1}, "^unexpected argument '-1' found$"),
        ({"epochs": 1.5}, "^invalid value '1.5' for '--epochs <EPOCHS>'"),
        ({"overrides": {"ddpg.gamma": 3.0}}, r"^config --set ddpg.gamma=3.0: field `ddpg.gamma`: 3 is not a number in \[0, "),
    ]:
        with pytest.raises(RuntimeError, match=message):
            mamic.train("reach", out=tmp_path / "never", **kwargs)
    assert not (tmp_path / "never").exists()
    # A panic (none is known to be reachable; this is its stderr, backtrace on, as Rust
    # prints it): the panic's message and place, not the backtrace's note.
    fake = tmp_path / "mamic"
    fake.write_text(
        "#!/bin/sh\n"
        "cat >&2 <<'END'\n"
        "thread 'main' (4242) panicked at crates/mamic-core/src/replay.rs:170:13:\n"
        "assertion `left == right` failed: episode length differs from the buffer's horizon\n"
        "  left: 200\n"
        " right: 160\n"
        "stack backtrace:\n"
        "   0: __rustc::rust_begin_unwind\n"
        "note: Some details are omitted, run with `RUST_BACKTRACE=full` for a verbose backtrace.\n"
        "END\n"
        "exit 101\n"
    )
    fake.chmod(0o755)
    monkeypatch.setenv("MAMIC_BIN", str(fake))
    with pytest.raises(RuntimeError) as raised:
        mamic.train("reach", out=tmp_path / "never")
    assert str(raised.value) == (
        "mamic train panicked at crates/mamic-core/src/replay.rs:170:13: assertion `left == right` failed: "
        "episode length differs from the buffer's horizon left: 200 right: 160"
    )


def test_extract_gives_f_and_its_tables_like_the_cli(tmp_path):
    import subprocess

    from mamic._train import _binary

    demos = tmp_path / "receptor.mcap"
    subprocess.run([_binary(), "demo", "receptor", "--episodes", "30", "-o", str(demos)], check=True, capture_output=True)
    result = mamic.extract(demos, tmp_path / "f", subgoals=2)
    assert result["model"].is_file() and (tmp_path / "f" / "fig4.png").is_file()
    assert [row["subgoal"] for row in result["stats"]] == ["1", "2", "any"], result["stats"]
    assert all(float(row["mean_error_m"]) > 0 for row in result["f_error"]), result["f_error"]
    with pytest.raises(RuntimeError, match="--force"):
        mamic.extract(demos, tmp_path / "f", subgoals=2)
