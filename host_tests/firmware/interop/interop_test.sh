#!/usr/bin/env bash
# Interop and end-to-end tests of `ahrs run` through ptys (host only; ctest label "interop").
#   interop_test.sh mavlink AHRS WORKDIR [DECL]  node-mavlink (npm, pinned in package.json) decodes the stream
#   interop_test.sh gpsd    AHRS WORKDIR [DECL]  gpsd 3.22 reads the NMEA stream and reports ATT objects;
#                                                the raw sentences it relays are checked too
#   interop_test.sh gcs     AHRS WORKDIR         node-mavlink as a ground station over UDP on 127.0.0.1 talks
#                                                to the MAVLink component (params, commands: gcs_mavlink.mjs)
#   interop_test.sh signalk AHRS WORKDIR         signalk-server (npm, signalk/package.json) on 127.0.0.1 with a
#                                                UDP input for our deltas and one for our NMEA; its REST API
#                                                must show what we sent (signalk/check_signalk.py)
#   interop_test.sh gpsd_tcp AHRS WORKDIR [DECL] the same gpsd over the network: it reads our NMEA from
#                                                tcp://127.0.0.1:PORT, our tcpin server (--output nmea@tcpin:...)
#   interop_test.sh reopen  AHRS WORKDIR         the pty disappears and comes back: the loop reopens it
#                                                (and the text metadata line is sent again)
# DECL: run with --declination DECL (east positive): the decoded headings must be the estimate CSV's
# magnetic ones + DECL (wrapped); without it they must be the magnetic ones and no $HCHDT is sent.
# Each run: socat makes a linked pty pair A <-> B; `ahrs run` writes to A; the client reads B.
# The decoded values are compared with the run's own estimate CSV by check_interop.py.
# Exit 0 pass, 1 fail, 77 skip (a client that is not installed; ctest SKIP_RETURN_CODE).
set -uo pipefail
mode=$1 ahrs=$2 work=$3 decl=${4:-}
decl_args=() check_decl=()
if [ -n "$decl" ]; then
  decl_args=(--declination "$decl")
  check_decl=(--declination "$decl")
fi
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
mkdir -p "$work" && cd "$work" || exit 1
rm -f A B est.csv decoded.jsonl run.log gpsd.out
pids=()
cleanup() {
  local p
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null; done
  wait 2>/dev/null
  if [ -n "${gpsd_pid:-}" ]; then
    # gpsd leaves SysV shared-memory segments behind: remove those its PID created.
    ipcs -m -p 2>/dev/null | awk -v p="$gpsd_pid" '$3 == p {print $1}' | while read -r id; do ipcrm -m "$id"; done
  fi
}
trap cleanup EXIT
skip() { echo "SKIP: $*"; exit 77; }
fail() { echo "FAIL: $*"; [ -f run.log ] && sed 's/^/  ahrs: /' run.log; exit 1; }
command -v socat >/dev/null || skip "socat is not installed (Debian package socat)"

# The estimate CSV stays relative to magnetic north and says which declination the streams used.
check_csv_north() {
  grep -q "^# north: magnetic " est.csv || fail "est.csv: no '# north: magnetic' line"
  if [ -n "$decl" ]; then
    grep -q "^# declination_deg: $decl (east positive" est.csv || fail "est.csv: declination_deg is not $decl"
  else
    grep -q "^# declination_deg: none " est.csv || fail "est.csv: declination_deg is not 'none'"
  fi
}

start_ptys() {  # socat pty pair A <-> B in $work
  rm -f A B
  socat pty,rawer,b115200,link="$work/A" pty,rawer,b115200,link="$work/B" 2>socat.log &
  socat_pid=$!
  pids+=("$socat_pid")
  for _ in $(seq 100); do [ -e A ] && [ -e B ] && return 0; sleep 0.05; done
  fail "socat did not create the ptys: $(cat socat.log)"
}

# npm_setup PACKAGE_JSON MODULE: the pinned npm packages of PACKAGE_JSON in the work folder (once;
# again when the file changed). Skips (77) when node/npm are missing or the install fails (offline).
npm_setup() {
  command -v node >/dev/null || skip "node is not installed"
  command -v npm >/dev/null || skip "npm is not installed"
  if [ ! -f "node_modules/$2/package.json" ] || ! cmp -s "$1" package.json; then
    cp "$1" package.json
    timeout 600 npm install --no-audit --no-fund --loglevel=error >npm.log 2>&1 ||
      { sed 's/^/  npm: /' npm.log | tail -20; skip "npm install of $1 failed (no registry?)"; }
  fi
}

