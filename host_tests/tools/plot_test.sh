#!/usr/bin/env bash
# The figures of `ahrs replay --plot` and `ahrs eval --plots` (scripts/plot_attitude.py, matplotlib).
#   plot_test.sh replay  AHRS WORKDIR BROAD_DIR   PNG and SVG of a short replay (robust; ekf+comp before/after):
#                                                 signature, size, axis labels, series ids, the legend's RMSE
#                                                 equal to the replay's own figures; stdout untouched
#   plot_test.sh eval    AHRS WORKDIR BROAD_DIR   two files: per-file PNG + SVG and the summary beside the
#                                                 anchors; --json stays valid JSON
#   plot_test.sh errors  AHRS WORKDIR BROAD_DIR   bad --plot / --plots paths (exit 2), no matplotlib or no
#                                                 python (exit 1 naming python3-matplotlib), nothing run before
#   plot_test.sh anchors SCRIPT ANCHORS_MD        scripts/broad_anchors.csv is what the script makes of ANCHORS.md
set -uo pipefail
mode=$1
fail() { echo "FAIL: $*"; [ -f err.txt ] && sed 's/^/  stderr: /' err.txt; exit 1; }

if [ "$mode" = anchors ]; then
  script=$2 md=$3
  [ -r "$md" ] || { echo "SKIP: $md not readable"; exit 77; }
  /usr/bin/python3 "$script" anchors "$md" >anchors.csv.now 2>err.txt || fail "the anchors command failed"
  diff -u "$(dirname "$script")/broad_anchors.csv" anchors.csv.now || fail "broad_anchors.csv differs from $md (regenerate it: see its header)"
  echo "OK: broad_anchors.csv = the table of $md ($(grep -vc '^#' anchors.csv.now) lines)"
  exit 0
fi

ahrs=$2 work=$3 broad=$4
mkdir -p "$work" && cd "$work" || exit 1
f02=$broad/02_undisturbed_slow_rotation_B.csv.gz
f16=$broad/16_undisturbed_fast_translation_B.csv.gz
[ -r "$f02" ] && [ -r "$f16" ] || { echo "SKIP: BROAD files not in $broad"; exit 77; }

is_png() {  # FILE MIN_BYTES: PNG signature, an IHDR of 1300 x 1050, at least MIN_BYTES
  [ "$(head -c 8 "$1" | od -An -tx1 | tr -d ' \n')" = 89504e470d0a1a0a ] || fail "$1: no PNG signature"
  [ "$(head -c 16 "$1" | tail -c 4)" = IHDR ] || fail "$1: no IHDR chunk first"
  local wh
  wh=$(head -c 24 "$1" | tail -c 8 | od -An -tu1 | awk '{print $1*16777216+$2*65536+$3*256+$4 "x" $5*16777216+$6*65536+$7*256+$8}')
  [ "$wh" = "$3" ] || fail "$1: $wh pixels, expected $3"
  [ "$(stat -c %s "$1")" -ge "$2" ] || fail "$1: only $(stat -c %s "$1") bytes"
}
has() {  # FILE TEXT...: every TEXT occurs in FILE
  local f=$1 t
  shift
  for t in "$@"; do grep -qF -- "$t" "$f" || fail "$f lacks '$t'"; done
}
json_total() {  # JSON-FILE KEY: the metrics' KEY total RMSE, 2 decimals
  /usr/bin/python3 -c "import json,sys; m=json.load(open(sys.argv[1]))['metrics']; print('%.2f' % m[sys.argv[2]]['total_deg'])" "$1" "$2"
}

case "$mode" in
replay)
  rm -f r.png c.svg out.json
  "$ahrs" replay "$f02" --max-samples 15000 --plot r.png --json -q >out.json 2>err.txt || fail "replay --plot r.png: exit $?"
  is_png r.png 20000 1300x1050
  /usr/bin/python3 -c 'import json,sys; json.load(open(sys.argv[1]))' out.json || fail "stdout is not the JSON alone"
  "$ahrs" replay "$f16" --max-samples 15000 --estimator ekf+comp --plot c.svg --json -q >out.json 2>err.txt ||
    fail "replay --estimator ekf+comp --plot c.svg: exit $?"
  has c.svg '<svg' 'roll [deg]' 'pitch [deg]' 'yaw [deg]' 'roll error [deg]' 'yaw error [deg]' 'time [s]' \
    'total error [deg] (BROAD)' 'inclination error [deg] (BROAD)' 'moving (scored)' 'reference' \
    'EKF (before the compensator)' 'after the compensator' 'id="ref-roll"' 'id="ekf-yaw"' 'id="comp-pitch"' \
    'id="ekf-err-roll"' 'id="comp-err-yaw"' 'id="comp-total-err"' 'id="ekf-incl-err"'
  # the legend carries the replay's own RMSE (before and after the compensator)
  raw=$(json_total out.json broad_raw) comp=$(json_total out.json broad_comp) || fail "no metrics in the JSON: $(cat out.json)"
  has c.svg "EKF (before the compensator): RMSE total ${raw}°" "after the compensator (gains of the params): RMSE total ${comp}°"
  [ "$(grep -c '<path' c.svg)" -ge 40 ] || fail "c.svg has only $(grep -c '<path' c.svg) paths"
  echo "OK: r.png $(stat -c %s r.png) bytes, c.svg $(stat -c %s c.svg) bytes (EKF ${raw}°, compensated ${comp}°)"
  ;;
