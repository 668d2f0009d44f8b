#!/usr/bin/env bash
# One device call of the gridworld results (issues 12 and 14), resumable across calls:
#  1. grows the gridworld-hard evolution (results/runs/gridworld-hard, 30 iterations, K workers
#     on GPU 0) for HARD_S seconds;
#  2. re-trains its best on 5 fresh seeds at 1x and 2x the full budget (`limen eval`);
#  3. runs or resumes the gridworld-medium ablation (results/runs/ablate-gridworld-medium, 10
#     iterations per configuration) for ABLATE_S seconds.
# Everything comes back in OUT: run-gridworld-hard.tgz, hard_retrain_{1x,2x}.json,
# ablate-gridworld-medium.tgz and the logs. Unpack them into results/runs/ for the next call.
#
#   bash bench/device_gridworld_runs.sh OUT [HARD_S] [ABLATE_S] [RETRAIN_S]
# ABLATE_S 0 skips the ablation; RETRAIN_S (150) limits each re-training.
set -uo pipefail
out=$1; hard_s=${2:-240}; ablate_s=${3:-240}; retrain_s=${4:-150}
mkdir -p "$out"
. bench/device_setup.sh > "$out/setup.log" 2>&1 || { cat "$out/setup.log"; exit 1; }
log() { grep --line-buffered -v -i warning | tee -a "$out/$1"; }

prev=results/runs/gridworld-hard
[ -f "$prev/run.json" ] || prev=-
bash bench/device_evolve_resume.sh "$out" gridworld-hard 30 "$hard_s" "$prev" --devices 0

best=/tmp/run-gridworld-hard/best_interface.py
if [ -f "$best" ]; then
  for f in 1 2; do
    longer=(); [ "$f" = 1 ] || longer=(--longer "$f")
    timeout "$retrain_s" python3 -m limen.cli eval --task gridworld-hard --interface "$best" --seeds 5 \
      --seed 1000 --cascade-threshold 0 "${longer[@]}" --json > "$out/hard_retrain_${f}x.json" \
      2> >(log "hard_retrain.log")
    echo "re-trained at ${f}x: exit $?" | tee -a "$out/hard_retrain.log"
  done
fi

[ "$ablate_s" -gt 0 ] || { ls -la "$out"; exit 0; }
abl=/tmp/ablate-gridworld-medium
rm -rf "$abl"
if [ -f results/runs/ablate-gridworld-medium/ablation-settings.json ]; then
  cp -r results/runs/ablate-gridworld-medium "$abl"
  args=(--resume)
else
  args=(--task gridworld-medium --iterations 10 --devices 0)
fi
start=$(date +%s)
timeout -s INT -k 30 "$ablate_s" python3 -m limen.cli ablate --out "$abl" "${args[@]}" 2>&1 |
  log ablate.log
echo "ablate exit ${PIPESTATUS[0]}, wall $(( $(date +%s) - start )) s" | tee -a "$out/ablate.log"
[ -d "$abl" ] && tar czf "$out/ablate-gridworld-medium.tgz" -C /tmp ablate-gridworld-medium
ls -la "$out"
