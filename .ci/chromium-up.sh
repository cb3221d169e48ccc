#!/usr/bin/env bash
# Headless Chromium for the report page test (tests/cli/report.rs), from Debian's packages.
set -euo pipefail
if command -v chromium >/dev/null 2>&1; then
    exit 0
fi
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
apt-get install -y --no-install-recommends chromium
