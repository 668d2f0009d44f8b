#!/usr/bin/env bash
# The main job: an offline evolution on gridworld-easy, on the CPU, no API key needed.
# Installs into ./.venv on first use. Extra arguments go to `limen evolve`.
set -euo pipefail
cd "$(dirname "$0")"
sha=$(sha1sum pyproject.toml | cut -c1-12)
stamp=.venv/.run-installed-$sha  # test.sh's stamp (.installed-$sha) covers it too
if [ ! -x .venv/bin/limen ] || { [ ! -f "$stamp" ] && [ ! -f .venv/.installed-$sha ]; }; then
  python3 -m venv .venv
  .venv/bin/python -m pip install --quiet --upgrade pip
  .venv/bin/python -m pip install --quiet -e .
  touch "$stamp"
fi
# Candidates are traced behind bubblewrap (limen/safety/wall.py): Debian's package.
if ! command -v bwrap >/dev/null && [ "$(id -u)" = 0 ]; then
  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq bubblewrap
fi
exec .venv/bin/limen evolve --task gridworld-easy --mutator offline --iterations 4 \
  --out runs/demo --resume "$@"
