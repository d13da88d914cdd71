#!/usr/bin/env bash
# The magnetometer calibration learned in place (issue #24 items 1, 3, 4; docs/calibration.md).
#   mag_learn_test.sh truth AHRS WORKDIR    the command lines: 600 s of boat motion with a hard
#                                 iron leave [mag] offset_uT within 1.0 uT of it; the next start with
#                                 the file has a total RMSE within 1.2x the undistorted run's
#   mag_learn_test.sh magnet AHRS WORKDIR   a board magnet for 60 s (--sim-hard-iron-at) is not learned
#   mag_learn_test.sh files AHRS WORKDIR    a corrupt file at start is refused with file:line (exit 2) and
#                                 the .bak not used; a full disk while saving keeps the old file (the
#                                 temporary file is a link to /dev/full: ENOSPC, no root needed); a
#                                 save keeps the previous file as .bak
set -uo pipefail
mode=$1 ahrs=$2 work=$3
rm -rf "$work" && mkdir -p "$work" && cd "$work" || exit 1
fail() { echo "FAIL: $*"; exit 1; }
total() { sed -n 's/.*accuracy .*: total \([0-9.]*\),.*/\1/p' "$1"; }
boat=(--device sim-spi:synthetic --synthetic-motion boat --serial /dev/null -q)

case "$mode" in
truth)
  "$ahrs" run --device sim-spi:synthetic --synthetic-motion boat --synthetic-duration 600 --duration 600 \
    --sim-hard-iron=25,-15,10 --learn-calibration F.toml --serial /dev/null -q 2>learn.txt \
    || fail "learning run: exit $? ($(tail -n 3 learn.txt))"
  grep "mag learn" learn.txt
  [ -f F.toml ] || fail "no F.toml written: $(grep 'mag learn' learn.txt)"
  off=$(sed -n 's/^offset_uT = \[\(.*\)\]$/\1/p' F.toml)
  [ -n "$off" ] || fail "no [mag] offset_uT in F.toml: $(cat F.toml)"
  err=$(echo "$off" | awk -F', *' '{x=$1-25; y=$2+15; z=$3-10; printf "%.3f", sqrt(x*x+y*y+z*z)}')
  awk -v e="$err" 'BEGIN {exit !(e < 1.0)}' || fail "offset [$off]: $err uT from (25, -15, 10)"
  "$ahrs" run "${boat[@]}" --synthetic-duration 120 --duration 120 2>clean.txt || fail "undistorted run"
  "$ahrs" run "${boat[@]}" --synthetic-duration 120 --duration 120 --sim-hard-iron=25,-15,10 --calibration F.toml \
    2>cal.txt || fail "calibrated run: exit $? ($(tail -n 3 cal.txt))"
  a=$(total clean.txt) b=$(total cal.txt)
  [ -n "$a" ] && [ -n "$b" ] || fail "no accuracy lines"
  awk -v a="$a" -v b="$b" 'BEGIN {exit !(b <= 1.2 * a)}' || fail "total RMSE $b deg with the file, $a undistorted"
  echo "PASS: offset [$off] ($err uT off); total RMSE $b deg with the file, $a deg undistorted"
  ;;
magnet)
  "$ahrs" run "${boat[@]}" --synthetic-duration 600 --duration 600 --sim-hard-iron=25,-15,10 \
    --sim-hard-iron-at 200:260 --learn-calibration G.toml 2>out.txt || fail "run: exit $? ($(tail -n 3 out.txt))"
  grep "mag learn" out.txt
  grep -q " 0 accepted" out.txt || fail "the magnet was learned: $(grep 'mag learn' out.txt)"
  [ ! -e G.toml ] || fail "G.toml written: $(cat G.toml)"
  echo "PASS: a magnet on for 60 s of 600 was not learned"
  ;;
files)
  printf 'format_version = 1\n[mag]\noffset_uT = [1.0, 2.0\n' >H.toml  # half-written
  printf 'format_version = 1\n[mag]\noffset_uT = [1.0, 2.0, 3.0]\n' >H.toml.bak
  "$ahrs" run "${boat[@]}" --synthetic-duration 5 --duration 5 --learn-calibration H.toml 2>corrupt.txt
  rc=$?
  [ $rc = 2 ] || fail "corrupt file: exit $rc, expected 2 ($(cat corrupt.txt))"
  grep -q "H.toml:[0-9]*:[0-9]*" corrupt.txt || fail "no file:line: $(cat corrupt.txt)"
  grep -q "H.toml.bak.*is not used" corrupt.txt || fail "the .bak not mentioned: $(cat corrupt.txt)"
  # full disk: the learned fit cannot be written; the old file stays as it was
  printf 'format_version = 1\n\n[gyro]\nbias_rads = [0.001, 0.0, 0.0]\n' >K.toml
  cp K.toml K.orig
  ln -s /dev/full K.toml.tmp
  "$ahrs" run "${boat[@]}" --synthetic-duration 600 --duration 600 --sim-hard-iron=25,-15,10 \
    --learn-calibration K.toml 2>full.txt
  rc=$?
  [ $rc = 1 ] || fail "full disk: exit $rc, expected 1 ($(tail -n 3 full.txt))"
  grep -q "not saved: K.toml.tmp: write failed: No space left on device (K.toml is unchanged)" full.txt \
    || fail "no full-disk message: $(grep -i 'mag\|save' full.txt)"
  cmp -s K.toml K.orig || fail "K.toml changed after a failed save"
  [ ! -e K.toml.bak ] || fail "K.toml.bak made by a failed save"
  # the same save with room: the fit is written, the [gyro] section kept, the old file kept as .bak
  rm -f K.toml.tmp
  "$ahrs" run "${boat[@]}" --synthetic-duration 600 --duration 600 --sim-hard-iron=25,-15,10 \
    --learn-calibration K.toml 2>ok.txt || fail "save: exit $? ($(tail -n 3 ok.txt))"
  cmp -s K.toml.bak K.orig || fail "K.toml.bak is not the previous file"
  grep -q '^\[gyro\]' K.toml && grep -q '^\[mag\]' K.toml || fail "sections: $(cat K.toml)"
  [ ! -e K.toml.tmp ] || fail "a stray K.toml.tmp"
  echo "PASS: corrupt file refused with file:line, .bak not used; full disk kept the old file; save kept .bak"
  ;;
*) fail "unknown mode $mode" ;;
esac
