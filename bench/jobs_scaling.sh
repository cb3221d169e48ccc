#!/usr/bin/env bash
# Cold runs of one pipeline at --jobs 1 and --jobs 2, binaries and jobs alternating, so that
# every ratio compares runs of the same minutes (this VM's speed drifts by up to 2x).
#
#   bench/jobs_scaling.sh PIPELINE ROUNDS FLOW_BINARY...
#
# Prints per run: binary, jobs, wall seconds, the `dataset` task's own time, and an md5 of
# every (key, artifact) pair in the index, which must agree across binaries and jobs when
# the outputs are meant to be identical. Needs sqlite3. Caches go to a temporary folder.
set -euo pipefail
pipeline=$1; rounds=$2; shift 2
work=$(mktemp -d); trap 'rm -rf "$work"' EXIT
echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs)"
echo "start $(date -u +%FT%TZ) load $(cut -d' ' -f1-3 /proc/loadavg)"
for _ in $(seq "$rounds"); do
  for bin in "$@"; do
    for jobs in 1 2; do
      rm -rf "$work/c" "$work/o"
      s=$(date +%s.%N)
      "$bin" run "$pipeline" --cache "$work/c" --out "$work/o" -j "$jobs" -q >/dev/null 2>&1
      e=$(date +%s.%N)
      ix="file:$work/c/index.sqlite?mode=ro"
      d=$(sqlite3 "$ix" "select round((finished-started)*1000,1) from results where stage='dataset'")
      m=$(sqlite3 "$ix" "select key, artifact from results order by 1" | md5sum | cut -c1-8)
      printf '%s -j %s %.2f s  dataset %s ms  artifacts %s\n' "$(basename "$bin")" "$jobs" \
        "$(echo "$e - $s" | bc)" "$d" "$m"
    done
  done
done
echo "end $(date -u +%FT%TZ) load $(cut -d' ' -f1-3 /proc/loadavg)"
