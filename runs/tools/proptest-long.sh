#!/usr/bin/env bash
# The long randomized property-test run (not CI, which draws one fixed set:
# PROPTEST_RNG_SEED in .cargo/config.toml). Each round draws a fresh seed for
# every property test of the unit tests and of runs' integration tests
# (agents, bad input). proptest saves a failing case's seed under
# proptest-regressions/ beside the test's source: commit that file, and every
# later `cargo test` replays the case first.
#   bash runs/tools/proptest-long.sh [ROUNDS]     (default 20)
set -euo pipefail
cd "$(dirname "$0")/../.."
rounds=${1:-20}
case $rounds in '' | *[!0-9]*) echo "ROUNDS must be a positive integer, got '$rounds'" >&2; exit 2 ;; esac
for i in $(seq 1 "$rounds"); do
  seed=$(od -An -N4 -tu4 /dev/urandom | tr -d ' ')
  echo "round $i/$rounds: PROPTEST_RNG_SEED=$seed"
  PROPTEST_RNG_SEED=$seed cargo test --workspace --release --lib -q
  PROPTEST_RNG_SEED=$seed cargo test -p hypodagger-runs --release --test it -q -- agents:: bad_input::
done
echo "$rounds rounds passed"
