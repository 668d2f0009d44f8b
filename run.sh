#!/usr/bin/env bash
# The main job: an offline evolution on gridworld-easy, on the CPU, no API key needed.
# Installs into ./.venv on first use. Extra arguments go to `limen evolve`.
set -euo pipefail
cd "$(dirname "$0")"
if [ ! -x .venv/bin/limen ]; then
  python3 -m venv .venv
  .venv/bin/python -m pip install --quiet --upgrade pip
  .venv/bin/python -m pip install --quiet -e .
fi
exec .venv/bin/limen evolve --task gridworld-easy --mutator offline --iterations 4 \
  --out runs/demo --resume "$@"
