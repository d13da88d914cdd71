#!/usr/bin/env bash
# A recording replays to the estimates of the run that wrote it, and a recording streams.
#   roundtrip_test.sh roundtrip AHRS WORKDIR BUS   BUS = spi | i2c: `ahrs run --record --estimates`
#       (synthetic motion, identity mount, 10 s) == `ahrs replay REC --out` == `ahrs run --device
#       sim-BUS:REC --estimates`, every field of every row as written; the same recording without
#       its mag_hold metadata line replays differently (the policy is what the line says)
#   roundtrip_test.sh late-error AHRS WORKDIR      a malformed row after 5000 good ones: replay exits
#       2 with file:line:column, the estimates before it are whole rows; `ahrs run --device
#       sim-spi:` exits non-zero with the same location on stderr
set -u
mode=${1:?mode}
ahrs=${2:?AHRS}
work=${3:?WORKDIR}
rm -rf "$work" && mkdir -p "$work" && cd "$work" || exit 1
fail() { echo "FAIL: $*"; exit 1; }

# Data rows (non-comment lines after the header) of two CSV files, compared as text.
same_rows() {
  diff <(grep -v '^#' "$1") <(grep -v '^#' "$2") >/dev/null
}

case "$mode" in
roundtrip)
  bus=${4:?BUS}
  printf '[mount]\nmatrix = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\n' >identity_mount.toml
  "$ahrs" run --config identity_mount.toml --device "sim-$bus:synthetic" --duration 10 \
    --record rec.csv --estimates run.csv -q >/dev/null 2>run.log || fail "ahrs run exit $?: $(tail -3 run.log)"
  grep -q '^# mag_hold: true$' rec.csv || fail "no '# mag_hold: true' line in the recording"
  # rows whose status has kSampleMagStale (bit 1)
  stale=$(awk -F, '/^#/ { next } !c { for (i = 1; i <= NF; i++) if ($i == "status") c = i; next }
                   int($c / 2) % 2 == 1 { n++ } END { print n + 0 }' rec.csv)
  [ "$stale" -gt 100 ] || fail "only $stale rows flagged mag stale: the test would not see the policy"
  rows=$(grep -vc '^#' run.csv)
  [ "$rows" -gt 1900 ] || fail "only $rows estimate lines"
  "$ahrs" replay rec.csv --out replay.csv -q >/dev/null 2>replay.log || fail "replay exit $?: $(cat replay.log)"
  same_rows run.csv replay.csv || fail "ahrs replay of the recording differs from the run's estimates"
  "$ahrs" run --config identity_mount.toml --device "sim-$bus:rec.csv" --estimates rerun.csv -q \
    >/dev/null 2>rerun.log || fail "ahrs run --device sim-$bus:rec.csv exit $?: $(tail -3 rerun.log)"
  same_rows run.csv rerun.csv || fail "ahrs run --device sim-$bus:rec.csv differs from the run's estimates"
  grep -v '^# mag_hold:' rec.csv >rec_nohold.csv
  "$ahrs" replay rec_nohold.csv --out nohold.csv -q >/dev/null 2>&1 || fail "replay without mag_hold exit $?"
  same_rows run.csv nohold.csv && fail "without the mag_hold line the replay should skip stale values, but equals the run"
  echo "OK: sim-$bus: $rows estimate rows equal (run, replay, run from the recording); $stale stale rows"
  ;;
late-error)
  "$ahrs" run --device sim-spi:synthetic --duration 30 --record rec.csv -q >/dev/null 2>run.log || fail "ahrs run exit $?"
  header=$(grep -n '^t_s,' rec.csv | cut -d: -f1)
  bad=$((header + 5001))
  awk -v bad="$bad" -F, 'NR == bad { OFS = ","; $2 = "1.5x" } { print }' rec.csv >bad.csv
  "$ahrs" replay bad.csv --out est.csv -q >/dev/null 2>replay.log
  rc=$?
  [ "$rc" -eq 2 ] || fail "replay exit $rc, expected 2: $(cat replay.log)"
  grep -q "bad.csv:$bad:[0-9]*: gyr_x: expected a number, found '1.5x'" replay.log || fail "message: $(cat replay.log)"
  n=$(grep -vc '^#' est.csv)
  [ "$n" -eq 5001 ] || fail "$n estimate lines (header + 5000 rows expected)"
  awk -F, '!/^#/ { if (nf == 0) nf = NF; else if (NF != nf) exit 1 }' est.csv || fail "a torn estimate line"
  [ "$(tail -c1 est.csv | od -An -c | tr -d ' ')" = '\n' ] || fail "est.csv does not end with a newline"
  "$ahrs" run --device sim-spi:bad.csv -q >/dev/null 2>run2.log
  rc=$?
  [ "$rc" -ne 0 ] || fail "ahrs run --device sim-spi:bad.csv exit 0"
  grep -q "bad.csv:$bad:[0-9]*: gyr_x" run2.log || fail "ahrs run: no location of the bad row: $(tail -5 run2.log)"
  echo "OK: line $bad reported by replay (exit 2, 5000 whole estimate rows) and by run (exit $rc)"
  ;;
*) echo "usage: $0 roundtrip AHRS WORKDIR spi|i2c | late-error AHRS WORKDIR"; exit 2 ;;
esac
