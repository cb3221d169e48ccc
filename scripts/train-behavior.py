#!/usr/bin/env python3
"""Train a Hopper-v5 behaviour policy online with d3rlpy's SAC and export its actor.

The `medium` dataset of the continuous pipelines needs a behaviour policy at about one third
of an expert's return (an expert SAC reaches about 3,300 on Hopper, so the target is about
1,100). This script trains SAC online from a fixed seed, evaluates the exported actor every
`--eval-every` steps over 10 seeded episodes (seeds 10000..10009), and stops at the first
evaluation whose mean return reaches `--target`, or past `--max-seconds` of wall time, or at
`--max-steps`. The latest evaluated actor is written at every evaluation; at the end it is
evaluated again over `--final-episodes` episodes (seeds 0..) and the summary appended to the
curve. The actor is written as the continuous
protocol's JSON MLP (docs/continuous-protocol.md, "Policy files"); the evaluation runs that
very file through the same numpy forward pass the worker uses, so what is measured is what
is shipped. The learning curve is written beside it as TSV.

    <venv python> scripts/train-behavior.py --out pipelines/behavior/hopper-medium.json

Run it with the interpreter printed by scripts/python-env.sh. Deterministic for a given seed
on one machine and thread count (torch CPU kernels may differ across machines).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time


def parse_args() -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--env", default="Hopper-v5")
    p.add_argument("--out", required=True, help="the JSON MLP policy file to write")
    p.add_argument("--curve", help="learning-curve TSV (default: OUT with .curve.tsv)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--max-steps", type=int, default=200_000)
    p.add_argument("--start-steps", type=int, default=5_000, help="uniform random actions first")
    p.add_argument("--eval-every", type=int, default=5_000)
    p.add_argument("--target", type=float, default=1100.0, help="stop at this eval mean return")
    p.add_argument("--actor", default="64,64", help="actor hidden units")
    p.add_argument("--critic", default="256,256", help="critic hidden units")
    p.add_argument("--max-seconds", type=float, default=3300.0, help="stop at the first eval past this wall time")
    p.add_argument("--final-episodes", type=int, default=20)
    p.add_argument("--threads", type=int, default=1)
    return p.parse_args()


def set_threads(n: int) -> None:
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[var] = str(n)


def export_actor(sac, action_low, action_high) -> dict:
    """The SAC actor's deterministic action tanh(mu(encoder(s))) as the protocol's JSON MLP."""
    import torch

    policy = sac.impl.modules.policy
    layers = []
    mods = list(policy._encoder._layers)
    for i, m in enumerate(mods):
        if isinstance(m, torch.nn.Linear):
            nxt = mods[i + 1] if i + 1 < len(mods) else None
            if not isinstance(nxt, torch.nn.ReLU):
                raise RuntimeError(f"unexpected encoder layout: {policy._encoder}")
            layers.append((m, "relu"))
    layers.append((policy._mu, "linear"))
    out = []
    for lin, act in layers:
        w = lin.weight.detach().cpu().numpy().astype("float64")
        b = lin.bias.detach().cpu().numpy().astype("float64")
        out.append(
            {
                "weight": [[round(float(x), 8) for x in row] for row in w],
                "bias": [round(float(x), 8) for x in b],
                "activation": act,
            }
        )
    return {
        "kind": "mlp",
        "layers": out,
        "output": "tanh",
        "action_low": [float(x) for x in action_low],
        "action_high": [float(x) for x in action_high],
    }


def mlp_act(spec: dict, obs):
    import numpy as np

    h = np.asarray(obs, dtype=np.float64)
    for layer in spec["_np"]:
        w, b, act = layer
        h = w @ h + b
        if act == "relu":
            h = np.maximum(h, 0.0)
        elif act == "tanh":
            h = np.tanh(h)
    low, high = spec["_low"], spec["_high"]
    return low + (np.tanh(h) + 1.0) * 0.5 * (high - low)


def load_mlp(text: str) -> dict:
    import numpy as np

    spec = json.loads(text)
    spec["_np"] = [
        (np.array(l["weight"], dtype=np.float64), np.array(l["bias"], dtype=np.float64), l["activation"])
        for l in spec["layers"]
    ]
    spec["_low"] = np.array(spec["action_low"], dtype=np.float64)
    spec["_high"] = np.array(spec["action_high"], dtype=np.float64)
    return spec


def evaluate(env_id: str, spec: dict, episodes: int, seed: int) -> tuple[list[float], list[int]]:
    import gymnasium

    env = gymnasium.make(env_id)
    returns, lengths = [], []
    for i in range(episodes):
        obs, _ = env.reset(seed=seed + i)
        total, n, done = 0.0, 0, False
        while not done:
            obs, r, term, trunc, _ = env.step(mlp_act(spec, obs).astype("float32"))
            total += float(r)
            n += 1
            done = term or trunc
        returns.append(total)
        lengths.append(n)
    env.close()
    return returns, lengths


def main() -> int:
    args = parse_args()
    set_threads(args.threads)
    import numpy as np
    import torch

    torch.set_num_threads(args.threads)
    torch.set_num_interop_threads(args.threads)
    import d3rlpy
    import gymnasium
    from d3rlpy.dataset import TransitionMiniBatch

    d3rlpy.seed(args.seed)
    torch.use_deterministic_algorithms(True)
    hidden = lambda s: [int(x) for x in s.split(",")]  # noqa: E731
    sac = d3rlpy.algos.SACConfig(
        actor_encoder_factory=d3rlpy.models.VectorEncoderFactory(hidden(args.actor)),
        critic_encoder_factory=d3rlpy.models.VectorEncoderFactory(hidden(args.critic)),
        batch_size=256,
    ).create(device="cpu:0")
    env = gymnasium.make(args.env)
    env.action_space.seed(args.seed)
    obs_dim = env.observation_space.shape[0]
    act_dim = env.action_space.shape[0]
    low, high = env.action_space.low, env.action_space.high
    if not (np.all(low == -1.0) and np.all(high == 1.0)):
        raise SystemExit(f"{args.env}: actions not in [-1, 1]; this script does not scale them")
    sac.create_impl((obs_dim,), act_dim)

    cap = args.max_steps
    o_buf = np.zeros((cap, obs_dim), np.float32)
    a_buf = np.zeros((cap, act_dim), np.float32)
    r_buf = np.zeros((cap, 1), np.float32)
    n_buf = np.zeros((cap, obs_dim), np.float32)
    t_buf = np.zeros((cap, 1), np.float32)
    one = np.ones((256, 1), np.float32)
    rng = np.random.default_rng(args.seed)

    curve_path = args.curve or (os.path.splitext(args.out)[0] + ".curve.tsv")
    curve = ["step\tepisodes\teval_mean\teval_min\teval_max\twall_s"]
    t0 = time.time()
    obs, _ = env.reset(seed=args.seed)
    episodes = 0
    best = None
    spec_text = None
    for step in range(1, cap + 1):
        if step <= args.start_steps:
            act = env.action_space.sample()
        else:
            act = sac.sample_action(obs[None].astype(np.float32))[0]
        nobs, r, term, trunc, _ = env.step(act)
        i = step - 1
        o_buf[i], a_buf[i], r_buf[i, 0], n_buf[i], t_buf[i, 0] = obs, act, r, nobs, float(term)
        obs = nobs
        if term or trunc:
            episodes += 1
            obs, _ = env.reset()
        if step > args.start_steps:
            idx = rng.integers(0, step, size=256)
            batch = TransitionMiniBatch(
                observations=o_buf[idx],
                actions=a_buf[idx],
                rewards=r_buf[idx],
                next_observations=n_buf[idx],
                next_actions=a_buf[idx],
                terminals=t_buf[idx],
                intervals=one,
                transitions=[],
            )
            sac.update(batch)
        if step % args.eval_every == 0:
            text = json.dumps(export_actor(sac, low, high), separators=(",", ":"))
            rets, _ = evaluate(args.env, load_mlp(text), 10, 10_000)
            mean = float(np.mean(rets))
            line = f"{step}\t{episodes}\t{mean:.1f}\t{min(rets):.1f}\t{max(rets):.1f}\t{time.time() - t0:.0f}"
            curve.append(line)
            print(line, file=sys.stderr, flush=True)
            with open(curve_path + ".tmp", "w") as f:
                f.write("\n".join(curve) + "\n")
            os.replace(curve_path + ".tmp", curve_path)
            if best is None or mean > best[0]:
                best = (mean, step)
            spec_text = text
            write_text(args.out, spec_text + "\n")  # the latest evaluated actor, kept if stopped
            if mean >= args.target or time.time() - t0 >= args.max_seconds:
                break
    wall = time.time() - t0
    rets, lens = evaluate(args.env, load_mlp(spec_text), args.final_episodes, 0)
    summary = (
        f"# final: step {step}, {args.final_episodes} episodes seeds 0..{args.final_episodes - 1}: "
        f"mean return {np.mean(rets):.1f} (min {min(rets):.1f}, max {max(rets):.1f}), "
        f"mean length {np.mean(lens):.0f}; wall {wall:.0f} s; target {args.target}; "
        f"best eval {best[0]:.1f} at step {best[1]}"
    )
    curve.append(summary)
    print(summary, file=sys.stderr)
    with open(curve_path + ".tmp", "w") as f:
        f.write("\n".join(curve) + "\n")
    os.replace(curve_path + ".tmp", curve_path)
    write_text(args.out, spec_text + "\n")
    return 0


def write_text(path: str, text: str) -> None:
    with open(path + ".tmp", "w") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(path + ".tmp", path)


if __name__ == "__main__":
    sys.exit(main())