free_tcp_port() { python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'; }
free_udp_port() { python3 -c 'import socket; s=socket.socket(socket.AF_INET, socket.SOCK_DGRAM); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'; }

case "$mode" in
mavlink)
  npm_setup "$here/package.json" node-mavlink
  start_ptys
  cp "$here/decode_mavlink.mjs" .   # ESM resolves node_modules next to the script
  node decode_mavlink.mjs "$work/B" 2500 >decoded.jsonl 2>node.log &
  node_pid=$!
  pids+=("$node_pid")
  sleep 0.5
  "$ahrs" run --device sim-spi:synthetic --protocol mavlink --serial "$work/A" --realtime --duration 6 \
    --attitude raw --sysid 7 --compid 201 --estimates est.csv "${decl_args[@]}" 2>run.log || fail "ahrs run exited $?"
  wait "$node_pid" || fail "the decoder failed: $(cat node.log)"
  grep -q "0 bytes dropped" run.log || fail "bytes were dropped on the pty"
  check_csv_north
  python3 "$here/check_interop.py" mavlink decoded.jsonl est.csv --sysid 7 --compid 201 --min 250 "${check_decl[@]}" \
    || fail "mismatch"
  ;;
gpsd)
  command -v gpsd >/dev/null || skip "gpsd is not installed (Debian packages gpsd gpsd-clients)"
  command -v gpspipe >/dev/null || skip "gpspipe is not installed (Debian package gpsd-clients)"
  start_ptys
  port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
  gpsd -N -n -b -s 115200 -f 8N1 -S "$port" -P "$work/gpsd.pid" "$work/B" 2>gpsd.log &
  gpsd_pid=$!
  pids+=("$gpsd_pid")
  for _ in $(seq 100); do (echo >/dev/tcp/127.0.0.1/"$port") 2>/dev/null && break; sleep 0.05; done
  # -w: gpsd's JSON reports; -r: the raw sentences it relays, each before the report it made of it
  timeout 12 gpspipe -w -r -n 320 127.0.0.1:"$port" >gpsd.out 2>gpspipe.log &
  pipe_pid=$!
  pids+=("$pipe_pid")
  sleep 0.5
  "$ahrs" run --device sim-spi:synthetic --protocol nmea --serial "$work/A" --realtime --duration 8 \
    --output-rate 10 --estimates est.csv "${decl_args[@]}" 2>run.log || fail "ahrs run exited $?"
  wait "$pipe_pid"
  check_csv_north
  kind=$(sed -n 's/^# estimator: //p' est.csv)
  comp=()
  [ "$kind" = "ekf+comp" ] && comp=(--compensated)
  python3 "$here/check_interop.py" gpsd gpsd.out est.csv --min 40 "${comp[@]}" "${check_decl[@]}" || fail "mismatch"
  ;;
gcs)
  npm_setup "$here/package.json" node-mavlink
  cp "$here/gcs_mavlink.mjs" .
  port=$(free_udp_port)
  timeout 30 node gcs_mavlink.mjs "$port" 7 201 20000 >gcs.json 2>node.log &
  node_pid=$!
  pids+=("$node_pid")
  sleep 0.5
  timeout 40 "$ahrs" run --device sim-spi:synthetic --synthetic-duration 30 --realtime --duration 25 \
    --output "mavlink@udp:127.0.0.1:$port" --sysid 7 --compid 201 2>run.log &
  ahrs_pid=$!
  pids+=("$ahrs_pid")
  wait "$node_pid"
  rc=$?
  kill -INT "$ahrs_pid" 2>/dev/null
  wait "$ahrs_pid" 2>/dev/null
  cat gcs.json
  [ "$rc" = 0 ] || fail "the ground station failed: $(cat gcs.json node.log)"
  grep -q "^  replies        output 1 (mavlink@udp:127.0.0.1:$port): [1-9][0-9]* bytes read, [1-9][0-9]* frames (0 bad CRC" run.log ||
    fail "no replies line in the summary"
  python3 - gcs.json <<'PY' || fail "mismatch"
