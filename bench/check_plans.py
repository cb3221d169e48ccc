#!/usr/bin/env python3
"""Checks the task counts of pipeline files: `flow plan FILE --json` must hold
H x (2K + M + 1) train tasks (K RRS splits and their swaps, the M-fold CV trains, one
retrain on all data; M = 0 without an M-fold partition) and H distinct AH pairs.

Usage: python3 bench/check_plans.py [--flow target/release/flow] FILE:H ...
Exits 1 if a count differs.
"""
import collections
import json
import subprocess
import sys

import re


def expected_subsets(path):
    text = open(path).read()
    k = int(re.search(r"repeats:\s*(\d+)", text).group(1))
    cv = re.search(r"cv:\s*\[([^\]]*)\]", text)
    folds = [int(x) for x in cv.group(1).split(",") if x.strip()] if cv else []
    m = sum(f for f in folds if f != 2)
    return k, m, 2 * k + m + 1


def main(argv):
    flow = "target/release/flow"
    if argv[:1] == ["--flow"]:
        flow, argv = argv[1], argv[2:]
    ok = True
    for arg in argv:
        path, h = arg.rsplit(":", 1)
        h = int(h)
        out = subprocess.run([flow, "plan", path, "--json"], capture_output=True, text=True)
        if out.returncode != 0:
            print(f"{path}: flow plan failed:\n{out.stderr}")
            ok = False
            continue
        plan = json.loads(out.stdout)
        stages = collections.Counter(t["stage"] for t in plan["tasks"])
        train = [t for t in plan["tasks"] if t["stage"] == "train"]
        ahs = {t["ah"] for t in train}
        k, m, per = expected_subsets(path)
        want = h * per
        good = len(train) == want and len(ahs) == h
        ok &= good
        print(
            f"{'ok  ' if good else 'FAIL'} {path}: {len(ahs)} AH pairs (want {h}), "
            f"{len(train)} train tasks (want {h} x (2x{k} + {m} + 1) = {want}); "
            f"stages {dict(sorted(stages.items()))}; total {plan['counts']['total']}"
        )
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
