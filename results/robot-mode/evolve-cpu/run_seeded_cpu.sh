#!/usr/bin/env bash
# reacher-reach in robot mode seeded from the sim-mode run of the same seed (limen evolve
# --seed-from, limen/mutators/port.py): its best two candidates carried onto the sensors
# as iterations 1-2, then 22 offline mutations, as many candidates as the unseeded
# robot-mode runs of run_cpu.sh; then the best candidate's best-seed policy rolled out
# 100 episodes in native MuJoCo. From the repository root, two runs at a time on the CPU.
set -euo pipefail
cd results/robot-mode/evolve-cpu
L=../../../.venv/bin/python
for seed in 0 1; do
  sfx=$([ $seed = 0 ] || echo -seed$seed)
  { time $L -m limen.cli evolve --task reacher-reach --observe robot --mutator offline \
      --seed-from reacher-sim$sfx --seed-n 2 --iterations 24 --seed $seed --save-policies \
      --out reacher-robot-seeded$sfx; } > reacher-robot-seeded$sfx.log 2>&1 &
done
wait
for out in reacher-robot-seeded reacher-robot-seeded-seed1; do
  best=$($L -c "import json; r=[json.loads(l) for l in open('$out/candidates.jsonl')]; \
print(max((x for x in r if x.get('ok')), key=lambda x: x['fitness'])['id'])")
  { time $L -m limen.cli transfer "$out/policies/$best" --episodes 100 --json \
      > "transfer-$out-$best.json"; } 2> "transfer-$out-$best.time"
done
