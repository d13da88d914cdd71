#!/usr/bin/env bash
# End-to-end tests of the `ahrs run` binary on the simulated chip.
#   e2e_test.sh sigterm AHRS WORKDIR   SIGTERM mid-run: exit 0, summary printed, recordings complete
#   e2e_test.sh config  AHRS WORKDIR   config errors name file:line:column and the allowed range (exit 2);
#                                      exit code + message of usage / input errors, CLI11 prefixes, start-up line
#   e2e_test.sh rate    AHRS WORKDIR   output count and rate (decimation), both buses; 4, 10, 16.7 Hz start and stream
#   e2e_test.sh reset   AHRS WORKDIR   chip reset mid-run (--inject reset-at:4): detected, reconfigured,
#                                      streaming to the end of --duration, < 0.6 s of samples lost; both
#                                      buses, own data-ready and a 1 kHz timer; dead-at:4 ends with exit 1
#   e2e_test.sh broad   AHRS WORKDIR BROAD_DIR  register path vs sample replay within 5 % (ekf) / 20 % (robust) total RMSE
#   e2e_test.sh tune_register_path AHRS WORKDIR BROAD_DIR SCRIPT  scripts/register-path-set writes the
#                                      register-path twins; `ahrs tune --robust --register-path` searches
#                                      on both and leaves both out; refusals (no twin, no --robust)
#   e2e_test.sh disk    AHRS WORKDIR   recording to a file that cannot grow past 64 KiB (ulimit -f; as root
#                                      also a 64 KiB tmpfs): reported once at once, whole lines, rows written +
#                                      dropped = samples, telemetry complete; --on-record-error stop ends it
#   e2e_test.sh paths   AHRS WORKDIR   two outputs (or an output and an input) on one file, by name, hard
#                                      link or symlink: exit 2 naming both options, nothing overwritten
set -uo pipefail
mode=$1 ahrs=$2 work=$3
mkdir -p "$work" && cd "$work" || exit 1
fail() { echo "FAIL: $*"; [ -f run.log ] && sed 's/^/  ahrs: /' run.log; exit 1; }
count_lines() { grep -c "$1" "$2" || true; }

case "$mode" in
sigterm)
  rm -f rec.csv est.csv out.txt run.log
  "$ahrs" run --device sim-spi:synthetic --synthetic-duration 120 --realtime --protocol text --serial out.txt \
    --record rec.csv --estimates est.csv 2>run.log &
  pid=$!
  sleep 2.5
  kill -TERM "$pid"
  wait "$pid"
  rc=$?
  [ "$rc" = 0 ] || fail "exit code $rc after SIGTERM (expected 0)"
  grep -q "ended by signal" run.log || fail "no summary / not ended by the signal"
  n_samples=$(sed -n 's/^  samples *\([0-9]*\) stepped.*/\1/p' run.log)
  rows=$(sed -n 's/^  recording *\([0-9]*\) sample rows, \([0-9]*\) estimate rows.*/\1 \2/p' run.log)
  [ -n "$n_samples" ] && [ "$n_samples" -gt 100 ] || fail "too few samples before the signal: '$n_samples'"
  [ "$rows" = "$n_samples $n_samples" ] || fail "summary rows '$rows' != samples $n_samples"
  for f in rec.csv est.csv; do
    data=$(grep -vc '^#' "$f")
    [ "$data" = $((n_samples + 1)) ] || fail "$f has $data lines incl. header, expected $((n_samples + 1)) (flushed?)"
    [ "$(tail -c 1 "$f" | od -An -c | tr -d ' ')" = '\n' ] || fail "$f ends in a partial line"
  done
  echo "OK: SIGTERM after $n_samples samples; both recordings complete"
  ;;
