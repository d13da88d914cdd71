#!/usr/bin/env bash
# End-to-end: the board behaviours of issue #27 through `ahrs run` on the simulated chip, with the
# issue's own command lines (docs/driver.md).
#   board_test.sh mag-dead AHRS WORKDIR   --inject mag-dead-at:2 --duration 10: accelerometer and gyro
#     keep streaming (longest gap < 20 ms, no chip reset) and every sample after 2.25 s is 6-axis
#     (status bit kSampleMagInvalid, 512); with mag-back-at:4 fresh magnetometer samples return
#   board_test.sh mpu6500 AHRS WORKDIR    --sim-who-am-i 0x70: exit 0, the 6-axis warning, no_heading on
#     every step, inclination within 1.2x the 9-axis run's
#   board_test.sh ak-reset AHRS WORKDIR   --sim-ak-reset-ms 50 starts and runs to its end
#   board_test.sh spi-refused AHRS WORKDIR  --spi-read-hz 30000000 (and [device] spi_read_hz) is exit 2
#   board_test.sh spi-trace AHRS WORKDIR  --sim-spi-max-hz 12000000: the default clock reads no corrupt
#     sample in 60 s; --spi-read-hz 20000000 is caught (corrupt_reads=N > 0, at most the simulated slips,
#     and those N samples are not stepped)
set -uo pipefail
mode=$1 ahrs=$2 work=$3
mkdir -p "$work" && cd "$work" || exit 1
fail() { echo "FAIL: $*"; [ -f run.log ] && sed 's/^/  ahrs: /' run.log; exit 1; }
field() { sed -n "s/.* $1=\([0-9]*\).*/\1/p" run.log | head -1; }

case "$mode" in
mag-dead)
  "$ahrs" run --device sim-spi:synthetic --inject mag-dead-at:2 --duration 10 --protocol none --record rec.csv \
    2>run.log || fail "exit $?"
  gap=$(sed -n 's/.*longest gap \([0-9.]*\) ms.*/\1/p' run.log)
  awk -v g="$gap" 'BEGIN { exit !(g != "" && g < 20) }' || fail "longest gap '$gap' ms, expected < 20"
  [ "$(field resets)" = 0 ] || fail "the chip was reset for a magnetometer fault"
  [ "$(field mag_resets)" -ge 1 ] || fail "the AK8963 was not set up again"
  # every sample after 2.25 s (the 200 ms silence timeout + margin) flagged kSampleMagInvalid
  awk -F, '!/^#/ && $1 != "t_s" { if ($1 > 2.25) { n++; if (int($11 / 512) % 2 == 1) inv++ } }
           END { if (n < 1500 || inv != n) { print "6-axis samples after 2.25 s: " inv " of " n; exit 1 } }' rec.csv ||
    fail "not 6-axis after 2 s"
  grep -q "^  magnetometer   1[5-9][0-9][0-9] samples 6-axis" run.log || fail "no 6-axis count in the summary"
  "$ahrs" run --device sim-spi:synthetic --inject mag-dead-at:2,mag-back-at:4 --duration 12 --protocol none \
    --record back.csv 2>run.log || fail "mag-back-at: exit $?"
  awk -F, '!/^#/ && $1 != "t_s" && $1 > 10 && $11 % 2 == 1 { f++ } END { exit !(f > 150) }' back.csv ||
    fail "no fresh magnetometer samples after mag-back-at:4 (the retry comes 5 s after the failed set-up)"
  echo "OK: magnetometer dead at 2 s: longest gap $gap ms, 6-axis after 2.25 s, back after mag-back-at"
  ;;
mpu6500)
  acc() { sed -n 's/^  accuracy .*inclination \([0-9.]*\) .*/\1/p' "$1"; }
  "$ahrs" run --device sim-spi:synthetic --duration 20 --protocol none 2>nine.log || fail "9-axis run: exit $?"
  "$ahrs" run --device sim-spi:synthetic --sim-who-am-i 0x70 --duration 20 --protocol none 2>run.log ||
    fail "exit $?"
  grep -q "WARNING: WHO_AM_I 0x70: an MPU-6500" run.log || fail "no start-up warning"
  grep -q "6-axis (no magnetometer)" run.log || fail "the start-up line does not say 6-axis"
  steps=$(sed -n 's/^  samples *\([0-9]*\) stepped.*/\1/p' run.log)
  [ "$(field no_heading)" = "$steps" ] || fail "no_heading on $(field no_heading) of $steps steps"
  i9=$(acc nine.log) i6=$(acc run.log)
  awk -v a="$i6" -v b="$i9" 'BEGIN { exit !(a != "" && b != "" && a <= 1.2 * b) }' ||
    fail "inclination $i6 deg vs 9-axis $i9 deg (bound 1.2x)"
  echo "OK: MPU-6500 runs 6-axis: inclination $i6 deg (9-axis $i9 deg)"
  ;;
ak-reset)
  "$ahrs" run --device sim-spi:synthetic --sim-ak-reset-ms 50 --duration 5 --protocol none 2>run.log ||
    fail "exit $?"
  grep -q "ended by duration reached" run.log || fail "did not run to the end"
  "$ahrs" run --device sim-i2c:synthetic --sim-ak-reset-ms 50 --duration 5 --protocol none 2>run.log ||
    fail "sim-i2c: exit $?"
  echo "OK: a 50 ms AK8963 soft reset is waited for"
  ;;
spi-refused)
  "$ahrs" run --spi-read-hz 30000000 --duration 1 2>run.log
  rc=$?
  [ "$rc" = 2 ] || fail "--spi-read-hz 30000000: exit $rc, expected 2"
  grep -q -- "--spi-read-hz: 30000000 Hz is outside 1000000..20000000" run.log || fail "message"
  printf '[device]\nspi_read_hz = 30000000\n' >c.toml
  "$ahrs" run --config c.toml --duration 1 2>run.log
  rc=$?
  [ "$rc" = 2 ] || fail "[device] spi_read_hz = 30000000: exit $rc, expected 2"
  grep -q "spi_read_hz" run.log || fail "the config error does not name the key"
  "$ahrs" run --spi-read-hz 20000000 --duration 1 --protocol none 2>run.log || fail "20 MHz: exit $?"
  grep -q "SPI reads 20 MHz, writes 1 MHz" run.log || fail "the start-up line does not show the clock"
  echo "OK: SPI read clocks above 20 MHz are refused"
  ;;
spi-trace)
  "$ahrs" run --device sim-spi:synthetic --sim-spi-max-hz 12000000 --duration 60 --protocol none 2>run.log ||
    fail "default clock: exit $?"
  [ "$(field corrupt_reads)" = 0 ] && [ "$(field spi_slips)" = 0 ] || fail "corrupt reads at 10 MHz"
  "$ahrs" run --device sim-spi:synthetic --sim-spi-max-hz 12000000 --spi-read-hz 20000000 --duration 60 \
    --protocol none 2>run.log || fail "20 MHz: exit $?"
  n=$(field corrupt_reads) slips=$(field spi_slips)
  steps=$(sed -n 's/^  samples *\([0-9]*\) stepped.*/\1/p' run.log)
  [ "$n" -gt 0 ] && [ "$n" -le "$slips" ] || fail "corrupt_reads=$n with $slips simulated slips"
  [ $((steps + n)) = 12001 ] || fail "$steps samples stepped + $n dropped, expected 12001"
  echo "OK: 20 MHz over a 12 MHz trace: $n of $slips slipped reads caught and dropped; none at 10 MHz"
  ;;
*)
  echo "board_test.sh: unknown mode $mode" >&2
  exit 2
  ;;
esac
