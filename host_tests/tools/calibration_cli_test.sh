#!/usr/bin/env bash
# The calibration file through the program's command lines (issue #12).
#   calibration_cli_test.sh apply AHRS WORKDIR BROAD_DIR
#       `ahrs run`, `ahrs replay` and `ahrs eval --calibration FILE` (and [device] calibration in the
#       run config, relative to it): a file of another format_version, a non-finite value, a
#       singular soft-iron matrix, an unknown key and a missing file are exit 2 naming
#       file:line:column and the key; a file without sections is the identity (said, and the same
#       result as no file); a file's corrections change the estimate (run, replay, eval).
#   calibration_cli_test.sh bias AHRS WORKDIR BROAD_DIR DISTORT
#       --no-bias-learning / [estimator] bias_learning = false: BROAD 02 with an injected gyro bias and a
#       calibration file holding the true bias is estimated as well as the undistorted file (robust, ekf).
#   calibration_cli_test.sh broad AHRS WORKDIR BROAD_DIR DISTORT
#       distorted BROAD 02/04 + `ahrs calibrate mag` within 10 % of the undistorted files (see the mode).
#   calibration_cli_test.sh live AHRS WORKDIR
#       `ahrs calibrate mag|gyro --device sim-*:synthetic` with --sim-* errors: hard/soft iron and gyro bias
#       recovered within the stated tolerances, a partial rotation refused, SIGINT writes nothing.
#   calibration_cli_test.sh poses AHRS WORKDIR
#       `ahrs calibrate accel --device sim-spi:synthetic --synthetic-motion poses|poses12` with a known
#       accelerometer offset and scale: recovered within 0.02 m/s^2 and 0.002 (issue #26).
set -uo pipefail
mode=$1 ahrs=$2 work=$3
mkdir -p "$work" && cd "$work" || exit 1
fail() { echo "FAIL: $*"; exit 1; }
# expect_error EXIT_CODE TEXT CMD...: CMD exits with EXIT_CODE and its stderr contains TEXT
expect_error() {
  local want=$1 text=$2
  shift 2
  "$@" >out.txt 2>err.txt
  local rc=$?
  [ "$rc" = "$want" ] || fail "$*: exit $rc, expected $want ($(cat err.txt))"
  grep -qF -- "$text" err.txt || fail "$*: stderr '$(cat err.txt)' lacks '$text'"
  echo "ok ($*): $(grep -F -- "$text" err.txt | head -n 1)"
}
# json_field FILE KEY: the first number after "KEY": in a JSON file
json_field() { sed -n "s/.*\"$2\":\([-0-9.e]*\).*/\1/p" "$1" | head -n 1; }

case "$mode" in
poses)
  # The command line of the issue, then the twelve-pose sequence (cross-axis terms: off-diagonal < 0.002).
  for motion in poses poses12; do
    rm -f "F_$motion.toml"
    "$ahrs" calibrate accel --device sim-spi:synthetic --synthetic-motion "$motion" --sim-acc-offset=0.3,-0.2,0.1 \
      --sim-acc-scale=1.02,0.98,1.01 --out "F_$motion.toml" >"cal_$motion.log" 2>&1 \
      || fail "calibrate accel --synthetic-motion $motion: exit $? ($(tail -n 3 "cal_$motion.log"))"
    grep -q "distinct poses held" "cal_$motion.log" || fail "no pose progress in cal_$motion.log"
    /usr/bin/python3 - "F_$motion.toml" <<'PY' || fail "$motion: the fit is not the simulated chip's truth"
import sys, tomllib
import numpy as np
c = tomllib.load(open(sys.argv[1], "rb"))["accel"]
off = np.array(c["offset_ms2"]); scale = np.linalg.inv(np.array(c["matrix"]))  # measured = S true + o
print(f"{sys.argv[1]}: offset {off.round(4)}, scale {np.diag(scale).round(5)}, poses {c['poses']}")
ok = np.all(np.abs(off - [0.3, -0.2, 0.1]) <= 0.02)
ok &= np.all(np.abs(scale - np.diag([1.02, 0.98, 1.01])) <= 0.002)
sys.exit(0 if ok else 1)
PY
  done
  # the poses need the pose sequence: the default motion holds none
  expect_error 1 "refused" "$ahrs" calibrate accel --device sim-spi:synthetic --duration 20 --out F_default.toml
  expect_error 2 "--synthetic-motion: expected one of default, rest, poses, poses12, found 'pose'" \
    "$ahrs" calibrate accel --device sim-spi:synthetic --synthetic-motion pose --out F_bad.toml
  expect_error 2 "--synthetic-motion: expected one of default, rest, poses, poses12, found 'boat'" \
    "$ahrs" run --device sim-spi:synthetic --synthetic-motion boat --duration 1
  echo "PASS"
  ;;
