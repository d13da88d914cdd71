#!/usr/bin/env bash
# The examples a reader copies from the README and docs/, checked against the program (issue #20: they had drifted).
#   readme_examples_test.sh AHRS README WORKDIR
# 1. The text protocol's sample line (the ``` block line starting "t=" after "A line of a slot"):
#    the same fields, in the same order, with the same number formats (decimals, hex) as the line
#    `ahrs run --duration 3` prints last.
# 2. Every `--option` of every `ahrs SUBCOMMAND ...` in the README (``` blocks and `inline code`)
#    is an option of that subcommand's --help; no "no `ahrs SUBCOMMAND` command" for one that exists.
# 3. The telemetry sizes: "MAVLink N B ..., NMEA N B (N B with --declination 12.5 ...), text N B,
#    all three N B (N B with a declination)" are `bytes written` / `output slots` (to the nearest byte) of
#    `ahrs run --duration 60 --protocol P --serial FILE`, and every "all three protocols ... up to about
#    N Hz" is what 115200 baud 8N1 (11,520 B/s) carries at that size.
set -uo pipefail
ahrs=$1 readme=$2 work=$3
mkdir -p "$work" && cd "$work" || exit 1
[ -x /usr/bin/python3 ] || { echo "SKIP: /usr/bin/python3 not found"; exit 77; }
fail() { echo "FAIL: $*"; exit 1; }
# The README and the docs/ pages it hands off to, read as one text.
cat "$readme" "$(dirname "$readme")"/docs/*.md >all_docs.md || fail "cannot read $readme and docs/"
readme=$work/all_docs.md

# 1. the text line (to a file: a pipe is not what this checks)
"$ahrs" run --duration 3 --serial text.out -q 2>err.txt || fail "ahrs run --duration 3: $(cat err.txt)"
/usr/bin/python3 - "$readme" text.out <<'PY' || fail "the README's text line"
import re, sys
readme = open(sys.argv[1], encoding="utf-8").read()
got = [l for l in open(sys.argv[2]).read().split("\n") if l.startswith("t=")][-1]
at = readme.index("A line of a slot")
want = re.search(r"```\n\s*(t=[^\n]*)\n", readme[at:]).group(1).strip()
def shape(line):
    out = []
    for field in line.split(" "):
        key, _, value = field.partition("=")
        parts = []
        for v in value.split(","):
            if re.fullmatch(r"-?\d+\.(\d+)", v): parts.append("number with %d decimals" % len(v.split(".")[1]))
            elif re.fullmatch(r"0x[0-9a-f]+", v): parts.append("hex")
            elif re.fullmatch(r"-?\d+", v): parts.append("integer")
            else: parts.append("word")
        out.append(key + "=" + ",".join(parts))
    return out
w, g = shape(want), shape(got)
if w != g:
    print("README: " + want + "\nahrs:   " + got)
    for i in range(max(len(w), len(g))):
        a = w[i] if i < len(w) else "-"; b = g[i] if i < len(g) else "-"
        if a != b: print("  field %d: README %s, program %s" % (i + 1, a, b))
    sys.exit(1)
print("ok: the text line has the program's %d fields in its order and formats" % len(g))
PY

# 2. the options of the README's commands
for c in run replay tune eval bench calibrate; do "$ahrs" "$c" --help >"help_$c.txt" || fail "ahrs $c --help"; done
/usr/bin/python3 - "$readme" <<'PY' || fail "options in the README that the program does not have"
import re, sys
s = open(sys.argv[1], encoding="utf-8").read()
texts = []
for b in re.findall(r"```[^\n]*\n(.*?)```", s, re.S):
    texts += b.replace("\\\n", " ").split("\n")
texts += re.findall(r"`([^`\n]*)`", re.sub(r"```.*?```", "", s, flags=re.S))
bad, n = [], 0
have = {}
for c in ["run", "replay", "tune", "eval", "bench", "calibrate"]:
    have[c] = set(re.findall(r"^\s+(?:-\w,)?(--[a-z][a-z0-9-]*)", open("help_%s.txt" % c).read(), re.M))
for line in texts:
    for part in re.split(r" \| |;|&&|\$\(|\)", line):
        m = re.search(r"(?:^|\s|/)ahrs\s+(run|replay|tune|eval|bench|calibrate)\b(.*)", part)
        if not m: continue
        for o in re.findall(r"(?<![\w-])(--[a-z][a-z0-9-]*)", m.group(2)):
            n += 1
            if o not in have[m.group(1)]: bad.append("ahrs %s %s  (in: %s)" % (m.group(1), o, part.strip()[:100]))
# and no sentence says a command of the program does not exist ("no `ahrs calibrate` command")
for c in re.findall(r"\bno `(?:scripts/)?ahrs (\w+)` command", " ".join(s.split())):
    if c in have: bad.append("the README says there is no `ahrs %s` command; `ahrs --help` lists it" % c)
for b in bad: print("  not in --help: " + b)
print("ok: %d options named in the README's ahrs commands, %d not in their --help" % (n, len(bad)))
sys.exit(1 if bad or n < 20 else 0)
PY

# 3. bytes per output slot and what 115200 baud carries
size() {  # PROTOCOL [ARGS...]: bytes written / output slots, to the nearest byte
  local p=$1
  shift
  "$ahrs" run --duration 60 --protocol "$p" --serial slot.out "$@" 2>err.txt >/dev/null || fail "run --protocol $p: $(cat err.txt)"
  sed -n 's/^  telemetry *\([0-9]*\) output slots.* \([0-9]*\) bytes written.*/\1 \2/p' err.txt | awk '{ print int($2 / $1 + 0.5) }'
}
mav=$(size mavlink) nmea=$(size nmea) nmea_d=$(size nmea --declination 12.5) text=$(size text)
all=$(size mavlink,nmea,text) all_d=$(size mavlink,nmea,text --declination 12.5)
/usr/bin/python3 - "$readme" "$mav" "$nmea" "$nmea_d" "$text" "$all" "$all_d" <<'PY' || fail "the README's telemetry sizes"
import re, sys
s = " ".join(open(sys.argv[1], encoding="utf-8").read().split())
mav, nmea, nmea_d, text, all3, all3_d = (int(x) for x in sys.argv[2:])
ok = True
def need(pattern, what):
    global ok
    if not re.search(pattern, s):
        print("  README lacks %s (the program: MAVLink %d B, NMEA %d B (%d B with a declination), text %d B, "
              "all three %d B (%d B))" % (what, mav, nmea, nmea_d, text, all3, all3_d)); ok = False
