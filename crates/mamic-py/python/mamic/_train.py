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

from . import _mamic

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


def _failure(command, result):
    """What a failed ``mamic`` command reports: its ``error: ...`` line(s) (the CLI's own
    errors and its argument parser's), or for a panic the panic's message and place,
    never the backtrace note that follows them."""
    lines = (result.stderr or "").strip().splitlines()
    errors = [line[len("error: "):] for line in lines if line.startswith("error: ")]
    if errors:
        return "; ".join(errors)
    for i, line in enumerate(lines):
        thread, marker, place = line.partition(" panicked at ")
        if not marker or not thread.startswith("thread "):
            continue
        # `thread 'main' panicked at src/x.rs:1:2:` and the message on the lines below it.
        message = []
        for below in lines[i + 1:]:
            if below.startswith(("note: ", "stack backtrace:")):
                break
            message.append(below.strip())
        text = " ".join(m for m in message if m)
        return f"mamic {command} panicked at {place.rstrip(':')}: {text}" if text else f"mamic {command} panicked at {place}"
    if result.returncode < 0:
        return f"mamic {command} was killed by signal {-result.returncode}"
    if result.stderr is None:
        return f"mamic {command} exited with status {result.returncode} (its messages are above)"
    rest = [line for line in lines if line.strip() and not line.startswith("note: ")]
    return rest[-1] if rest else f"mamic {command} exited with status {result.returncode}"


def train(scene, algo=None, epochs=None, seed=None, workers=None, config=None, out=None, overrides=None, quiet=True):
    """Trains with the Rust learner and returns the metrics, one dict per epoch.

    ``algo``: ``her``, ``ddpg``, a micro curriculum: ``micro-g``, ``micro-sg``,
    ``alpha-mix`` (as ``mamic train --algo``; their metrics add ``alpha``,
    ``gen_success``, ``gen_feasible``, ``gen_to_desired`` and ``gen_to_achieved``), or
    ``mamic`` (sub-goals from demonstrations learnt in stages; adds ``stage`` and
    ``subgoal_1``...). None: the scene's preset, as ``mamic train <scene>``: ``mamic``
    for ``receptor`` (its F prepared from cached scripted demonstrations on the first
    run), ``her`` elsewhere.
    ``config``: a TOML file path; ``overrides``: {"section.field": value} (``--set``),
    e.g. {"curriculum.gan_iterations": 50}.
    Raises RuntimeError with the trainer's message when it fails."""
    # Always name the run directory, so that the metrics are read from where they were written.
    # The CLI's default directory name, with the preset's algorithm where none is given.
    named = algo if algo is not None else ("mamic" if scene == "receptor" else "her")
    run_dir = Path(out) if out is not None else Path("runs") / f"{scene}-{named}-seed{seed or 0}"
    args = [_binary(), "train", scene, "--out", str(run_dir)]
    if algo is not None:
        args += ["--algo", algo]
    for flag, value in (("--epochs", epochs), ("--seed", seed), ("--workers", workers), ("--config", config)):
        if value is not None:
            args += [flag, str(value)]
    for key, value in (overrides or {}).items():
        args += ["--set", f"{key}={_toml_value(value)}"]
    result = subprocess.run(args, capture_output=quiet, text=True)
    if result.returncode != 0:
        raise RuntimeError(_failure("train", result))
    return read_metrics(run_dir)


def resume(run_dir, epochs=None, quiet=True):
    """Continues the run in ``run_dir`` from its latest checkpoint and returns all its
    metrics, as ``mamic train --resume DIR``: a killed run ends as if it had never
    stopped. ``epochs``: the epoch count to continue to (``--epochs``), which extends a
    finished run; the result is, bit for bit, the run started with that budget.
    Raises RuntimeError with the trainer's message when it fails (no such run, an
    ``epochs`` below those done, ...)."""
    args = [_binary(), "train", "--resume", str(run_dir)]
    if epochs is not None:
        args += ["--epochs", str(epochs)]
    result = subprocess.run(args, capture_output=quiet, text=True)
    if result.returncode != 0:
        raise RuntimeError(_failure("train", result))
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
        raise RuntimeError(_failure("eval", result))
    return json.loads(result.stdout.strip().splitlines()[-1])


def extract(demos, out, subgoals=2, seed=0, force=False):
    """Sub-goals from demonstrations and the sub-goal extractor F, as ``mamic extract``:
    ``demos`` is an MCAP file of ``mamic demo`` (or ``mamic.make`` episodes recorded by
    it), ``out`` the directory that receives ``subgoals.safetensors`` (F),
    ``subgoal_stats.csv``, ``f_error.csv``, ``fig4.png`` and ``fig4_signals.csv``. Returns
    a dict: ``model`` (F's path), ``stats`` and ``f_error`` (the two tables as lists of
    dicts).
    Raises RuntimeError with the command's message when it fails."""
    args = [_binary(), "extract", str(demos), "--subgoals", str(subgoals), "--seed", str(seed), "-o", str(out)]
    if force:
        args.append("--force")
    result = subprocess.run(args, capture_output=True, text=True)
    if result.returncode != 0:
        raise RuntimeError(_failure("extract", result))

    def table(name):
        with open(Path(out) / name, newline="") as f:
            return list(csv.DictReader(f))

    return {"model": Path(out) / "subgoals.safetensors", "stats": table("subgoal_stats.csv"), "f_error": table("f_error.csv")}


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


