#!/usr/bin/env bash
# The project's test command (README): libtorch set-up (once), Rust tests, then the Python
# checks of our files with the official `mcap` package, all in the project-local .venv.
set -euo pipefail
cd "$(dirname "$0")/.."

bash scripts/setup-libtorch.sh
cargo test --workspace --locked

venv=.venv
# Idempotent: pip skips what is already installed.
"$venv/bin/pip" install --quiet --disable-pip-version-check pytest mcap
"$venv/bin/python" -m pytest -q tests/python
