#!/usr/bin/env bash
# Python steps/s of mamic (single env and vectorised) next to the Rust-native figure and
# Gymnasium-Robotics' FetchPush-v4 (the peer), in one run.
set -euo pipefail
cd "$(dirname "$0")/.."
peer_python=${PEER_PYTHON:-/tmp/peer-venv/bin/python}
bash scripts/setup-libtorch.sh
cargo build --release -q -p mamic-cli
.venv/bin/pip install --quiet --disable-pip-version-check gymnasium "maturin>=1.16,<2"
VIRTUAL_ENV="$PWD/.venv" PATH="$PWD/.venv/bin:$PATH" maturin develop --release --quiet -m crates/mamic-py/Cargo.toml
echo "== peer: Gymnasium-Robotics FetchPush-v4"
"$peer_python" ../shared/peer/bench_mujoco_fetch.py --seconds 5 --repeats 3 --episodes 0 2>&1 | grep -i -E "push|reach|slide" | head -5
echo "== mamic: Rust-native"
./target/release/mamic bench sim push --seconds 5 --repeats 3 --threads 2
echo "== mamic: through Python"
.venv/bin/python benchmarks/python_env_speed.py --scene push --seconds 5
"$peer_python" ../shared/peer/cpuload.py 2>/dev/null || true
