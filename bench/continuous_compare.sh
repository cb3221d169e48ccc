#!/usr/bin/env bash
# Issue 23 item 9: flow's continuous pipeline against the plain d3rlpy loop a user would write
# without it, on the same machine in the same minutes (BENCHMARKS.md, "Issue 23").
#
#   bench/continuous_compare.sh [--j1]
#
# (a) `flow run bench/continuous-small.yaml -j 2` on a fresh cache; (b) the plain loop
# (bench/continuous_loop.py, one process) on the episodes flow generated (`flow export`);
# (c) a copy of the YAML with one more AH pair (lr 3e-4), `flow run -j 2` on the same cache;
# (d) the plain loop with `--add-pair` (it redoes everything); (e) `flow run` again, nothing
# to do. With --j1 also (f) flow cold at `-j 1` on a second fresh cache and (g) its +1-pair
# rerun. Everything runs under `nice`. Work files go to target/continuous-compare/ (deleted
# first). Needs a release build (`cargo build --release`) and scripts/python-env.sh's Python.
set -euo pipefail
cd "$(dirname "$0")/.."
FLOW=${FLOW:-target/release/flow}
PY=${FLOW_PYTHON:-${FLOW_PYTHON_ENV:-${XDG_CACHE_HOME:-$HOME/.cache}/flow/python-env}/bin/python}
W=target/continuous-compare
J1=0
[ "${1:-}" = "--j1" ] && J1=1
rm -rf "$W"
mkdir -p "$W"
sed -e 's/^name: continuous-small$/name: continuous-small-plus/' \
    -e 's/lr: \[1.0e-3, 1.0e-4\]}/lr: [1.0e-3, 1.0e-4, 3.0e-4]}/' \
    bench/continuous-small.yaml > "$W/plus.yaml"
if cmp -s bench/continuous-small.yaml "$W/plus.yaml"; then
    echo "could not add the pair to the YAML" >&2
    exit 2
fi

load() { cut -d' ' -f1-3 /proc/loadavg; }
ROWS=()

# timed NAME CMD...: runs CMD under /usr/bin/time -v, prints its output's tail, keeps a row.
timed() {
    local name=$1
    shift
    local before after
    before=$(load)
    /usr/bin/time -v -o "$W/$name.time" nice "$@" > "$W/$name.out" 2>&1
    after=$(load)
    local wall user sys
    wall=$(awk -F': ' '/Elapsed \(wall clock\)/ {print $2}' "$W/$name.time" |
        awk -F: '{ if (NF == 3) print $1*3600 + $2*60 + $3; else print $1*60 + $2 }')
    user=$(awk -F': ' '/User time/ {print $2}' "$W/$name.time")
    sys=$(awk -F': ' '/System time/ {print $2}' "$W/$name.time")
    local shown="$*"
    echo "== $name: ${shown//$PY/python}"
    grep -v '^\s*$' "$W/$name.out" | grep -v 'Running\|Compiling' | tail -n 12 | sed 's/^/   /'
    echo "   wall ${wall} s, user ${user} s, sys ${sys} s, load before ${before}, after ${after}"
    ROWS+=("$name|$wall|$user|$sys|$before|$after")
}

# executed STAGE RESULTS_DIR: the number of tasks of STAGE the run executed (run.json).
executed() {
    python3 -c 'import json,sys; print(json.load(open(sys.argv[2]))["executed"].get(sys.argv[1], 0))' "$1" "$2/run.json"
}
flow_counts() {
    echo "   executed: $(executed gym-train "$1") trainings, $(executed gym-fqe "$1") FQE fits, $(executed gym-truth "$1") rollout sets"
}

# stage_times PIPELINE CACHE: the seconds `flow show` records per stage, summed over the tasks
# of the plan (each task's own compute time; the tasks cached before are in it too).
stage_times() {
    "$FLOW" plan "$1" --cache "$2" --json | python3 -c '
import json, re, subprocess, sys
flow, cache = sys.argv[1], sys.argv[2]
tot, n = {}, {}
for t in json.load(sys.stdin)["tasks"]:
    out = subprocess.run([flow, "show", t["key"], "--cache", cache], capture_output=True, text=True).stdout
    m = re.search(r"^computed: *(.*?) on ", out, re.M)
    if not m:
        continue
    secs = 0.0
    for v, u in re.findall(r"([0-9.]+) *(ms|min|h|s)\b", m.group(1)):
        secs += float(v) * {"ms": 0.001, "s": 1, "min": 60, "h": 3600}[u]
    tot[t["stage"]] = tot.get(t["stage"], 0.0) + secs
    n[t["stage"]] = n.get(t["stage"], 0) + 1
print("   task seconds by stage (flow show): " + ", ".join(f"{k} {v:.1f} s/{n[k]}" for k, v in sorted(tot.items(), key=lambda kv: -kv[1])))
' "$FLOW" "$2"
}

