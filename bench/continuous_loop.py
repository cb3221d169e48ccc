"""The loop a user would write without flow, for bench/continuous-small.yaml (issue 23 item 9).

Plain d3rlpy, one process, one thing after another, nothing cached: read the episodes flow
generated (`flow export KEY --out FILE`, the episodes format of docs/continuous-protocol.md),
make 3 random halves of the episodes (RRS, as flow's `rrs: {repeats: 3}`, the same counts,
not the same draws), train d3rlpy's BCQ for every (pair, train half), fit d3rlpy's FQE on
every valid half, then for the selectors the pipeline lists:

- one-split: the pair with the best FQE estimate on the first split;
- rrs-3: the pair with the best mean FQE estimate over the 3 splits;
- oracle: the pair whose policy retrained on all data has the best true value.

oracle needs every pair retrained on all data and rolled out, so the loop retrains every pair
(as flow does for that selector), and rolls each one out `--rollouts` episodes (episode i
resets with seed + i, the same seeds for every policy, as flow's truth task).

The hyperparameters are flow's for the pipeline (stages/src/stage/gym/train.rs, fqe.rs):
BCQConfig(actor_encoder_factory=VectorEncoderFactory(hidden), actor_learning_rate=lr,
batch_size=100, n_action_samples=10), 200 steps; FQEConfig(learning_rate=1e-4,
batch_size=100, gamma=0.99, encoder_factory=VectorEncoderFactory([256, 256])), 200 steps;
torch on one thread (flow's default `threads: 1`). Training uses d3rlpy's own `fit` on an
`MDPDataset`, as a user would, not flow's worker.

    python bench/continuous_loop.py EPISODES_FILE [--add-pair] [--json OUT]

It prints the wall time and the trainings, FQE fits and rollouts it performed.
"""

import argparse
import json
import os
import struct
import sys
import time

T0 = time.perf_counter()

PAIRS = [([64, 64], 1e-3), ([64, 64], 1e-4)]
EXTRA_PAIR = ([64, 64], 3e-4)  # --add-pair: the third learning rate


def parse_args():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("episodes", help="an episodes file (flow export of the dataset task)")
    ap.add_argument("--add-pair", action="store_true", help="one more AH pair: BCQ [64, 64] at lr 3e-4")
    ap.add_argument("--repeats", type=int, default=3, help="RRS splits (default 3)")
    ap.add_argument("--steps", type=int, default=200, help="BCQ gradient steps (default 200)")
    ap.add_argument("--action-samples", type=int, default=10, help="BCQ n_action_samples (default 10)")
    ap.add_argument("--fqe-steps", type=int, default=200, help="FQE gradient steps (default 200)")
    ap.add_argument("--rollouts", type=int, default=10, help="rollouts a true value (default 10)")
    ap.add_argument("--max-steps", type=int, default=1000, help="a rollout's step limit (default 1000)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--threads", type=int, default=1, help="torch threads (default 1, as flow's)")
    ap.add_argument("--json", help="write the counts, times and choices here")
    return ap.parse_args()


args = parse_args()
for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ[var] = str(args.threads)

import contextlib  # noqa: E402
import io  # noqa: E402

import gymnasium  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
    import d3rlpy  # noqa: E402  (its old-gym import notice)

import logging  # noqa: E402

import structlog  # noqa: E402

# d3rlpy logs every fit's config through structlog; NoopAdapterFactory only drops the files.
structlog.configure(wrapper_class=structlog.make_filtering_bound_logger(logging.WARNING))
torch.set_num_threads(args.threads)
T_IMPORT = time.perf_counter() - T0


def read_episodes(path):
    """The episodes format of docs/continuous-protocol.md."""
    with open(path, "rb") as f:
        raw = f.read()
    if raw[:8] != b"FLOWEPS1":
        sys.exit(f"{path}: not an episodes file")
    (h,) = struct.unpack("<Q", raw[8:16])
    head = json.loads(raw[16 : 16 + h])
    T, od, ad = head["steps"], head["obs_dim"], head["act_dim"]
    off = 16 + h

    def take(n, shape):
        nonlocal off
        a = np.frombuffer(raw, dtype="<f4", count=n, offset=off).reshape(shape)
        off += 4 * n
        return a

    obs = take(T * od, (T, od))
    act = take(T * ad, (T, ad))
    rew = take(T, (T,))
    nxt = take(T * od, (T, od))
    return head, obs, act, rew, nxt


def mdp(head, obs, act, rew, ids):
    """The episodes `ids` as a d3rlpy MDPDataset (terminals and timeouts as the header says)."""
    lens = [e["len"] for e in head["episodes"]]
    starts = np.concatenate([[0], np.cumsum(lens)[:-1]])
    parts, s0 = [], []
    for i in ids:
        s, n = starts[i], lens[i]
        term = np.zeros(n, np.float32)
        tout = np.zeros(n, np.float32)
        if head["episodes"][i]["terminal"]:
            term[-1] = 1.0
        else:
            tout[-1] = 1.0
        parts.append((obs[s : s + n], act[s : s + n], rew[s : s + n], term, tout))
        s0.append(obs[s])
    o, a, r, t, u = (np.concatenate([p[k] for p in parts]) for k in range(5))
    ds = d3rlpy.dataset.MDPDataset(observations=o, actions=a, rewards=r, terminals=t, timeouts=u)
    return ds, np.asarray(s0, np.float32)


