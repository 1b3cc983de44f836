"""A sweep spec run as Ray Tune trials on a local Ray (``mamic.sweep(spec, address=...)``
and ``mamic sweep --ray``): both trials finish, their metrics reach Tune, and their run
directories hold what the same points run by the local runner hold."""
import csv
import os
import subprocess
import sys
from pathlib import Path

import pytest

import mamic
from mamic._sweep import _local_ray_environment
from mamic._train import _binary

# Before Ray is imported: its services on the loopback address, no usage report.
_local_ray_environment()
import ray  # noqa: E402

# Two points of one epoch of two cycles each (reach, HER, 1 worker): seconds each.
SPEC = """root = "{root}"
epochs = 1
[set]
"run.workers" = 1
"schedule.cycles_per_epoch" = 2
"schedule.test_episodes_per_worker" = 2
"ddpg.batch_size" = 64
[[grid]]
scenes = ["reach"]
algos = ["her"]
seeds = [0, 1]
"""


def _write_spec(path, root):
    path.write_text(SPEC.format(root=root))
    return path


def _without_wall_clock(run_dir):
    """metrics.csv's rows without the wall-clock columns: what a fixed seed makes equal."""
    with open(run_dir / "metrics.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    return [{k: v for k, v in row.items() if k not in ("epoch_seconds", "wall_seconds")} for row in rows]


def test_the_cli_runs_a_spec_on_ray(tmp_path):
    # Before the module's own Ray starts: `--ray local` starts one for the sweep.
    spec = _write_spec(tmp_path / "cli.toml", "cli-runs")
    env = {**os.environ, "MAMIC_PYTHON": sys.executable}
    result = subprocess.run([_binary(), "sweep", str(spec), "--ray", "local"], cwd=tmp_path, env=env, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    for seed in (0, 1):
        assert f"reach-her-seed{seed}: epoch 1" in result.stdout, result.stdout
        assert len(_without_wall_clock(tmp_path / "cli-runs" / f"reach-her-seed{seed}")) == 1


@pytest.fixture(scope="module")
def local_ray():
    # A small Ray of this process's own: 2 CPUs, a small object store, no dashboard.
    ray.init(num_cpus=2, object_store_memory=80 * 1024 * 1024, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def test_a_spec_on_ray_gives_the_runs_of_the_local_runner(tmp_path, local_ray, monkeypatch):
    monkeypatch.chdir(tmp_path)
    local = mamic.sweep(_write_spec(tmp_path / "local.toml", "local-runs"))
    assert sorted(local) == ["reach-her-seed0", "reach-her-seed1"]

    on_ray = mamic.sweep(_write_spec(tmp_path / "ray.toml", "ray-runs"), address="local")
    assert sorted(on_ray) == ["reach-her-seed0", "reach-her-seed1"]
    for name, result in on_ray.items():
        # Tune's result is the point's last epoch, as metrics.csv has it.
        assert result["point"] == name
        assert result["epoch"] == 1
        assert result["env_steps"] == 2 * 2 * 50, result
        run_dir = tmp_path / "ray-runs" / name
        assert result["test_success"] == float(_without_wall_clock(run_dir)[-1]["test_success"])
        assert _without_wall_clock(run_dir) == _without_wall_clock(tmp_path / "local-runs" / name), name
        assert (run_dir / "checkpoint_latest.safetensors").is_file()

    # Tune kept the experiment: run again, it is restored, nothing is retrained, and the
    # results are the same.
    assert (tmp_path / "ray-runs" / "_tune" / "ray").is_dir()
    before = {n: (tmp_path / "ray-runs" / n / "metrics.csv").stat().st_mtime_ns for n in on_ray}
    again = mamic.sweep(tmp_path / "ray.toml", address="local")
    assert {n: r["test_success"] for n, r in again.items()} == {n: r["test_success"] for n, r in on_ray.items()}
    assert {n: (tmp_path / "ray-runs" / n / "metrics.csv").stat().st_mtime_ns for n in on_ray} == before


def test_the_cli_refuses_a_bad_spec_before_ray_starts(tmp_path):
    spec = tmp_path / "bad.toml"
    spec.write_text(SPEC.format(root="runs").replace('scenes = ["reach"]', 'scenes = ["rech"]'))
    result = subprocess.run([_binary(), "sweep", str(spec), "--ray", "local"], capture_output=True, text=True)
    assert result.returncode == 1, result
    assert "rech" in result.stderr and "panicked" not in result.stderr, result.stderr
    with pytest.raises(RuntimeError, match="rech"):
        mamic.sweep(spec, address="local")
