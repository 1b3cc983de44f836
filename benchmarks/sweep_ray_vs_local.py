"""The same two-point sweep by the local runner and as Ray Tune trials on a local Ray,
side by side: the wall-clock of each (Ray's includes starting Ray).

    .venv/bin/python benchmarks/sweep_ray_vs_local.py [EPOCHS]

Needs the Python module with Ray (`pip install mamic[ray]`) and a built `mamic`.
The points: reach, HER, seeds 0 and 1, 1 worker, epochs of 5 cycles (default 3 epochs).
"""
import os
import sys
import tempfile
import time
from pathlib import Path

from mamic._sweep import _local_ray_environment

_local_ray_environment()
import mamic  # noqa: E402

SPEC = """root = "{root}"
epochs = {epochs}
[set]
"run.workers" = 1
"schedule.cycles_per_epoch" = 5
"schedule.test_episodes_per_worker" = 5
[[grid]]
scenes = ["reach"]
algos = ["her"]
seeds = [0, 1]
"""

epochs = int(sys.argv[1]) if len(sys.argv) > 1 else 3
os.chdir(tempfile.mkdtemp(prefix="mamic-sweep-bench-"))
Path("local.toml").write_text(SPEC.format(root="local-runs", epochs=epochs))
Path("ray.toml").write_text(SPEC.format(root="ray-runs", epochs=epochs))
start = time.time()
mamic.sweep("local.toml", jobs=1)
local = time.time() - start
start = time.time()
mamic.sweep("ray.toml", address="local", jobs=1)
on_ray = time.time() - start
print(f"local runner {local:.1f} s, Ray Tune {on_ray:.1f} s, ratio {on_ray / local:.2f} (in {os.getcwd()})")
