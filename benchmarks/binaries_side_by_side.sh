#!/usr/bin/env bash
# Speed of two mamic binaries side by side, alternating A B A B in one run, so that a
# change that touches a hot path (a restructuring, say) can be checked for a slowdown
# on a shared, noisy machine: `bench sim` on SCENES (one thread and all cores) and
# `bench learner push` (one worker, batch 256, as in docs/benchmarks.md) on one and two
# torch threads.
#
#   bash benchmarks/binaries_side_by_side.sh OLD_BINARY NEW_BINARY
#
# Build the old one from a worktree, e.g.
#   git worktree add /tmp/mamic-old <commit> && (cd /tmp/mamic-old && cargo build --release -p mamic-cli)
# ROUNDS (default 3), SCENES (default "push pick_and_place") and SIM_SECONDS (default 3)
# change the run.
set -euo pipefail
old=${1:?usage: $0 OLD_BINARY NEW_BINARY}
new=${2:?usage: $0 OLD_BINARY NEW_BINARY}
rounds=${ROUNDS:-3}
scenes=${SCENES:-push pick_and_place}
seconds=${SIM_SECONDS:-3}
for round in $(seq 1 "$rounds"); do
  for which in old new; do
    binary=$old
    [ "$which" = new ] && binary=$new
    for scene in $scenes; do
      echo "== round $round, $which: bench sim $scene"
      "$binary" bench sim "$scene" --seconds "$seconds" --repeats 3
    done
    for threads in 1 2; do
      echo "== round $round, $which: bench learner push, $threads torch thread(s)"
      "$binary" bench learner push --torch-threads "$threads"
    done
  done
done
