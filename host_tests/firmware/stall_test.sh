#!/usr/bin/env bash
# End-to-end: a stalled loop on the simulated chip (issue 20).
#   stall_test.sh pause AHRS WORKDIR   --inject pause-at:5:3 on sim-spi:synthetic (motion throughout):
#     the 3 s the loop did not read are counted missed (about 600 samples at 200 Hz), one sample is
#     flagged stall, the gyro bias right after the gap is the one before it (to one update: 0.01 deg/s) and stays near
#     it, and the attitude error of the 30 s after the gap is small (robust and ekf+comp).
#     Measured (window 8..38 s, RMS total vs the known truth): robust 2.7 deg, ekf+comp 2.8 deg with
#     the re-initialisation; 19.9 and 26.6 deg when the estimators only skipped the gap; 1.3 and 1.2
#     deg without a pause. The bounds below: 5 deg, and 0.5 deg/s for the bias.
#   stall_test.sh magzero AHRS WORKDIR [BROAD_DIR]   a recording whose magnetometer columns are all 0:
#     `ahrs replay`, `ahrs eval` (on a zeroed BROAD copy, when BROAD_DIR is given) and `ahrs run` from
#     it warn once, name the file, and the estimates are flagged mag_rejected + no_heading (6-axis)
#   stall_test.sh inputs AHRS WORKDIR   sensor values the estimator must not trust: an accelerometer
#     saturated on one axis (--sim-acc-scale=1e30,1,1) is rejected on every sample (never a confident
#     attitude); a gyro offset of 1000 deg/s (--sim-gyro-bias=1000,0,0) is found inconsistent with the
#     accelerometer, flagged gyro_invalid and warned about; the normal run has neither
set -uo pipefail
mode=$1 ahrs=$2 work=$3
mkdir -p "$work" && cd "$work" || exit 1
fail() { echo "FAIL: $*"; [ -f run.log ] && sed 's/^/  ahrs: /' run.log; exit 1; }

