#!/usr/bin/env bash
# Gyro bias over die temperature end to end (issue 24 item 2, item 3's second known-truth check).
#   gyro_temperature_test.sh known-truth AHRS WORKDIR
#     The issue's command lines: `ahrs calibrate gyro-temperature --device sim-spi:synthetic
#     --synthetic-motion rest --sim-temperature 20:50 --sim-gyro-tempco 0.02,-0.03,0.01 --out T.toml`
#     writes a model whose slopes are the simulated tempco (within 2 %) and whose bias at 45 deg C is the
#     simulated one (synthetic 0.1,-0.15,0.2 + tempco * (45 - 25), within 0.01 deg/s); then `ahrs run
#     --device sim-spi:synthetic --synthetic-duration 20 --duration 20 --sim-temperature 45
#     --sim-gyro-tempco 0.02,-0.03,0.01 --calibration T.toml` has a gyro bias error under 0.05 deg/s at
#     t = 1 s and a total RMSE below the same run's without --calibration. The 0.6x RMSE ratio of the
#     issue is checked on the same lines with --synthetic-rest 1 (the motion starts after the first
#     second); on the exact lines (moving from t = 0) the estimator's start-up error while it moves
#     dominates both runs (3.78 deg with no gyro bias at all), see docs/calibration.md.
#     Outside the fitted range (--sim-temperature 60) the summary warns, counting the clamped samples.
#   gyro_temperature_test.sh refusals AHRS WORKDIR
#     A range under 10 deg C: exit 2 with the reason; a device that moves: exit 1; --from a replay CSV
#     (no die temperature): exit 1 with the reason; a bad [gyro_temperature] table at `ahrs run`:
#     exit 2 naming file:line:column; a bad --sim-temperature / --sim-gyro-tempco: exit 2 naming the
#     option; `ahrs replay --calibration` with a model says it needs a temp_degC column. --from a
#     recording with a temp_degC column (the recording above, a column and a drift added) fits it.
set -uo pipefail
mode=$1 ahrs=$2 work=$3
mkdir -p "$work" && cd "$work" || exit 1
fail() { echo "FAIL: $*"; exit 1; }
expect_error() {  # expect_error EXIT_CODE TEXT CMD...: CMD exits with EXIT_CODE, its stderr (or stdout) has TEXT
  local want=$1 text=$2
  shift 2
  "$@" >out.txt 2>err.txt
  local rc=$?
  [ "$rc" = "$want" ] || fail "$*: exit $rc, expected $want ($(cat err.txt))"
  grep -qF -- "$text" err.txt out.txt || fail "$*: output '$(cat err.txt out.txt)' lacks '$text'"
  echo "ok ($*): $(grep -hF -- "$text" err.txt out.txt | head -n 1)"
}
total() { sed -n 's/^  accuracy .*: total \([0-9.]*\),.*/\1/p' "$1"; }
bias_at_1s() { sed -n 's/^  gyro bias .*: \([0-9.]*\) deg\/s at t = 1 s.*/\1/p' "$1"; }
calibrate() {
  "$ahrs" calibrate gyro-temperature --device sim-spi:synthetic --synthetic-motion rest "$@"
}

case "$mode" in
known-truth)
  rm -f T.toml
  calibrate --sim-temperature 20:50 --sim-gyro-tempco 0.02,-0.03,0.01 --out T.toml >cal.out 2>cal.err ||
    fail "calibrate: exit $? ($(tail -n 3 cal.err))"
  grep -q "still windows, 0 moving; die temperature .* deg C now, still windows over" cal.err || fail "no progress line in cal.err"
  grep -q "model linear" cal.out || fail "a linear truth did not give the linear model: $(cat cal.out)"
  /usr/bin/python3 - T.toml <<'PY' || fail "the model is not the simulated chip's truth"
import math, sys, tomllib
g = tomllib.load(open(sys.argv[1], "rb"))["gyro_temperature"]
deg = math.pi / 180
ok = g["order"] == 1 and g["range_degC"][0] < 20.1 and g["range_degC"][1] > 49.9
for axis, tc, b0 in (("x", 0.02, 0.1), ("y", -0.03, -0.15), ("z", 0.01, 0.2)):
    c = g["coeff_" + axis]
    at45 = (c[0] + c[1] * (45 - g["ref_degC"])) / deg
    want = b0 + tc * 20
    print(f"{axis}: slope {c[1] / deg:.5f} deg/s/C (sim {tc}), bias at 45 C {at45:.4f} deg/s (sim {want:.4f})")
    ok &= abs(c[1] / deg - tc) <= 0.02 * abs(tc) and abs(at45 - want) <= 0.01
