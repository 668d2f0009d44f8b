#!/usr/bin/env bash
# Issue 36's GPU table: sim and robot mode side by side at the task budgets, each trained
# interface then rolled out 100 episodes in native MuJoCo (limen eval --transfer 100).
# From .mjdev/ on the device (bench/make_device_bundle.sh; carry ".mjdev"):
#   cd .mjdev && . bench/device_setup.sh && mkdir -p /tmp/r && \
#     timeout 530 bash bench/device_robot_mode.sh /tmp/r 3; tar czf $OUT/r.tgz -C /tmp r
# Job names after the two arguments run only those jobs (in the list's order), e.g.
#   bash bench/device_robot_mode.sh /tmp/r 3 panda_default_sim panda_default_robot
# with none, all six.
# (one archive: a call brings back at most 8 files). Jobs whose JSON is already in
# results/robot-mode/gpu/ (an earlier call's, unpacked into .mjdev/ before this one) or in
# OUT are skipped; J jobs run at once (default 3), so JAX must not preallocate the GPU.
set -uo pipefail
out=$1 jobs=${2:-3}
shift $(( $# < 2 ? $# : 2 ))
only=("$@")
export XLA_PYTHON_CLIENT_PREALLOCATE=false
have=results/robot-mode/gpu
I=results/robot-mode/interfaces
nvidia-smi --query-gpu=name --format=csv,noheader > "$out/device.txt" 2>&1
run() {  # name task observe interface
  local name=$1 task=$2 observe=$3 iface=$4
  [ -s "$have/$name.json" ] || [ -s "$out/$name.json" ] && return 0
  local moved=(--transfer 100)
  # TRANSFER=0: no transfer here; the policy is saved for limen transfer on another machine
  [ "${TRANSFER:-100}" = 0 ] && moved=(--policy "$out/$name.policy")
  { time python3 -m limen.cli eval --task "$task" --observe "$observe" --interface "$iface" \
      "${moved[@]}" --no-sandbox --json > "$out/$name.json.part"; } 2> "$out/$name.log" \
    && mv "$out/$name.json.part" "$out/$name.json"
}
list=(
  "go1_c0005_sim go1-push sim results/runs/go1-push/code/c0005.py"
  "go1_c0005_robot go1-push robot $I/go1_c0005_robot.py"
  "go1_default_robot go1-push robot $I/go1_default_robot.py"
  "panda_default_sim panda-track sim $I/panda_default_sim.py"
  "panda_default_robot panda-track robot $I/panda_default_robot.py"
  "go1_default_sim go1-push sim $I/go1_default_sim.py"
)
for want in ${only[@]+"${only[@]}"}; do
  case " $(printf '%s ' "${list[@]%% *}") " in
    *" $want "*) ;;
    *) echo "unknown job: $want (jobs: $(printf '%s ' "${list[@]%% *}"))" >&2; exit 2 ;;
  esac
done
for job in "${list[@]}"; do
  if [ ${#only[@]} -gt 0 ]; then
    case " ${only[*]} " in *" ${job%% *} "*) ;; *) continue ;; esac
  fi
  while [ "$(jobs -rp | wc -l)" -ge "$jobs" ]; do sleep 2; done
  run $job &
done
wait
ls -la "$out"
