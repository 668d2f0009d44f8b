#!/usr/bin/env bash
# Usage there: bash bench/device_mujoco.sh OUTDIR TASK [bench_mujoco.py args...]
# Run from a folder holding limen/, tasks/, bench/, whl/ (mujoco, mujoco-core, mujoco-mjx,
# glfw, trimesh wheels for py3.12) and assets.tar.xz (the Playground XML folders and the
# menagerie Go1/Panda files the scenes reference, trimmed to fit the carry limit).
set -uo pipefail
out=$1; task=$2; shift 2; mkdir -p "$out"
python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --target /tmp/site \
  whl/*.whl || exit 1
mkdir -p /tmp/mj && tar xJf assets.tar.xz -C /tmp/mj
export PYTHONPATH=/tmp/site:$PWD PYTHONUNBUFFERED=1 XLA_PYTHON_CLIENT_PREALLOCATE=false \
  LIMEN_MENAGERIE=/tmp/mj/assets/menagerie LIMEN_PLAYGROUND=/tmp/mj/assets/playground
nvidia-smi -L
python3 bench/bench_mujoco.py --task "$task" --json "$out/$task.json" \
  --policy-dir "/tmp/policy-$task" "$@" 2>&1 | grep --line-buffered -v Warn | tee "$out/$task.log"
# one file per policy: the device returns few files
[ -d "/tmp/policy-$task" ] && tar czf "$out/policy-$task.tgz" -C /tmp "policy-$task"
