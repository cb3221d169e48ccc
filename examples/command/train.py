#!/usr/bin/env python3
"""Count-based behaviour cloning for flow's `command` algorithm (pure Python, no numpy).

Reads flow's train JSON, estimates pi(a | o) = (n(o, a) + s) / (n(o) + A s) with
smoothing s = --smoothing, and writes the policy JSON flow expects. Observations with no
data (or with s = 0 and n(o) = 0) get the uniform row. See README.md for the protocol.
"""

import argparse
import json
import random
import sys


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--train", required=True, help="flow's train JSON")
    ap.add_argument("--policy", required=True, help="where to write the policy JSON")
    ap.add_argument("--smoothing", type=float, default=1.0,
                    help="additive pseudo-count per action (>= 0)")
    ap.add_argument("--seed", type=int, default=0,
                    help="random seed (unused: counting is deterministic)")
    args = ap.parse_args()
    if args.smoothing < 0:
        sys.exit("--smoothing must be non-negative")
    random.seed(args.seed)

    with open(args.train) as f:
        data = json.load(f)
    n_obs, n_actions = data["n_obs"], data["n_actions"]
    if n_obs is None:
        sys.exit("this script only handles tabular domains")

    counts = [[0.0] * n_actions for _ in range(n_obs)]
    for traj in data["trajectories"]:
        for step in traj["steps"]:
            counts[step["obs"]][step["action"]] += 1.0

    probs = []
    for row in counts:
        total = sum(row) + n_actions * args.smoothing
        if total > 0:
            probs.append([(c + args.smoothing) / total for c in row])
        else:
            probs.append([1.0 / n_actions] * n_actions)

    with open(args.policy, "w") as f:
        json.dump({"n_obs": n_obs, "n_actions": n_actions, "probs": probs}, f)
    print(f"cloned {sum(map(sum, counts)):.0f} decisions into {n_obs} rows", file=sys.stderr)


if __name__ == "__main__":
    main()
