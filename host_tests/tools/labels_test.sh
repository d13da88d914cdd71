#!/usr/bin/env bash
# What the tools call their results (issue #20: robust results filed under "ekf").
#   labels_test.sh json AHRS WORKDIR BROAD_DIR   eval --json: "estimator" is the one that ran and the
#                  per-file / mean results are "raw" (+ in_sample / cross_validated with ekf+comp); replay
#                  --json: broad_raw / euler_raw, *_comp only with ekf+comp; eval's text names the estimator
#   labels_test.sh calibrate AHRS WORKDIR        calibrate gyro's progress says "above the limit" when the
#                  device moves; a refused gyro / accel / mag fit prints nothing fitted on stdout
set -uo pipefail
mode=$1 ahrs=$2 work=$3 broad=${4:-}
mkdir -p "$work" && cd "$work" || exit 1
fail() { echo "FAIL: $*"; exit 1; }
py() { /usr/bin/python3 - "$@"; }

case "$mode" in
json)
  [ -x /usr/bin/python3 ] || { echo "SKIP: /usr/bin/python3 not found"; exit 77; }
  f02="$broad/02_undisturbed_slow_rotation_B.csv.gz" f16="$broad/16_undisturbed_fast_translation_B.csv.gz"
  [ -f "$f02" ] && [ -f "$f16" ] || { echo "SKIP: BROAD files 02 and 16 not found in '$broad'"; exit 77; }
  for est in default robust ekf ekf+comp; do
    opt=()
    [ "$est" = default ] || opt=(--estimator "$est")
    want=$est
    [ "$est" = default ] && want=robust  # the built-in parameters' estimator
    "$ahrs" eval "$f02" "$f16" --max-samples 15000 "${opt[@]}" --json -q >eval.json 2>err.txt || fail "eval $est: $(cat err.txt)"
    py eval.json "$want" <<'PY' || fail "eval --json ($est): $(head -c 600 eval.json)"
import json, sys
j = json.load(open(sys.argv[1])); want = sys.argv[2]
assert j["estimator"] == want, "estimator %r, expected %r" % (j["estimator"], want)
comp = want == "ekf+comp"
for r in j["files"] + [j["mean"]]:
    assert "ekf" not in r, "a result filed under 'ekf'"
    assert isinstance(r["raw"]["total_deg"], float), r
    assert ("in_sample" in r) == comp and ("cross_validated" in r) == comp, r.keys()
PY
    "$ahrs" replay "$f02" --max-samples 15000 "${opt[@]}" --json -q >replay.json 2>err.txt || fail "replay $est: $(cat err.txt)"
    py replay.json "$want" <<'PY' || fail "replay --json ($est): $(head -c 600 replay.json)"
import json, sys
j = json.load(open(sys.argv[1])); want = sys.argv[2]
assert j["estimator"] == want, j["estimator"]
m = j["metrics"]
comp = want == "ekf+comp"
assert sorted(m) == sorted(["broad_raw", "euler_raw"] + (["broad_comp", "euler_comp"] if comp else [])), sorted(m)
PY
    "$ahrs" eval "$f02" --max-samples 15000 "${opt[@]}" -q >eval.txt 2>err.txt || fail "eval $est (text): $(cat err.txt)"
    head -n 1 eval.txt | grep -q "^estimator: $want, parameters: " || fail "eval $est text: '$(head -n 1 eval.txt)'"
    grep -q "EKF parameters" eval.txt && fail "eval $est text says EKF parameters: '$(head -n 1 eval.txt)'"
    echo "ok: $est: eval and replay label their results '$want' / raw"
  done
  echo "OK: eval and replay JSON keys and labels follow the estimator"
  ;;
calibrate)
  rm -f gyro.toml accel.toml mag.toml
  "$ahrs" calibrate gyro --device sim-spi:synthetic --duration 6 --out gyro.toml >out.txt 2>err.txt
  [ $? = 1 ] || fail "gyro on a moving device: not refused: $(cat err.txt)"
  grep -qE "gyro std 0\.[0-9]+ rad/s \(above the limit 0\.020: it moves, the fit would be refused\)" err.txt ||
    fail "the progress does not say the std is above the limit: $(cat err.txt)"
  grep -q "still below" err.txt && fail "'still below' while far above: $(cat err.txt)"
  [ ! -s out.txt ] || fail "a refused gyro fit printed a fit: $(cat out.txt)"
  [ ! -e gyro.toml ] || fail "a refused fit wrote gyro.toml"
  "$ahrs" run --duration 2 --record rec.csv -q >/dev/null 2>&1 || fail "cannot record rec.csv"
  for s in accel mag; do
    "$ahrs" calibrate $s --from rec.csv --out $s.toml >out.txt 2>err.txt
    [ $? = 1 ] || fail "$s from a 2 s recording: not refused: $(cat err.txt)"
    grep -q "^ahrs calibrate $s: refused: " err.txt || fail "$s: no refusal: $(cat err.txt)"
    [ ! -s out.txt ] || fail "a refused $s fit printed a fit (the identity): $(cat out.txt)"
  done
  "$ahrs" calibrate gyro --device sim-spi:synthetic --synthetic-rest 12 --duration 10 --out gyro.toml >out.txt 2>err.txt ||
    fail "gyro at rest: $(cat err.txt)"
  grep -q "(within the limit 0.020)" err.txt || fail "at rest the progress does not say within the limit: $(cat err.txt)"
  grep -q "^gyro: 2001 samples, bias " out.txt || fail "the accepted fit is not printed: $(cat out.txt)"
  echo "OK: calibrate says above / within the limit; refused fits print nothing fitted"
  ;;
*)
  echo "unknown mode $mode" >&2
  exit 2
  ;;
esac