sys.exit(0 if ok else 1)
PY
  run=(--device sim-spi:synthetic --synthetic-duration 20 --duration 20 --sim-temperature 45
       --sim-gyro-tempco 0.02,-0.03,0.01 --protocol none)
  for rest in "" "--synthetic-rest 1"; do
    # shellcheck disable=SC2086
    "$ahrs" run "${run[@]}" $rest --calibration T.toml >/dev/null 2>with.log || fail "run with T.toml: exit $?"
    # shellcheck disable=SC2086
    "$ahrs" run "${run[@]}" $rest >/dev/null 2>without.log || fail "run without: exit $?"
    grep -q "gyro temp      linear bias(T) fitted over 20.0 to 50.0 deg C applied on" with.log ||
      fail "no gyro temp line: $(grep 'gyro temp' with.log)"
    grep -q "left the model's fitted range" with.log && fail "45 deg C is inside the range: $(cat with.log)"
    a=$(total with.log) b=$(total without.log) e=$(bias_at_1s with.log)
    echo "${rest:-moving from t = 0}: total RMSE $a deg with --calibration, $b without; bias error at 1 s $e deg/s"
    [ -n "$a" ] && [ -n "$b" ] && [ -n "$e" ] || fail "the summary lacks the accuracy or bias lines"
    awk -v e="$e" 'BEGIN { exit !(e < 0.05) }' || fail "bias error at t = 1 s $e deg/s (at most 0.05)"
    if [ -z "$rest" ]; then
      awk -v a="$a" -v b="$b" 'BEGIN { exit !(a < b) }' || fail "RMSE $a with the model, $b without"
    else
      awk -v a="$a" -v b="$b" 'BEGIN { exit !(a <= 0.6 * b) }' || fail "RMSE $a with the model, not <= 0.6 x $b"
    fi
  done
  "$ahrs" run --device sim-spi:synthetic --synthetic-duration 20 --duration 20 --sim-temperature 60 \
    --sim-gyro-tempco 0.02,-0.03,0.01 --protocol none --calibration T.toml >/dev/null 2>hot.log ||
    fail "hot run: exit $? ($(tail -n 2 hot.log))"
  grep -q "WARNING        the die temperature left the model's fitted range on 4001 samples (0 below, 4001 above)" \
    hot.log || fail "60 deg C outside the range: no warning ($(grep -A1 'gyro temp' hot.log))"
  echo "ok: 60 deg C is said to be outside the fitted range"
  ;;
refusals)
  expect_error 2 "the die temperature spans 4.9 deg C (at least 10.0 needed)" \
    calibrate --sim-temperature 30:35 --sim-gyro-tempco 0.02,-0.03,0.01 --duration 60 --out N.toml
  [ -e N.toml ] && fail "a refused fit wrote N.toml"
  expect_error 1 "refused: no rest period with a temperature: keep the device still while it warms up (0 still windows, 60 moving)" \
    "$ahrs" calibrate gyro-temperature --device sim-spi:synthetic --sim-temperature 20:50 --duration 60 --out M.toml
  "$ahrs" run --device sim-spi:synthetic --synthetic-motion rest --duration 20 --protocol none --record rec.csv \
    >/dev/null 2>rec.log || fail "record: exit $?"
  expect_error 1 "the samples carry no die temperature (the recording has no temp_degC column" \
    "$ahrs" calibrate gyro-temperature --from rec.csv --out R.toml
  # the same recording with a temp_degC column (a ramp 20 -> 40 deg C and a drift of 0.05 deg/s per deg C
  # on x added to the gyro): --from fits it
  /usr/bin/python3 - rec.csv temp.csv <<'PY' || fail "could not write temp.csv"
import math, sys
rows = [l.rstrip("\n") for l in open(sys.argv[1]) if not l.startswith("#")]
head, data = rows[0].split(","), rows[1:]
gx = head.index("gyr_x")
with open(sys.argv[2], "w") as f:
    f.write(rows[0] + ",temp_degC\n")
    for i, line in enumerate(data):
        v = line.split(",")
        t = 20.0 + 20.0 * i / len(data)
        v[gx] = repr(float(v[gx]) + 0.05 * (t - 30.0) * math.pi / 180)
        f.write(",".join(v) + f",{t:.3f}\n")
PY
  "$ahrs" calibrate gyro-temperature --from temp.csv --out R.toml >from.out 2>from.err ||
    fail "--from temp.csv: exit $? ($(cat from.err))"
  slope=$(sed -n 's/^  x: .* slope at the reference \([-0-9.]*\) deg\/s per deg C.*/\1/p' from.out)
  awk -v s="$slope" 'BEGIN { exit !(s != "" && s > 0.049 && s < 0.051) }' || fail "--from: slope '$slope' ($(cat from.out))"
  echo "ok (--from a recording with temp_degC): $(grep '^  x:' from.out)"
  printf 'format_version = 1\n[gyro_temperature]\norder = 2\n' >bad.toml
  expect_error 2 "bad.toml:3:9: gyro_temperature.order: expected 1 (linear) or 3 (cubic)" \
    "$ahrs" run --device sim-spi:synthetic --duration 1 --protocol none --calibration bad.toml
  printf 'format_version = 1\n[gyro_temperature]\norder = 1\nref_degC = 30\nrange_degC = [20, 40]\n' >half.toml
  expect_error 2 "half.toml:2:1: gyro_temperature.coeff_x is missing" \
    "$ahrs" run --device sim-spi:synthetic --duration 1 --protocol none --calibration half.toml
  expect_error 2 "--sim-temperature '20:x': expected START[:END] in deg C" \
    "$ahrs" run --device sim-spi:synthetic --duration 1 --protocol none --sim-temperature 20:x
  expect_error 2 "--sim-temperature '200': expected START[:END]" \
    "$ahrs" run --device sim-spi:synthetic --duration 1 --protocol none --sim-temperature 200
  expect_error 2 "--sim-gyro-tempco '0.1,0.2': expected 3 finite numbers" \
    "$ahrs" run --device sim-spi:synthetic --duration 1 --protocol none --sim-gyro-tempco 0.1,0.2
  printf 'format_version = 1\n[gyro_temperature]\norder = 1\nref_degC = 30\nrange_degC = [20, 40]\n%s\n%s\n%s\n' \
    'coeff_x = [0.001, 0.0001]' 'coeff_y = [0, 0]' 'coeff_z = [0, 0]' >ok.toml
  expect_error 0 "its [gyro_temperature] model needs a temp_degC column (the BROAD files and" \
    "$ahrs" replay rec.csv --calibration ok.toml --out est.csv
  ;;
*)
  echo "usage: $0 known-truth|refusals AHRS WORKDIR" >&2
  exit 2
  ;;
esac
echo PASS
