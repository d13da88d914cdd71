#!/usr/bin/env bash
# check_sources.sh AHRS_PROGRAM: the packaging sources, without building a package (ctest):
# maintainer scripts and shell scripts parse, the unit passes `systemd-analyze verify` with empty
# output (with AHRS_PROGRAM as /usr/bin/ahrs), scripts/deploy --dry-run prints the expected commands
# and rejects bad arguments, scripts/package rejects an unknown architecture.
# Prints one line per check and "N passed, N failed"; exits 1 on a failure.
set -uo pipefail
[ $# = 1 ] || { echo "usage: $0 AHRS_PROGRAM" >&2; exit 2; }
PROG=$1
REPO=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
PKGSRC=$REPO/firmware/packaging
WORK=$(mktemp -d /tmp/ahrs-check-sources.XXXXXX)
trap 'rm -rf "$WORK"' EXIT
pass=0 fail=0
check() {
  local d=$1; shift
  if "$@" >"$WORK/log" 2>&1; then echo "PASS: $d"; pass=$((pass + 1))
  else echo "FAIL: $d"; sed 's/^/    | /' "$WORK/log" | tail -n 15; fail=$((fail + 1)); fi
}
version=$(sed -n 's/^project(ahrs VERSION \([0-9][0-9.]*\).*/\1/p' "$REPO/CMakeLists.txt" | head -n 1)-1

for s in postinst prerm postrm; do
  check "firmware/packaging/$s: executable, #!/bin/sh, sh -n clean" sh -c \
    "[ -x '$PKGSRC/$s' ] && [ \"\$(head -n 1 '$PKGSRC/$s')\" = '#!/bin/sh' ] && sh -n '$PKGSRC/$s'"
done
for s in scripts/package scripts/deploy scripts/lib/package.sh host_tests/packaging/check_packages.sh; do
  check "$s: bash -n clean" bash -n "$REPO/$s"
done

verify_unit() {
  local root=$WORK/sdroot out rc=0
  mkdir -p "$root/lib/systemd" "$root/bin" "$root/usr/bin" "$root/usr/lib/systemd/system"
  cp -a /lib/systemd/system "$root/lib/systemd/"
  cp -L /bin/sh "$root/bin/sh"  # ExecReload: the shell's kill (dash, Essential)
  cp "$PROG" "$root/usr/bin/ahrs"
  cp "$PKGSRC/ahrs.service" "$root/usr/lib/systemd/system/"
  out=$(systemd-analyze verify --root="$root" ahrs.service 2>&1) || rc=$?
  if [ -n "$out" ] || [ $rc != 0 ]; then echo "rc=$rc: $out"; return 1; fi
}
check "firmware/packaging/ahrs.service: systemd-analyze verify: exit 0, empty output" verify_unit

dry_run() {
  "$REPO/scripts/deploy" pi@board --arch arm64 --dry-run >"$WORK/dry.out" </dev/null || return 1
  cat "$WORK/dry.out"
  sed -n 's/^  \(\$ .*\)/\1/p' "$WORK/dry.out" >"$WORK/dry.cmds"
  # shellcheck disable=SC2016
  printf '%s\n' \
    "\$ $REPO/scripts/package arm64" \
    '$ REMOTE_DIR=$(ssh pi@board mktemp -d /tmp/ahrs-deploy.XXXXXX)' \
    "\$ scp $REPO/dist/ahrs_${version}_arm64.deb pi@board:\"\$REMOTE_DIR\"/" \
    "\$ ssh pi@board sudo apt-get install -y -o Dpkg::Options::=--force-confdef -o Dpkg::Options::=--force-confold \"\$REMOTE_DIR\"/ahrs_${version}_arm64.deb" \
    '$ ssh pi@board sudo systemctl enable ahrs.service' \
    '$ ssh pi@board sudo systemctl restart ahrs.service' \
    '$ ssh pi@board systemctl --no-pager --lines=20 status ahrs.service' \
    '$ ssh pi@board rm -rf "$REMOTE_DIR"' | diff -u - "$WORK/dry.cmds"
}
check "scripts/deploy pi@board --arch arm64 --dry-run: the 8 expected commands in order" dry_run
fails_with() {  # fails_with RC TEXT CMD...: CMD exits RC and says TEXT on stderr
  local want=$1 text=$2 rc=0; shift 2
  "$@" >"$WORK/out" 2>&1 </dev/null || rc=$?
  cat "$WORK/out"
  [ $rc = "$want" ] && grep -qF -- "$text" "$WORK/out"
}
check "scripts/deploy without HOST: exit 2, says so" fails_with 2 "no HOST given" "$REPO/scripts/deploy" --dry-run
check "scripts/deploy --arch mips: exit 1, names the allowed values" \
  fails_with 1 "--arch 'mips': expected arm64 or armhf" "$REPO/scripts/deploy" b --arch mips --dry-run
check "scripts/deploy --config missing.toml: exit 1, names the file" \
  fails_with 1 "--config '$WORK/missing.toml': no such file" "$REPO/scripts/deploy" b --arch arm64 --config "$WORK/missing.toml" --dry-run
check "scripts/deploy --bogus: exit 2" fails_with 2 "unknown option '--bogus'" "$REPO/scripts/deploy" b --bogus
check "scripts/package mips: exit 2, names the known architectures" \
  fails_with 2 "unknown architecture 'mips'" "$REPO/scripts/package" mips
check "scripts/package --help: exit 0" fails_with 0 "usage: scripts/package ARCH" "$REPO/scripts/package" --help

# The README's serial-to-UDP bridge for a ground station, on a pty pair instead of a USB adapter:
#   socat -u FILE:/dev/ttyUSB0,rawer,b115200 UDP-SENDTO:GCS_ADDRESS:14550
udp_bridge() {
  command -v socat >/dev/null || { echo "socat not installed"; return 1; }
  local a=$WORK/ptyA b=$WORK/ptyB out=$WORK/udp.bin port=$((20000 + $$ % 20000)) pids=() i n last written
  socat pty,rawer,b115200,link="$a" pty,rawer,b115200,link="$b" & pids+=($!)
  for i in $(seq 50); do [ -e "$a" ] && [ -e "$b" ] && break; sleep 0.1; done
  socat -u UDP-RECV:"$port" OPEN:"$out",creat,trunc & pids+=($!)
  socat -u FILE:"$b",rawer,b115200 UDP-SENDTO:127.0.0.1:"$port" & pids+=($!)
  sleep 0.3
  "$PROG" run --device sim-spi:synthetic --protocol mavlink --serial "$a" --duration 2 -q 2>"$WORK/run.err" \
    || { cat "$WORK/run.err"; kill "${pids[@]}"; return 1; }
  written=$(sed -n 's/.* \([0-9][0-9]*\) bytes written.*/\1/p' "$WORK/run.err")
  last=-1
  for i in $(seq 50); do  # until the received file stops growing
    n=$(stat -c %s "$out" 2>/dev/null || echo 0)
    [ "$n" = "$written" ] && break
    [ "$n" = "$last" ] && [ "$n" != 0 ] && [ "$i" -gt 10 ] && break
    last=$n; sleep 0.1
  done
  kill "${pids[@]}" 2>/dev/null; wait "${pids[@]}" 2>/dev/null
  echo "written $written bytes, received over UDP $(stat -c %s "$out") bytes, first byte $(head -c 1 "$out" | od -An -tx1 | tr -d ' ')"
  [ -n "$written" ] && [ "$written" -gt 0 ] && [ "$(stat -c %s "$out")" = "$written" ] \
    && [ "$(head -c 1 "$out" | od -An -tx1 | tr -d ' ')" = fd ]
}
check "README bridge: socat serial -> UDP carries the whole MAVLink v2 stream (0xFD frames, every byte)" udp_bridge

echo "$pass passed, $fail failed"
[ $fail = 0 ]
