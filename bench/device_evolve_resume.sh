#!/usr/bin/env bash
# One device call of an evolution that grows over several calls (a call lasts at most
# 10 minutes, a session has 30). It resumes PREVIOUS (a run archive an earlier call
# returned, or a results folder such as results/runs/TASK), runs `limen evolve --resume`
# until ITERATIONS are done or SECONDS pass (then SIGINT: finished candidates are kept,
# the one in training trains again next call, from its proposal kept in pending/), and
# packs the run directory into ONE file,
# OUTDIR/run-TASK.tgz (the device returns at most 8 files of 16 MiB each).
#
#   bash bench/device_evolve_resume.sh OUTDIR TASK ITERATIONS SECONDS [PREVIOUS|-] [evolve args]
#
# Leave a minute of the call after SECONDS for the stop (SIGINT, then SIGKILL 60 s later)
# and the packing: e.g. 480 in a 600 s call.
# Evolve args (budget flags, --seconds per candidate, --seed) only apply to a new run; a
# resumed run keeps its run.json. MuJoCo tasks: run it from the folder that
# bench/make_device_bundle.sh builds (whl/ and assets.tar.xz are installed from there).
# PYTHON picks the interpreter (python3), LIMEN_RUN_DIR the scratch run directory.
set -uo pipefail
if [ $# -lt 4 ]; then
  echo "usage: $0 OUTDIR TASK ITERATIONS SECONDS [PREVIOUS|-] [limen evolve args...]" >&2
  exit 2
fi
out=$1; task=$2; iters=$3; limit=$4; prev=${5:--}
shift $(( $# < 5 ? $# : 5 ))
py=${PYTHON:-python3}
run=${LIMEN_RUN_DIR:-/tmp/run-$task}
max_bytes=$(( 16 * 1024 * 1024 ))
mkdir -p "$out" || exit 2

# The device has JAX but not MuJoCo: install carried wheels, unpack carried assets.
for w in whl .whl; do
  if ls "$w"/*.whl >/dev/null 2>&1; then
    "$py" -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade \
      --target /tmp/site "$w"/*.whl || exit 1
    export PYTHONPATH=/tmp/site:$PWD
  fi
done
if [ -f assets.tar.xz ]; then
  mkdir -p /tmp/mj && tar xJf assets.tar.xz -C /tmp/mj || exit 1
  export LIMEN_MENAGERIE=/tmp/mj/assets/menagerie LIMEN_PLAYGROUND=/tmp/mj/assets/playground
fi
export PYTHONPATH=${PYTHONPATH:-$PWD} PYTHONUNBUFFERED=1

rm -rf "$run"
if [ "$prev" != - ]; then
  if [ -d "$prev" ]; then
    [ -f "$prev/run.json" ] || { echo "error: $prev holds no run.json" >&2; exit 2; }
    mkdir -p "$(dirname "$run")" && cp -r "$prev" "$run" || exit 2
  elif [ -f "$prev" ]; then
    mkdir -p "$run" && tar xzf "$prev" -C "$run" --strip-components=1 || {
      echo "error: $prev is not a run archive from this script" >&2; exit 2; }
  else
    echo "error: PREVIOUS $prev is neither a run folder nor an archive" >&2; exit 2
  fi
  echo "resuming $(wc -l < "$run/candidates.jsonl") finished candidates from $prev"
fi
before=$(cat "$run/candidates.jsonl" 2>/dev/null | wc -l)

command -v nvidia-smi >/dev/null && nvidia-smi -L
start=$(date +%s)
timeout -s INT -k 60 "$limit" "$py" -m limen.cli evolve --task "$task" --iterations "$iters" \
  --out "$run" --resume "$@" 2>&1 | grep --line-buffered -v Warning | tee -a "$out/evolve-$task.log"
rc=${PIPESTATUS[0]}
echo "evolve exit $rc, wall $(( $(date +%s) - start )) s" | tee -a "$out/evolve-$task.log"
[ -f "$run/run.json" ] || { echo "error: no run was created" >&2; exit 1; }
COLUMNS=200 "$py" -m limen.cli show "$run" > "$out/show-$task.txt" 2>&1
gpu=$(nvidia-smi --query-gpu=name --format=csv,noheader 2>/dev/null | head -1)
echo "- $(date -u +%FT%TZ) ${gpu:-no GPU}: $(( $(date +%s) - start )) s, evolve exit $rc," \
  "candidates $before -> $(wc -l < "$run/candidates.jsonl")" >> "$run/calls.md"

# One archive for the whole run; policies go first if it would not come back.
archive=$out/run-$task.tgz
tar czf "$archive" -C "$(dirname "$run")" "$(basename "$run")"
if [ "$(stat -c %s "$archive")" -gt "$max_bytes" ] && [ -d "$run/policies" ]; then
  echo "warning: the archive is over 16 MiB; packed without policies/" >&2
  tar czf "$archive" --exclude=policies -C "$(dirname "$run")" "$(basename "$run")"
fi
size=$(stat -c %s "$archive")
[ "$size" -le "$max_bytes" ] || echo "warning: $archive is $size bytes, over the device's 16 MiB" >&2
echo "packed $(wc -l < "$run/candidates.jsonl") candidates into $archive ($size bytes)"
tail -25 "$out/show-$task.txt"
case $rc in 0|124|130) exit 0 ;; *) exit "$rc" ;; esac  # a time limit is a normal end
