#!/usr/bin/env python3
"""Costs of the continuous worker's parts, for bench/continuous-costs.md.

    <venv python> scripts/bench-continuous.py [--steps 300] [--threads 1] [--kernels native|portable] [--bcq-samples N] [--digest]

Uses stages/python/flow_worker.py's own functions in this process: a random Hopper-v5
dataset from `generate`'s episode loop, then timed d3rlpy updates of BCQ, CQL and AWAC at the
paper's policy sizes (d3rlpy's default batch sizes), FQE updates, and rollouts. `--kernels
native` (the worker's default) runs MKL's and ATen's fastest kernels for this CPU;
`portable` sets MKL_CBWR=COMPATIBLE and ATEN_CPU_CAPABILITY=default, the same kernels on
every x86 CPU.
Prints one JSON object on stdout. `--digest` adds a hash of the trained parameters, to
compare bits between thread counts and kernel settings.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.dont_write_bytecode = True  # no __pycache__ in the checkout
sys.path.insert(0, os.path.join(HERE, "..", "stages", "python"))

PAPER = {
    "bcq": [[512, 512], [64, 64]],
    "cql": [[256, 256, 256], [64, 64, 64]],
    "awac": [[256, 256, 256, 256], [64, 64, 64, 64]],
}


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--steps", type=int, default=300)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--kernels", choices=("native", "portable"), default="native")
    p.add_argument("--bcq-samples", type=int, help="BCQ's n_action_samples (d3rlpy default 100)")
    p.add_argument("--episodes", type=int, default=500, help="random Hopper episodes to generate")
    p.add_argument("--rollout-steps", type=int, default=5000)
    p.add_argument("--only", help="comma-separated parts: generate,train,fqe,rollout")
    p.add_argument("--algos", default="bcq,cql,awac")
    p.add_argument("--digest", action="store_true")
    args = p.parse_args()
    if args.kernels == "portable":
        os.environ["MKL_CBWR"] = "COMPATIBLE"
        os.environ["ATEN_CPU_CAPABILITY"] = "default"
    import flow_worker as fw

    fw.set_threads(args.threads)
    torch, d3rlpy = fw.init_torch(0, args.threads)
    import numpy as np

    parts = set((args.only or "generate,train,fqe,rollout").split(","))
    out = {
        "threads": args.threads,
        "kernels": args.kernels,
        "bcq_n_action_samples": args.bcq_samples or 100,
        "MKL_CBWR": os.environ.get("MKL_CBWR"),
        "ATEN_CPU_CAPABILITY": os.environ.get("ATEN_CPU_CAPABILITY"),
        "torch_capability": torch.backends.cpu.get_cpu_capability(),
        "steps": args.steps,
    }

    env = fw.make_env("Hopper-v5", 1000)
    t, c = time.perf_counter(), time.process_time()
    cols, lens, terms, returns = fw.run_episodes(env, None, args.episodes, 0, True)
    dt, dc = time.perf_counter() - t, time.process_time() - c
    od, ad = env.observation_space.shape[0], env.action_space.shape[0]
    obs, act, rew, nxt = (np.asarray(c, dtype=np.float32) for c in cols)
    eps = fw.Episodes("Hopper-v5", obs.reshape(-1, od), act.reshape(-1, ad), rew, nxt.reshape(-1, od), lens, terms)
    if "generate" in parts:
        out["generate"] = {
            "episodes": args.episodes,
            "steps": eps.steps,
            "mean_return": round(float(np.mean(returns)), 2),
            "mean_length": round(float(np.mean(lens)), 1),
            "seconds": round(dt, 2),
            "env_steps_per_s": round(eps.steps / dt),
            "env_steps_per_cpu_s": round(eps.steps / dc),
        }

    class Req:
        path = "bench"

        def bad(self, field, message):
            return fw.BadInput("bench", field, message)

    def timed(learner, batch_size, seed):
        batches = fw.Batches(eps, seed)
        for _ in range(10):
            learner.update(batches.sample(batch_size))
        t, c = time.perf_counter(), time.process_time()
        for _ in range(args.steps):
            learner.update(batches.sample(batch_size))
        wall, cpu = time.perf_counter() - t, time.process_time() - c
        return {"steps_per_s": round(args.steps / wall, 2), "steps_per_cpu_s": round(args.steps / cpu, 2)}

    def digest(modules):
        h = hashlib.sha256()
        for name, prm in sorted(modules.named_parameters()):
            h.update(prm.detach().cpu().numpy().tobytes())
        return h.hexdigest()[:16]

    trained = None
    if "train" in parts or "fqe" in parts or "rollout" in parts:
        out["train"] = {}
        for algo, sizes in PAPER.items():
            if algo not in args.algos.split(",") and algo != "bcq":
                continue
            for hidden in sizes if "train" in parts else sizes[1:] if algo == "bcq" else []:
                d3rlpy.seed(0)
                params = {"actor_hidden": hidden, "actor_learning_rate": 1e-3}
                if algo == "bcq" and args.bcq_samples:
                    params["n_action_samples"] = args.bcq_samples
                cfg = fw.build_config(algo, params, Req(), {})
                learner = cfg.create(device="cpu:0")
                learner.create_impl((od,), ad)
                row = {"batch_size": cfg.batch_size, **timed(learner, cfg.batch_size, 0)}
                if args.digest:
                    row["digest"] = digest(learner.impl.modules.policy)
                out["train"][f"{algo} {hidden}"] = row
                if algo == "bcq" and hidden == [64, 64]:
                    trained = learner
    if "fqe" in parts:
        d3rlpy.seed(0)
        cfg = fw.build_config("fqe", {}, Req(), {"gamma": 0.99})
        fqe = d3rlpy.ope.FQE(algo=trained, config=cfg, device="cpu:0")
        fqe.create_impl((od,), ad)
        out["fqe"] = {"batch_size": cfg.batch_size, "hidden": "d3rlpy default [256, 256]", **timed(fqe, cfg.batch_size, 1)}
        if args.digest:
            out["fqe"]["digest"] = digest(fqe.impl.modules.q_funcs)
    if "rollout" in parts:
        pol = fw.D3Policy("bench", trained)
        n = 0
        t, c = time.perf_counter(), time.process_time()
        i = 0
        while n < args.rollout_steps:
            _, lens_, _, _ = fw.run_episodes(env, pol, 1, 1000 + i, False)
            n += lens_[0]
            i += 1
        out["rollout"] = {"policy": "d3rlpy BCQ [64, 64]", "steps": n, "steps_per_s": round(n / (time.perf_counter() - t)), "steps_per_cpu_s": round(n / (time.process_time() - c))}
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
