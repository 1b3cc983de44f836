#!/usr/bin/env bash
# The project's test command (README): Rust tests, then the Python checks of our files
# with the official `mcap` package, in a project-local virtual environment it creates.
set -euo pipefail
cd "$(dirname "$0")/.."

cargo test --workspace --locked

venv=.venv
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
fi
# Idempotent: pip skips what is already installed.
"$venv/bin/pip" install --quiet --disable-pip-version-check pytest mcap
"$venv/bin/python" -m pytest -q tests/python
