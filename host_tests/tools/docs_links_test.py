#!/usr/bin/env python3
"""README.md and docs/*.md as a reader follows them (issue #25): every relative link resolves to a
file of the repository (or beside it: ../shared), every #anchor to a heading of its page, no page
of docs/ is unreachable from the README, and README.md stays short.
    docs_links_test.py SOURCE_DIR"""
import os
import re
import sys

root = sys.argv[1]
pages = [os.path.join(root, "README.md")] + sorted(
    os.path.join(root, "docs", f) for f in os.listdir(os.path.join(root, "docs")) if f.endswith(".md"))


def anchor(text):
    t = re.sub(r"[^\w\- ]", "", text.strip().lower())
    return t.replace(" ", "-")


def parse(path):
    """(anchors, links): GitHub's heading anchors (duplicates get -1, -2) and (line, target) links
    outside code blocks."""
    anchors, seen, links, fence = set(), {}, [], False
    for n, line in enumerate(open(path, encoding="utf-8"), 1):
        if line.startswith("```"):
            fence = not fence
            continue
        if fence:
            continue
        m = re.match(r"^#+ (.*)", line)
        if m:
            a = anchor(m.group(1))
            k = seen.get(a, -1) + 1
            seen[a] = k
            anchors.add(a if k == 0 else f"{a}-{k}")
        for t in re.findall(r"\[[^\]]*\]\(([^)\s]+)\)", re.sub(r"`[^`]*`", "", line)):
            links.append((n, t))
    return anchors, links


info = {os.path.realpath(p): parse(p) for p in pages}
bad, n, reached = [], 0, set()
for p in pages:
    for line, t in info[os.path.realpath(p)][1]:
        if re.match(r"^[a-z]+:", t):
            continue
        n += 1
        path, _, frag = t.partition("#")
        target = os.path.realpath(os.path.join(os.path.dirname(p), path)) if path else os.path.realpath(p)
        where = f"{os.path.relpath(p, root)}:{line}: {t}"
        if not os.path.exists(target):
            bad.append(f"{where}: no such file")
            continue
        reached.add(target)
        if frag:
            if target not in info:
                info[target] = parse(target) if target.endswith(".md") else (set(), [])
            if frag not in info[target][0]:
                bad.append(f"{where}: no heading with the anchor #{frag}")
for p in pages[1:]:
    if os.path.realpath(p) not in reached:
        bad.append(f"{os.path.relpath(p, root)}: no link leads to it")
lines = sum(1 for _ in open(pages[0], encoding="utf-8"))
if lines > 200:
    bad.append(f"README.md: {lines} lines (at most about 200: the rest belongs in docs/)")
for b in bad:
    print("  " + b)
print(f"ok: {n} relative links in {len(pages)} pages, {len(bad)} broken; README.md {lines} lines")
sys.exit(1 if bad or n < 10 else 0)
