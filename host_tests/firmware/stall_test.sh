#!/usr/bin/env bash
# End-to-end: a stalled loop on the simulated chip (issue 20).
#   stall_test.sh pause AHRS WORKDIR   --inject pause-at:5:3 on sim-spi:synthetic (motion throughout):
#     the 3 s the loop did not read are counted missed (about 600 samples at 200 Hz), one sample is
#     flagged stall, the gyro bias right after the gap is the one before it (to one update: 0.01 deg/s) and stays near
#     it, and the attitude error of the 30 s after the gap is small (robust and ekf+comp).
#     Measured (window 8..38 s, RMS total vs the known truth): robust 2.7 deg, ekf+comp 2.8 deg with
#     the re-initialisation; 19.9 and 26.6 deg when the estimators only skipped the gap; 1.3 and 1.2
#     deg without a pause. The bounds below: 5 deg, and 0.5 deg/s for the bias.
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
*)
  echo "usage: stall_test.sh pause AHRS WORKDIR" >&2
  exit 2
  ;;
esac
