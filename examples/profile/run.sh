#!/usr/bin/env bash
# Where a step goes, per scenario: callgrind's instruction counts of the server's batch
# path in process (`excavator bench batch`: one residual session for a whole episode (900 rounds), then the same
# episodes on one thread), summarised by table.py into the table of docs/results.md
# ("Where a step goes"). Counts, not timings: the same on any x86-64 machine for the same
# binary, whatever else the machine runs. About 20 minutes for every scenario.
#
#   examples/profile/run.sh [OUT_DIR] [SCENARIO ...]   (default: out/profile, every scenario)
set -euo pipefail
cd "$(dirname "$0")/../.."
out=${1:-out/profile}
shift || true
scenarios=("$@")
if [ ${#scenarios[@]} -eq 0 ]; then
  scenarios=(free-0 gravel-p30 cut-loose-sand-5 cut-loose-sand-10 cut-loose-sand-15 cut-gravel-5 cut-gravel-10 cut-gravel-15 cut-dense-sandy-gravel-5 cut-dense-sandy-gravel-10 cut-dense-sandy-gravel-15 cut-clay-5 cut-clay-10 cut-clay-15 second-pass-gravel-10)
fi
mkdir -p "$out"
cargo build --release --quiet
for sc in "${scenarios[@]}"; do
  echo "profiling $sc" >&2
  valgrind --tool=callgrind --callgrind-out-file="$out/cg.$sc" ./target/release/excavator bench batch --json --sessions 1 --rounds 900 --scenario "$sc" >"$out/out.$sc" 2>"$out/err.$sc"
done
python3 examples/profile/table.py "$out" "${scenarios[@]}"
