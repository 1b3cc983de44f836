"""Sweeps from Python: on this machine, or on a Ray cluster as Ray Tune trials.

``sweep(spec)`` runs ``mamic sweep spec`` here. ``sweep(spec, address=...)`` runs each
point of the spec as a Ray Tune trial on whichever node Ray schedules it: the trial runs
``mamic sweep spec --only POINT`` there (which trains the point, continues it where it
stopped or skips it when it is done: the local runner's own idempotence), and reports
each epoch's row of the point's metrics.csv to Tune as it is written. Ray is an
optional extra: ``pip install mamic[ray]``.

On a cluster every node needs the ``mamic`` binary (``MAMIC_BIN``, or on ``PATH``, at
the same path everywhere) and must see the spec and the sweep's run root at the same
path (a shared filesystem), since each trial's run directory is where the spec puts it.
The command is also ``mamic sweep spec.toml --ray ADDRESS``.
"""
import csv
import json
import os
import subprocess
import time
from pathlib import Path

from ._train import _binary, _failure

# How often a trial looks at its point's metrics.csv for new epochs (s).
_POLL_SECONDS = 1.0


def points(spec):
    """The spec's points as ``mamic sweep --dry-run --json`` lists them (name, dir,
    scene, algo, seed, epochs, status, epochs_done, train_args, resume_args), and the
    sweep's root and job count: a dict with ``points``, ``root``, ``jobs``, ``spec``.
    Raises RuntimeError with the CLI's message for a bad spec."""
    result = subprocess.run([_binary(), "sweep", str(spec), "--dry-run", "--json"], capture_output=True, text=True)
    if result.returncode != 0:
        raise RuntimeError(_failure("sweep", result))
    return json.loads(result.stdout)


def _rows(metrics_csv):
    """The rows of a metrics.csv written so far (numbers as floats), or [] if absent."""
    try:
        with open(metrics_csv, newline="") as f:
            return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]
    except FileNotFoundError:
        return []


def _run_point(config):
    """A Ray Tune trial: one point, trained (or continued, or found done) by the local
    runner, each new epoch reported to Tune."""
    from ray import tune

    binary, spec, cwd, name = (config[k] for k in ("binary", "spec", "cwd", "point"))
    run_dir = Path(cwd) / config["dirs"][name]
    metrics_csv = run_dir / "metrics.csv"
    log_path = run_dir.with_name(run_dir.name + ".ray.log")
    reported = len(_rows(metrics_csv))
    reported_any = False
    # The sweep's root, where this trial's log goes beside the point's run directory
    # (Tune's own storage under it usually made it already).
    run_dir.parent.mkdir(parents=True, exist_ok=True)
    with open(log_path, "a") as log:
        child = subprocess.Popen([binary, "sweep", spec, "--only", name, "--jobs", "1"], cwd=cwd, stdout=log, stderr=subprocess.STDOUT)
        try:
            while True:
                finished = child.poll() is not None
                rows = _rows(metrics_csv)
                for row in rows[reported:]:
                    tune.report({**row, "point": name})
                    reported_any = True
                reported = max(reported, len(rows))
                if finished:
                    break
                time.sleep(_POLL_SECONDS)
        finally:
            if child.poll() is None:
                child.kill()
                child.wait()
    if child.returncode != 0:
        tail = log_path.read_text().strip().splitlines()[-3:]
        raise RuntimeError(f"point {name}: mamic sweep exited with status {child.returncode}: {' / '.join(tail)}")
    rows = _rows(metrics_csv)
    if rows and not reported_any:
        # Done before this trial started: its last epoch is the trial's result.
        tune.report({**rows[-1], "point": name})