apply)
  broad=${4:?BROAD dir}
  rec=$(ls "$broad"/02_*.csv.gz 2>/dev/null | head -n 1)
  [ -n "$rec" ] || { echo "SKIP: BROAD 02 not in $broad"; exit 77; }
  printf 'format_version = 2\n' >version.toml
  printf 'format_version = 1\n[gyro]\nbias_rads = [0.01, nan, 0.0]\n' >nonfinite.toml
  printf 'format_version = 1\n[mag]\noffset_uT = [1, 2, 3]\nmatrix = [[1, 0, 0], [0, 1, 0], [1, 0, 0]]\n' >singular.toml
  printf 'format_version = 1\n[mag]\noffset_uT = [1, 2, 3]\nofset = 4\n' >unknown.toml
  printf '# nothing fitted yet\nformat_version = 1\n' >empty.toml
  printf 'format_version = 1\n[mag]\noffset_uT = [25.0, -15.0, 10.0]\n' >offset.toml
  # Every refusal, through each command: exit 2 with file:line:column, the key and what is wrong.
  for cmd in "run --device sim-spi:synthetic --duration 1" "replay $rec --max-samples 100" "eval $rec --max-samples 100 -q"; do
    # shellcheck disable=SC2086
    {
      expect_error 2 "version.toml:1:18: format_version: expected 1" "$ahrs" $cmd --calibration version.toml
      expect_error 2 "nonfinite.toml:3:13: gyro.bias_rads: element 1: the value is not finite" "$ahrs" $cmd --calibration nonfinite.toml
      expect_error 2 "singular.toml:4:10: mag.matrix: the matrix is singular" "$ahrs" $cmd --calibration singular.toml
      expect_error 2 "unknown.toml:4:1: unknown key 'mag.ofset'" "$ahrs" $cmd --calibration unknown.toml
      expect_error 2 "missing.toml: cannot open" "$ahrs" $cmd --calibration missing.toml
    }
  done
  # The run config: [device] calibration relative to the config file; a missing one is an error.
  mkdir -p etc
  cp version.toml etc/cal.toml
  printf '[device]\ncalibration = "cal.toml"\n' >etc/run.toml
  expect_error 2 "etc/cal.toml:1:18: format_version: expected 1" "$ahrs" run --config etc/run.toml --duration 1
  printf '[device]\ncalibration = "none.toml"\n' >etc/missing.toml
  expect_error 2 "etc/none.toml: cannot open" "$ahrs" run --config etc/missing.toml --duration 1
  printf '[device]\ncalibration = 3\n' >etc/type.toml
  expect_error 2 "etc/type.toml:2:15: device.calibration: expected a string" "$ahrs" run --config etc/type.toml --duration 1
  # A file without sections: the identity, said at start-up, the same accuracy as no file.
  cp empty.toml etc/cal.toml
  "$ahrs" run --config etc/run.toml --duration 10 2>run_empty.log >/dev/null || fail "run with an empty calibration: $(cat run_empty.log)"
  grep -qF "calibration etc/cal.toml: no [gyro], [accel] or [mag] section yet: the identity" run_empty.log \
    || fail "no identity note: $(cat run_empty.log)"
  "$ahrs" run --duration 10 2>run_none.log >/dev/null || fail "run: $(cat run_none.log)"
  acc() { sed -n 's/.*BROAD RMSE, deg): total \([0-9.]*\).*/\1/p' "$1"; }
  [ -n "$(acc run_none.log)" ] && [ "$(acc run_empty.log)" = "$(acc run_none.log)" ] \
    || fail "identity calibration changed the run: $(acc run_empty.log) vs $(acc run_none.log)"
  echo "ok: empty calibration file = identity (run total RMSE $(acc run_none.log) deg both)"
  # A hard-iron offset that is not there: it distorts the field the estimator sees (run, replay, eval).
  "$ahrs" run --duration 10 --calibration offset.toml 2>run_offset.log >/dev/null || fail "run: $(cat run_offset.log)"
  grep -qF "calibration offset.toml: [mag] applied" run_offset.log || fail "no note: $(cat run_offset.log)"
  awk -v a="$(acc run_offset.log)" -v b="$(acc run_none.log)" 'BEGIN {exit !(a > b + 1.0)}' \
    || fail "run: the offset did not change the estimate ($(acc run_offset.log) vs $(acc run_none.log) deg)"
  echo "ok: run --calibration applied: total RMSE $(acc run_none.log) -> $(acc run_offset.log) deg"
  "$ahrs" replay "$rec" --json -q >replay_none.json || fail "replay"
  "$ahrs" replay "$rec" --json -q --calibration empty.toml >replay_empty.json || fail "replay empty"
  "$ahrs" replay "$rec" --json -q --calibration offset.toml >replay_offset.json || fail "replay offset"
  grep -qF '"calibration":"offset.toml"' replay_offset.json || fail "replay JSON lacks the calibration: $(cat replay_offset.json)"
  t0=$(json_field replay_none.json total_deg) te=$(json_field replay_empty.json total_deg) to=$(json_field replay_offset.json total_deg)
  [ "$t0" = "$te" ] || fail "replay: identity calibration changed the result ($te vs $t0)"
  awk -v a="$to" -v b="$t0" 'BEGIN {exit !(a > b + 1.0)}' || fail "replay: the offset did not change the estimate ($to vs $t0)"
  echo "ok: replay --calibration applied: total RMSE $t0 -> $to deg (empty file: $te)"
  "$ahrs" eval "$rec" --json -q >eval_none.json || fail "eval"
  "$ahrs" eval "$rec" --json -q --calibration offset.toml >eval_offset.json || fail "eval offset"
  e0=$(json_field eval_none.json total_deg) eo=$(json_field eval_offset.json total_deg)
  [ "$e0" = "$t0" ] || fail "eval without calibration ($e0) != replay ($t0)"
  awk -v a="$eo" -v b="$to" 'BEGIN {d = a - b; exit !(d < 1e-3 && d > -1e-3)}' || fail "eval with the offset ($eo) != replay ($to)"
  echo "ok: eval --calibration applied as replay: $e0 -> $eo deg"
  ;;
