#!/usr/bin/env bash
# End-to-end tests of defects in the outputs of the `ahrs` binary (issue 20, item 5).
#   output_test.sh tune  AHRS WORKDIR BROAD_DIR DEFAULT_PARAMS  `ahrs tune FILE` from parameters that select
#                        "robust" (no compensator) fits the EKF's compensator, says so, writes ekf+comp;
#                        --estimator robust is refused (exit 2)
#   output_test.sh pipe  AHRS WORKDIR  a virtual-clock run to a pipe whose reader starts late gets every
#                        message (stdout and a FIFO); a real-time run to a full pipe says it drops as it does
#   output_test.sh full  AHRS WORKDIR  --serial /dev/full: the failure said once, 0 bytes written, the error
#                        in the summary
#   output_test.sh fifo  AHRS WORKDIR  --serial FIFO without a reader: waited for with a message, SIGTERM
#                        ends the wait (exit 0); a reader that comes late gets the run's lines
#   output_test.sh gz    AHRS WORKDIR  --record / --estimates NAME.gz are gzip, the same text as without .gz,
#                        replayed by `ahrs replay` and --device sim-spi:; a recording that cannot grow
#                        decodes to whole lines, the rows counted written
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
pipe)
  # the summary's telemetry counts, from run.log
  messages() { sed -n 's/^  telemetry .* output slots ([^)]*), \([0-9]*\) messages.*/\1/p' run.log; }
  dropped() { sed -n 's/^  telemetry .* bytes written, \([0-9]*\) bytes dropped.*/\1/p' run.log; }
  rm -f run.log
  n=$( (sleep 1; cat) < <("$ahrs" run --duration 60 --serial - 2>run.log) | wc -l)
  grep -q "ended by duration reached" run.log || { cat run.log; fail "stdout: the run did not end by its duration"; }
  [ "$(dropped)" = 0 ] || { cat run.log; fail "stdout: $(dropped) bytes dropped on a virtual clock"; }
  [ -n "$(messages)" ] && [ "$n" = "$(messages)" ] || { cat run.log; fail "stdout: $n lines read, the summary says $(messages) messages"; }
  echo "ok: stdout to a pipe read late: $n lines = $(messages) messages, 0 dropped"
  rm -f fifo run.log && mkfifo fifo || fail "mkfifo"
  ( (sleep 1; cat fifo) | wc -l >fifo.count ) &
  reader=$!
  "$ahrs" run --duration 60 --serial fifo 2>run.log || { cat run.log; fail "FIFO: exit $?"; }
  wait "$reader"
  n=$(cat fifo.count)
  [ "$(dropped)" = 0 ] && [ "$n" = "$(messages)" ] || { cat run.log; fail "FIFO: $n lines read, $(messages) messages, $(dropped) bytes dropped"; }
  echo "ok: a FIFO read late: $n lines = $(messages) messages, 0 dropped"
  # real time, a reader that never reads: the drops are said while the run goes on, not only in the summary
  rm -f run.log
  "$ahrs" run --duration 3 --realtime --protocol mavlink,nmea,text --output-rate 200 --serial - 2>run.log | sleep 5
  [ "$(dropped)" -gt 0 ] 2>/dev/null || { cat run.log; fail "real time: no bytes dropped into a pipe never read"; }
  first=$(grep -n "^ahrs run: telemetry: the output is full (a real-time output is never waited for)" run.log | head -n 1 | cut -d: -f1)
  summary=$(grep -n "^ahrs run summary" run.log | cut -d: -f1)
  [ -n "$first" ] && [ "$first" -lt "$summary" ] || { cat run.log; fail "real time: the drops were not said as they began"; }
  [ "$(grep -c '^ahrs run: telemetry:' run.log)" -le 2 ] || { cat run.log; fail "real time: drop lines not rate-limited"; }
  echo "ok: real time: $(dropped) bytes dropped, said at once: $(sed -n "${first}p" run.log)"
  ;;
full)
  rm -f run.log
  "$ahrs" run --duration 5 --serial /dev/full 2>run.log
  rc=$?
  [ "$rc" = 0 ] || { cat run.log; fail "exit $rc"; }
  [ "$(grep -c "^ahrs run: telemetry: file write /dev/full: $(printf 'No space left on device')" run.log)" = 1 ] \
    || { cat run.log; fail "the ENOSPC failure is not said exactly once"; }
  grep -q "^  telemetry .* 0 bytes written, [1-9][0-9]* bytes dropped, .* [1-9][0-9]* write failures" run.log \
    || { cat run.log; fail "the summary does not say 0 bytes written, bytes dropped and the failures"; }
  grep -q "^                 first output error: file write /dev/full: No space left on device" run.log \
    || { cat run.log; fail "the summary lacks the error"; }
  echo "ok: $(grep '^  telemetry' run.log)"
  ;;
