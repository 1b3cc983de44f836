#!/usr/bin/env bash
# The project's test command (README): libtorch set-up (once), the Rust tests, then the
# Python module (built with maturin into the project-local .venv) and its tests: the
# gymnasium environments, Stable-Baselines3 as a real client, and our MCAP files read
# by the official `mcap` package, and a sweep on a local Ray (Ray Tune).
set -euo pipefail
cd "$(dirname "$0")/.."

bash scripts/setup-libtorch.sh
cargo test --workspace --locked

venv=.venv
# Idempotent: pip skips what is already installed (torch is already there for SB3).
"$venv/bin/pip" install --quiet --disable-pip-version-check pytest mcap mcap-protobuf-support safetensors gymnasium stable-baselines3 "ray[tune]>=2.40,<3" "maturin>=1.16,<2"
VIRTUAL_ENV="$PWD/$venv" PATH="$PWD/$venv/bin:$PATH" maturin develop --quiet -m crates/mamic-py/Cargo.toml
"$venv/bin/python" -m pytest -q tests/python
