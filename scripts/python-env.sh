#!/usr/bin/env bash
# Make (or check) the Python environment of flow's continuous pipelines.
#
#   bash scripts/python-env.sh        # prints the interpreter's absolute path as its last line
#
# The virtual environment lives at $FLOW_PYTHON_ENV, by default
# ${XDG_CACHE_HOME:-$HOME/.cache}/flow/python-env, and gets the exact pins of
# scripts/python-requirements.txt (Python 3.11; the interpreter that makes the venv is
# $FLOW_PYTHON_BASE, else python3.11, else python3 if it is 3.11). Idempotent: a rerun whose
# requirements file is unchanged (a stamp holds its SHA-256) only checks that the packages
# import; a changed requirements file is installed over the environment. A half-finished
# install leaves no stamp, so the next run installs again. Progress goes to stderr; stdout
# carries only the interpreter's path. Needs PyPI (torch's CUDA wheels: ~6 GB, a few minutes).
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
req="$here/python-requirements.txt"
env_dir="${FLOW_PYTHON_ENV:-${XDG_CACHE_HOME:-$HOME/.cache}/flow/python-env}"
stamp="$env_dir/.flow-requirements.sha256"
imports="import numpy, gymnasium, mujoco, h5py, torch, d3rlpy"

say() { echo "python-env: $*" >&2; }
die() {
    echo "python-env: error: $*" >&2
    exit 2
}

[ -f "$req" ] || die "$req: missing"
want="$(sha256sum "$req" | cut -d' ' -f1)"
py="$env_dir/bin/python"

if [ -x "$py" ] && [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
    say "checking $env_dir"
    if "$py" -c "$imports" >/dev/null 2>&1; then
        say "ok"
        echo "$py"
        exit 0
    fi
    say "the packages do not import; installing again"
fi

if [ ! -x "$py" ]; then
    if [ -e "$env_dir" ] && [ -n "$(ls -A "$env_dir" 2>/dev/null)" ] && [ ! -f "$env_dir/pyvenv.cfg" ]; then
        die "$env_dir exists and is not a virtual environment; remove it or set FLOW_PYTHON_ENV"
    fi
    base=""
    for cand in "${FLOW_PYTHON_BASE:-}" python3.11 python3; do
        [ -n "$cand" ] || continue
        command -v "$cand" >/dev/null 2>&1 || continue
        if "$cand" -c 'import sys, venv; sys.exit(sys.version_info[:2] != (3, 11))' 2>/dev/null; then
            base="$cand"
            break
        fi
    done
    [ -n "$base" ] || die "needs Python 3.11 with the venv module (python3.11, or set FLOW_PYTHON_BASE)"
    say "creating $env_dir with $(command -v "$base")"
    mkdir -p "$(dirname "$env_dir")"
    "$base" -m venv --clear "$env_dir" >&2
fi

rm -f "$stamp"
start=$(date +%s)
say "installing $(grep -cv '^\s*\(#\|$\)' "$req") pinned packages from $req"
"$py" -m pip install --no-input --disable-pip-version-check --quiet -r "$req" >&2
"$py" -m pip check >&2 || die "pip check failed in $env_dir"
"$py" -c "$imports" >&2 || die "the packages do not import in $env_dir"
echo "$want" >"$stamp.tmp"
mv "$stamp.tmp" "$stamp"
say "installed in $(($(date +%s) - start)) s, $(du -sh "$env_dir" | cut -f1) on disk"
echo "$py"