echo "# bench/continuous_compare.sh, $(date -u '+%Y-%m-%d %H:%M UTC')"
echo "commit $(git rev-parse --short HEAD)$(git diff --quiet HEAD -- . || echo ' (modified)')"
echo "nproc $(nproc); $(lscpu | awk -F': *' '/Model name/ {print "CPU " $2; exit}'); load $(load)"
"$PY" -c 'import d3rlpy, torch, gymnasium, mujoco; print("d3rlpy", d3rlpy.__version__, "torch", torch.__version__, "gymnasium", gymnasium.__version__, "mujoco", mujoco.__version__)' 2>/dev/null | tail -1
echo
# What every flow worker that trains, scores or rolls out pays before it starts: a Python
# with torch, d3rlpy and gymnasium imported (the plain loop pays it once).
timed imports "$PY" -c 'import torch, gymnasium, d3rlpy'
echo

timed a-flow-cold-j2 "$FLOW" run bench/continuous-small.yaml -j 2 --cache "$W/cache" --out "$W/results"
flow_counts "$W/results/continuous-small"
stage_times bench/continuous-small.yaml "$W/cache"
key=$("$FLOW" plan bench/continuous-small.yaml --cache "$W/cache" --json |
    python3 -c 'import json,sys; print(next(t["key"] for t in json.load(sys.stdin)["tasks"] if t["stage"] == "gym-data"))')
"$FLOW" export "$key" --cache "$W/cache" --out "$W/hopper-40.episodes" > /dev/null
echo "   dataset exported: flow export ${key:0:12} ($(stat -c %s "$W/hopper-40.episodes") bytes)"

timed b-plain-loop "$PY" bench/continuous_loop.py "$W/hopper-40.episodes" --json "$W/b.json"

echo "== plan of the +1-pair copy on the same cache:"
"$FLOW" plan "$W/plus.yaml" --cache "$W/cache" | tail -n 1 | sed 's/^/   /'
timed c-flow-plus1-j2 "$FLOW" run "$W/plus.yaml" -j 2 --cache "$W/cache" --out "$W/results"
flow_counts "$W/results/continuous-small-plus"
stage_times "$W/plus.yaml" "$W/cache"

timed d-plain-loop-plus1 "$PY" bench/continuous_loop.py "$W/hopper-40.episodes" --add-pair --json "$W/d.json"

timed e-flow-rerun "$FLOW" run "$W/plus.yaml" -j 2 --cache "$W/cache" --out "$W/results"
flow_counts "$W/results/continuous-small-plus"

if [ "$J1" = 1 ]; then
    timed f-flow-cold-j1 "$FLOW" run bench/continuous-small.yaml -j 1 --cache "$W/cache1" --out "$W/results1"
    flow_counts "$W/results1/continuous-small"
    stage_times bench/continuous-small.yaml "$W/cache1"
    timed g-flow-plus1-j1 "$FLOW" run "$W/plus.yaml" -j 1 --cache "$W/cache1" --out "$W/results1"
    flow_counts "$W/results1/continuous-small-plus"
    stage_times "$W/plus.yaml" "$W/cache1"
fi

echo
echo "| run | wall s | user s | sys s | load before | load after |"
echo "|---|---:|---:|---:|---|---|"
for r in "${ROWS[@]}"; do
    IFS='|' read -r n w u s b a <<< "$r"
    echo "| $n | $w | $u | $s | $b | $a |"
done
echo
echo "flow's selections (results/continuous-small*/selection.json):"
for d in "$W"/results/continuous-small "$W"/results/continuous-small-plus; do
    python3 -c 'import json,sys
s = json.load(open(sys.argv[1] + "/selection.json"))
parts = ["%s: %s true value %.2f" % (k, v["ah"], v["true_value"]) for k, v in s.items()]
print("  " + sys.argv[1].rsplit("/", 1)[1] + ": " + "; ".join(parts))' "$d" || true
done
echo "load at the end: $(load)"
