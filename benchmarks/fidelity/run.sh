#!/usr/bin/env bash
# World fidelity side by side (issue 13): the same scripted probes on Gymnasium-Robotics'
# MuJoCo Fetch v4 envs and on mamic's envs, joined into one table (docs/fidelity.md).
#   bash benchmarks/fidelity/run.sh [--quick] [--keep DIR]
# MuJoCo peer venv (shared/peer/README.md):
#   python3 -m venv /tmp/peer-venv && /tmp/peer-venv/bin/pip install gymnasium-robotics "mujoco==3.2.7"
# Override the interpreters with MUJOCO_PYTHON / MAMIC_PYTHON.
set -euo pipefail
cd "$(dirname "$0")/../.."
exec nice -n 19 python3 benchmarks/fidelity/run.py \
  --mujoco-python "${MUJOCO_PYTHON:-/tmp/peer-venv/bin/python}" \
  --mamic-python "${MAMIC_PYTHON:-$PWD/.venv/bin/python}" "$@"