config)
  printf '[output]\nrate_hz = 10\nspeling = 1\n' >unknown.toml
  printf '[device]\nsample_rate_hz = 5000\n' >range.toml
  printf '[output]\nrate_hz = [1\n' >syntax.toml
  check() {  # check FILE EXPECTED_TEXT
    "$ahrs" run --config "$1" --duration 1 >/dev/null 2>err.txt
    local rc=$?
    [ "$rc" = 2 ] || fail "--config $1: exit $rc, expected 2 ($(cat err.txt))"
    grep -qF -- "$2" err.txt || fail "--config $1: message '$(cat err.txt)' lacks '$2'"
    echo "ok: $(cat err.txt)"
  }
  check unknown.toml "unknown.toml:3:1: unknown key 'output.speling'"
  check range.toml "range.toml:2:18: device.sample_rate_hz: 5000 is out of range [4, 1000]"
  check syntax.toml "syntax.toml:2:"
  "$ahrs" run --config /nonexistent.toml >/dev/null 2>err.txt
  [ $? = 2 ] && grep -q "/nonexistent.toml: cannot open" err.txt || fail "missing config file: $(cat err.txt)"
  "$ahrs" run --device usb:x >/dev/null 2>err.txt
  [ $? = 2 ] && grep -q "unknown kind 'usb'" err.txt || fail "bad --device: $(cat err.txt)"
  "$ahrs" run --drdy timer:0 >/dev/null 2>err.txt
  [ $? = 2 ] && grep -q "timer rate must be" err.txt || fail "bad --drdy: $(cat err.txt)"
  "$ahrs" run --protocol json >/dev/null 2>err.txt
  [ $? = 2 ] && grep -q "protocol 'json'" err.txt || fail "bad --protocol: $(cat err.txt)"
  # exit code + exact message: usage / configuration / input-file errors 2, runtime failures 1
  printf '[device]\nsample_rate_hz = 300\n' >divider.toml
  printf 't_s,gyr_x\n' >bad.csv
  expect() {  # expect RC MESSAGE ARGS...: exit code and the whole first line of stderr
    local rc_want=$1 msg=$2
    shift 2
    "$ahrs" "$@" >/dev/null 2>err.txt
    local rc=$?
    [ "$rc" = "$rc_want" ] || fail "ahrs $*: exit $rc, expected $rc_want ($(cat err.txt))"
    [ "$(head -n 1 err.txt)" = "$msg" ] || fail "ahrs $*: message '$(head -n 1 err.txt)', expected '$msg'"
    echo "ok: exit $rc: $msg"
  }
  expect 2 "ahrs run: divider.toml:2:18: device.sample_rate_hz: 300 Hz is not 1000/(1+N) Hz for an integer N (nearest: 333.333 Hz with SMPLRT_DIV 2)" \
    run --config divider.toml
  expect 2 "ahrs run: --sample-rate: 16.7 Hz is not 1000/(1+N) Hz for an integer N (nearest: 16.6667 Hz with SMPLRT_DIV 59)" \
    run --sample-rate 16.7
  expect 2 "ahrs run: --inject 'bogus:1': expected drdy-miss:N, drdy-late:N, fail-every:N, stuck-data, stuck-at:SECONDS, mag-overflow, reset-at:SECONDS, dead-at:SECONDS, mag-dead-at:SECONDS, mag-back-at:SECONDS or pause-at:SECONDS:DURATION" \
    run --inject bogus:1 --duration 1
  expect 2 "ahrs run: --device: /nonexistent.csv: cannot open: No such file or directory" run --device sim-spi:/nonexistent.csv
  "$ahrs" replay /nonexistent.csv >/dev/null 2>err.txt
  [ $? = 2 ] && grep -qx "ahrs replay: /nonexistent.csv: cannot open: No such file or directory" err.txt \
    || fail "replay of a missing file: $(cat err.txt)"
  expect 2 "ahrs run: --device: bad.csv:1:1: expected a header with t_s, gyr_x..z, acc_x..z, mag_x..z; missing: gyr_y, gyr_z, acc_x, acc_y, acc_z, mag_x, mag_y, mag_z; found 2 columns: 't_s', 'gyr_x'" \
    run --device sim-i2c:bad.csv
  expect 2 "ahrs run: --output-rate: -1e-09 is out of range (0, 1000]" run --output-rate -1e-9
  expect 2 "ahrs run: --duration: inf is out of range [0, 1e+09]" run --duration inf
  expect 2 "ahrs run: output rate 300 Hz is above the sample rate 200 Hz (telemetry is decimated from the samples)" \
    run --output-rate 300
  expect 2 "ahrs run: --params: /nonexistent.toml: cannot open: No such file or directory" run --params /nonexistent.toml
  # the magnetic declination: finite, within +-180 (east positive)
  decl_msg="is not a magnetic declination: expected a finite number of degrees in [-180, 180], east positive, west negative (true heading = magnetic heading + declination)"
  expect 2 "ahrs run: --declination: nan $decl_msg" run --declination nan
  expect 2 "ahrs run: --declination: -200 $decl_msg" run --declination -200
  printf '[heading]\ndeclination_deg = inf\n' >decl.toml
  expect 2 "ahrs run: decl.toml:2:19: heading.declination_deg: inf $decl_msg" run --config decl.toml
  "$ahrs" run --duration 0.1 --protocol nmea --serial /dev/null --declination -3.5 2>err.txt \
    || fail "--declination -3.5: $(cat err.txt)"
  grep -q "to /dev/null, true north (declination 3.5 deg W)" err.txt || fail "start-up line: $(head -n 1 err.txt)"
  for cmd in run replay eval tune bench; do
    "$ahrs" $cmd --no-such-option >/dev/null 2>err.txt
    rc=$?
    [ "$rc" = 2 ] || fail "ahrs $cmd --no-such-option: exit $rc"
    grep -q "^ahrs $cmd: " err.txt || fail "ahrs $cmd: CLI11 error without the 'ahrs $cmd:' prefix: $(cat err.txt)"
    grep -v "^ahrs $cmd: " err.txt | grep -q . && fail "ahrs $cmd: unprefixed line in: $(cat err.txt)"
  done
  echo "ok: CLI11 errors of run, replay, eval, tune, bench carry the command prefix (exit 2)"
  "$ahrs" run --duration 0.1 --protocol nmea,text --serial /dev/null 2>err.txt || fail "start-up line run"
  [ "$(head -n 1 err.txt)" = "ahrs run: sim-spi:synthetic (seed 1), SPI reads 10 MHz, writes 1 MHz, 200 Hz, output nmea,text at 50 Hz to /dev/null" ] \
    || fail "start-up line: '$(head -n 1 err.txt)'"
  grep -q "  " <(head -n 1 err.txt) && fail "double space in the start-up line"
  echo "OK"
  ;;
