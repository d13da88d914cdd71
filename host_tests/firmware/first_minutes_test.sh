#!/usr/bin/env bash
# The first five minutes of a new user (issue #26), end to end.
#   first_minutes_test.sh latency AHRS WORKDIR     --latency-report on a virtual clock is refused (exit 2,
#                                  saying why); with --realtime it measures (p50 > 0)
#   first_minutes_test.sh eval AHRS WORKDIR ROOT BROAD_DIR  `ahrs eval` piped: one plain line per step with [i/n],
#                                  elapsed and the time left; no terminal codes
#   first_minutes_test.sh scripts AHRS WORKDIR ROOT  scripts/lib/common.sh: the up-to-date path of
#                                  scripts/ahrs asks neither dpkg nor the build; a source newer than the
#                                  last build does ask the build; the build's progress is shown per 10 %
#                                  when piped
set -uo pipefail
mode=$1 ahrs=$2 work=$3
mkdir -p "$work" && cd "$work" || exit 1
fail() { echo "FAIL: $*"; exit 1; }

case "$mode" in
latency)
  "$ahrs" run --device sim-spi:synthetic --duration 1 --latency-report -q >out.txt 2>err.txt
  rc=$?
  [ $rc = 2 ] || fail "--latency-report on the virtual clock: exit $rc, expected 2 ($(cat err.txt))"
  grep -q "virtual clock, where every latency would read 0: add --realtime" err.txt || fail "no reason given: $(cat err.txt)"
  "$ahrs" run --device sim-spi:synthetic --duration 1 --realtime --latency-report --protocol text --serial /dev/null \
    >out.txt 2>&1 || fail "--realtime --latency-report: exit $? ($(tail -n 3 out.txt))"
  p50=$(sed -n 's/.*latency .* p50 \([0-9.]*\) us.*/\1/p' out.txt)
  [ -n "$p50" ] || fail "no latency line: $(cat out.txt)"
  awk -v p="$p50" 'BEGIN {exit !(p > 0)}' || fail "p50 $p50 us with a real clock"
  echo "PASS: refused on the virtual clock; with --realtime p50 $p50 us"
  ;;
eval)
  broad=${5:-}
  a=$(ls "$broad"/02_*.csv.gz 2>/dev/null | head -n 1) b=$(ls "$broad"/04_*.csv.gz 2>/dev/null | head -n 1)
  [ -n "$a" ] && [ -n "$b" ] || { echo "SKIP: BROAD 02/04 not in '$broad'"; exit 77; }
  "$ahrs" eval "$a" "$b" --estimator robust --max-samples 12000 >eval.txt 2>progress.txt \
    || fail "eval: exit $? ($(tail -n 3 progress.txt))"
  cat progress.txt
  grep -qE '^\[load 1/2\] .*: [0-9]+ rows · [0-9]+ s elapsed, ~[0-9]+ s left$' progress.txt || fail "no [load 1/2] line"
  grep -qE '^\[estimate 2/2\] .* · [0-9]+ s elapsed$' progress.txt || fail "no [estimate 2/2] line"
  if grep -q $'\r\|\033' progress.txt; then fail "terminal codes in piped progress"; fi
  "$ahrs" eval "$a" "$b" --estimator robust --max-samples 12000 -q >eval_q.txt 2>progress_q.txt || fail "eval -q"
  [ ! -s progress_q.txt ] || fail "-q still printed: $(cat progress_q.txt)"
  echo "PASS"
  ;;
