#!/usr/bin/env bash
# End-to-end tests of defects in the outputs of the `ahrs` binary (issue 20, item 5).
#   output_test.sh tune  AHRS WORKDIR BROAD_DIR DEFAULT_PARAMS  `ahrs tune FILE` from parameters that select
#                        "robust" (no compensator) fits the EKF's compensator, says so, writes ekf+comp;
#                        --estimator robust is refused (exit 2)
set -uo pipefail
mode=$1 ahrs=$2 work=$3
mkdir -p "$work" && cd "$work" || exit 1
fail() { echo "FAIL: $*"; exit 1; }
section() { sed -n "/^\[$1\]/,/^\$/p" "$2"; }

case "$mode" in
tune)
  broad=${4:?BROAD_DIR} defaults=${5:?default_params.toml}
  f=$(ls "$broad"/02_*.csv.gz 2>/dev/null | head -n 1)
  [ -n "$f" ] || { echo "SKIP: BROAD 02 not in $broad"; exit 77; }
  grep -q '^estimator = "robust"' "$defaults" || fail "$defaults does not select robust: the test needs another start"
  rm -f p.toml p_ekf.toml
  "$ahrs" tune "$f" --max-samples 20000 -q --out p.toml 2>tune.log || { cat tune.log; fail "ahrs tune exit $?"; }
  grep -q 'select estimator "robust", which has no compensator: the compensator is fitted on the EKF' tune.log \
    || { cat tune.log; fail "no note that the compensator is fitted on the EKF"; }
  grep -q '^# note: .*which has no compensator' p.toml || fail "the params file's comment does not say it"
  grep -q '^estimator = "ekf+comp"' p.toml || fail "the params file does not select ekf+comp"
  # the same fit as from parameters that select the EKF itself, and not the built-in gains
  sed 's/^estimator = "robust"/estimator = "ekf"/' "$defaults" >ekf.toml
  "$ahrs" tune "$f" --max-samples 20000 -q --params ekf.toml --out p_ekf.toml 2>tune2.log \
    || { cat tune2.log; fail "ahrs tune --params ekf.toml exit $?"; }
  [ -n "$(section compensator p.toml)" ] || fail "no [compensator] in p.toml"
  [ "$(section compensator p.toml)" = "$(section compensator p_ekf.toml)" ] \
    || { diff <(section compensator p.toml) <(section compensator p_ekf.toml); fail "the fit differs from the EKF's"; }
  [ "$(section compensator p.toml)" != "$(section compensator "$defaults")" ] || fail "the built-in gains were written"
  "$ahrs" tune "$f" --max-samples 20000 --estimator robust --out r.toml >/dev/null 2>err.log
  rc=$?
  [ "$rc" = 2 ] && grep -q -- "--estimator robust: the robust estimator has no compensator to fit" err.log \
    || { cat err.log; fail "--estimator robust: exit $rc, expected 2 with the reason"; }
  [ ! -e r.toml ] || fail "--estimator robust wrote a file"
  echo "OK: fitted on the EKF, said so, ekf+comp written; --estimator robust refused"
  ;;
*) echo "usage: $0 tune AHRS WORKDIR ..."; exit 2 ;;
esac
exit 0