def sweep(spec, address=None, jobs=None, only=None, name=None, quiet=True):
    """Runs every point of a sweep spec (see ``benchmarks/sweeps/``).

    ``address=None``: here, as ``mamic sweep spec`` (``jobs`` runs at a time); returns
    each point's metrics (name -> list of rows). ``address``: a Ray cluster (``"auto"``
    for the one this node belongs to, ``"host:6379"``, or ``"local"`` for a Ray started
    in this process); each point is a Tune trial (``jobs``: trials at a time, default the
    spec's or as many as fit the cluster's CPUs at each run's ``run.torch_threads``).
    Returns name -> the point's last reported metrics. An interrupted Ray sweep is
    continued by calling this again with the same ``name`` (Tune restores the experiment
    from ``<root>/_tune/<name>``; each point then continues from its checkpoint).
    ``only``: a list of point names."""
    spec = str(Path(spec).resolve())
    listing = points(spec)
    chosen = [p for p in listing["points"] if not only or p["name"] in only]
    missing = sorted(set(only or []) - {p["name"] for p in listing["points"]})
    if missing:
        raise ValueError(f"{spec}: no such point(s): {', '.join(missing)}")
    if address is None:
        args = [_binary(), "sweep", spec]
        if jobs is not None:
            args += ["--jobs", str(jobs)]
        for point in only or []:
            args += ["--only", point]
        result = subprocess.run(args, capture_output=quiet, text=True)
        if result.returncode != 0:
            raise RuntimeError(_failure("sweep", result))
        from ._train import read_metrics

        return {p["name"]: read_metrics(p["dir"]) for p in chosen}
    return _sweep_on_ray(spec, listing, chosen, address, jobs, name)


def _local_ray_environment():
    """A Ray of this machine alone: its services on the loopback address (Ray reads this
    when it is imported; on Linux it otherwise binds the node's network address), and no
    usage report sent out."""
    os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")


def _sweep_on_ray(spec, listing, chosen, address, jobs, name):
    if address == "local":
        _local_ray_environment()
    try:
        import ray
        from ray import tune
    except ImportError as e:
        raise ImportError("sweeping on Ray needs Ray Tune: pip install mamic[ray]") from e

    cwd = os.getcwd()
    root = Path(listing["root"])
    root = root if root.is_absolute() else Path(cwd) / root
    name = name or Path(spec).stem
    if not ray.is_initialized():
        if address == "local":
            ray.init(include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address=address, include_dashboard=False, log_to_driver=False)
    threads = max([p.get("torch_threads", 1) for p in chosen] or [1])
    concurrent = jobs
    trainable = tune.with_resources(_run_point, {"cpu": threads})
    param_space = {
        "binary": _binary(),
        "spec": spec,
        "cwd": cwd,
        "dirs": {p["name"]: p["dir"] for p in chosen},
        "point": tune.grid_search([p["name"] for p in chosen]),
    }
    storage = str(root / "_tune")
    experiment = str(Path(storage) / name)
    if tune.Tuner.can_restore(experiment):
        tuner = tune.Tuner.restore(experiment, trainable=trainable, resume_unfinished=True, resume_errored=True)
    else:
        tuner = tune.Tuner(
            trainable,
            param_space=param_space,
            tune_config=tune.TuneConfig(max_concurrent_trials=concurrent),
            # A trial whose node was lost is started again elsewhere (up to 3 times): it
            # continues the point from its last checkpoint on the shared run root.
            run_config=tune.RunConfig(name=name, storage_path=storage, verbose=0, failure_config=tune.FailureConfig(max_failures=3)),
        )
    results = tuner.fit()
    errors = [r.error for r in results if r.error is not None]
    if errors:
        raise RuntimeError(f"{len(errors)} of {len(results)} points failed: {errors[0]}")
    return {r.metrics["point"]: r.metrics for r in results}


def main(argv=None):
    """``python -m mamic._sweep SPEC --address ADDRESS``: what ``mamic sweep --ray`` runs."""
    import argparse
    import sys

    parser = argparse.ArgumentParser(prog="python -m mamic._sweep", description="Run a mamic sweep spec on Ray Tune.")
    parser.add_argument("spec")
    parser.add_argument("--address", required=True, help="auto, HOST:PORT, or local")
    parser.add_argument("--jobs", type=int)
    parser.add_argument("--only", action="append")
    parser.add_argument("--name", help="the Tune experiment's name (default: the spec's file name)")
    args = parser.parse_args(argv)
    try:
        results = sweep(args.spec, address=args.address, jobs=args.jobs, only=args.only, name=args.name)
    except (RuntimeError, ValueError, ImportError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    for point, metrics in sorted(results.items()):
        print(f"{point}: epoch {int(metrics['epoch'])}, test success {metrics['test_success']:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
