#!/usr/bin/env bash
# Does a refactor keep the results? Runs the same `limen evolve` at REV (a git worktree,
# imported first through PYTHONPATH) and in this checkout, then compares the two run
# directories' candidates with bench/compare_runs.py (--by-code for parallel runs).
#
#   bash bench/compare_refactor.sh REV OUTDIR [limen evolve args...]
#   bash bench/compare_refactor.sh HEAD~3 /tmp/cmp --iterations 4            # ./run.sh's run
#   bash bench/compare_refactor.sh HEAD~3 /tmp/cmp-k2 --iterations 4 --workers 2
#   bash bench/compare_refactor.sh HEAD~3 /tmp/cmp-rr --task reacher-reach --observe robot \
#        --iterations 2                                     # a robot-mode MuJoCo run
# SIDES=before runs only REV's side (start it before the change, while you work);
# SIDES=after then runs this checkout's and compares. A side whose run is complete is
# not run again (--resume).
set -euo pipefail
rev=$1 out=$2
shift 2
here=$(cd "$(dirname "$0")/.." && pwd)
py=$here/.venv/bin/python
mkdir -p "$out"
out=$(cd "$out" && pwd)
if [ ! -d "$out/src" ]; then
  git -C "$here" worktree add --detach "$out/src" "$rev" >/dev/null
fi
by_code=""
case " $* " in *" --workers "*|*" --devices "*) by_code=--by-code ;; esac
args=(--task gridworld-easy --mutator offline "$@")
for side in ${SIDES:-before after}; do
  src=$out/src
  [ $side = after ] && src=$here
  start=$(date +%s)
  (cd "$src" && PYTHONPATH=$src "$py" -m limen.cli evolve "${args[@]}" --out "$out/$side" \
     --resume > "$out/$side.log" 2>&1)
  echo "$side ($(git -C "$src" rev-parse --short HEAD)): $(( $(date +%s) - start )) s"
done
[ "${SIDES:-after}" = before ] && exit 0
"$py" "$here/bench/compare_runs.py" "$out/before" "$out/after" $by_code
