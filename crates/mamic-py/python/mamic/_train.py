"""The Rust trainer from Python, and trained policies as plain numpy.

``train`` runs the ``mamic`` command-line trainer (the Rust learner on libtorch) and
returns its metrics; it writes the same run directory as ``mamic train``. The binary is
found from ``$MAMIC_BIN``, then ``mamic`` on ``PATH``, then this checkout's
``target/release`` or ``target/debug`` build. It finds libtorch through the rpath cargo
gave it (the torch==2.13.0 wheel in the project's ``.venv``, see
``scripts/setup-libtorch.sh``); ``pip install mamic[train]`` declares that torch.

``load`` reads a checkpoint (``checkpoint_best.mamic``) and gives a policy that acts on
observations with numpy alone: evaluating a trained policy needs no PyTorch.
"""
import csv
import json
import os
import shutil
import struct
import subprocess
from pathlib import Path

import numpy as np

_MAGIC = b"MAMICKP1"
_DTYPES = {"f32": np.float32, "f64": np.float64, "bool": np.bool_}


def _binary():
    env = os.environ.get("MAMIC_BIN")
    if env:
        return env
    found = shutil.which("mamic")
    if found:
        return found
    root = Path(__file__).resolve().parents[4]
    for profile in ("release", "debug"):
        candidate = root / "target" / profile / "mamic"
        if candidate.exists():
            return str(candidate)
    raise FileNotFoundError(
        "the mamic trainer binary was not found: set MAMIC_BIN, put `mamic` on PATH "
        "(cargo install --path crates/mamic-cli), or build this checkout (cargo build --release -p mamic-cli)"
    )


def _toml_value(value):
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    return repr(value)


def train(scene, algo="her", epochs=None, seed=None, workers=None, config=None, out=None, overrides=None, quiet=True):
    """Trains with the Rust learner and returns the metrics, one dict per epoch.

    ``config``: a TOML file path; ``overrides``: {"section.field": value} (``--set``).
    Raises RuntimeError with the trainer's message when it fails."""
    # Always name the run directory, so that the metrics are read from where they were written.
    run_dir = Path(out) if out is not None else Path("runs") / f"{scene}-{algo}-seed{seed or 0}"
    args = [_binary(), "train", scene, "--algo", algo, "--out", str(run_dir)]
    for flag, value in (("--epochs", epochs), ("--seed", seed), ("--workers", workers), ("--config", config)):
        if value is not None:
            args += [flag, str(value)]
    for key, value in (overrides or {}).items():
        args += ["--set", f"{key}={_toml_value(value)}"]
    result = subprocess.run(args, capture_output=quiet, text=True)
    if result.returncode != 0:
        message = (result.stderr or "").strip().splitlines()
        raise RuntimeError(message[-1] if message else f"mamic train exited with {result.returncode}")
    return read_metrics(run_dir)


def read_metrics(run_dir):
    """metrics.csv of a run directory as a list of dicts of numbers."""
    with open(Path(run_dir) / "metrics.csv", newline="") as f:
        return [{k: float(v) if "." in v or "e" in v.lower() or "nan" in v.lower() else int(v) for k, v in row.items()} for row in csv.DictReader(f)]


def read_checkpoint(path):
    """(metadata dict, {name: numpy array}) of a mamic checkpoint file."""
    data = Path(path).read_bytes()
    if len(data) < 24 or data[:8] != _MAGIC:
        raise ValueError(f"{path}: not a mamic checkpoint (bad magic)")
    (header_len,) = struct.unpack_from("<Q", data, 8)
    header = json.loads(data[16 : 16 + header_len])
    offset, arrays = 16 + header_len, {}
    for entry in header["arrays"]:
        dtype = np.dtype(_DTYPES[entry["dtype"]]).newbyteorder("<")
        arrays[entry["name"]] = np.frombuffer(data, dtype=dtype, count=entry["len"], offset=offset)
        offset += entry["len"] * dtype.itemsize
    return header["meta"], arrays


class Policy:
    """A trained actor with its normalisers: ``act(observation dict) -> action (4,)``."""

    def __init__(self, meta, actor):
        config = meta["config"]["ddpg"]
        self.obs_norm, self.goal_norm = meta["obs_normalizer"], meta["goal_normalizer"]
        obs_size = self.obs_norm["size"]
        sizes = [obs_size + 3] + [config["hidden_units"]] * config["hidden_layers"] + [4]
        self.layers, offset = [], 0
        for n_in, n_out in zip(sizes[:-1], sizes[1:]):
            w = actor[offset : offset + n_in * n_out].reshape(n_out, n_in).astype(np.float64)
            offset += n_in * n_out
            b = actor[offset : offset + n_out].astype(np.float64)
            offset += n_out
            self.layers.append((w, b))
        if offset != len(actor):
            raise ValueError(f"actor has {len(actor)} parameters; the config implies {offset}")
        self.scene = meta["config"]["scene"]["name"]
        self.epochs = meta["progress"]["epochs_done"]

    @staticmethod
    def _normalize(x, n):
        x = np.clip(np.asarray(x, dtype=np.float64), -n["clip_obs"], n["clip_obs"])
        return np.clip((x - np.asarray(n["mean"])) / np.asarray(n["std"]), -n["clip"], n["clip"])

    def act(self, obs):
        h = np.concatenate([self._normalize(obs["observation"], self.obs_norm), self._normalize(obs["desired_goal"], self.goal_norm)], axis=-1)
        for i, (w, b) in enumerate(self.layers):
            h = h @ w.T + b
            if i < len(self.layers) - 1:
                h = np.maximum(h, 0.0)
        return np.tanh(h).astype(np.float32)


def load(run_dir_or_checkpoint):
    """The policy of a run directory (its best checkpoint, else its latest) or of a checkpoint file."""
    path = Path(run_dir_or_checkpoint)
    if path.is_dir():
        for name in ("checkpoint_best.mamic", "checkpoint_latest.mamic"):
            if (path / name).exists():
                path = path / name
                break
        else:
            raise FileNotFoundError(f"{run_dir_or_checkpoint}: the run directory holds no checkpoint")
    meta, arrays = read_checkpoint(path)
    return Policy(meta, arrays["actor"])