QUIET = dict(logger_adapter=d3rlpy.logging.NoopAdapterFactory(), show_progress=False)


def train(ds, hidden, lr, seed):
    d3rlpy.seed(seed)
    bcq = d3rlpy.algos.BCQConfig(
        actor_encoder_factory=d3rlpy.models.VectorEncoderFactory(hidden_units=hidden),
        actor_learning_rate=lr,
        batch_size=100,
        n_action_samples=args.action_samples,
    ).create(device="cpu:0")
    bcq.fit(ds, n_steps=args.steps, n_steps_per_epoch=args.steps, **QUIET)
    return bcq


def fqe_estimate(bcq, ds, s0, seed):
    d3rlpy.seed(seed)
    cfg = d3rlpy.ope.FQEConfig(
        learning_rate=1e-4,
        batch_size=100,
        gamma=0.99,
        encoder_factory=d3rlpy.models.VectorEncoderFactory(hidden_units=[256, 256]),
    )
    fqe = d3rlpy.ope.FQE(algo=bcq, config=cfg, device="cpu:0")
    fqe.fit(ds, n_steps=args.fqe_steps, n_steps_per_epoch=args.fqe_steps, **QUIET)
    return float(np.mean(fqe.predict_value(s0, bcq.predict(s0))))


def rollout(bcq, env_id, seed):
    env = gymnasium.make(env_id, max_episode_steps=args.max_steps)
    low, high = env.action_space.low, env.action_space.high
    returns = []
    for i in range(args.rollouts):
        obs, _ = env.reset(seed=seed + i)
        total = 0.0
        while True:
            a = np.clip(bcq.predict(np.asarray(obs, np.float32)[None])[0], low, high)
            obs, r, term, trunc, _ = env.step(a.astype(env.action_space.dtype))
            total += float(r)
            if term or trunc:
                break
        returns.append(total)
    env.close()
    return float(np.mean(returns))


def main():
    head, obs, act, rew, _ = read_episodes(args.episodes)
    pairs = PAIRS + ([EXTRA_PAIR] if args.add_pair else [])
    n = len(head["episodes"])
    n_valid = min(max(round(n * 0.5), 1), max(n - 1, 1))
    rng = np.random.default_rng(args.seed)
    splits = []
    for _ in range(args.repeats):
        perm = rng.permutation(n)
        splits.append((sorted(perm[n_valid:]), sorted(perm[:n_valid])))
    halves = [(mdp(head, obs, act, rew, tr), mdp(head, obs, act, rew, va)) for tr, va in splits]
    counts = {"trainings": 0, "fqe_fits": 0, "rollout_sets": 0}
    times = {"train": 0.0, "fqe": 0.0, "rollout": 0.0}
    seed = args.seed
    estimates = []
    for hidden, lr in pairs:
        row = []
        for (tr, _), (va, s0) in halves:
            seed += 1
            t = time.perf_counter()
            bcq = train(tr, hidden, lr, seed)
            times["train"] += time.perf_counter() - t
            counts["trainings"] += 1
            t = time.perf_counter()
            row.append(fqe_estimate(bcq, va, s0, seed))
            times["fqe"] += time.perf_counter() - t
            counts["fqe_fits"] += 1
        estimates.append(row)
    all_ds, _ = mdp(head, obs, act, rew, range(n))
    truths = []
    for hidden, lr in pairs:  # oracle needs every pair's all-data policy and true value
        seed += 1
        t = time.perf_counter()
        bcq = train(all_ds, hidden, lr, seed)
        times["train"] += time.perf_counter() - t
        counts["trainings"] += 1
        t = time.perf_counter()
        truths.append(rollout(bcq, head["env"], 10_000))
        times["rollout"] += time.perf_counter() - t
        counts["rollout_sets"] += 1
    label = [f"bcq{{hidden={h},lr={lr:g}}}" for h, lr in pairs]
    pick = {
        "one-split": int(np.argmax([r[0] for r in estimates])),
        "rrs-3": int(np.argmax([np.mean(r) for r in estimates])),
        "oracle": int(np.argmax(truths)),
    }
    wall = time.perf_counter() - T0
    out = {
        "pairs": len(pairs),
        **counts,
        "wall_s": round(wall, 2),
        "import_s": round(T_IMPORT, 2),
        **{f"{k}_s": round(v, 2) for k, v in times.items()},
        "selection": {k: {"ah": label[i], "true_value": round(truths[i], 2)} for k, i in pick.items()},
        "estimates": {label[i]: [round(e, 4) for e in r] for i, r in enumerate(estimates)},
    }
    print(
        f"plain loop: {len(pairs)} pairs, {counts['trainings']} trainings, {counts['fqe_fits']} FQE fits, "
        f"{counts['rollout_sets']} rollout sets of {args.rollouts} in {wall:.1f} s wall "
        f"(imports {T_IMPORT:.1f} s, train {times['train']:.1f} s, FQE {times['fqe']:.1f} s, "
        f"rollouts {times['rollout']:.1f} s)"
    )
    for k, v in out["selection"].items():
        print(f"  {k}: {v['ah']} true value {v['true_value']}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)


main()