rate)
  for bus in sim-spi sim-i2c; do
    rm -f out.txt run.log
    "$ahrs" run --device "$bus:synthetic" --duration 10 --output-rate 25 --protocol text --serial out.txt 2>run.log \
      || fail "$bus: exit $?"
    n=$(count_lines '^t=' out.txt)
    [ "$n" = 251 ] || fail "$bus: $n text lines, expected 251 (10 s at 25 Hz, both ends)"
    grep -q "samples        2001 stepped over 10.000 s of sample time (200.0 Hz)" run.log || fail "$bus: sample count/rate"
    grep -q "251 output slots (25.1 Hz)" run.log || fail "$bus: output slots"
    grep -q "0 missed, 0 late" run.log || fail "$bus: unexpected misses"
    echo "ok: $bus 2001 samples at 200 Hz, 251 lines at 25 Hz"
  done
  rm -f out.txt run.log
  "$ahrs" run --device sim-spi:synthetic --duration 10 --protocol text --serial out.txt --inject drdy-miss:20 2>run.log \
    || fail "inject: exit $?"
  missed=$(sed -n 's/.* events, \([0-9]*\) missed.*/\1/p' run.log)
  samples=$(sed -n 's/^  samples *\([0-9]*\) stepped.*/\1/p' run.log)
  [ "$missed" -ge 99 ] && [ "$missed" -le 101 ] || fail "inject drdy-miss:20: $missed missed, expected ~100"
  [ $((samples + missed)) -ge 2000 ] && [ $((samples + missed)) -le 2002 ] || fail "samples $samples + missed $missed"
  grep -q "data_ready_missed=$missed" run.log || fail "driver health does not show the same misses"
  echo "OK: injected drdy misses: $missed counted, $samples stepped"
  # 4 .. 16.7 Hz: start-up (AK8963 through SLV4) and streaming on both buses
  for bus in sim-spi sim-i2c; do
    for r in 4:249 10:99 16.6667:59; do
      rate=${r%%:*} n=$(( ${r#*:} ))
      rm -f run.log
      "$ahrs" run --device "$bus:synthetic" --sample-rate "$rate" --duration 30 --protocol text --serial out.txt 2>run.log \
        || fail "$bus at $rate Hz: exit $?"
      samples=$(sed -n 's/^  samples *\([0-9]*\) stepped.*/\1/p' run.log)
      want=$(( 30 * 1000 / (1 + n) + 1 ))
      [ "$samples" -ge $((want - 1)) ] && [ "$samples" -le $((want + 1)) ] || fail "$bus at $rate Hz: $samples samples, expected $want"
      grep -q " resets=0 " run.log && grep -q "bad_register=0 " run.log || fail "$bus at $rate Hz: reconfigured"
      head -n 1 run.log | grep -q "output text at $rate Hz" || fail "$bus at $rate Hz: start-up line $(head -n 1 run.log)"
      echo "ok: $bus at $rate Hz: $samples samples, no reconfiguration"
    done
  done
  ;;
reset)
  # bound: one reset costs less than 0.6 s of samples (120 at 200 Hz, 600 at 1 kHz)
  for bus in sim-spi sim-i2c; do
    for drdy in auto timer:1000; do
      rm -f out.txt run.log
      rate=200; [ "$drdy" = auto ] || rate=1000
      "$ahrs" run --device "$bus:synthetic" --drdy "$drdy" --duration 10 --output-rate 25 --protocol text \
        --serial out.txt --inject reset-at:4 2>run.log || fail "$bus $drdy: exit $?"
      grep -q "ended by duration reached" run.log || fail "$bus $drdy: did not run to the end of --duration"
      grep -q " resets=1 " run.log || fail "$bus $drdy: driver health does not show one reset"
      grep -q "^  recovery       1 chip resets found by the driver, 1 samples after a reconfiguration (estimator re-initialised 1 times)" run.log \
        || fail "$bus $drdy: recovery line"
      lost=$(sed -n 's/.* gaps (\([0-9]*\) samples missing by timestamps).*/\1/p' run.log)
      samples=$(sed -n 's/^  samples *\([0-9]*\) stepped.*/\1/p' run.log)
      bound=$((rate * 6 / 10))
      [ -n "$lost" ] && [ "$lost" -gt 0 ] && [ "$lost" -lt "$bound" ] || fail "$bus $drdy: $lost samples lost (bound $bound)"
      [ $((samples + lost)) = $((rate * 10 + 1)) ] || fail "$bus $drdy: $samples stepped + $lost lost != $((rate * 10 + 1))"
      # telemetry resumed after the reset and went on to the end (25 Hz: t = 5.00 .. 10.00 is 126 lines)
      after=$(awk -F'[= ]' '/^t=/ && $2 >= 5.0 { n++ } END { print n + 0 }' out.txt)
      last=$(tail -n 1 out.txt | sed -n 's/^t=\([0-9.]*\) .*/\1/p')
      [ "$after" = 126 ] || fail "$bus $drdy: $after text lines from t = 5 s on, expected 126"
      [ "$last" = 10.0000 ] || fail "$bus $drdy: last text line at t=$last, expected 10.0000"
      echo "ok: $bus $drdy: reset at 4 s, $lost samples lost (< $bound), $samples stepped, last line t=$last"
    done
    rm -f run.log
    "$ahrs" run --device "$bus:synthetic" --duration 10 --protocol none --inject dead-at:4 2>run.log
    rc=$?
    [ "$rc" = 1 ] || fail "$bus dead-at:4: exit $rc, expected 1"
    grep -q "ended by failure" run.log || fail "$bus dead-at:4: not ended by a failure"
    grep -q "FAILED         data-ready: no data-ready event for 20[0-9][0-9] ms .*the device does not answer either" run.log \
      || fail "$bus dead-at:4: unclear error"
    echo "ok: $bus dead-at:4: $(grep FAILED run.log | cut -c 1-120)..."
  done
  echo "OK"
  ;;
broad)
  broad=${4:?BROAD_DIR}
  py=""
  for p in python3 /usr/bin/python3; do "$p" -c 'import numpy' 2>/dev/null && { py=$p; break; }; done
  [ -n "$py" ] || { echo "SKIP: no python3 with numpy (Debian python3-numpy) for broad_score.py"; exit 77; }
  scorer="$broad/../../tools/broad_score.py"
  [ -f "$scorer" ] || { echo "SKIP: $scorer not found"; exit 77; }
  n=0
  # The paper's EKF within 5 %: the driver's conversions and timing (a wrong scale, axis or dt shows
  # as a much larger difference). The robust estimator within 20 %: the simulated AK8963 measures at
  # 100 Hz (held in between) where the recording has the field at about 200 Hz, and the robust
  # estimator's field gating decides sample by sample, so the two inputs score differently on some
  # files: on the 13 (scripts/register-path-set; ahrs eval of the twins vs of the files) -2.0 % to
  # +17.5 % (15: 1.71 vs 2.01; 08 +16.9 %; 31 +15.8 %; 02 +5.0 %; 16 +2.9 %; mean +4.9 %). The sample-exact
  # check of the driver's output is firmware.e2e.tune_register_path (half an LSB).
  # The estimates of `ahrs run` are of the body frame (the sensor axes turned by [mount]); BROAD's
  # reference is of the sensor: score with the identity mount.
  printf '[mount]\nmatrix = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\n' >identity_mount.toml
  for spec in "ekf 5" "robust 20"; do
    set -- $spec
    est=$1 tol=$2
    for f in "$broad"/02_*.csv.gz "$broad"/16_*.csv.gz "$broad"/31_*.csv.gz; do
      [ -f "$f" ] || continue
      n=$((n + 1))
      b=$(basename "$f" .csv.gz)
      "$ahrs" run --config identity_mount.toml --device "sim-spi:$f" --estimator "$est" --estimates "run_$b.csv" 2>run.log || fail "$b: ahrs run exit $?"
      "$ahrs" replay "$f" --estimator "$est" --out "replay_$b.csv" >replay.log 2>&1 || { cat replay.log; fail "$b: ahrs replay"; }
      r=$("$py" "$scorer" "$f" "run_$b.csv") || fail "$b: scoring the register path"
      s=$("$py" "$scorer" "$f" "replay_$b.csv") || fail "$b: scoring the replay"
      tr=$(printf '%s' "$r" | "$py" -c 'import json,sys; print(json.load(sys.stdin)["total_rmse_deg"])')
      ts=$(printf '%s' "$s" | "$py" -c 'import json,sys; print(json.load(sys.stdin)["total_rmse_deg"])')
      echo "$b ($est): register path total RMSE $tr deg, sample replay $ts deg"
      "$py" -c "import sys; sys.exit(0 if abs($tr - $ts) <= 0.01 * $tol * $ts else 1)" \
        || fail "$b ($est): register path $tr deg vs replay $ts deg: more than $tol % apart"
    done
  done
  [ "$n" -gt 0 ] || { echo "SKIP: no BROAD files in $broad"; exit 77; }
  echo "OK: $n runs within their tolerance"
  ;;
tune_register_path)
  broad=${4:?BROAD_DIR} script=${5:?register-path-set}
  command -v python3 >/dev/null || { echo "SKIP: no python3 (register-path-set and the sample check need it)"; exit 77; }
  f02=$(ls "$broad"/02_*.csv.gz 2>/dev/null | head -n 1) f16=$(ls "$broad"/16_*.csv.gz 2>/dev/null | head -n 1)
  [ -n "$f02" ] && [ -n "$f16" ] || { echo "SKIP: BROAD 02 and 16 not in $broad"; exit 77; }
  rm -rf in twins && mkdir -p in
  ln -s "$f02" in/ && ln -s "$f16" in/
  AHRS_PROGRAM=$ahrs bash "$script" twins in 2>gen.log || { cat gen.log; fail "register-path-set failed"; }
  for f in in/*.csv.gz; do
    b=$(basename "$f")
    [ -f "twins/$b" ] || fail "no twin twins/$b"
    # the twin holds the chip's samples (the AK8963 field held between its 100 Hz measurements) and the reference
    zcat "twins/$b" >twin.csv && zcat "$f" >orig.csv || fail "$b: cannot read"
    grep -q '^# mag_hold: true' twin.csv || fail "$b: twin without the mag_hold metadata"
    grep -q "^# source: BROAD ${b%%.*} through the register path" twin.csv || fail "$b: twin source line"
    [ "$(grep -v '^#' twin.csv | sed -n 1p)" = "t_s,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z,mag_x,mag_y,mag_z,status,ref_qw,ref_qx,ref_qy,ref_qz,moving" ] \
      || fail "$b: twin header"
    [ "$(grep -vc '^#' twin.csv)" = "$(grep -vc '^#' orig.csv)" ] || fail "$b: twin row count"
    # What the driver decoded is what the chip encoded: every gyro / accel value within half an LSB of
    # the recording's (2000 deg/s and 16 g full scale: 1.0653e-3 rad/s, 4.788e-3 m/s^2 per LSB), and
    # every fresh field value (status bit 1 clear) one of the recording's last few values within
    # 0.1 uT (the AK8963's 0.15 uT LSB, adjusted); a wrong scale, axis, sign or sample shows here.
    python3 - orig.csv twin.csv <<'PY' || fail "$b: the register path's samples are not the recording's"
import math, sys
def rows(path):
    head, out = None, []
    for line in open(path):
        if line.startswith("#"):
            continue
        v = line.rstrip("\n").split(",")
        if head is None:
            head = v
        else:
            out.append(v)
    return head, out
hf, f = rows(sys.argv[1])
ht, t = rows(sys.argv[2])
col = lambda h, names: [h.index(n) for n in names]
g, a, m = ("gyr_x", "gyr_y", "gyr_z"), ("acc_x", "acc_y", "acc_z"), ("mag_x", "mag_y", "mag_z")
lsb_g, lsb_a = math.radians(2000.0) / 32768.0, 16.0 * 9.80665 / 32768.0
st = ht.index("status")
worst = {"gyr": 0.0, "acc": 0.0, "mag": 0.0}
fresh = 0
for k, (x, y) in enumerate(zip(f, t)):
    for name, names, lsb in (("gyr", g, lsb_g), ("acc", a, lsb_a)):
        d = max(abs(float(x[i]) - float(y[j])) / lsb for i, j in zip(col(hf, names), col(ht, names)))
        worst[name] = max(worst[name], d)
    if int(y[st]) & 0x206 == 0 and k >= 5:
        fresh += 1
        d = min(max(abs(float(f[k - L][i]) - float(y[j])) for i, j in zip(col(hf, m), col(ht, m))) for L in range(6))
        worst["mag"] = max(worst["mag"], d)
print(f"{sys.argv[2]}: worst gyro {worst['gyr']:.4f} LSB, accel {worst['acc']:.4f} LSB, field {worst['mag']:.3f} uT over {fresh} fresh values")
sys.exit(0 if worst["gyr"] <= 0.5005 and worst["acc"] <= 0.5005 and worst["mag"] <= 0.1 and fresh > 1000 else 1)
PY
  done
  "$ahrs" tune in --robust --register-path twins --cross-validate --robust-search tau_mag_s --max-samples 20000 \
    --out p.toml 2>tune.log >table.txt || { cat tune.log; fail "ahrs tune --register-path exit $?"; }
  grep -q "searched on 2 file(s) and their register-path twins (--register-path twins)" p.toml \
    || { cat p.toml; fail "params comment does not name the twins"; }
  grep -q "^robust search over 4 files" tune.log || { cat tune.log; fail "the search is not over the files and their twins"; }
  [ "$(grep -c '  |  in-sample' table.txt)" = 2 ] || { cat table.txt; fail "the table lacks the register-path cells"; }
  grep -q "mean (register path): in-sample" table.txt || { cat table.txt; fail "no register-path mean"; }
  # each left-out file's search ran on the other file and its twin only (2 recordings, not 3)
  [ "$(grep -c '^\[robust cross-validation [12]/2\] .*(searched on 2 recordings)' tune.log)" = 2 ] \
    || { cat tune.log; fail "a left-out file's twin was searched on"; }
  "$ahrs" tune in --robust --register-path /nonexistent --max-samples 2000 >/dev/null 2>err.log
  [ $? = 2 ] && grep -q "no twin /nonexistent/02_" err.log || { cat err.log; fail "a missing twin folder is not exit 2 naming it"; }
  rm twins/16_*.csv.gz
  "$ahrs" tune in --robust --register-path twins --max-samples 2000 >/dev/null 2>err.log
  [ $? = 2 ] && grep -q "no twin twins/16_" err.log || { cat err.log; fail "a missing twin is not exit 2 naming it"; }
  "$ahrs" tune in --register-path twins >/dev/null 2>err.log
  [ $? = 2 ] && grep -q -- "--register-path needs --robust" err.log || { cat err.log; fail "--register-path without --robust"; }
  echo "OK: twins written, searched and left out in pairs, refusals"
  ;;
disk)
  # disk_case LABEL DIR [ULIMIT_KIB]: 20 s at 200 Hz, text on a pipe, the recording in DIR
  disk_case() {
    local label=$1 dir=$2 lim=${3:-unlimited}
    rm -f "$dir/rec.csv" "$dir/est.csv" run.log
    local lines
    lines=$( (ulimit -f "$lim"; exec "$ahrs" run --duration 20 --protocol text --serial - --record "$dir/rec.csv" \
               --estimates "$dir/est.csv" 2>run.log) | grep -c '^t=')
    grep -q "ended by duration reached" run.log || fail "$label: the run did not go on to its duration"
    [ "$lines" = 1001 ] || fail "$label: $lines text lines on stdout, expected 1001 (attitude keeps streaming)"
    [ "$(grep -c 'write failed' run.log)" = 2 ] || fail "$label: expected one failure line per writer"
    grep -q "^ahrs run: --record $dir/rec.csv: write failed: $4" run.log || fail "$label: no '$4' for --record"
    local w d
    read -r w d < <(sed -n 's/^  recording *\([0-9]*\) sample rows, [0-9]* estimate rows written; \([0-9]*\) sample.*/\1 \2/p' run.log)
    [ -n "$w" ] && [ $((w + d)) = 4001 ] || fail "$label: rows written $w + dropped $d != 4001 samples"
    [ "$(grep -vc '^#' "$dir/rec.csv")" = $((w + 1)) ] || fail "$label: rec.csv does not hold the $w rows written"
    for f in rec.csv est.csv; do
      [ "$(tail -c 1 "$dir/$f" | od -An -c | tr -d ' ')" = '\n' ] || fail "$label: $f ends mid-line"
    done
    "$ahrs" replay "$dir/rec.csv" -q >/dev/null || fail "$label: rec.csv does not replay"
    echo "ok: $label: $w rows written, $d dropped, reported at once: $(grep -m1 'write failed' run.log)"
  }
  disk_case "ulimit -f 64" . 64 "File too large (EFBIG)"
  rm -f rec.csv est.csv run.log
  n=$( (ulimit -f 64; exec "$ahrs" run --duration 20 --protocol text --serial - --record rec.csv \
          --on-record-error stop 2>run.log) | grep -c '^t=')
  rc=${PIPESTATUS[0]}
  grep -q "ended by failure" run.log && grep -q "FAILED         recording: --record rec.csv: write failed" run.log \
    || fail "--on-record-error stop: the run did not end on the failure"
  [ "$n" -lt 1001 ] || fail "--on-record-error stop: $n text lines, the run went on"
  echo "ok: --on-record-error stop ends the run after $n text lines"
  if [ "$(id -u)" = 0 ] && mkdir -p tmpfs && mount -t tmpfs -o size=64k ahrs-e2e "$PWD/tmpfs" 2>/dev/null; then
    trap 'umount "$PWD/tmpfs" 2>/dev/null' EXIT
    disk_case "64 KiB tmpfs" "$PWD/tmpfs" unlimited "No space left on device (ENOSPC)"
  else
    echo "skipped: a real 64 KiB tmpfs (needs root and mount)"
  fi
  echo "OK"
  ;;
