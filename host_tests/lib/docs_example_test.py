#!/usr/bin/env python3
"""docs/library.md's Python example runs as written (BROAD path from AHRS_BROAD_DIR) and prints the
figures the page states after it ("total X deg, heading Y, inclination Z over N samples").
    docs_example_test.py DOCS/library.md"""
import io
import os
import re
import sys
from contextlib import redirect_stdout

text = open(sys.argv[1], encoding="utf-8").read()
block = re.search(r"```python\n(.*?)```", text, re.S).group(1)
broad = os.environ.get("AHRS_BROAD_DIR", "")
if not os.path.isdir(broad):
    print(f"SKIP: AHRS_BROAD_DIR={broad!r} is not a folder")
    sys.exit(0)
code = block.replace("../shared/data/broad", broad)
out = io.StringIO()
with redirect_stdout(out):
    exec(compile(code, "docs/library.md", "exec"), {})
printed = out.getvalue()
print(printed)
m = re.search(r"On the file above: total ([0-9.]+) deg, heading ([0-9.]+), inclination ([0-9.]+) over (\d+)", text)
d = re.search(r"'total_deg': ([0-9.]+), 'heading_deg': ([0-9.]+), 'inclination_deg': ([0-9.]+), 'n': (\d+)", printed)
if not m or not d:
    print("FAIL: the stated figures or the printed broad_rmse dict not found")
    sys.exit(1)
ok = all(abs(float(a) - float(b)) < 0.0005 for a, b in zip(m.groups()[:3], d.groups()[:3])) and m.group(4) == d.group(4)
by_hand = re.search(r"total RMSE ([0-9.]+) deg", printed)
ok = ok and by_hand is not None and abs(float(by_hand.group(1)) - float(d.group(1))) < 0.0005
print(("PASS" if ok else "FAIL") + f": docs state {m.groups()}, the example printed {d.groups()}, by hand {by_hand and by_hand.group(1)}")
sys.exit(0 if ok else 1)
