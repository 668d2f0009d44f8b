#!/usr/bin/env bash
# Makes a device call's $OUT fit what comes back from it (at most 8 files, 16 MiB each,
# 64 MiB in all, no deeper than two folders): each folder under OUTDIR becomes one tar,
# cut into 15 MiB parts, and the loose files stay. Two leases on one card
# (bench/device_robot_lease.sh with LEASE=...) pack about 7 files each, one folder each.
#   bash bench/out_fit.sh OUTDIR
# Back here, each folder: cat /work/.device/N/<folder>.tar.part-* | tar xf - -C DEST
# Exits 1, after packing, when the parts and files are still more than the limits allow
# (say which), so the call's log tells before the files fail to come back.
set -euo pipefail
out=${1:?usage: $0 OUTDIR}
cd "$out"
for d in */; do
  [ -d "$d" ] || continue
  d=${d%/}
  tar cf - "$d" | split -b 15m -d - "$d.tar.part-"
  rm -rf "$d"
done
n=$(find . -maxdepth 1 -type f | wc -l)
total=$(du -cb -- * 2>/dev/null | tail -1 | cut -f1)
ls -l
if [ "$n" -gt 8 ] || [ "$total" -gt $(( 64 * 1024 * 1024 )) ]; then
  echo "out_fit: $n files, $total bytes: over 8 files or 64 MiB, some will not come back" >&2
  exit 1
fi
