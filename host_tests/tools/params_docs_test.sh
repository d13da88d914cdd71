#!/usr/bin/env bash
# tools.params_docs: the parameter table of docs/estimators.md is `ahrs params --markdown` (the
# estimators' tables: core/include/ahrs/core/attitude_estimator.hpp, robust_estimator.hpp), between
# its two markers. On a difference: the diff, and how to regenerate the block.
# usage: params_docs_test.sh AHRS DOCS_PAGE WORKDIR
set -euo pipefail
ahrs=$1 page=$2 work=$3
mkdir -p "$work"
"$ahrs" params --markdown >"$work/want.md"
begin='<!-- begin: ahrs params --markdown -->'
end='<!-- end: ahrs params --markdown -->'
grep -qxF -- "$begin" "$page" || { echo "FAIL: $page has no line '$begin'"; exit 1; }
grep -qxF -- "$end" "$page" || { echo "FAIL: $page has no line '$end'"; exit 1; }
awk -v b="$begin" -v e="$end" '$0 == e { on = 0 } on { print } $0 == b { on = 1 }' "$page" >"$work/have.md"
if ! diff -u "$work/have.md" "$work/want.md"; then
  echo "FAIL: $page's parameter table is not the program's (- page, + ahrs params --markdown)."
  echo "Regenerate: scripts/params-table (writes the block between the markers)"
  exit 1
fi
echo "OK: $page has the $(grep -c '^| `' "$work/want.md") parameters of ahrs params --markdown"
