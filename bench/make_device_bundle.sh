#!/usr/bin/env bash
# Builds .mjdev/, what the device machine needs for bench/device_mujoco.sh: it has JAX
# but not MuJoCo, and no network. The bundle holds the code, the runs that grow over calls
# (results/runs/, for bench/device_evolve_resume.sh), the wheels and the scene assets.
# Run from the repository root with the [mujoco] extra installed here; then carry ".mjdev"
# and run, there:
#   cd .mjdev && timeout 320 bash bench/device_mujoco.sh $OUT go1-push --seeds 1 --rollout
set -euo pipefail
out=.mjdev
py=${PYTHON:-python3}
rm -rf "$out" && mkdir -p "$out/whl" "$out/assets/menagerie" "$out/assets/playground"
cp -r limen tasks bench "$out/"
mkdir -p "$out/results"
if [ -n "${RUNS:-}" ]; then
  # RUNS="go1-push-robot ...": only these runs, without their kept policies (the device
  # only adds to a run), so the checkpoints of stopped trainings fit the 64 MiB carry
  mkdir -p "$out/results/runs"
  for r in $RUNS; do
    cp -r "results/runs/$r" "$out/results/runs/" && rm -rf "$out/results/runs/$r/policies"
  done
else
  cp -r results/runs results/robot-mode "$out/results/"  # not the other results
fi
# py3.12 wheels for the device (the carry limit is 64 MiB in all)
$py -m pip download -q --no-deps --python-version 3.12 --only-binary=:all: \
  --platform manylinux_2_28_x86_64 -d "$out/whl" mujoco==4.0.1 mujoco-core==4.0.1 \
  mujoco-mjx==3.17.0 glfw==2.11.1 trimesh==5.2.4 flatbuffers==26.12.11
# Only the scene files and meshes the two tasks load, from the installed packages.
$py - "$out/assets" <<'PY'
import shutil, sys
from pathlib import Path
from limen.authoring.mujoco_assets import menagerie_dir, playground_dir
dst = Path(sys.argv[1])
for robot in ("unitree_go1", "franka_emika_panda"):
    src = menagerie_dir(robot)
    (dst / "menagerie" / robot).mkdir(parents=True)
    for f in src.glob("*.xml"):
        shutil.copy(f, dst / "menagerie" / robot)
    shutil.copytree(src / "assets", dst / "menagerie" / robot / "assets")
for rel in ("locomotion/go1/xmls", "manipulation/franka_emika_panda/xmls"):
    shutil.copytree(playground_dir() / rel, dst / "playground" / rel)
PY
tar cJf "$out/assets.tar.xz" -C "$out" assets && rm -r "$out/assets"
du -sh "$out"
