#!/usr/bin/env bash
# One device call (issue 55): the seeded go1 robot candidate c0001 evaluated by the code before
# the containment work
# (old/, in-process tracing) and after it (traced in its own process, graphs in the trainer),
# same seed, same reduced budget: whether a CPU-only tracer's export runs on cuda, the check
# and compile seconds, and the fitness either way. Build the bundle here first:
#   RUNS="go1-push-robot-seeded" PYTHON=.venv/bin/python bash bench/make_device_bundle.sh
#   git worktree add /tmp/old 6c5ddc7 && mkdir -p .mjdev/old && cp -r /tmp/old/limen /tmp/old/tasks .mjdev/old/
# then carry ".mjdev" and run, there: cd .mjdev && bash bench/device_containment.sh $OUT
set -uo pipefail
out=$1
. bench/device_setup.sh > "$out/setup.log" 2>&1 || { cat "$out/setup.log"; exit 1; }
nvidia-smi --query-gpu=name --format=csv,noheader | tee "$out/device.txt"
python3 -c "import jax; print(jax.__version__, jax.devices())" | tee -a "$out/device.txt"
iface=$PWD/results/runs/go1-push-robot-seeded/code/c0001.py
flags="eval --task go1-push --observe robot --interface $iface --json --seed 0 --full-steps 6000000 --cascade-steps 3000000 --cascade-threshold 0"
base=$PYTHONPATH
for v in new old; do
  # from the tree's own folder: `python3 -m` puts the working folder first on the path
  if [ $v = old ]; then export PYTHONPATH=/tmp/site:$PWD/old; cd old; else export PYTHONPATH=$base; fi
  ( time timeout 270 python3 -m limen.cli $flags ) > "$out/$v.json" 2> "$out/$v.log"
  [ $v = old ] && cd ..
  tail -c 600 "$out/$v.log"
  python3 - "$out/$v.json" <<'PY'
import json, sys
try:
    r = json.load(open(sys.argv[1]))
except Exception as e:
    print(sys.argv[1], "unreadable:", e); sys.exit(0)
print(sys.argv[1], r.get("ok"), r.get("fitness"), r.get("per_seed"), {k: round(v, 2) for k, v in (r.get("timings") or {}).items()}, r.get("error"))
PY
done
