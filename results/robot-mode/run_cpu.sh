#!/usr/bin/env bash
# reacher-reach in sim and robot mode on the CPU, 3 seeds at the task's budget, each then
# rolled out 100 episodes in native MuJoCo (--transfer 100). From the repository root;
# `bash results/robot-mode/run_cpu.sh robot` runs the robot-mode rows only.
set -euo pipefail
out=results/robot-mode
L=.venv/bin/limen
run() {  # name, then limen eval's arguments
  local name=$1; shift
  { time $L eval --task reacher-reach "$@" --transfer 100 --json > "$out/$name.json"; } 2> "$out/$name.time"
}
[ "${1:-}" = robot ] || run hand_sim --interface results/mujoco-cpu/hand_interface.py
run hand_robot --observe robot --interface "$out/hand_robot_interface.py"
run default_robot --observe robot --interface "$out/default_robot_interface.py"  # the task's
