#!/usr/bin/env bash
# Does a second process reuse the first one's compiles? Two `limen eval` runs of the same
# interface (gridworld-easy's default, a tiny budget) share one fresh LIMEN_CACHE, as the
# workers of `limen evolve` and a resumed run do; prints each one's check / compile seconds
# and the second's share of the first's. Twice: with JAX's own threshold (only graphs that
# took over a second to compile are cached) and with worker_env's (every graph), then the
# second process's check + compile under the one against the other.
#   bash bench/bench_compile_cache.sh [PYTHON]
set -euo pipefail
cd "$(dirname "$0")/.."
py=${1:-python3}
cache=$(mktemp -d)
trap 'rm -rf "$cache"' EXIT
for threshold in 1 0; do  # 1: JAX's default; 0: limen.core.task.worker_env's
  rm -rf "${cache:?}"/*
  for i in 1 2; do
    LIMEN_CACHE=$cache JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS=$threshold "$py" -m limen.cli \
      eval --task gridworld-easy --json \
      --interface bags/gridworld-easy-c0000/policy/interface.py --num-envs 32 --num-steps 8 \
      --full-steps 1024 --cascade-steps 512 --chunks 4 --seeds 2 --eval-episodes 8 2>/dev/null
  done
  echo "{\"entries\": $(find "$cache" -name '*-cache' | wc -l)}"
done | "$py" -c "
import json, sys
lines = [json.loads(line) for line in sys.stdin]
seconds = []
for name, (a, b, n) in (('over 1 s only (JAX default)', lines[:3]), ('every graph (worker_env)', lines[3:])):
    t = [a['timings'], b['timings']]
    print(f'{name}: {n[\"entries\"]} cache entries')
    for i, x in enumerate(t, 1):
        print(f'  process {i}: check {x[\"check_s\"]:.2f} s, compile {x[\"compile_s\"]:.2f} s, total {x[\"total_s\"]:.2f} s')
    seconds.append(t[1]['check_s'] + t[1]['compile_s'])
    print(f'  second / first (check + compile): {seconds[-1] / (t[0][\"check_s\"] + t[0][\"compile_s\"]):.2f}')
print(f'second process, every graph / over 1 s only (check + compile): {seconds[1] / seconds[0]:.2f}')
"
