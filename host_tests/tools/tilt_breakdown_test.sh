#!/usr/bin/env bash
# scripts/broad-tilt-breakdown on BROAD 02: its inclination column is BROAD's metric as `ahrs replay`
# computes it (same file, same parameters), its rate bands cover every moving sample, and the mean
# row is printed. Skipped (77) without the BROAD files or numpy.
# usage: tilt_breakdown_test.sh AHRS SCRIPT BROAD_DIR
set -euo pipefail
prog=$1 script=$2 broad=${3:-${AHRS_BROAD_DIR:-}}
f=$broad/02_undisturbed_slow_rotation_B.csv.gz
[ -n "$broad" ] && [ -f "$f" ] || { echo "no BROAD files: skipped"; exit 77; }
/usr/bin/python3 -c "import numpy" 2>/dev/null || { echo "no numpy: skipped"; exit 77; }
out=$(AHRS_PROG=$prog /usr/bin/python3 "$script" "$f")
echo "$out"
want=$("$prog" replay "$f" -q --json | /usr/bin/python3 -c 'import json,sys; print(json.load(sys.stdin)["metrics"]["broad_raw"]["inclination_deg"])')
echo "$out" | /usr/bin/python3 -c '
import re, sys
want = float(sys.argv[1])
lines = sys.stdin.read().splitlines()
row = [l for l in lines if l.startswith("02_undisturbed_slow_rotation_B")]
assert len(row) == 1, "no row for 02"
f = row[0].split()
incl = float(f[1])
assert abs(incl - want) < 0.002, f"inclination {incl} vs ahrs replay {want}"
shares = [float(s) for s in re.findall(r"\(\s*(\d+)%\)", row[0])]
assert len(shares) == 5 and abs(sum(shares) - 100) <= 3, f"rate bands cover {sum(shares)} % of the moving samples"
assert any(l.startswith("mean") for l in lines), "no mean row"
print(f"ok: inclination {incl} (replay {want}), bands {shares}")
' "$want"
