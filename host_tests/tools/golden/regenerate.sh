#!/bin/sh
# Regenerates the golden replay (change indication) after an INTENDED change of results:
#   host_tests/tools/golden/regenerate.sh [path/to/ahrs [OUT_DIR]]
#   (default: build/firmware/ahrs, written into this folder; an OUT_DIR to compare first)
# Input: the first 10,000 samples of BROAD 07 (35 s: the rest phase and 9 s of movement), read
# from $AHRS_BROAD_DIR (default ../shared/data/broad); only the outputs are committed.
# tools_golden_test compares every 10th estimate row and the metrics with a 1e-4 deg tolerance.
# Its parameters are those of params.toml / params_robust.toml read on top of the core defaults;
# `ahrs replay --params` reads them on top of the built-in ones, so each file sets every key in
# which the two differ (GoldenReplay.ParamsFilesMeanTheSameOnTheBuiltInAndTheCoreDefaults checks it).
set -eu
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../../.." && pwd)
ahrs=${1:-$root/build/firmware/ahrs}
out=${2:-$here}
broad=${AHRS_BROAD_DIR:-$root/../shared/data/broad}
in="$broad/07_undisturbed_fast_rotation_B.csv.gz"
[ -x "$ahrs" ] || { echo "regenerate.sh: $ahrs: not an executable (give the path of ahrs)" >&2; exit 1; }
[ -f "$in" ] || { echo "regenerate.sh: $in not found (set AHRS_BROAD_DIR)" >&2; exit 1; }
mkdir -p "$out"
"$ahrs" replay "$in" --params "$here/params.toml" --max-samples 10000 --out-every 10 \
  --out "$out/replay_07_10000.csv" --quiet
"$ahrs" replay "$in" --params "$here/params.toml" --max-samples 10000 --json --quiet > "$out/replay_07_10000.json"
# the robust estimator (its core defaults): 30,000 samples (105 s: rest, motion, the field gate)
"$ahrs" replay "$in" --params "$here/params_robust.toml" --max-samples 30000 --out-every 30 \
  --out "$out/replay_07_robust_30000.csv" --quiet
"$ahrs" replay "$in" --params "$here/params_robust.toml" --max-samples 30000 --json --quiet \
  > "$out/replay_07_robust_30000.json"
echo "regenerated $out/replay_07_10000.{csv,json} and replay_07_robust_30000.{csv,json}; review the diff before committing"
