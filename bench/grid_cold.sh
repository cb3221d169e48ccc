#!/usr/bin/env bash
# A pipeline cold, once per binary, one after the other on fresh caches, as a user runs it:
#
#   bench/grid_cold.sh <pipeline.yaml> <jobs> <flow binary>...
#
# Prints, per binary: tasks, wall, user and system CPU, CPU use and peak RSS (from
# `/usr/bin/time -v`), then which result files are byte-identical across the binaries.
# Nothing else should run meanwhile (BENCHMARKS.md says what did). Scratch goes to
# ${TMPDIR:-/tmp}/flow-grid-cold-<pid>/ and is removed at the end, but for the results folders.
set -euo pipefail
[ $# -ge 3 ] || { echo "usage: $0 <pipeline.yaml> <jobs> <flow binary>..." >&2; exit 2; }
pipeline=$1 jobs=$2
shift 2
work=${TMPDIR:-/tmp}/flow-grid-cold-$$
mkdir -p "$work"
i=0
for flow in "$@"; do
  i=$((i + 1))
  cache=$work/cache-$i out=$work/out-$i
  echo "== $i: $flow ($(date -u +%FT%TZ), load $(cut -d' ' -f1-3 /proc/loadavg))"
  /usr/bin/time -v -o "$work/time-$i" "$flow" run "$pipeline" --cache "$cache" --out "$out" \
    -j "$jobs" -q > "$work/stdout-$i" 2>&1 || { echo "run $i failed:"; tail -20 "$work/stdout-$i"; exit 1; }
  tasks=$(python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['tasks'])" "$out"/*/run.json)
  awk -v tasks="$tasks" -F': ' '
    /Elapsed \(wall clock\)/ { wall = $2 }
    /User time/ { user = $2 }
    /System time/ { sys = $2 }
    /Percent of CPU/ { cpu = $2 }
    /Maximum resident/ { rss = $2 }
    END { printf "tasks %s  wall %s  user %s s  system %s s  CPU %s  peak RSS %d KB\n", tasks, wall, user, sys, cpu, rss }
  ' "$work/time-$i"
  echo "   ended $(date -u +%FT%TZ), load $(cut -d' ' -f1-3 /proc/loadavg)"
  rm -rf "$cache"
done
echo "== result files against run 1"
for j in $(seq 2 $i); do
  for f in "$work"/out-1/*/*.*; do
    name=$(basename "$f")
    other=$(echo "$work"/out-"$j"/*/"$name")
    if [ ! -e "$other" ]; then echo "run $j: $name missing"
    elif cmp -s "$f" "$other"; then echo "run $j: $name identical"
    else echo "run $j: $name differs"; fi
  done
done
echo "results folders in $work/out-*"
