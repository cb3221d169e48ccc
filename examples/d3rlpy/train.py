#!/usr/bin/env python3
"""d3rlpy's continuous BCQ as your own algorithm: a `command` pair of flow.

flow runs, in a fresh work folder holding a copy of this file:

    {python} train.py --train {train} --policy {policy} --seed {seed32} --threads {threads} ...

`--train` is the training subset as a NumPy archive (`observations`, `actions`, `rewards`,
`next_observations`, `terminals`, `timeouts`, `episode_lengths`, `env`; see
docs/continuous-protocol.md); `--policy` is where the trained policy goes, here a d3rlpy
learnable (`LearnableBase.save`). flow's worker scores it by FQE and rolls it out.
Everything random is seeded with `--seed`, so the same task gives the same bytes.
"""

import argparse
import contextlib
import io


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--train", required=True, help="the training subset (.npz)")
    ap.add_argument("--policy", required=True, help="where to write the policy")
    ap.add_argument("--seed", type=int, required=True, help="a 32-bit seed")
    ap.add_argument("--threads", type=int, default=1, help="torch's threads")
    ap.add_argument("--steps", type=int, default=100, help="gradient steps")
    ap.add_argument("--width", type=int, default=64, help="width of the actor's two hidden layers")
    ap.add_argument("--lr", type=float, default=1e-3, help="the actor's learning rate")
    ap.add_argument("--batch", type=int, default=100, help="transitions per step")
    ap.add_argument("--action-samples", type=int, default=10, help="BCQ's n_action_samples")
    args = ap.parse_args()

    import numpy as np
    import torch

    torch.set_num_threads(args.threads)
    torch.use_deterministic_algorithms(True)
    with contextlib.redirect_stderr(io.StringIO()):  # d3rlpy's `import gym` notice
        import d3rlpy
    d3rlpy.seed(args.seed)

    d = np.load(args.train)
    dataset = d3rlpy.dataset.MDPDataset(
        observations=d["observations"],
        actions=d["actions"],
        rewards=d["rewards"],
        terminals=d["terminals"],
        timeouts=d["timeouts"],
    )
    bcq = d3rlpy.algos.BCQConfig(
        actor_encoder_factory=d3rlpy.models.VectorEncoderFactory([args.width, args.width]),
        actor_learning_rate=args.lr,
        batch_size=args.batch,
        n_action_samples=args.action_samples,
    ).create(device="cpu:0")
    bcq.fit(
        dataset,
        n_steps=args.steps,
        n_steps_per_epoch=args.steps,
        logger_adapter=d3rlpy.logging.NoopAdapterFactory(),
        show_progress=False,
    )
    bcq.save(args.policy)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