import json, sys
g = json.load(open(sys.argv[1]))
names = ["DECLINATION", "DECL_ENABLE", "OUT_RATE_HZ", "SAMPLE_RATE_HZ", "HEARTBEAT_HZ", "HIGHRES_IMU", "CAL_ENABLE",
         "BIAS_LEARN", "EST_KIND", "EKF_SIGMA_G", "EKF_C_MAG", "ROB_TAU_ACC", "ROB_TAU_MAG", "ROB_LEAD_S"]
errors = []
def check(cond, what):
    if not cond: errors.append(what)
check(g["count"] == len(names) and g["names"] == names, "PARAM_VALUE list: %s" % g["names"])
check(g["values"]["SAMPLE_RATE_HZ"] == 200 and g["values"]["OUT_RATE_HZ"] == 50, "values %s" % g["values"])
check(g["read"] == 1, "PARAM_REQUEST_READ HEARTBEAT_HZ = %s, expected 1" % g["read"])
check(g["accepted"] == 4, "PARAM_SET HEARTBEAT_HZ 4 answered %s" % g["accepted"])
check(g["refused"] == 4, "PARAM_SET HEARTBEAT_HZ 50 (out of (0, 10]) answered %s, expected the unchanged 4" % g["refused"])
r = g["results"]
check(g["acks"]["request_message"] == r["accepted"], "REQUEST_MESSAGE(ATTITUDE): %s" % g["acks"])
check(g["acks"]["request_unknown"] == r["denied"], "REQUEST_MESSAGE(9999): %s" % g["acks"])
check(g["acks"]["unsupported"] == r["unsupported"], "COMPONENT_ARM_DISARM: %s" % g["acks"])
check(not g["otherAnswered"], "a command for component 1 was answered")
check(g["seen"]["heartbeats"] >= 1 and g["seen"]["attitude"] > 10, "stream %s" % g["seen"])
if errors:
    print("\n".join(errors))
    sys.exit(1)
print("gcs: %d params listed, read/set/refused and 3 ACKs as expected" % g["count"])
PY
  ;;
signalk)
  npm_setup "$here/signalk/package.json" signalk-server
  cp "$here/signalk/bind_loopback.cjs" .
  http=$(free_tcp_port) skp=$(free_udp_port) nmp=$(free_udp_port)
  rm -rf skconf && mkdir -p skconf
  cat >skconf/settings.json <<JSON
{
  "port": $http,
  "mdns": false,
  "interfaces": { "nmea-tcp": false, "tcp": false, "appstore": false, "plugins": false },
  "pipedProviders": [
    { "id": "ahrsdelta", "enabled": true,
      "pipeElements": [ { "type": "providers/simple",
        "options": { "type": "SignalK", "subOptions": { "type": "udp", "port": $skp } } } ] },
    { "id": "ahrsnmea", "enabled": true,
      "pipeElements": [ { "type": "providers/simple",
        "options": { "type": "NMEA0183", "subOptions": { "type": "udp", "port": $nmp } } } ] }
  ]
}
JSON
  PORT=$http timeout 120 node -r ./bind_loopback.cjs node_modules/signalk-server/bin/signalk-server -c "$work/skconf" \
    >sk.log 2>&1 &
  sk_pid=$!
  pids+=("$sk_pid")
  api="http://127.0.0.1:$http/signalk/v1/api/vessels/self/navigation"
  up=0
  for _ in $(seq 600); do
    python3 -c "import urllib.request; urllib.request.urlopen('http://127.0.0.1:$http/signalk', timeout=1)" 2>/dev/null && { up=1; break; }
    kill -0 "$sk_pid" 2>/dev/null || break
    sleep 0.1
  done
  [ "$up" = 1 ] || fail "signalk-server did not answer on 127.0.0.1:$http: $(tail -20 sk.log)"
  printf '[nmea]\nxdr = true\nrot = true\n' >marine.toml  # the marine sentences (off by default)
  "$ahrs" run --config marine.toml --device sim-spi:synthetic --realtime --duration 4 --declination 12.5 --output-rate 10 \
    --output "signalk@udp:127.0.0.1:$skp" --output "nmea@udp:127.0.0.1:$nmp" --output "signalk,nmea@file:$work/sent.txt" \
    2>run.log || fail "ahrs run exited $?"
  sleep 1
  python3 -c "import urllib.request, sys; sys.stdout.write(urllib.request.urlopen('$api', timeout=5).read().decode())" \
    >navigation.json || fail "GET $api failed: $(tail -20 sk.log)"
  python3 "$here/signalk/check_signalk.py" navigation.json sent.txt ahrsdelta ahrsnmea || fail "mismatch (navigation.json, sent.txt)"
  ;;
