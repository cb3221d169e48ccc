#!/usr/bin/env bash
# Does a training kernel run as fast beside another as alone? Runs bench/kernels.rs alone,
# then two copies at once (one a core), ROUNDS times alternating, and prints each kernel's
# median CPU seconds (its own thread's CPU time, so time slicing does not count) alone and
# paired. The ratio bounds what `--jobs 2` can gain over `--jobs 1` on this machine for
# training-bound pipelines: if each of two concurrent trainings costs r times its solo CPU,
# two cores do at most 2/r times the work of one.
#
#   bench/concurrency.sh [ROUNDS]      (default 3; needs the authors' N=1000 file, as kernels.rs)
set -euo pipefail
rounds=${1:-3}
here="$(cd "$(dirname "$0")" && pwd)"
cd "$here/.."
bin=$(cargo bench -p flow-stages --bench kernels --no-run --message-format=json 2>/dev/null |
  sed -n 's/.*"executable":"\([^"]*kernels-[^"]*\)".*/\1/p' | tail -1)
[ -x "$bin" ] || { echo "kernels bench binary not found" >&2; exit 1; }
work=$(mktemp -d); trap 'rm -rf "$work"' EXIT
echo "machine: $(nproc) cores, $(lscpu | sed -n 's/^Model name: *//p' | head -1)"
echo "start $(date -u +%FT%TZ) load $(cut -d' ' -f1-3 /proc/loadavg)"
for r in $(seq "$rounds"); do
  "$bin" --peak 50 --runs 5 > "$work/solo-$r.txt"
  "$bin" --peak 50 --runs 5 > "$work/pa-$r.txt" & "$bin" --peak 50 --runs 5 > "$work/pb-$r.txt" & wait
done
echo "end $(date -u +%FT%TZ) load $(cut -d' ' -f1-3 /proc/loadavg)"
# One line per kernel: solo medians of the rounds, paired medians (both copies), ratio of medians.
python3 - "$work" "$rounds" <<'PY'
import sys, statistics as st, pathlib
work, rounds = pathlib.Path(sys.argv[1]), int(sys.argv[2])
def read(p):
    out = {}
    for line in p.read_text().splitlines():
        cells = [c.strip() for c in line.split("|")]
        if len(cells) > 8 and cells[1] and cells[1][0].isalpha() and cells[1] != "kernel":
            try: out[cells[1]] = float(cells[7])
            except ValueError: pass
    return out
solo = [read(work / f"solo-{r}.txt") for r in range(1, rounds + 1)]
pair = [read(work / f"p{x}-{r}.txt") for r in range(1, rounds + 1) for x in "ab"]
print("| kernel | solo CPU s (median of %d) | paired CPU s (median of %d) | paired / solo |" % (rounds, 2 * rounds))
print("|---|---:|---:|---:|")
for k in solo[0]:
    s = st.median(d[k] for d in solo); p = st.median(d[k] for d in pair)
    print(f"| {k} | {s:.4f} | {p:.4f} | {p / s:.2f} |")
PY