bias)
  # A recording with an injected gyro bias, the estimator's bias learning off, a calibration file
  # holding the true bias: estimated as well as the undistorted recording (within 10 %), while the same
  # recording without the file is far worse (so the learning is off and the bias matters).
  broad=${4:?BROAD dir} distort=${5:?scripts/distort-recording}
  rec=$(ls "$broad"/02_*.csv.gz 2>/dev/null | head -n 1)
  [ -n "$rec" ] || { echo "SKIP: BROAD 02 not in $broad"; exit 77; }
  command -v python3 >/dev/null || { echo "SKIP: python3 not found"; exit 77; }
  add=(0.02 -0.015 0.01)  # rad/s: 1.1, -0.9, 0.6 deg/s
  python3 "$distort" "$rec" biased.csv.gz --gyro-bias "${add[0]},${add[1]},${add[2]}" || fail "distort-recording"
  # The recording's own bias (BROAD's gyros carry one): its first 3 s, at rest.
  rm -f own.toml
  "$ahrs" calibrate gyro --from "$rec" --duration 3 --out own.toml >calibrate.log 2>&1 || fail "calibrate gyro: $(cat calibrate.log)"
  read -r bx by bz < <(sed -n 's/^bias_rads = \[\(.*\), \(.*\), \(.*\)\]/\1 \2 \3/p' own.toml)
  [ -n "$bz" ] || fail "no bias in own.toml: $(cat own.toml)"
  true_bias=$(awk -v x="$bx" -v y="$by" -v z="$bz" -v a="${add[0]}" -v b="${add[1]}" -v c="${add[2]}" \
    'BEGIN {printf "%.9g, %.9g, %.9g", x + a, y + b, z + c}')
  printf 'format_version = 1\n[gyro]\nbias_rads = [%s]\n' "$true_bias" >true.toml
  for est in robust ekf; do
    "$ahrs" replay "$rec" --json -q --estimator "$est" >clean.json || fail "replay"
    "$ahrs" replay "$rec" --json -q --estimator "$est" --no-bias-learning --calibration own.toml >clean_off.json || fail "replay"
    "$ahrs" replay biased.csv.gz --json -q --estimator "$est" --no-bias-learning --calibration true.toml >cal.json || fail "replay"
    "$ahrs" replay biased.csv.gz --json -q --estimator "$est" --no-bias-learning >nocal.json || fail "replay"
    grep -qF '"bias_learning":false' cal.json || fail "JSON lacks bias_learning false: $(cat cal.json)"
    c0=$(json_field clean.json total_deg) c1=$(json_field clean_off.json total_deg)
    t=$(json_field cal.json total_deg) n=$(json_field nocal.json total_deg)
    echo "$est: undistorted $c0 (learning on) / $c1 (learning off, own bias from a file); biased + learning off: with the true bias $t, without a file $n deg"
    awk -v t="$t" -v c="$c1" 'BEGIN {exit !(t <= 1.1 * c)}' || fail "$est: biased + true bias $t deg is not within 10 % of the undistorted $c1 deg"
    awk -v t="$t" -v c="$c0" 'BEGIN {exit !(t <= 1.1 * c)}' || fail "$est: biased + true bias $t deg is not within 10 % of the undistorted $c0 deg (learning on)"
    awk -v t="$t" -v n="$n" 'BEGIN {exit !(n > 2 * t)}' || fail "$est: without the file $n deg is not much worse than $t deg: is the learning off?"
  done
  # The run config key does what the flag does.
  printf '[estimator]\nbias_learning = false\n' >nolearn.toml
  "$ahrs" run --config nolearn.toml --calibration true.toml --duration 2 2>run.log >/dev/null || fail "run: $(cat run.log)"
  grep -qF "gyro bias learning off: the calibration's [gyro] bias" run.log || fail "run: no note: $(cat run.log)"
  grep -qE "gyro bias now 0.0000 0.0000 0.0000 deg/s" run.log || fail "run: the estimator learned a bias: $(grep 'bias now' run.log)"
  echo "ok: [estimator] bias_learning = false: $(grep -F 'bias learning off' run.log)"
  ;;
