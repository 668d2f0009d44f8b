#!/usr/bin/env bash
# Re-trains one interface on 5 fresh seeds in one device call (issue 12's check that an
# evolved reward is not farmed): at the budget on key(1000), or at F x the budget on
# key(2000), the seeds the gridworld re-trainings used. Gate off: every seed trains all.
# For Go1 and Panda (constant learning rate) the Fx run also reports its checkpoint at the
# budget, `at_budget`: the 1x training on the same seeds, so F=2 alone gives both.
#
#   . bench/device_setup.sh
#   bash bench/device_retrain.sh OUTDIR TASK INTERFACE [F] [limen eval args...]
#
# Writes OUTDIR/retrain-TASK-Fx.json (the `limen eval --json` record) and .log.
set -uo pipefail
if [ $# -lt 3 ]; then
  echo "usage: $0 OUTDIR TASK INTERFACE [F] [limen eval args...]" >&2
  exit 2
fi
out=$1; task=$2; iface=$3; longer=${4:-1}
shift $(( $# < 4 ? $# : 4 ))
[ -f "$iface" ] || { echo "error: no interface file $iface" >&2; exit 2; }
mkdir -p "$out" || exit 2
extra=()  # --longer trains on key(seed + 1000): key(2000) here
[ "$longer" != 1 ] && extra=(--longer "$longer")
name=$out/retrain-$task-${longer}x
command -v nvidia-smi >/dev/null && nvidia-smi -L | tee "$name.log"
python3 -m limen.cli eval --task "$task" --interface "$iface" --seeds 5 --seed 1000 \
  --cascade-threshold 0 --seconds 3000 --memory-mb 16000 --json "${extra[@]}" "$@" \
  > "$name.json" 2> >(grep --line-buffered -v Warn | tee -a "$name.log" >&2)
rc=$?
echo "eval exit $rc" | tee -a "$name.log"
python3 - "$name.json" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
print("success", r.get("fitness"), "per seed", r.get("per_seed"), "timings", r.get("timings"),
      "hacking", r.get("hacking"))
if r.get("at_budget"):
    a = r["at_budget"]
    print("at the budget", a["steps"], "steps: success", a["fitness"], "per seed", a["per_seed"])
PY
exit $rc
