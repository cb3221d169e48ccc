#!/usr/bin/env bash
# flow side by side with what a user would pick instead, in one invocation, on one machine:
#
# 1. training: flow's BC, POIS, BC+POIS and BC+mini-POIS (bench/train_compare.rs) against
#    the lean PyTorch reference ../shared/bench/torch_ssr.py, matched configurations, on the
#    same 500-trajectory train half of the authors' N=1000 Sepsis-POMDP file;
# 2. engine: flow on the SSR task shape (bench/ssr_shape.py: trivial built-in P-MDP tasks)
#    against Snakemake on ../shared/bench/snakemake/ (its Snakefile with trivial shell
#    actions, run through its harness bench.py): plan, cold, no-op, +10% AH pairs.
#
# Every ratio printed is of two figures measured by this invocation.
#
# usage: bench/compare.sh [--venv DIR] [--work DIR] [--runs N] [--h 54,540] [--s 5]
#                         [--sm-variant default|fast] [--no-train] [--no-engine]
#   --venv  a virtualenv with torch, numpy, pandas and snakemake (default ../venv-bench):
#             python3 -m venv ../venv-bench && ../venv-bench/bin/pip install torch numpy pandas snakemake
#   --work  scratch folder (default: a new mktemp -d); results land in WORK/*.jsonl
#   --runs  repetitions per figure, medians reported (default 3; mini-POIS in torch: 1)
#   --sm-variant  Snakemake flags from bench.py: default, or fast (-q all --nolock
#             --scheduler greedy --max-jobs-per-timespan 100000/1s)
# Paths are relative to the repository root; SSR_DATA overrides the CSV.
set -euo pipefail

ROOT=$(cd "$(dirname "$0")/.." && pwd)
SHARED=$ROOT/../shared/bench
VENV=$ROOT/../venv-bench
WORK=""
RUNS=3
HS=54
S=5
SM_VARIANT=default
TRAIN=1
ENGINE=1
while [ $# -gt 0 ]; do
  case "$1" in
    --venv) VENV=$2; shift ;;
    --work) WORK=$2; shift ;;
    --runs) RUNS=$2; shift ;;
    --h) HS=$2; shift ;;
    --s) S=$2; shift ;;
    --sm-variant) SM_VARIANT=$2; shift ;;
    --no-train) TRAIN=0 ;;
    --no-engine) ENGINE=0 ;;
    *) echo "unknown argument $1" >&2; exit 2 ;;
  esac
  shift
done
[ -n "$WORK" ] || WORK=$(mktemp -d)
mkdir -p "$WORK"
WORK=$(cd "$WORK" && pwd)
VENV=$(cd "$VENV" && pwd)
PY=$VENV/bin/python
CSV=${SSR_DATA:-$ROOT/../shared/reference/ssr-data/marginalized_sepsis_1000_w_noise_05.csv}
cd "$ROOT"

# The log is committed: it names the work folder relative to the repository, never by
# this machine's absolute path.
case "$WORK/" in
  "$ROOT"/*) WORK_SHOWN=${WORK#"$ROOT"}; WORK_SHOWN=${WORK_SHOWN#/} ;;
  *) WORK_SHOWN="a scratch folder outside the repository" ;;
esac
echo "# bench/compare.sh $(date -u +%FT%TZ), commit $(git rev-parse --short HEAD), work ${WORK_SHOWN:-.}"
echo "# machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs)"
echo "# load average at start: $(cut -d' ' -f1-3 /proc/loadavg)"
cargo build --release -q
FLOW=$ROOT/target/release/flow

if [ "$TRAIN" = 1 ]; then
  echo
  echo "## training: flow vs lean PyTorch (1 thread each, same train half)"
  # The train half torch_ssr.py draws (numpy RandomState(0), 500 of the 1000 ids).
  "$PY" - "$CSV" > "$WORK/train_ids.txt" <<'EOF'
import sys, numpy as np, pandas as pd
df = pd.read_csv(sys.argv[1]); df = df[df["Action_taken"] != -1]
ids = df["Trajectory"].unique()
print("\n".join(str(i) for i in np.random.RandomState(0).choice(ids, size=len(ids) // 2, replace=False)))
EOF
  rm -f "$WORK/flow_train.jsonl" "$WORK/torch_train.jsonl"
  cargo bench -q -p flow-stages --bench train_compare -- --csv "$CSV" \
    --train-ids "$WORK/train_ids.txt" --runs "$RUNS" > "$WORK/flow_train.jsonl"
  SSR_DATA=$CSV "$PY" "$SHARED/torch_ssr.py" --impl lean --threads 1 --repeats "$RUNS" \
    --cases bc,bc_pretrain,pois,bc+minipois --repeats-minipois 1 \
    --out "$WORK/torch_train.jsonl" > "$WORK/torch_train.log"
  "$PY" "$ROOT/bench/compare_summary.py" train "$WORK/flow_train.jsonl" "$WORK/torch_train.jsonl"
fi

if [ "$ENGINE" = 1 ]; then
  echo
  echo "## engine: flow vs Snakemake on the SSR task shape (S = $S, --jobs/--cores 2)"
  # bench.py wants WFBENCH_ROOT holding venv/ and a copy of sm/.
  WF=$WORK/snakemake
  mkdir -p "$WF"
  ln -sfn "$VENV" "$WF/venv"
  rm -rf "$WF/sm" && cp -r "$SHARED/snakemake/sm" "$WF/sm" && chmod -R u+w "$WF/sm"
  rm -f "$WF/results.jsonl" "$WORK/flow_engine.jsonl"
  for H in ${HS//,/ }; do
    H2=$(python3 -c "print(round(1.1 * $H))")
    "$PY" "$ROOT/bench/engine_flow.py" "$FLOW" "$H" "$H2" "$S" "$RUNS" "$WORK/flow-$H" \
      >> "$WORK/flow_engine.jsonl"
    WFBENCH_ROOT=$WF "$PY" "$SHARED/snakemake/bench.py" snakemake "$H" "$S" \
      --runs "$RUNS" --cold-runs 1 --incr-runs 1 --variant "$SM_VARIANT" > "$WF/bench-$H.log"
  done
  "$PY" "$ROOT/bench/compare_summary.py" engine "$WORK/flow_engine.jsonl" "$WF/results.jsonl"
fi
echo
echo "# load average at end: $(cut -d' ' -f1-3 /proc/loadavg)"
