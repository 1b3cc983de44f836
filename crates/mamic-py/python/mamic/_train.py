"""The Rust trainer from Python, and trained policies as plain numpy.

``train`` runs the ``mamic`` command-line trainer (the Rust learner on libtorch) and
returns its metrics; it writes the same run directory as ``mamic train``. The binary is
found from ``$MAMIC_BIN``, then ``mamic`` on ``PATH``, then this checkout's
``target/release`` or ``target/debug`` build. It finds libtorch through the rpath cargo
gave it (the torch==2.13.0 wheel in the project's ``.venv``, see
``scripts/setup-libtorch.sh``); ``pip install mamic[train]`` declares that torch.

``load`` reads a checkpoint (``checkpoint_best.safetensors``, checked against its
sha256 entry) with the ``safetensors`` package and gives a policy that acts on
observations with numpy alone: using a trained policy needs no PyTorch.
"""
import csv
import hashlib
import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import safetensors
import safetensors.numpy

_FORMAT = "mamic-checkpoint-2"
# The container of earlier versions, refused with what to do.
_OLD_MAGIC = b"MAMICKP1"
_LAST_COMMIT_WITH_OLD_FORMAT = "aac5795"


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


def evaluate(target, episodes=100, seed=12345):
    """Deterministic episodes of a trained policy (a run directory, i.e. its best
    checkpoint, or a checkpoint file), run by the Rust evaluator that the trainer's test
    phase and ``mamic eval`` use. Returns a dict: ``success_rate``, ``successes``,
    ``episodes``, ``epochs_done``, ``scene``, ``label``, ``checkpoint``, ``seed``.
    Raises RuntimeError with the evaluator's message when it fails."""
    args = [_binary(), "eval", str(target), "--episodes", str(episodes), "--seed", str(seed), "--json"]
    result = subprocess.run(args, capture_output=True, text=True)
    if result.returncode != 0:
        message = (result.stderr or "").strip().splitlines()
        raise RuntimeError(message[-1] if message else f"mamic eval exited with {result.returncode}")
    return json.loads(result.stdout.strip().splitlines()[-1])


def read_metrics(run_dir):
    """metrics.csv of a run directory as a list of dicts of numbers."""
    with open(Path(run_dir) / "metrics.csv", newline="") as f:
        return [{k: float(v) if "." in v or "e" in v.lower() or "nan" in v.lower() else int(v) for k, v in row.items()} for row in csv.DictReader(f)]


def read_checkpoint(path):
    """(metadata, tensors) of a mamic checkpoint (a safetensors file): metadata maps each
    component ("trainer", "agent.obs_normalizer", ...) to its parsed JSON entry, tensors
    maps names ("agent.actor.0.weight", ...) to numpy arrays. The file's sha256 entry is
    checked, so a truncated, corrupt or edited file raises ValueError naming the file."""
    path = Path(path)
    data = path.read_bytes()
    if data[:8] == _OLD_MAGIC:
        raise ValueError(
            f"{path}: written in the container of earlier mamic versions (MAMICKP1), which this version "
            f"no longer reads: evaluate it with mamic at commit {_LAST_COMMIT_WITH_OLD_FORMAT}, or train again"
        )
    try:
        tensors = safetensors.numpy.load(data)
        with safetensors.safe_open(str(path), framework="np") as f:
            metadata = dict(f.metadata() or {})
    except Exception as e:  # the package raises its own SafetensorError, or OSError
        raise ValueError(f"{path}: not a safetensors file, or truncated or corrupt ({e})") from None
    if metadata.get("format") != _FORMAT:
        raise ValueError(f"{path}: format {metadata.get('format')!r}, expected {_FORMAT!r}")
    stored = metadata.pop("sha256", None)
    digest = hashlib.sha256()
    for key in sorted(metadata):
        digest.update(key.encode() + b"\0" + metadata[key].encode() + b"\0")
    for name in sorted(tensors):
        digest.update(name.encode() + b"\0")
        digest.update(np.ascontiguousarray(tensors[name]).tobytes())
    if digest.hexdigest() != stored:
        raise ValueError(f"{path}: corrupt or edited (sha256 mismatch)")
    meta = {key: json.loads(value) for key, value in metadata.items() if key != "format"}
    return meta, tensors


class Policy:
    """A trained actor with its normalisers: ``act(observation dict) -> action (4,)``."""

    def __init__(self, meta, tensors, prefix="agent"):
        trainer = meta["trainer"]
        self.scene = trainer["config"]["scene"]["name"]
        self.epochs = trainer["progress"]["epochs_done"]
        self.layers, i = [], 0
        while f"{prefix}.actor.{i}.weight" in tensors:
            w = tensors[f"{prefix}.actor.{i}.weight"].astype(np.float64)
            b = tensors[f"{prefix}.actor.{i}.bias"].astype(np.float64)
            self.layers.append((w, b))
            i += 1
        if not self.layers:
            raise ValueError(f"the checkpoint has no {prefix}.actor layers")
        self.obs_norm, self.goal_norm = ({**meta[f"{prefix}.{part}"], "mean": tensors[f"{prefix}.{part}.mean"], "std": tensors[f"{prefix}.{part}.std"]} for part in ("obs_normalizer", "goal_normalizer"))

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
        for name in ("checkpoint_best.safetensors", "checkpoint_latest.safetensors", "checkpoint_best.mamic", "checkpoint_latest.mamic"):
            if (path / name).exists():
                path = path / name
                break
        else:
            raise FileNotFoundError(f"{run_dir_or_checkpoint}: the run directory holds no checkpoint")
    meta, tensors = read_checkpoint(path)
    return Policy(meta, tensors)
