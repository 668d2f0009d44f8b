#!/usr/bin/env bash
# Issue 36: one robot-mode evolution over several back-to-back device calls on the same
# machine. A machine stays warm 30 s after a call, and a process that started its own
# session (setsid) runs on between calls, so the evolution keeps its compiled graphs and
# its trainings in memory instead of starting again each call (on an H100 a fresh start
# cost three workers 145-166 s of compiling). Every call packs the run as it stands
# (bench/pack_run.py), so a chain that breaks (the next call found a fresh machine)
# loses only what happened since the last pack: carry those files back as before.
#
# First call, from .mjdev/ (bench/make_device_bundle.sh; carry ".mjdev"):
#   cd .mjdev && . bench/device_setup.sh && WORKERS=3 bash bench/device_robot_lease.sh start $OUT 560 22
# Next calls, at once after the last one returned (carry nothing; the copy `start` made
# in /tmp/limen-lease is the one that runs):
#   bash /tmp/limen-lease/tree/bench/device_robot_lease.sh wait $OUT 580
# Last call: SIGINT to the evolution SECONDS-50 s after the call starts (or when it has
# ended by itself), then the pack:
#   bash /tmp/limen-lease/tree/bench/device_robot_lease.sh stop $OUT 450
#
#   start OUTDIR SECONDS [ITERATIONS] [limen evolve args...]
#   wait|stop OUTDIR SECONDS
# Two leases on one card (LEASE below) bring back more than the 8 files a call may: end
# such a call with `bash <tree>/bench/out_fit.sh $OUT`, one tar in parts per folder.
# TASK (go1-push), RUN (results/runs/go1-push-robot, relative to .mjdev/), WORKERS (2),
# OBSERVE (robot), LEASE (/tmp/limen-lease: another folder runs a second evolution on the
# same card, its calls then name it too) and DEADLINE (1700 s: the evolution's own limit,
# just under the 30 minutes a machine is held) come from the environment. `wait` and
# `stop` exit 3 on a machine where no evolution was started (a fresh one): then rebuild
# the bundle and `start` again. A session with one call left may start and stop in it:
#   ... start $OUT/start 5 12 [args...]; \
#     bash /tmp/limen-lease/tree/bench/device_robot_lease.sh stop $OUT 540
set -uo pipefail
here=${LEASE:-/tmp/limen-lease}  # the evolution's home on the device, outside the synced tree
if [ $# -lt 3 ]; then
  echo "usage: $0 start|wait|stop OUTDIR SECONDS [ITERATIONS] [limen evolve args...]" >&2
  exit 2
fi
verb=$1 out=$2 limit=$3
shift 3
t0=$(date +%s)
mkdir -p "$out" || exit 2
say() { echo "[$verb $(( $(date +%s) - t0 )) s] $*" | tee -a "$here/lease.log"; }
alive() { [ -f "$here/pid" ] && kill -0 "$(cat "$here/pid")" 2>/dev/null; }

pack() {  # the run as it stands, with the evolution's log so far
  # shellcheck disable=SC1091
  . "$here/env"
  cd "$here/tree" || return 1
  nvidia-smi --query-gpu=name --format=csv,noheader 2>/dev/null | head -1 > "$out/device.txt"
  COLUMNS=200 python3 -m limen.cli show "$RUN" > "$out/show-run.txt" 2>&1
  python3 bench/pack_run.py "$RUN" "$out" --ckpt-mb "${CKPT_MB:-30}" 2>&1 | tee -a "$here/lease.log"
  cp "$here/evolve.log" "$out/evolve.log"
  cp "$here/lease.log" "$out/lease.log"
  tail -20 "$out/show-run.txt"
}

wait_until() {  # until $1 s after the call began, or until the evolution has ended
  while alive && [ $(( $(date +%s) - t0 )) -lt "$1" ]; do sleep 5; done
}

case $verb in
  start)
    iters=${1:-20}
    [ $# -gt 0 ] && shift
    if alive; then say "an evolution runs here already: use wait or stop"; exit 2; fi
    rm -rf "$here" && mkdir -p "$here" || exit 2
    cp -r . "$here/tree" || exit 2  # the bundle (this folder), run included
    RUN=${RUN:-results/runs/go1-push-robot}
    # what device_setup.sh exported, for the later calls' shells
    { echo "export PYTHONPATH='$here/tree:/tmp/site' PYTHONUNBUFFERED=1"
      echo "export LIMEN_MENAGERIE='${LIMEN_MENAGERIE:-}' LIMEN_PLAYGROUND='${LIMEN_PLAYGROUND:-}'"
      echo "RUN='$RUN'"; } > "$here/env"
    . "$here/env"
    cd "$here/tree" && mkdir -p "$RUN" || exit 2
    resume=()
    [ -f "$RUN/run.json" ] && resume=(--resume)
    say "$(nvidia-smi -L 2>/dev/null | head -1); $(wc -l < "$RUN/candidates.jsonl" 2>/dev/null || echo 0) candidates in $RUN"
    echo "- $(date -u +%FT%TZ) $(nvidia-smi --query-gpu=name --format=csv,noheader 2>/dev/null | head -1): lease started, $(wc -l < "$RUN/candidates.jsonl" 2>/dev/null || echo 0) candidates" >> "$RUN/calls.md"
    # setsid: the evolution is its own session, so it outlives this call; its pid is
    # written from inside (setsid may fork), and `timeout` passes SIGINT on to limen.
    setsid bash -c 'echo $$ > "$0/pid"; exec timeout -s INT -k 30 "$1" "${@:2}"' "$here" \
      "${DEADLINE:-1700}" python3 -m limen.cli evolve --task "${TASK:-go1-push}" \
      --observe "${OBSERVE:-robot}" --mutator offline --iterations "$iters" --devices 0 \
      --workers-per-device "${WORKERS:-2}" --save-policies --out "$RUN" \
      ${resume[@]+"${resume[@]}"} "$@" > "$here/evolve.log" 2>&1 < /dev/null &
    sleep 2
    alive || { say "the evolution did not start:"; tail -20 "$here/evolve.log"; exit 1; }
    say "evolution started (pid $(cat "$here/pid"))"
    wait_until $(( limit - 40 ))
    ;;
  wait)
    alive || [ -f "$here/env" ] || { echo "no evolution was started on this machine (a fresh one)" >&2; exit 3; }
    wait_until $(( limit - 40 ))
    ;;
  stop)
    [ -f "$here/env" ] || { echo "no evolution was started on this machine (a fresh one)" >&2; exit 3; }
    wait_until $(( limit - 50 ))
    if alive; then
      say "SIGINT to the evolution"
      kill -INT "$(cat "$here/pid")"
      for _ in $(seq 40); do alive || break; sleep 1; done
      alive && { say "still running: SIGKILL"; kill -KILL "$(cat "$here/pid")"; }
    fi
    . "$here/env"
    echo "- $(date -u +%FT%TZ) $(nvidia-smi --query-gpu=name --format=csv,noheader 2>/dev/null | head -1): lease stopped, $(wc -l < "$here/tree/$RUN/candidates.jsonl") candidates" >> "$here/tree/$RUN/calls.md"
    ;;
  *) echo "unknown verb $verb (start, wait or stop)" >&2; exit 2 ;;
esac
alive && say "evolution running" || say "evolution ended: $(tail -1 "$here/evolve.log")"
pack
