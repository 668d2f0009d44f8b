#!/usr/bin/env bash
# Issue 40's GPU rows in one device call: the 30-iteration gridworld-medium offline run as
# today (K = 8 workers on the GPU) and batched (--batch G), each from an empty compile
# cache, with bench/bench_genomes.py. Carry ".whl" (xminigrid and the packages the device
# lacks: see results/genomes/README.md); there, from the repository root:
#   bash bench/device_genomes.sh $OUT 8,16
# and, for each run's second run on a compile cache the first filled (another seed):
#   bash bench/device_genomes.sh $OUT 16 --warm
set -uo pipefail
out=${1:-out}; batches=${2:-8,16}; warm=${3:-}
mkdir -p "$out"
. bench/device_setup.sh > "$out/setup.log" 2>&1 || { cat "$out/setup.log"; exit 1; }
nvidia-smi --query-gpu=name --format=csv,noheader | tee "$out/device.txt"
timeout 540 python3 bench/bench_genomes.py runs --task gridworld-medium --iterations 30 \
  --batch "$batches" --today "--devices 0 --workers-per-device 8 --seconds 300" \
  --batched "--devices 0 --seconds 300" --root /tmp/genome-runs $warm 2>&1 | tee "$out/runs.txt"
for r in /tmp/genome-runs/*/; do
  n=$(basename "$r"); cp "$r/candidates.jsonl" "$out/candidates-$n.jsonl" 2>/dev/null
done
tar czf "$out/runs.tgz" -C /tmp genome-runs 2>/dev/null
ls -la "$out"
