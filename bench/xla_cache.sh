#!/usr/bin/env bash
# Carries LIMEN's XLA compile cache from one device machine to the next. Every call starts
# on a fresh machine, so without it each session pays again for graphs that do not change
# between candidates (the check's state sampler, the default interface, a candidate that
# was training when the last call stopped): on an H100 a fresh machine's first go1-push
# candidate took 192 s, a warm one's 152 s.
#
#   bash bench/xla_cache.sh pack OUTDIR [MAX_MIB]   # the newest entries, <= MAX_MIB (15)
#   bash bench/xla_cache.sh unpack ARCHIVE          # into the cache the workers use
#
# The cache is the workers' (limen.core.task.compile_cache_dir; PYTHON picks the interpreter
# that imports limen, python3). Entries are compressed already, so the archive is a plain
# tar. A cache from another GPU model or JAX simply misses: XLA's key holds the device
# kind and the versions.
set -uo pipefail
cache=$("${PYTHON:-python3}" -c 'from limen.core.task import compile_cache_dir; print(compile_cache_dir())') || {
  echo "error: limen does not import here (set PYTHONPATH or PYTHON)" >&2; exit 2; }
case ${1:-} in
  pack)
    [ $# -ge 2 ] || { echo "usage: $0 pack OUTDIR [MAX_MIB]" >&2; exit 2; }
    out=$2; cap=$(( ${3:-15} * 1024 * 1024 ))
    [ -d "$cache" ] || { echo "no XLA cache at $cache: nothing packed"; exit 0; }
    mkdir -p "$out" || exit 2
    list=$(mktemp)
    # Newest first (the last call's graphs), skipping any one entry over the cap. An entry
    # is KEY-cache with its KEY-atime: JAX's LRU eviction reads the atime of every entry.
    find "$cache" -maxdepth 1 -type f -name '*-cache' -printf '%T@ %s %f\n' | sort -rn |
      while read -r _ size name; do
        [ -f "$cache/${name%-cache}-atime" ] && echo "$size $name ${name%-cache}-atime"
      done | awk -v cap="$cap" '$1 <= cap - total { total += $1; print $2; print $3 }' > "$list"
    kept=$(grep -c -- '-cache$' "$list"); all=$(find "$cache" -maxdepth 1 -name '*-cache' | wc -l)
    tar cf "$out/xla-cache.tar" -C "$cache" -T "$list" || exit 1
    rm -f "$list"
    echo "packed $kept of $all XLA cache entries into $out/xla-cache.tar" \
      "($(stat -c %s "$out/xla-cache.tar") bytes)"
    ;;
  unpack)
    [ $# -ge 2 ] || { echo "usage: $0 unpack ARCHIVE" >&2; exit 2; }
    [ -f "$2" ] || { echo "error: no archive $2" >&2; exit 2; }
    mkdir -p "$cache" && tar xf "$2" -C "$cache" || exit 1
    echo "unpacked $(tar tf "$2" | grep -c -- '-cache$') XLA cache entries into $cache"
    ;;
  *)
    echo "usage: $0 pack OUTDIR [MAX_MIB] | unpack ARCHIVE" >&2; exit 2 ;;
esac