live)
  # `ahrs calibrate --device` on the simulated chip with known injected errors (a scripted rotation:
  # the synthetic motion, seed 1): the recovered hard and soft iron and gyro bias match the injected
  # ones; a partial rotation is refused; SIGINT ends a capture without touching --out.
  command -v python3 >/dev/null || { echo "SKIP: python3 not found"; exit 77; }
  hard=30,-20,15
  soft=1.12,0.04,-0.03,0.04,0.93,0.05,-0.03,0.05,1.06  # 5-12 % scale, off-diagonal terms, symmetric
  rm -f mag.toml partial.toml gyro.toml keep.toml
  "$ahrs" calibrate mag --device sim-spi:synthetic --sim-hard-iron=$hard --sim-soft-iron=$soft --out mag.toml \
    >mag.out 2>mag.err || fail "calibrate mag: $(cat mag.err)"
  grep -q "coverage [0-9]* % of the sphere of directions (50 % needed)" mag.err || fail "no coverage progress: $(cat mag.err)"
  # Tolerances: offset 0.3 uT per axis; matrix * soft iron (scaled to determinant 1) within 0.01 of the
  # identity per element (the fit is symmetric with determinant 1: it undoes the soft iron up to its
  # size); the field after the fit 50 uT * cbrt(det soft iron) within 1 %.
  python3 - mag.toml "$hard" "$soft" <<'PY' || fail "recovered hard/soft iron: $(cat mag.out)"
import sys, tomllib
c = tomllib.load(open(sys.argv[1], "rb"))["mag"]
hard = [float(x) for x in sys.argv[2].split(",")]
s = [float(x) for x in sys.argv[3].split(",")]
S = [s[0:3], s[3:6], s[6:9]]
M = c["matrix"]
P = [[sum(M[i][k] * S[k][j] for k in range(3)) for j in range(3)] for i in range(3)]
det = lambda A: (A[0][0] * (A[1][1] * A[2][2] - A[1][2] * A[2][1]) - A[0][1] * (A[1][0] * A[2][2] - A[1][2] * A[2][0])
                 + A[0][2] * (A[1][0] * A[2][1] - A[1][1] * A[2][0]))
