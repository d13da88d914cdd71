#!/usr/bin/env bash
# The command line as a hostile user types it (issue #20), end to end on the `ahrs` binary.
#   cli_values_test.sh long-values AHRS WORKDIR  every option of every command (from its --help), and a
#                                  positional, given a 100,000-byte value: stderr stays short (the value is
#                                  echoed cut, with its length, never whole)
#   cli_values_test.sh seed AHRS WORKDIR         --seed / --max-samples / --threads take decimal digits
#                                  only: -1, 0x10, 2^64 refused (exit 2, what was expected and found); 010 is 10
#   cli_values_test.sh drdy-miss AHRS WORKDIR    --inject drdy-miss:1 (every data-ready edge lost): the
#                                  documented FAILED data-ready and exit 1, not "end of the source" and exit 0
set -uo pipefail
mode=$1 ahrs=$2 work=$3
mkdir -p "$work" && cd "$work" || exit 1
fail() { echo "FAIL: $*"; exit 1; }

case "$mode" in
long-values)
  "$ahrs" run --duration 2 --record rec.csv -q >/dev/null 2>&1 || fail "cannot record rec.csv"
  big=$(head -c 100000 /dev/zero | tr '\0' 'v')
  limit=3000  # a whole run summary (about 2.2 kB) fits; a 100 kB echo does not
  checked=0
  # COMMAND BASE-ARGS...: each option of COMMAND --help with the big value, after BASE-ARGS
  try_command() {
    local cmd=$1
    shift
    local opts
    opts=$("$ahrs" "$cmd" --help | sed -n 's/^ *\(-[a-zA-Z],\)\{0,1\}\(--[a-z][a-z0-9-]*\).*/\2/p' | sort -u)
    [ -n "$opts" ] || fail "ahrs $cmd --help lists no options"
    for o in $opts "" ; do
      [ "$o" = --help ] && continue
      local args=("$@")
      if [ -n "$o" ]; then args+=("$o" "$big"); else args+=("$big"); fi
      timeout 60 "$ahrs" "$cmd" "${args[@]}" >/dev/null 2>err.txt
      local n
      n=$(wc -c <err.txt)
      [ "$n" -lt "$limit" ] || fail "ahrs $cmd ${o:-(positional)} <100000 bytes>: $n bytes on stderr: $(head -c 300 err.txt)..."
      checked=$((checked + 1))
    done
  }
  try_command run --duration 0.05 -q
  try_command replay rec.csv -q
  try_command eval rec.csv -q
  try_command tune rec.csv --out t.toml -q
  try_command calibrate gyro --from rec.csv --out c.toml
  try_command bench --samples 10
  # the message says how long the value was
  "$ahrs" run --device "sim-spi:$big" >/dev/null 2>err.txt
  grep -qxF "ahrs run: --device: $(head -c 80 <<<"$big")... (100000 bytes): cannot open: File name too long" err.txt ||
    fail "--device sim-spi:<big>: the length is not said: $(head -c 300 err.txt)"
  "$ahrs" run --protocol "$big" >/dev/null 2>err.txt
  grep -qxF "ahrs run: --protocol: protocol '$(head -c 80 <<<"$big")... (100000 bytes)' is not one of mavlink | nmea | text | signalk (comma-separated), or none" err.txt ||
    fail "--protocol <big>: $(head -c 300 err.txt)"
  echo "OK: $checked option values of 100000 bytes, each answered in less than $limit bytes of stderr"
  ;;
seed)
  expect() {  # RC MESSAGE ARGS...: exit code and the first line of stderr
    local rc_want=$1 msg=$2
    shift 2
    "$ahrs" "$@" >/dev/null 2>err.txt
    local rc=$?
    [ "$rc" = "$rc_want" ] || fail "ahrs $*: exit $rc, expected $rc_want ($(cat err.txt))"
    [ "$(head -n 1 err.txt)" = "$msg" ] || fail "ahrs $*: message '$(head -n 1 err.txt)', expected '$msg'"
    echo "ok: exit $rc: $msg"
  }
  want="expected a decimal integer from 0 to 18446744073709551615 (digits only), found"
  expect 2 "ahrs run: --seed: $want '-1'" run --seed -1 --duration 0.1
  expect 2 "ahrs run: --seed: $want '0x10'" run --seed 0x10 --duration 0.1
  expect 2 "ahrs run: --seed: $want '18446744073709551616', which is larger" run --seed 18446744073709551616
  expect 2 "ahrs run: --seed: $want an empty value" run --seed ""
  expect 2 "ahrs calibrate: --seed: $want '-1'" calibrate gyro --device sim-spi:synthetic --seed -1 --out c.toml
  expect 2 "ahrs replay: --max-samples: $want '-1'" replay x.csv --max-samples -1
  expect 2 "ahrs eval: --max-samples: $want '-5'" eval x --max-samples -5
  expect 2 "ahrs tune: --threads: $want '-1'" tune x --threads -1
  "$ahrs" run --seed 010 --duration 0.1 -q >/dev/null 2>err.txt || fail "--seed 010: $(cat err.txt)"
  grep -qF "sim-spi:synthetic (seed 10)" err.txt || fail "--seed 010 is not seed 10: $(head -n 1 err.txt)"
  "$ahrs" run --seed 18446744073709551615 --duration 0.1 -q >/dev/null 2>err.txt || fail "--seed 2^64-1: $(cat err.txt)"
  grep -qF "(seed 18446744073709551615)" err.txt || fail "--seed 2^64-1: $(head -n 1 err.txt)"
  echo "OK: negative, hexadecimal, too large and empty counts refused; 010 is 10"
  ;;
drdy-miss)
  for dev in sim-spi:synthetic sim-i2c:synthetic; do
    "$ahrs" run --device "$dev" --inject drdy-miss:1 --duration 10 >out.txt 2>err.txt
    rc=$?
    [ "$rc" = 1 ] || fail "$dev --inject drdy-miss:1: exit $rc, expected 1: $(cat err.txt)"
    grep -q "ended by failure" err.txt || fail "$dev: not ended by the failure: $(head -n 2 err.txt)"
    grep -qE "^  FAILED +data-ready: no data-ready event for [0-9]+ ms \([0-9]+ waits\); the device answers reads: the data-ready line gives no edges$" err.txt ||
      fail "$dev: not the documented FAILED data-ready line: $(grep FAILED err.txt)"
    grep -qE "^  data-ready +0 events" err.txt || fail "$dev: events counted: $(grep '^  data-ready' err.txt)"
    echo "ok: $dev: $(grep FAILED err.txt | sed 's/^ *//')"
  done
  # every second edge lost still runs to the end (each wait ends at the next edge)
  "$ahrs" run --inject drdy-miss:2 --duration 2 >/dev/null 2>err.txt || fail "drdy-miss:2: exit $?: $(cat err.txt)"
  grep -q "ended by duration reached" err.txt || fail "drdy-miss:2: $(head -n 2 err.txt)"
  echo "OK: every edge lost ends the run as documented (exit 1)"
  ;;
*)
  echo "unknown mode $mode" >&2
  exit 2
  ;;
esac
