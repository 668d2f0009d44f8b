#!/usr/bin/env bash
# Issue 36, one device call of a robot-mode evolution of go1-push (φ reads only the
# task's sensors) that grows over calls: `limen evolve --task go1-push --observe robot
# --mutator offline` into RUN (default results/runs/go1-push-robot), resumed when RUN
# already holds a run, stopped by SIGINT SECONDS-60 s after it starts (finished candidates
# are kept; those in training go on next call from their last chunk, pending/<id>.train/),
# then RUN packed into OUTDIR/run-go1-push-robot.tgz and the trainings in flight into
# OUTDIR/ckpt-<id>.tgz (a call brings back at most 8 files).
# From .mjdev/ on the device (bench/make_device_bundle.sh copies results/runs/, so a
# partial run copied back into results/runs/go1-push-robot/ here travels with the bundle;
# RUNS=go1-push-robot copies only it, leaving room for its checkpoints; carry ".mjdev"):
#   cd .mjdev && . bench/device_setup.sh && bash bench/device_robot_evolve.sh $OUT 540
#
#   bash bench/device_robot_evolve.sh OUTDIR SECONDS [ITERATIONS] [limen evolve args...]
#
# WORKERS (environment, default 2) candidates train at once on GPU 0. Every candidate's
# best-seed policy is kept (--save-policies); the archive carries the best two.
# SECONDS is the time this script may take in all: the evolution gets SECONDS-60, the
# rest is for its stop (SIGINT, SIGKILL 30 s later) and the packing. The task's own budget
# (the one the robot default's 0.302 was measured at), two workers sharing GPU 0. Evolve
# args (budget flags, --seconds per candidate) only apply to a new run; a resumed run keeps
# its run.json (iterations, devices and workers may change).
set -uo pipefail
if [ $# -lt 2 ]; then
  echo "usage: $0 OUTDIR SECONDS [ITERATIONS] [limen evolve args...]" >&2
  exit 2
fi
out=$1; limit=$2; iters=${3:-10}
shift $(( $# < 3 ? $# : 3 ))
py=${PYTHON:-python3}
run=${LIMEN_RUN_DIR:-results/runs/go1-push-robot}
task=go1-push
mkdir -p "$out" || exit 2
export PYTHONPATH=${PYTHONPATH:-$PWD} PYTHONUNBUFFERED=1
log=$out/evolve-$task-robot.log

resume=()
if [ -f "$run/run.json" ]; then
  resume=(--resume)
  echo "resuming $(cat "$run/candidates.jsonl" 2>/dev/null | wc -l) finished candidates from $run" | tee -a "$log"
fi
before=$(cat "$run/candidates.jsonl" 2>/dev/null | wc -l)
command -v nvidia-smi >/dev/null && nvidia-smi -L | tee -a "$log"
gpu=$(nvidia-smi --query-gpu=name --format=csv,noheader 2>/dev/null | head -1)
echo "${gpu:-no GPU}" > "$out/device.txt"

start=$(date +%s)
evolve_s=$(( limit > 120 ? limit - 60 : limit / 2 ))
echo "evolve for at most $evolve_s s" | tee -a "$log"
timeout -s INT -k 30 "$evolve_s" "$py" -m limen.cli evolve --task "$task" --observe robot \
  --mutator offline --iterations "$iters" --devices 0 --workers-per-device "${WORKERS:-2}" \
  --save-policies --out "$run" ${resume[@]+"${resume[@]}"} "$@" 2>&1 | grep --line-buffered -v Warning | tee -a "$log"
rc=${PIPESTATUS[0]}
echo "evolve exit $rc, wall $(( $(date +%s) - start )) s" | tee -a "$log"
[ -f "$run/run.json" ] || { echo "error: no run was created" >&2; exit 1; }
COLUMNS=200 "$py" -m limen.cli show "$run" > "$out/show-$task-robot.txt" 2>&1
echo "- $(date -u +%FT%TZ) ${gpu:-no GPU}: $(( $(date +%s) - start )) s, evolve exit $rc," \
  "candidates $before -> $(cat "$run/candidates.jsonl" 2>/dev/null | wc -l)" >> "$run/calls.md"

# The run without its checkpoints, the best two candidates' policies (about 1 MB each; a
# call brings back 16 MiB a file: their native transfer runs after the call, on any CPU,
# limen transfer), and the trainings stopped mid-way (pending/<id>.train/, about 14 MB
# each on go1-push) as ckpt-<id>.tgz, furthest first, under CKPT_MB in all (the next call
# carries them back: 64 MiB for the whole tree). Unpack each here with
#   tar xzf FILE -C results/runs
"$py" bench/pack_run.py "$run" "$out" --ckpt-mb "${CKPT_MB:-30}" 2>&1 | tee -a "$log"
[ -f "$out/run-$(basename "$run").tgz" ] && [ "$(basename "$run")" != "$task-robot" ] &&
  mv "$out/run-$(basename "$run").tgz" "$out/run-$task-robot.tgz"
tail -25 "$out/show-$task-robot.txt"
case $rc in 0|124|130) exit 0 ;; *) exit "$rc" ;; esac  # a time limit is a normal end