k = det(P) ** (1.0 / 3.0)
off = max(abs(c["offset_uT"][i] - hard[i]) for i in range(3))
shape = max(abs(P[i][j] / k - (1.0 if i == j else 0.0)) for i in range(3) for j in range(3))
field = 50.0 * det(S) ** (1.0 / 3.0)
print(f"mag: offset error {off:.3f} uT, |M S / cbrt(det) - I| {shape:.4f}, field {c['field_uT']:.2f} uT (expected {field:.2f}), coverage {c['coverage']:.2f}")
ok = off < 0.3 and shape < 0.01 and abs(c["field_uT"] - field) < 0.01 * field
sys.exit(0 if ok else 1)
PY
  # Accuracy against the known truth (issue #12): the distorted chip with the fitted file is within
  # 10 % of the undistorted chip (total RMSE of the run summary); without the file, far off.
  acc() { "$ahrs" run --device sim-spi:synthetic --protocol none "$@" 2>&1 \
            | sed -n 's/.*BROAD RMSE, deg): total \([0-9.]*\),.*/\1/p'; }
  t_clean=$(acc)
  t_dist=$(acc --sim-hard-iron=$hard --sim-soft-iron=$soft)
  t_cal=$(acc --sim-hard-iron=$hard --sim-soft-iron=$soft --calibration mag.toml)
  [ -n "$t_clean" ] && [ -n "$t_dist" ] && [ -n "$t_cal" ] || fail "no accuracy line ($t_clean / $t_dist / $t_cal)"
  python3 -c "import sys; c, d, k = map(float, sys.argv[1:]); sys.exit(0 if k <= 1.10 * c and d > 5 * c else 1)" \
    "$t_clean" "$t_dist" "$t_cal" || fail "accuracy: undistorted $t_clean, distorted $t_dist, calibrated $t_cal deg"
  echo "ok: total RMSE vs truth: undistorted $t_clean, distorted $t_dist, distorted + calibration $t_cal deg"
  # A partial rotation (the first 3 s of the motion): refused, nothing written.
  "$ahrs" calibrate mag --device sim-spi:synthetic --duration 3 --sim-hard-iron=$hard --out partial.toml >/dev/null 2>partial.err
  rc=$?
  [ "$rc" = 1 ] || fail "partial rotation: exit $rc, expected 1 ($(cat partial.err))"
  grep -q "refused: the rotation covered [0-9]* % of the sphere of directions (at least 50 % needed)" partial.err \
    || fail "partial rotation: $(cat partial.err)"
  [ ! -e partial.toml ] || fail "partial rotation: partial.toml was written"
  echo "ok: partial rotation refused: $(grep refused partial.err)"
  # The gyro bias in the synthetic rest (10 s), into the file that already holds [mag] (kept).
  cp mag.toml both.toml
  "$ahrs" calibrate gyro --device sim-i2c:synthetic --synthetic-rest 12 --duration 10 --sim-gyro-bias=0.5,-0.3,0.25 \
    --out both.toml >gyro.out 2>gyro.err || fail "calibrate gyro: $(cat gyro.err)"
  python3 - both.toml mag.toml <<'PY' || fail "gyro bias: $(cat gyro.out)"