scripts)
  root=${4:?ROOT}
  # A copy of the scripts, with a fake build folder and a cmake and dpkg-query on PATH that record
  # every call: nothing real is configured, built or installed.
  mkdir -p bin fake/scripts/lib fake/core && cp "$root/scripts/lib/common.sh" fake/scripts/lib/ \
    && cp "$root/scripts/ahrs" fake/scripts/ || fail "copy"
  printf 'int x;\n' >fake/core/a.cpp
  for t in CMakeLists.txt; do printf '# fake\n' >"fake/$t"; done
  printf '#!/bin/sh\necho "cmake $*" >>%s/calls.txt\nexit 1\n' "$work" >bin/cmake
  printf '#!/bin/sh\necho "dpkg-query $*" >>%s/calls.txt\nexec /usr/bin/dpkg-query "$@"\n' "$work" >bin/dpkg-query
  chmod +x bin/cmake bin/dpkg-query
  b=$work/fake/build
  mkdir -p "$b/firmware"
  printf '#!/bin/sh\necho "fake ahrs $*"\n' >"$b/firmware/ahrs" && chmod +x "$b/firmware/ahrs"
  want=$(bash -c "source fake/scripts/lib/common.sh; printf '%s' \"\${AHRS_HOST_PKGS[*]}\"")
  printf '%s' "$want" >"$b/.ahrs-host-deps"
  sleep 1; touch "$b/.ahrs-built"
  : >calls.txt
  out=$(PATH=$work/bin:$PATH AHRS_BUILD=$b bash fake/scripts/ahrs --version 2>&1) || fail "fast path: $out"
  [ "$out" = "fake ahrs --version" ] || fail "fast path printed: $out"
  [ ! -s calls.txt ] || fail "the up-to-date path asked: $(cat calls.txt)"
  echo "ok: up to date: no dpkg-query, no cmake"
  # scripts/demo: says what it runs; an option given replaces the demo's own value (CLI11 refuses twice)
  cp "$root/scripts/demo" fake/scripts/
  out=$(PATH=$work/bin:$PATH AHRS_BUILD=$b bash fake/scripts/demo --duration 5 --protocol nmea 2>&1) || fail "demo: $out"
  echo "$out"
  echo "$out" | grep -qE '^\[demo \+[0-9]+s\] running: ahrs run' || fail "demo: the run is not said"
  args=$(echo "$out" | sed -n 's/^fake ahrs //p')
  [ "$(echo "$args" | grep -o -- '--duration' | wc -l)" = 1 ] && echo "$args" | grep -q -- '--duration 5' \
    || fail "demo --duration 5: ahrs got '$args'"
  echo "$args" | grep -q -- '--protocol nmea' && ! echo "$args" | grep -q -- '--protocol text' \
    || fail "demo --protocol nmea: ahrs got '$args'"
  echo "$args" | grep -q -- '--device sim-spi:synthetic' || fail "demo: the default device is gone: '$args'"
  echo "ok: demo options replace its defaults"
  # a source newer than the last build: the build is asked (the fake cmake fails: exit 1, said)
  sleep 1; touch fake/core/a.cpp
  out=$(PATH=$work/bin:$PATH AHRS_BUILD=$b bash fake/scripts/ahrs --version 2>&1) && fail "stale: no build asked: $out"
  grep -q '^cmake ' calls.txt || fail "stale: cmake not called ($out)"
  echo "$out" | grep -qE '^\[ahrs \+[0-9]+s\] (configuring|checking the build)' || fail "stale: no step said: $out"
  echo "ok: a newer source asks the build, and the step is said with its time"
  # the build's progress, piped: a line at the start and one per 10 %
  prog=$(printf '[  2%%] Building a\n[  5%%] Building b\n[ 12%%] Building c\n[ 50%%] Linking\n[100%%] Built\n' \
    | bash -c "source fake/scripts/lib/common.sh; build_progress ahrs $work/build.log" 2>&1)
  echo "$prog"
  [ "$(echo "$prog" | grep -c 'building ahrs:')" = 4 ] || fail "progress lines: $prog"
  echo "$prog" | grep -q 'building ahrs: 100 %' || fail "no 100 %"
  [ "$(wc -l <build.log)" = 5 ] || fail "the log lost lines"
  echo "PASS"
  ;;
*) fail "unknown mode $mode" ;;
esac