gpsd_tcp)
  command -v gpsd >/dev/null || skip "gpsd is not installed (Debian packages gpsd gpsd-clients)"
  command -v gpspipe >/dev/null || skip "gpspipe is not installed (Debian package gpsd-clients)"
  free_port() { python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'; }
  nport=$(free_port)
  # Our server first (gpsd connects to it); 12 s of real time, NMEA at 10 Hz to every client.
  "$ahrs" run --device sim-spi:synthetic --output "nmea/10@tcpin:127.0.0.1:$nport" --realtime --duration 12 \
    --estimates est.csv "${decl_args[@]}" 2>run.log &
  ahrs_pid=$!
  pids+=("$ahrs_pid")
  for _ in $(seq 100); do grep -q "output 1 (nmea@tcpin:127.0.0.1:$nport)" run.log 2>/dev/null && break; sleep 0.05; done
  grep -q "output 1 (nmea@tcpin:127.0.0.1:$nport) at 10 Hz" run.log || fail "no start line for the tcpin output"
  port=$(free_port)
  gpsd -N -n -S "$port" -P "$work/gpsd.pid" "tcp://127.0.0.1:$nport" 2>gpsd.log &
  gpsd_pid=$!
  pids+=("$gpsd_pid")
  for _ in $(seq 100); do (echo >/dev/tcp/127.0.0.1/"$port") 2>/dev/null && break; sleep 0.05; done
  timeout 10 gpspipe -w -r -n 320 127.0.0.1:"$port" >gpsd.out 2>gpspipe.log &
  pipe_pid=$!
  pids+=("$pipe_pid")
  wait "$pipe_pid"
  wait "$ahrs_pid" || fail "ahrs run exited $?"
  check_csv_north
  # the summary's line of the output: gpsd was a client, none was dropped as slow, nothing dropped
  line=$(grep -A1 "^  output 1 " run.log) || fail "no summary line for the output"
  echo "$line"
  echo "$line" | grep -qE "[1-9][0-9]* seen, 0 closed as slow" || fail "gpsd was not a client of the tcpin server"
  echo "$line" | grep -q " 0 bytes dropped" || fail "bytes were dropped on the way to gpsd"
  kind=$(sed -n 's/^# estimator: //p' est.csv)
  comp=()
  [ "$kind" = "ekf+comp" ] && comp=(--compensated)
  python3 "$here/check_interop.py" gpsd gpsd.out est.csv --min 40 "${comp[@]}" "${check_decl[@]}" || fail "mismatch"
  ;;
reopen)
  start_ptys
  cat B >first.txt 2>/dev/null &
  pids+=($!)
  "$ahrs" run --device sim-spi:synthetic --protocol text --serial "$work/A" --realtime --duration 6 \
    2>run.log &
  ahrs_pid=$!
  sleep 1.5
  kill "$socat_pid"; wait "$socat_pid" 2>/dev/null   # the device disappears
  sleep 1.0
  start_ptys                                         # and comes back under the same path
  cat B >second.txt 2>/dev/null &
  pids+=($!)
  wait "$ahrs_pid" || fail "ahrs run exited $? (must survive the disconnect)"
  sleep 0.3
  grep -E "write failures|reopens" run.log
  grep -qE " [1-9][0-9]* write failures" run.log || fail "no write failure counted"
  grep -qE " [1-9][0-9]* reopens" run.log || fail "the pty was not reopened"
  [ -s first.txt ] || fail "nothing arrived before the disconnect"
  [ -s second.txt ] || fail "nothing arrived after the reopen"
  n2=$(grep -c '^t=' second.txt)
  [ "$n2" -ge 50 ] || fail "only $n2 lines after the reopen"
  # the reader of the reopened device learns the north: the metadata line is sent again
  grep -q '^# ahrs text: north=magnetic (' second.txt || fail "no '# ahrs text: north=' line after the reopen"
  grep -q "ended by duration reached" run.log || fail "the run did not end normally"
  echo "OK: $(grep -c '^t=' first.txt) lines before, $n2 after the reopen"
  ;;
*) echo "usage: $0 mavlink|gpsd|gpsd_tcp|reopen AHRS WORKDIR [DECLINATION]"; exit 2 ;;
esac
exit 0