def _check_policy(path, meta, tensors, prefix="agent"):
    """The arrays a Policy uses, against the file's own config, as the Rust reader checks
    them: a file whose sha256 entry holds but whose actor or normalisers are not the ones
    its config makes (another scene's size, other layers) raises ValueError naming the
    file and the tensor, before anything acts with it."""
    try:
        config = meta["trainer"]["config"]
        scene, ddpg, normalizer = config["scene"]["name"], config["ddpg"], config["normalizer"]
        layers, units = int(ddpg["hidden_layers"]), int(ddpg["hidden_units"])
    except (KeyError, TypeError, ValueError) as e:
        raise ValueError(f"{path}: metadata `trainer` has no config with the scene, ddpg and normalizer ({e!r})") from None
    if config.get("algo") == "mamic":
        # A MaMiC policy acts in stages, its goal moving through the sub-goals its model F
        # predicts from the start state: not a plain observation -> action map.
        raise ValueError(
            f"{path}: a MaMiC policy (algo mamic) acts in stages with its sub-goal model; "
            "evaluate it with mamic.evaluate (or `mamic eval`), which runs the stages"
        )
    try:
        obs_size = _mamic.observation_size(scene)
    except ValueError as e:
        raise ValueError(f"{path}: its config's scene: {e}") from None

    def need(name, shape, dtype, needs):
        tensor = tensors.get(name)
        shape = list(shape)
        if tensor is None:
            raise ValueError(f"{path}: tensor `{name}` is missing; {needs} needs shape {shape}")
        got = list(tensor.shape)
        if got != shape:
            if len(got) == 1 and len(shape) == 1:
                raise ValueError(f"{path}: tensor `{name}` has {got[0]} values; {needs} needs {shape[0]}")
            raise ValueError(f"{path}: tensor `{name}` has shape {got} ({tensor.size} values); {needs} needs {shape}")
        if tensor.dtype != dtype:
            raise ValueError(f"{path}: tensor `{name}` is {tensor.dtype}; {needs} needs {np.dtype(dtype)}")

    sizes = [obs_size + 3] + [units] * layers + [4]
    for i, (n_in, n_out) in enumerate(zip(sizes, sizes[1:])):
        need(f"{prefix}.actor.{i}.weight", (n_out, n_in), np.float32, "the config's network")
        need(f"{prefix}.actor.{i}.bias", (n_out,), np.float32, "the config's network")
    extra = f"{prefix}.actor.{len(sizes) - 1}.weight"
    if extra in tensors:
        raise ValueError(f"{path}: tensor `{extra}` is one layer more than the config's network has ({layers} hidden)")
    for part, size, needs in (("obs_normalizer", obs_size, "the config's scene"), ("goal_normalizer", 3, "a goal")):
        entry = meta.get(f"{prefix}.{part}")
        if not isinstance(entry, dict):
            raise ValueError(f"{path}: no metadata `{prefix}.{part}`")
        if entry.get("size") != size:
            raise ValueError(f"{path}: metadata `{prefix}.{part}`: size {entry.get('size')}; {needs} needs {size}")
        for setting in ("eps", "clip", "clip_obs"):
            if entry.get(setting) != normalizer.get(setting):
                raise ValueError(
                    f"{path}: metadata `{prefix}.{part}`: {setting} {entry.get(setting)}, but the config's "
                    f"normalizer.{setting} is {normalizer.get(setting)}"
                )
        for name in ("mean", "std"):
            need(f"{prefix}.{part}.{name}", (size,), np.float64, needs)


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
    """The policy of a run directory (its best checkpoint, else its latest) or of a checkpoint file.

    A damaged file, or one whose actor or normalisers disagree with its own config,
    raises ValueError naming the file (and the tensor)."""
    path = Path(run_dir_or_checkpoint)
    if path.is_dir():
        for name in ("checkpoint_best.safetensors", "checkpoint_latest.safetensors", "checkpoint_best.mamic", "checkpoint_latest.mamic"):
            if (path / name).exists():
                path = path / name
                break
        else:
            raise FileNotFoundError(f"{run_dir_or_checkpoint}: the run directory holds no checkpoint")
    meta, tensors = read_checkpoint(path)
    _check_policy(path, meta, tensors)
    return Policy(meta, tensors)