fifo)
  rm -f fifo run.log && mkfifo fifo || fail "mkfifo"
  "$ahrs" run --duration 5 --serial fifo 2>run.log &
  pid=$!
  for _ in $(seq 100); do grep -q "waiting for a reader" run.log && break; sleep 0.1; done
  grep -q "^ahrs run: --serial fifo: waiting for a reader on the FIFO (SIGINT or SIGTERM stops)" run.log \
    || { kill -KILL "$pid"; cat run.log; fail "no message that the run waits for a reader"; }
  kill -TERM "$pid"
  for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
  if kill -0 "$pid" 2>/dev/null; then kill -KILL "$pid"; wait "$pid"; fail "SIGTERM did not end the wait for a reader (5 s)"; fi
  wait "$pid"
  rc=$?
  [ "$rc" = 0 ] || { cat run.log; fail "exit $rc after SIGTERM in the wait, expected 0"; }
  grep -q "stopped by a signal while waiting for a reader on the FIFO fifo" run.log || { cat run.log; fail "no stop message"; }
  echo "ok: waited for a reader, SIGTERM ended the wait: $(tail -n 1 run.log)"
  # a reader that comes while the run waits: the run goes on to its end
  rm -f run.log
  "$ahrs" run --duration 2 --serial fifo 2>run.log &
  pid=$!
  for _ in $(seq 100); do grep -q "waiting for a reader" run.log && break; sleep 0.1; done
  n=$(timeout 20 cat fifo | wc -l)
  wait "$pid" || { cat run.log; fail "the run with a late reader: exit $?"; }
  [ "$n" -gt 100 ] || { cat run.log; fail "the late reader got $n lines"; }
  echo "ok: a reader that comes late gets $n lines"
  ;;
gz)
  command -v gzip >/dev/null || { echo "SKIP: no gzip"; exit 77; }
  rm -f rec.csv* est.csv* a.csv b.csv
  "$ahrs" run --duration 5 --protocol none --record rec.csv.gz --estimates est.csv.gz 2>run.log || { cat run.log; fail "run .gz: exit $?"; }
  "$ahrs" run --duration 5 --protocol none --record rec.csv --estimates est.csv 2>run2.log || { cat run2.log; fail "run: exit $?"; }
  for f in rec est; do
    gzip -t "$f.csv.gz" || fail "$f.csv.gz is not gzip"
    cmp <(gzip -dc "$f.csv.gz") "$f.csv" || fail "$f.csv.gz does not hold the text of $f.csv"
  done
  [ "$(stat -c %s rec.csv.gz)" -lt "$(stat -c %s rec.csv)" ] || fail "rec.csv.gz is not smaller than rec.csv"
  "$ahrs" replay rec.csv.gz -q --out a.csv >/dev/null || fail "ahrs replay rec.csv.gz: exit $?"
  "$ahrs" replay rec.csv -q --out b.csv >/dev/null || fail "ahrs replay rec.csv: exit $?"
  cmp <(grep -v '^#' a.csv) <(grep -v '^#' b.csv) || fail "rec.csv.gz replays differently from rec.csv"
  "$ahrs" run --device sim-spi:rec.csv.gz --protocol none 2>run3.log || { cat run3.log; fail "--device sim-spi:rec.csv.gz: exit $?"; }
  grep -q "^  samples *1001 stepped" run3.log || { cat run3.log; fail "--device sim-spi:rec.csv.gz did not step its 1001 rows"; }
  echo "ok: gzip, the same text, replays ($(stat -c %s rec.csv.gz) of $(stat -c %s rec.csv) bytes)"
  # a recording that cannot grow past 16 KiB: said, whole lines up to the cut, rows written + dropped = samples
  rm -f rec.csv.gz run.log
  ( ulimit -f 16; exec "$ahrs" run --duration 20 --protocol none --record rec.csv.gz 2>run.log )
  grep -q "^ahrs run: --record rec.csv.gz: write failed: File too large (EFBIG) .*the .gz stream is cut at the failed write" run.log \
    || { cat run.log; fail "the cut .gz recording is not said"; }
  read -r w d < <(sed -n 's/^  recording *\([0-9]*\) sample rows, [0-9]* estimate rows written; \([0-9]*\) sample.*/\1 \2/p' run.log)
  [ -n "$w" ] && [ $((w + d)) = 4001 ] || { cat run.log; fail "rows written $w + dropped $d != 4001 samples"; }
  rows=$(gzip -dc rec.csv.gz 2>/dev/null | grep -vc '^#')
  [ "$rows" = $((w + 1)) ] || fail "the cut rec.csv.gz decodes to $rows lines, expected the header and $w rows"
  [ "$(gzip -dc rec.csv.gz 2>/dev/null | tail -c 1 | od -An -c | tr -d ' ')" = '\n' ] || fail "the cut rec.csv.gz ends mid-line"
  echo "ok: cut at 16 KiB: $w rows written and decodable, $d dropped"
  ;;
*) echo "usage: $0 tune|pipe|full|fifo|gz AHRS WORKDIR ..."; exit 2 ;;
esac
exit 0