need(r"MAVLink %d B" % mav, "'MAVLink %d B'" % mav)
need(r"NMEA %d B \(%d B with `--declination 12\.5`" % (nmea, nmea_d), "'NMEA %d B (%d B with --declination 12.5'" % (nmea, nmea_d))
need(r"text %d B" % text, "'text %d B'" % text)
need(r"all three %d B \(%d B with a declination\)" % (all3, all3_d), "'all three %d B (%d B with a declination)'" % (all3, all3_d))
hz, hz_d = 11520 // all3, 11520 // all3_d
said = re.findall(r"all three protocols[^.]*? up to about (\d+) Hz(?: \((?:[^()]*?; )?(\d+) Hz with a declination)?", s)
if len(said) < 2: print("  README: %d sentences 'all three protocols ... up to about N Hz', expected 2" % len(said)); ok = False
for n, n_d in said:
    if int(n) != hz or (n_d and int(n_d) != hz_d):
        print("  README says up to about %s Hz (%s with a declination); 115200 baud carries %d B x %d Hz (%d Hz)"
              % (n, n_d or "-", all3, hz, hz_d)); ok = False
print("ok: sizes MAVLink %d, NMEA %d/%d, text %d, all three %d/%d B; 115200 baud: %d Hz (%d Hz with a declination)"
      % (mav, nmea, nmea_d, text, all3, all3_d, hz, hz_d))
sys.exit(0 if ok else 1)
PY
echo "OK: the README's text line, option names and telemetry sizes match the program"
