#!/usr/bin/env bash
# Env steps/s of mamic and of Gymnasium-Robotics' MuJoCo Fetch (the peer), in one run on
# this machine, so that the ratio means something on a shared, noisy machine.
# Peer set-up (scratch venv outside the repo), once:
#   python3 -m venv /tmp/peer-venv && /tmp/peer-venv/bin/pip install gymnasium-robotics "mujoco==3.2.7"
set -euo pipefail
cd "$(dirname "$0")/.."
peer_python=${PEER_PYTHON:-/tmp/peer-venv/bin/python}
peer_script=${PEER_SCRIPT:-../shared/peer/bench_mujoco_fetch.py}
seconds=${SECONDS_PER_REPEAT:-5}
cargo build --release -q -p mamic-cli
echo "== peer: $peer_script"
"$peer_python" "$peer_script" --seconds "$seconds" --repeats 3 --episodes 20
for scene in push slide pick_and_place; do
  echo "== mamic: $scene"
  ./target/release/mamic bench sim "$scene" --seconds "$seconds" --repeats 3
done
"$peer_python" ../shared/peer/cpuload.py 2>/dev/null || true