paths)
  printf '# rate_hz: 200\nt_s,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z,mag_x,mag_y,mag_z,status\n' >in.csv
  awk 'BEGIN { for (i = 0; i < 100; i++) printf "%.3f,0,0,0,0,0,9.81,20,0,-40,1\n", i * 0.005 }' >>in.csv
  sum=$(md5sum in.csv)
  rm -f a.csv link.csv hard.csv dangling.csv target.csv
  ln -s in.csv link.csv; ln in.csv hard.csv; ln -s target.csv dangling.csv
  refuse() {  # refuse EXPECTED_TEXT ARGS...
    local want=$1; shift
    "$ahrs" "$@" 2>err.txt | cat >/dev/null  # stdout a pipe: "-" is not /dev/null
    local rc=${PIPESTATUS[0]}
    [ "$rc" = 2 ] || fail "ahrs $*: exit $rc, expected 2 ($(cat err.txt))"
    grep -qF -- "$want" err.txt || fail "ahrs $*: message '$(cat err.txt)' lacks '$want'"
    echo "ok: $(cat err.txt)"
  }
  refuse "FILE 'in.csv' and --out 'in.csv' are the same file" replay in.csv --out in.csv
  refuse "FILE 'in.csv' and --out 'link.csv' are the same file" replay in.csv --out link.csv
  refuse "FILE 'hard.csv' and --out 'in.csv' are the same file" replay hard.csv --out in.csv
  refuse "--record 'a.csv' and --estimates 'a.csv' are the same file" run --duration 1 --record a.csv --estimates a.csv
  refuse "--serial 'a.csv' and --record './a.csv' are the same file" run --duration 1 --serial a.csv --record ./a.csv
  refuse "--record 'dangling.csv' and --estimates 'target.csv' are the same file" run --duration 1 --protocol none \
    --record dangling.csv --estimates target.csv
  refuse "--device 'in.csv' and --record 'link.csv' are the same file" run --device sim-spi:in.csv --record link.csv
  refuse "--serial '-' and --estimates '-' are the same file" run --duration 1 --estimates -
  [ "$(md5sum in.csv)" = "$sum" ] || fail "in.csv was changed"
  [ ! -e a.csv ] && [ ! -e target.csv ] || fail "an output was opened before the refusal"
  "$ahrs" run --duration 1 --protocol none --record a.csv --estimates b.csv 2>/dev/null || fail "distinct paths refused"
  echo "OK"
  ;;
*) echo "usage: $0 sigterm|config|rate|reset|broad|disk|paths AHRS WORKDIR [BROAD_DIR]"; exit 2 ;;
esac
exit 0