import sys, tomllib, math
c = tomllib.load(open(sys.argv[1], "rb"))
m = tomllib.load(open(sys.argv[2], "rb"))
b = [x * 180.0 / math.pi for x in c["gyro"]["bias_rads"]]
err = max(abs(b[i] - t) for i, t in enumerate([0.5, -0.3, 0.25]))
print(f"gyro: bias {b[0]:.4f} {b[1]:.4f} {b[2]:.4f} deg/s, error {err:.4f} deg/s; [mag] kept: {c['mag'] == m['mag']}")
sys.exit(0 if err < 0.02 and c["mag"] == m["mag"] else 1)
PY
  # SIGINT mid-capture (paced in real time): exit 130, nothing written, the existing file untouched.
  cp both.toml keep.toml
  before=$(md5sum <keep.toml)
  "$ahrs" calibrate mag --device sim-spi:synthetic --realtime --duration 60 --out keep.toml >/dev/null 2>int.err &
  pid=$!
  # the prompt is printed once the handlers are installed; then a little capture
  for _ in $(seq 100); do grep -q "Turn the board" int.err 2>/dev/null && break; sleep 0.2; done
  sleep 1
  kill -INT "$pid"
  wait "$pid"
  rc=$?
  [ "$rc" = 130 ] || fail "SIGINT: exit $rc, expected 130 ($(cat int.err))"
  grep -q "interrupted after [0-9]* samples: nothing written (keep.toml unchanged)" int.err || fail "SIGINT: $(cat int.err)"
  [ "$(md5sum <keep.toml)" = "$before" ] || fail "SIGINT: keep.toml changed"
  ls keep.toml.tmp 2>/dev/null && fail "SIGINT: a temporary file was left"
  echo "ok: SIGINT: $(grep interrupted int.err)"
  # The device spec errors are usage errors (exit 2).
  expect_error 2 "--sim-hard-iron '1,2': expected 3 finite numbers" "$ahrs" calibrate mag --device sim-spi:synthetic --sim-hard-iron=1,2 --out x.toml
  expect_error 2 "--sim-*: the simulated sensor errors apply to sim-spi:synthetic and sim-i2c:synthetic only" \
    "$ahrs" calibrate mag --device sim-spi:rec.csv --sim-hard-iron=1,2,3 --out x.toml
  expect_error 2 "one of --from REC or --device DEV is needed" "$ahrs" calibrate mag --out x.toml
  ;;
broad)
  # BROAD 02 and 04 distorted with a 30/-20/15 uT hard iron and a soft iron with 7-12 % scale and
  # off-diagonal terms; `ahrs calibrate mag` on the distorted 02; the distorted files replayed with it
  # come back to within 10 % (total and heading RMSE, robust and ekf) of the undistorted files
  # replayed with the calibration fitted the same way on the undistorted 02 (the fit moves BROAD's own
  # already calibrated field a little: README, Calibration). Without the calibration: > 10x worse.
  broad=${4:?BROAD dir} distort=${5:?scripts/distort-recording}
  command -v python3 >/dev/null || { echo "SKIP: python3 not found"; exit 77; }
  for t in 02 04; do
    f=$(ls "$broad"/${t}_*.csv.gz 2>/dev/null | head -n 1)
    [ -n "$f" ] || { echo "SKIP: BROAD $t not in $broad"; exit 77; }
    python3 "$distort" "$f" "d$t.csv.gz" --hard-iron 30,-20,15 --soft-iron 1.12,0.04,-0.03,0.04,0.93,0.05,-0.03,0.05,1.06 \
      || fail "distort-recording $t"
    ln -sf "$f" "u$t.csv.gz"
  done
  rm -f cal.toml cal0.toml
  "$ahrs" calibrate mag --from d02.csv.gz --out cal.toml >cal.out 2>&1 || fail "calibrate (distorted): $(cat cal.out)"
  "$ahrs" calibrate mag --from u02.csv.gz --out cal0.toml >cal0.out 2>&1 || fail "calibrate (undistorted): $(cat cal0.out)"
  for est in robust ekf; do
    for t in 02 04; do
      "$ahrs" replay "d$t.csv.gz" --estimator $est --json -q >before.json || fail replay
      "$ahrs" replay "d$t.csv.gz" --estimator $est --json -q --calibration cal.toml >after.json || fail replay
      "$ahrs" replay "u$t.csv.gz" --estimator $est --json -q --calibration cal0.toml >ref.json || fail replay
      "$ahrs" replay "u$t.csv.gz" --estimator $est --json -q >raw.json || fail replay
      for k in total_deg heading_deg; do
        b=$(json_field before.json $k) a=$(json_field after.json $k) r=$(json_field ref.json $k) u=$(json_field raw.json $k)
        echo "$est $t $k: distorted $b, distorted + calibration $a, undistorted + calibration $r, undistorted $u"
        awk -v a="$a" -v r="$r" 'BEGIN {exit !(a <= 1.1 * r)}' || fail "$est $t $k: $a is not within 10 % of $r"
        awk -v a="$a" -v b="$b" 'BEGIN {exit !(b > 10 * a)}' || fail "$est $t $k: the distortion ($b) did not matter ($a)"
      done
    done
  done
  ;;
*)
  echo "unknown mode $mode"
  exit 2
  ;;
esac
echo "PASS: $mode"