eval)
  rm -rf figs out.json
  "$ahrs" eval "$f02" "$f16" --max-samples 15000 --plots figs --json -q >out.json 2>err.txt || fail "eval --plots: exit $?"
  /usr/bin/python3 -c 'import json,sys; json.load(open(sys.argv[1]))' out.json || fail "stdout is not the JSON alone"
  for n in 02_undisturbed_slow_rotation_B 16_undisturbed_fast_translation_B; do
    is_png "figs/$n.png" 20000 1300x1050
    has "figs/$n.svg" '<svg' 'roll [deg]' 'yaw error [deg]' 'time [s]' 'id="est-roll"' "$n: robust"
  done
  is_png figs/summary.png 10000 1400x850
  has figs/summary.svg '<svg' 'total RMSE [deg]' 'inclination RMSE [deg]' 'VQF 9D' 'Madgwick b=0.12' 'Fusion default' \
    'robust' '02_undisturbed_slow_rotation_B' '16_undisturbed_fast_translation_B' 'mean' 'NOT COMPARABLE'
  [ "$(find figs -type f | wc -l)" = 6 ] || fail "figs has $(find figs -type f | wc -l) files, expected 6: $(ls figs)"
  echo "OK: $(ls figs | tr '\n' ' ')"
  ;;
errors)
  expect() {  # EXIT TEXT CMD...: CMD exits EXIT with TEXT on stderr
    local want=$1 text=$2 rc
    shift 2
    "$@" >/dev/null 2>err.txt
    rc=$?
    [ "$rc" = "$want" ] || fail "$*: exit $rc, expected $want"
    grep -qF -- "$text" err.txt || fail "$*: message lacks '$text'"
    echo "ok ($rc): $(head -n 1 err.txt)"
  }
  touch plainfile
  expect 2 "folder 'no/such' does not exist" "$ahrs" replay "$f02" --max-samples 100 --plot no/such/x.png
  expect 2 "expected a file name ending in .png or .svg" "$ahrs" replay "$f02" --max-samples 100 --plot x.jpg
  expect 2 "'plainfile' is not a folder" "$ahrs" replay "$f02" --max-samples 100 --plot plainfile/x.svg
  expect 2 "'plainfile' is not a folder" "$ahrs" eval "$f02" --max-samples 100 --plots plainfile
  expect 2 "cannot be created: folder 'no/such' does not exist" "$ahrs" eval "$f02" --max-samples 100 --plots no/such/figs
  expect 2 "not with --ablation" "$ahrs" eval "$f02" --max-samples 100 --plots figs2 --ablation
  # a Python without matplotlib (site-packages off), and none at all: exit 1 naming the package
  printf '#!/bin/sh\nexec /usr/bin/python3 -S "$@"\n' >nompl && chmod +x nompl
  AHRS_PYTHON=$PWD/nompl expect 1 "install Debian's python3-matplotlib" "$ahrs" replay "$f02" --max-samples 100 --plot x.png
  grep -qF "matplotlib (or numpy) cannot be imported by $PWD/nompl" err.txt || fail "does not say that matplotlib is missing"
  AHRS_PYTHON=/nonexistent/python3 expect 1 "no usable python3" "$ahrs" eval "$f02" --max-samples 100 --plots figs3
  grep -qF "sudo apt-get install python3-matplotlib" err.txt || fail "does not name the package"
  AHRS_PLOT_SCRIPT=/nonexistent.py expect 1 "AHRS_PLOT_SCRIPT='/nonexistent.py': no such file" "$ahrs" replay "$f02" --max-samples 100 --plot x.png
  [ ! -e x.png ] || fail "x.png written after an error"
  ;;
*)
  echo "unknown mode $mode"
  exit 2
  ;;
esac
