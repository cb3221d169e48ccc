#!/usr/bin/env bash
# The core's FMA peak on one thread (bench/peak.rs, built for the host CPU).
# Usage: bench/peak.sh  -> prints f64/f32 Gflop/s; feed the f64 figure to
#   cargo bench -p flow-stages --bench kernels -- --peak <f64 Gflop/s>
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
out="$(mktemp -d)"
trap 'rm -rf "$out"' EXIT
rustc -O -C target-cpu=native --edition 2024 -o "$out/peak" "$here/peak.rs"
lscpu | sed -n 's/^Model name: *//p' | head -1
"$out/peak"
