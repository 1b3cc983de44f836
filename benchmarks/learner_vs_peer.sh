#!/usr/bin/env bash
# Learner throughput of mamic and of Stable-Baselines3 DDPG + HER (the peer), in one run on
# this machine, at the baselines' update ratio (40 updates per 100 env steps), one torch
# thread each (TORCH_THREADS=2 for two). MAMIC_ARGS adds options to mamic's side, e.g.
# MAMIC_ARGS="--set ddpg.matmul_precision=bf16".
# Peer set-up (scratch venv outside the repo), once:
#   python3 -m venv /tmp/peer-venv && /tmp/peer-venv/bin/pip install gymnasium-robotics "mujoco==3.2.7" stable-baselines3
set -euo pipefail
cd "$(dirname "$0")/.."
peer_python=${PEER_PYTHON:-/tmp/peer-venv/bin/python}
threads=${TORCH_THREADS:-1}
bash scripts/setup-libtorch.sh
cargo build --release -q -p mamic-cli
echo "== peer: SB3 DDPG+HER on FetchPush-v4, $threads torch thread(s)"
"$peer_python" ../shared/peer/bench_sb3_her.py --mode throughput --steps "${PEER_STEPS:-10000}" --threads "$threads" --eval-episodes 0
echo "== mamic: bench learner push, $threads torch thread(s)"
# shellcheck disable=SC2086 # MAMIC_ARGS is a list of words
./target/release/mamic bench learner push --torch-threads "$threads" ${MAMIC_ARGS:-}
"$peer_python" ../shared/peer/cpuload.py 2>/dev/null || true
