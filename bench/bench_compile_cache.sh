#!/usr/bin/env bash
# Does a second process reuse the first one's compiles? Two `limen eval` runs of the same
# interface (gridworld-easy's default, a tiny budget) share one fresh LIMEN_CACHE, as the
# workers of `limen evolve` and a resumed run do; prints each one's check / compile seconds
# and the second's share of the first's.
#   bash bench/bench_compile_cache.sh [PYTHON]
set -euo pipefail
cd "$(dirname "$0")/.."
py=${1:-python3}
cache=$(mktemp -d)
trap 'rm -rf "$cache"' EXIT
for i in 1 2; do
  LIMEN_CACHE=$cache "$py" -m limen.cli eval --task gridworld-easy --json \
    --interface bags/gridworld-easy-c0000/policy/interface.py --num-envs 32 --num-steps 8 \
    --full-steps 1024 --cascade-steps 512 --chunks 4 --seeds 2 --eval-episodes 8 2>/dev/null
done | "$py" -c "
import json, sys
t = [json.loads(line)['timings'] for line in sys.stdin]
for i, x in enumerate(t, 1):
    print(f'process {i}: check {x[\"check_s\"]:.1f} s, compile {x[\"compile_s\"]:.1f} s, total {x[\"total_s\"]:.1f} s')
print(f'second / first (check + compile): {(t[1][\"check_s\"] + t[1][\"compile_s\"]) / (t[0][\"check_s\"] + t[0][\"compile_s\"]):.2f}')
"
echo "cache entries written: $(find "$cache" -name '*-cache' | wc -l)"
