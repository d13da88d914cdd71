#!/bin/sh
# Regenerates the golden replay (change indication) after an INTENDED change of results:
#   host_tests/tools/golden/regenerate.sh [path/to/ahrs]      (default: build/firmware/ahrs)
# Input: the first 10,000 samples of BROAD 07 (35 s: the rest phase and 9 s of movement), read
# from $AHRS_BROAD_DIR (default ../shared/data/broad); only the outputs are committed.
# tools_golden_test compares every 10th estimate row and the metrics with a 1e-4 deg tolerance.
set -eu
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../../.." && pwd)
ahrs=${1:-$root/build/firmware/ahrs}
broad=${AHRS_BROAD_DIR:-$root/../shared/data/broad}
in="$broad/07_undisturbed_fast_rotation_B.csv.gz"
"$ahrs" replay "$in" --params "$here/params.toml" --max-samples 10000 --out-every 10 \
  --out "$here/replay_07_10000.csv" --quiet
"$ahrs" replay "$in" --params "$here/params.toml" --max-samples 10000 --json --quiet > "$here/replay_07_10000.json"
# the robust estimator (its core defaults): 30,000 samples (105 s: rest, motion, the field gate)
"$ahrs" replay "$in" --params "$here/params_robust.toml" --max-samples 30000 --out-every 30 \
  --out "$here/replay_07_robust_30000.csv" --quiet
"$ahrs" replay "$in" --params "$here/params_robust.toml" --max-samples 30000 --json --quiet \
  > "$here/replay_07_robust_30000.json"
echo "regenerated $here/replay_07_10000.{csv,json} and replay_07_robust_30000.{csv,json}; review the diff before committing"
