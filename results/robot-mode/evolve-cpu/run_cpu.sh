#!/usr/bin/env bash
# Offline evolutions of reacher-reach in sim and robot mode on the CPU (issue 36: an
# interface evolved on the robot's sensors against one evolved on the simulator's state),
# 24 mutations at the task's budget, seeds 0 and 1, then the best candidate's best-seed
# policy rolled out 100 episodes in native MuJoCo. From the repository root. The four
# runs took 9-17 min each, two at a time on the 2-core CPU.
set -euo pipefail
cd results/robot-mode/evolve-cpu
L=../../../.venv/bin/python
for seed in 0 1; do
  for mode in sim robot; do
    out=reacher-$mode$([ $seed = 0 ] || echo -seed$seed)
    { time $L -m limen.cli evolve --task reacher-reach --observe $mode --mutator offline \
        --iterations 24 --seed $seed --save-policies --out "$out"; } > "$out.log" 2>&1 &
  done
  wait
done
for out in reacher-sim reacher-robot reacher-sim-seed1 reacher-robot-seed1; do
  best=$($L -c "import json; r=[json.loads(l) for l in open('$out/candidates.jsonl')]; \
print(max((x for x in r if x.get('ok')), key=lambda x: x['fitness'])['id'])")
  $L -m limen.cli transfer "$out/policies/$best" --episodes 100 --json \
    > "transfer-$out-$best.json"
done