case "$mode" in
pause)
  for est in robust ekf+comp; do
    run() {  # run DURATION LOG [args]: the run with the pause, its summary in LOG
      "$ahrs" run --device sim-spi:synthetic --protocol none --estimator "$est" --inject pause-at:5:3 \
        --duration "$1" "${@:3}" 2>"$2"
      local rc=$?
      [ "$rc" = 0 ] || { [ "$2" = run.log ] || cp "$2" run.log; fail "$est: exit $rc"; }
    }
    run 38 run.log --estimates est.csv
    run 8 short.log
    missed=$(sed -n 's/^  data-ready *[0-9]* events, \([0-9]*\) missed.*/\1/p' run.log)
    [ -n "$missed" ] && [ "$missed" -ge 590 ] && [ "$missed" -le 610 ] ||
      fail "$est: the 3 s stall counted '$missed' missed samples, expected about 600"
    grep -q " stall=1 " run.log || fail "$est: the summary does not count one stall sample"
    grep -q "gaps (599 samples missing by timestamps)" run.log || fail "$est: the gap is not in the summary"
    # RMS total of the window 8..38 s from the two cumulative accuracy lines (n * rms^2 adds up)
    acc() { sed -n 's/^  accuracy .* over \([0-9]*\) moving samples .*: total \([0-9.]*\),.*/\1 \2/p' "$1"; }
    read -r n2 r2 <<<"$(acc run.log)"
    read -r n1 r1 <<<"$(acc short.log)"
    [ -n "${n2:-}" ] && [ -n "${n1:-}" ] || fail "$est: no accuracy lines"
    window=$(awk -v n1="$n1" -v r1="$r1" -v n2="$n2" -v r2="$r2" \
      'BEGIN { printf "%.3f", sqrt((n2 * r2 * r2 - n1 * r1 * r1) / (n2 - n1)) }')
    awk -v w="$window" 'BEGIN { exit !(w < 5.0) }' ||
      fail "$est: RMS total error $window deg in the 30 s after the stall (bound 5)"
    # the bias columns of the estimates: last row before the gap, first after it, the last row
    check=$(awk -F, -v est="$est" '
      /^#/ { next }
      $1 == "t_s" { for (i = 1; i <= NF; i++) c[$i] = i; next }
      { t = $1 + 0; b = $(c["bias_x_rads"]) "," $(c["bias_y_rads"]) "," $(c["bias_z_rads"]) }
      t < 5.5 { before = b; flags_before = $(c["flags"]) }
      t >= 8.0 && after == "" { after = b; flags_after = $(c["flags"]) }
      { last = b }
      END {
        if (int(flags_after / 2048) % 2 != 1) { print "first sample after the gap not flagged stall: " flags_after; exit }
        split(before, x, ","); split(after, a, ","); split(last, y, ",")
        for (i = 1; i <= 3; i++) {
          # the row shows the bias its step subtracted: the one before carries one update less
          d = (a[i] - x[i]) * 57.29577951308232
          if (d > 0.01 || d < -0.01) { printf "bias axis %d after the gap %s, before %s\n", i, after, before; exit }
        }
        for (i = 1; i <= 3; i++) {
          d = (y[i] - x[i]) * 57.29577951308232
          if (d > 0.5 || d < -0.5) { printf "bias axis %d moved %.3f deg/s after the gap (bound 0.5)\n", i, d; exit }
        }
        print "ok"
      }' est.csv)
    [ "$check" = ok ] || fail "$est: $check"
    echo "ok: $est: $missed samples missed, RMS total $window deg over the 30 s after the 3 s stall, bias kept"
  done
  echo "OK: a 3 s stall is counted and recovered from"
  ;;
magzero)
  rm -f rec.csv zero.csv est.csv run.log
  "$ahrs" run --device sim-spi:synthetic --duration 5 --protocol none --record rec.csv 2>run.log ||
    fail "recording the synthetic motion failed"
  # the magnetometer columns (8, 9, 10) to 0 on every data row
  awk -F, 'BEGIN { OFS = "," } /^#/ || $1 == "t_s" { print; next } { $8 = 0; $9 = 0; $10 = 0; print }' rec.csv >zero.csv
  for est in robust ekf; do
    "$ahrs" replay --estimator "$est" --out est.csv zero.csv >out.txt 2>run.log || fail "replay $est: exit $?"
    # (the first two rows carry no magnetometer value yet: status mag invalid)
    n=$(grep -c "zero.csv: the magnetometer columns are exactly 0, 0, 0 on 999 of 1001 rows" run.log)
    [ "$n" = 1 ] || fail "replay $est: warned $n times about the all-zero magnetometer (expected once)"
    bad=$(awk -F, '/^#/ { next } $1 == "t_s" { for (i = 1; i <= NF; i++) c[$i] = i; next }
      $1 + 0 >= 0.01 { f = $(c["flags"]) + 0; if (int(f / 4) % 2 != 1 || int(f / 4096) % 2 != 1) n++ } END { print n + 0 }' est.csv)
    [ "$bad" = 0 ] || fail "replay $est: $bad estimate rows not flagged mag_rejected + no_heading"
    init=$(awk -F, '/^#/ { next } $1 == "t_s" { for (i = 1; i <= NF; i++) c[$i] = i; next }
      { if (($(c["flags"]) + 0) % 2 == 1) n++ } END { print n + 0 }' est.csv)
    [ "$init" -le 2 ] || fail "replay $est: $init rows initialising (6-axis must initialise without a field)"
    echo "ok: replay $est warns once, every row flagged mag_rejected + no_heading"
  done
  "$ahrs" run --device sim-spi:zero.csv --protocol none 2>run.log || fail "run from zero.csv: exit $?"
  n=$(grep -c "warning: the magnetometer reads exactly 0, 0, 0" run.log)
  [ "$n" = 1 ] || fail "run: warned $n times (expected once)"
  grep -q "^  magnetometer   999 samples read exactly 0, 0, 0" run.log || fail "run: no summary line"
  # no heading on any sample: the first two have no magnetometer value yet, the others read 0, 0, 0
  grep -q " no_heading=1001 " run.log || fail "run: not every sample flagged no_heading"
  echo "ok: run warns once and counts 999 samples"
  if [ -n "${4:-}" ] && [ -f "$4/02_undisturbed_slow_rotation_B.csv.gz" ]; then
    gzip -dc "$4/02_undisturbed_slow_rotation_B.csv.gz" |
      awk -F, 'BEGIN { OFS = "," } /^#/ { print; next }
        $1 == "t_s" { for (i = 1; i <= NF; i++) c[$i] = i; print; next }
        { $(c["mag_x"]) = 0; $(c["mag_y"]) = 0; $(c["mag_z"]) = 0; print }' >broad_zero.csv
    "$ahrs" eval broad_zero.csv >out.txt 2>run.log || fail "eval: exit $?"
    n=$(grep -c "broad_zero.csv: the magnetometer columns are exactly 0, 0, 0" run.log)
    [ "$n" = 1 ] || fail "eval: warned $n times (expected once)"
    echo "ok: eval warns once"
  fi
  echo "OK: an all-zero magnetometer is said once and runs 6-axis without a heading"
  ;;
inputs)
  "$ahrs" run --device sim-spi:synthetic --duration 10 --protocol none --sim-acc-scale=1e30,1,1 2>run.log ||
    fail "acc scale: exit $?"
  grep -q " acc_rejected=2001 " run.log || fail "acc scale: not every sample rejected"
  grep -q " initialising=2001 " run.log || fail "acc scale: an attitude was reported from a saturated accelerometer"
  echo "ok: a saturated accelerometer is rejected on all 2001 samples"
  "$ahrs" run --device sim-spi:synthetic --duration 10 --protocol none --sim-gyro-bias=1000,0,0 2>run.log ||
    fail "gyro bias: exit $?"
  n=$(sed -n 's/^  WARNING        the gyro disagreed with the accelerometer on \([0-9]*\) samples.*/\1/p' run.log)
  [ -n "$n" ] && [ "$n" -gt 500 ] || fail "gyro bias 1000 deg/s: '$n' samples found inconsistent (expected > 500)"
  grep -q " gyro_invalid=$n " run.log || fail "gyro bias: the $n samples are not flagged gyro_invalid"
  echo "ok: a 1000 deg/s gyro offset: $n samples flagged gyro_invalid, warned"
  "$ahrs" run --device sim-spi:synthetic --duration 10 --protocol none 2>run.log || fail "normal run: exit $?"
  ! grep -q "WARNING" run.log || fail "normal run: a warning"
  grep -q " gyro_invalid=0 " run.log || fail "normal run: gyro flagged invalid"
  echo "OK: untrustworthy sensor values are flagged"
  ;;
*)
  echo "usage: stall_test.sh pause|magzero|inputs AHRS WORKDIR [BROAD_DIR]" >&2
  exit 2
  ;;
esac
