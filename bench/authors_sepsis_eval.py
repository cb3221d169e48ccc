#!/usr/bin/env python3
"""Evaluate flow's Sepsis policies with the SSR authors' own simulator (issue 24, item 2a).

flow's true value of a Sepsis policy is exact dynamic programming on its model of the
simulator (stages/src/sim/sepsis/, stages/src/sim/truth.rs). The authors' repository
(StanfordAI4HI/Split-select-retrain) values a policy with `evaluate_policy` in
envs/sepsis/create_behavior_policy.py: `np.random.seed(1998)`, then
`DataGenerator().simulate(5000, 20, policy, policy_idx_type, output_state_idx_type='full',
p_diabetes=0.2)`, the mean undiscounted return of the 5000 trajectories. This script does
exactly that, with their code, on flow's policies, and prints their Monte-Carlo value and
its standard error beside flow's exact value for the same policy.

It never imports create_behavior_policy.py (that file imports a `cf` module and a pickle
path that are not in their repository); it calls `DataGenerator.simulate` the same way.

Usage (from the repository root; numpy is the only dependency, so the project's
environment, `$(bash scripts/python-env.sh | tail -1)`, runs it):

    git clone https://github.com/StanfordAI4HI/Split-select-retrain /some/dir/ssr-authors
    flow run pipelines/sepsis.yaml                      # fills .flow/ and results/
    python bench/authors_sepsis_eval.py --authors /some/dir/ssr-authors \\
        --pipeline pipelines/sepsis.yaml --selectors all --all-trained \\
        --named behavior --named optimal --check-behavior --sample-rounds 3

What it evaluates (any mix, in this order):

  --named NAME           a flow named policy (`behavior`, `optimal`, `noisy-optimal`,
                         `uniform`, `no-treatment`; epsilon --epsilon, default 0.05). Its
                         exact value comes from `flow env value ENV --policy NAME`; its table
                         from `flow env sample sepsis-mdp --policy NAME` (--sample
                         trajectories, default 200000, flow's maximum, in --sample-rounds
                         samples of seeds --sample-seed, +1, ...: their logged action
                         probabilities give the policy's row at every full state they visit;
                         see "Coverage" below).
  --pipeline FILE        a pipeline already run with this cache (--cache, default .flow).
                         The script reads `flow plan FILE --json` for task keys, then
    --selectors S,..|all   each selector's deployed policy: the `retrain` task's artifact
                         names the deployed training (`policy_task`, retrain seed 0) and its
                         exact value (`true_values[0]`);
    --ah AH              one AH pair's all-data training (label `train AH on all`) and its
                         exact value (the artifact of `truth of AH on all`), repeatable;
    --all-trained        every all-data training of the pipeline.
  --policy FILE[=VALUE]  a policy file written by `flow export TRAIN_KEY --out FILE`, with
                         flow's exact value if you have it (e.g. `flow export TRUTH_KEY`).

Policy files are stages/src/data/policy.rs's JSON, `{"table": {"n_obs", "n_actions",
"probs"}}`: 144 rows (Sepsis-POMDP: hr*48 + bp*16 + o2*8 + abx*4 + vaso*2 + vent) or 1440
rows (Sepsis-MDP: diab*720 + hr*240 + bp*80 + o2*40 + gl*8 + abx*4 + vaso*2 + vent),
actions 4*abx + 2*vent + vaso (stages/src/sim/sepsis/state.rs). The script maps each flow
index to the authors' through their own `State.get_state_idx` ('proj_obs' for 144 rows,
'full' for 1440) and their action index through `Action.get_action_idx`, and says whether
the mapping is the identity. A 144-row table is simulated with policy_idx_type 'proj_obs',
a 1440-row one with 'full' (what evaluate_policy's default and their behaviour policy use).

--check-behavior compares flow's behaviour policy (sampled as for --named) with the
authors' own full-state behaviour table, marginalized_005_policy.npz inside their
envs/sepsis/ens_ope.zip, row by row, and evaluates that table too; flow's exact value of
it comes from a throwaway pipeline (in a temporary folder, with its own cache) whose one AH
pair is a `command` that copies the table as its policy.

flow is run as --flow (default target/release/flow). One policy takes 10-20 s (5000
trajectories of their pure-Python simulator); a named policy adds its samples.

Coverage: a table rebuilt from a sample has rows only at the states the sample visited
(unvisited rows are set uniform). After each simulation the script counts the authors'
steps taken at a state whose row was not known; the column `unknown` must be 0 for the
value to be that of flow's policy (it is reported, never hidden).

Columns: flow's exact value; the authors' MC value (their evaluate_policy's first number)
+- its standard error (sd of the 5000 returns / sqrt(5000); their second number, the sd of
every reward cell, is printed as `their sd`); the difference in standard errors; `ok` when
|difference| <= 3 SE. `--csv FILE` writes the same rows. Exit 2 on bad input.

Their DataGenerator imports tqdm (only to wrap a loop with the bar disabled); without
tqdm installed the script provides a pass-through stand-in, so numpy suffices.
"""

import argparse
import csv
import io
import json
import math
import os
import subprocess
import sys
import tempfile
import types
import zipfile

import numpy as np

N_TRAJECTORIES = 5000
N_STEPS = 20
SEED = 1998
P_DIABETES = 0.2
N_OBS, N_FULL, N_ACTIONS = 144, 1440, 8


class InputError(Exception):
    """Bad input: reported with exit code 2."""


def load_authors(path):
    """Imports the authors' sepsisSimDiabetes package from their checkout at `path`."""
    pkg_dir = os.path.join(path, "envs", "sepsis")
    if not os.path.isfile(os.path.join(pkg_dir, "sepsisSimDiabetes", "DataGenerator.py")):
        raise InputError(
            f"{path}: not a checkout of StanfordAI4HI/Split-select-retrain "
            "(no envs/sepsis/sepsisSimDiabetes/DataGenerator.py)"
        )
    try:
        import tqdm  # noqa: F401  (their DataGenerator imports tqdm_notebook)
    except ImportError:
        stub = types.ModuleType("tqdm")
        stub.tqdm_notebook = lambda it, **_kw: it
        sys.modules["tqdm"] = stub
    sys.path.insert(0, pkg_dir)
    from sepsisSimDiabetes.Action import Action
    from sepsisSimDiabetes.DataGenerator import DataGenerator
    from sepsisSimDiabetes.State import State

    return types.SimpleNamespace(
        Action=Action, DataGenerator=DataGenerator, State=State, pkg_dir=pkg_dir
    )


def flow_obs_levels(i):
    """flow's POMDP observation index -> (hr, bp, o2, abx, vaso, vent)."""
    return (i // 48, i // 16 % 3, i // 8 % 2, i // 4 % 2, i // 2 % 2, i % 2)


def flow_full_levels(i):
    """flow's full index -> (diab, hr, bp, o2, gl, abx, vaso, vent)."""
    return (i // 720, i // 240 % 3, i // 80 % 3, i // 40 % 2, i // 8 % 5, i // 4 % 2, i // 2 % 2, i % 2)


def index_maps(au):
    """flow -> authors row and action permutations, through the authors' State/Action."""
    obs = np.empty(N_OBS, dtype=int)
    for i in range(N_OBS):
        hr, bp, o2, abx, vaso, vent = flow_obs_levels(i)
        s = au.State(state_categs=[hr, bp, o2, 2, abx, vaso, vent], diabetic_idx=0)
        obs[i] = s.get_state_idx("proj_obs")
    full = np.empty(N_FULL, dtype=int)
    for i in range(N_FULL):
        diab, hr, bp, o2, gl, abx, vaso, vent = flow_full_levels(i)
        s = au.State(state_categs=[hr, bp, o2, gl, abx, vaso, vent], diabetic_idx=diab)
        full[i] = s.get_state_idx("full")
    act = np.empty(N_ACTIONS, dtype=int)
    for a in range(N_ACTIONS):
        # flow: 4*abx + 2*vent + vaso
        act_obj = au.Action(action_idx=0)
        act_obj.antibiotic, act_obj.ventilation, act_obj.vasopressors = a >> 2 & 1, a >> 1 & 1, a & 1
        act[a] = act_obj.get_action_idx()
    for name, perm, n in (("observation", obs, N_OBS), ("full-state", full, N_FULL), ("action", act, N_ACTIONS)):
        if sorted(perm.tolist()) != list(range(n)):
            raise InputError(f"the {name} index map from flow to the authors is not a permutation")
    return obs, full, act


def to_authors(table, known, maps):
    """A flow table (rows x 8) -> (authors' table, its known mask, policy_idx_type)."""
    obs, full, act = maps
    rows = table.shape[0]
    if rows == N_OBS:
        perm, idx_type = obs, "proj_obs"
    elif rows == N_FULL:
        perm, idx_type = full, "full"
    else:
        raise InputError(f"a Sepsis policy has {N_OBS} or {N_FULL} rows, this one {rows}")
    out = np.empty_like(table)
    out_known = np.empty_like(known)
    out[np.ix_(perm, act)] = table
    out_known[perm] = known
    return out, out_known, idx_type


def authors_evaluate(au, policy, idx_type):
    """Their evaluate_policy, line for line, plus the per-trajectory returns and visits."""
    np.random.seed(SEED)
    dgen = au.DataGenerator()
    states, actions, lengths, rewards, diab, _tx, _r, _d = dgen.simulate(
        N_TRAJECTORIES,
        N_STEPS,
        policy=policy,
        policy_idx_type=idx_type,
        output_state_idx_type="full",
        p_diabetes=P_DIABETES,
        use_tqdm=False,
    )
    value = sum(sum(rewards))[0] / N_TRAJECTORIES  # their expression
    their_sd = float(np.std(rewards.flatten()))
    returns = rewards.sum(axis=1)[:, 0]
    se = float(returns.std(ddof=1) / math.sqrt(N_TRAJECTORIES))
    acted = states[:, :N_STEPS, 0][actions[:, :, 0] >= 0]  # full states where an action was drawn
    return float(value), se, their_sd, acted


def visited_rows(au, acted, idx_type):
    """The policy rows the simulation read: full states -> the policy's index type."""
    if idx_type == "full":
        return acted
    row = {int(s): au.State(state_idx=int(s), idx_type="full").get_state_idx(idx_type) for s in np.unique(acted)}
    return np.array([row[int(s)] for s in acted], dtype=int)


def read_policy_json(path):
    """stages/src/data/policy.rs's JSON -> (rows x 8 array, all-known mask)."""
    try:
        with open(path) as f:
            doc = json.load(f)
    except (OSError, json.JSONDecodeError) as e:
        raise InputError(f"{path}: {e}") from e
    t = doc.get("table") if isinstance(doc, dict) else None
    if not isinstance(t, dict):
        raise InputError(f"{path}: not a tabular flow policy (expected {{\"table\": {{...}}}})")
    try:
        n_obs, n_act, probs = int(t["n_obs"]), int(t["n_actions"]), t["probs"]
    except (KeyError, TypeError, ValueError) as e:
        raise InputError(f"{path}: field table.{e} missing or malformed") from e
    if n_act != N_ACTIONS or len(probs) != n_obs * n_act:
        raise InputError(f"{path}: table.probs holds {len(probs)} values for {n_obs} x {n_act}")
    table = np.asarray(probs, dtype=float).reshape(n_obs, n_act)
    if np.any(np.abs(table.sum(axis=1) - 1) > 1e-6):
        raise InputError(f"{path}: a row of table.probs does not sum to 1")
    return table, np.ones(n_obs, dtype=bool)


class Flow:
    """The flow binary and its cache."""

    def __init__(self, binary, cache):
        self.binary, self.cache = binary, cache

    def run(self, *args):
        cmd = [self.binary, "--quiet", "--color", "never", *args]
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode != 0:
            raise InputError(f"`{' '.join(cmd)}` failed ({r.returncode}): {r.stderr.strip()}")
        return r.stdout

    def export(self, key, tmpdir):
        out = os.path.join(tmpdir, key[:16] + ".json")
        self.run("export", key, "--cache", self.cache, "--out", out)
        return out

    def named_value(self, env, name, epsilon):
        text = self.run("env", "value", env, "--policy", name, "--epsilon", str(epsilon))
        nums = [w for w in text.replace("=", " ").replace(":", " ").split() if _is_float(w)]
        if not nums:
            raise InputError(f"`flow env value {env} --policy {name}` printed no number: {text!r}")
        return float(nums[-1])

    def named_table(self, name, epsilon, trajectories, seeds, tmpdir, au=None):
        """A named policy's full-state rows, from the action probabilities it logs in one
        sample per seed (their union; a state logged differently by two samples is an error)."""
        table = np.full((N_FULL, N_ACTIONS), 1.0 / N_ACTIONS)
        known = np.zeros(N_FULL, dtype=bool)
        for seed in seeds:
            out = os.path.join(tmpdir, f"sample-{name}-{seed}.csv")
            self.run(
                "env", "sample", "sepsis-mdp", "--policy", name, "--epsilon", str(epsilon),
                "--trajectories", str(trajectories), "--seed", str(seed), "--out", out,
            )
            t, k = read_ssr_full_csv(out, au)
            os.remove(out)
            both = known & k
            if np.any(np.abs(table[both] - t[both]) > 1e-9):
                raise InputError(f"flow env sample --policy {name}: two seeds logged different rows")
            known |= k
            table[k] = t[k]
        return table, known

    def exact_of_table(self, table, tmpdir):
        """flow's exact value of any table: a throwaway pipeline whose one AH pair is a
        `command` that copies the table as its policy (its own cache, under tmpdir)."""
        env = "sepsis-pomdp" if table.shape[0] == N_OBS else "sepsis-mdp"
        d = tempfile.mkdtemp(dir=tmpdir)
        with open(os.path.join(d, "table.json"), "w") as f:
            json.dump({"n_obs": table.shape[0], "n_actions": N_ACTIONS, "probs": table.tolist()}, f)
        with open(os.path.join(d, "pipeline.yaml"), "w") as f:
            f.write(
                "name: authors-table\nseed: 0\n"
                f"dataset: {{env: {env}, trajectories: 20, behavior: {{policy: behavior, epsilon: 0.05}}}}\n"
                "splits: {rrs: {repeats: 1, valid_fraction: 0.5}}\n"
                "algorithms:\n  - algo: command\n"
                "    params: {command: 'cp {script} {policy}', script: table.json}\n"
                "ope: wis\nselectors: [oracle]\ntruth: exact\n"
            )
        pipe = os.path.join(d, "pipeline.yaml")
        cache = os.path.join(d, ".flow")
        self.run("run", pipe, "--cache", cache, "--out", os.path.join(d, "results"), "--jobs", "1")
        plan = json.loads(self.run("plan", pipe, "--cache", cache, "--json"))
        truth = [t for t in plan["tasks"] if t["stage"] == "truth" and t["label"].endswith(" on all")]
        if len(truth) != 1:
            raise InputError(f"the throwaway pipeline {pipe} has {len(truth)} all-data truth tasks")
        out = os.path.join(d, "truth.json")
        self.run("export", truth[0]["key"], "--cache", cache, "--out", out)
        with open(out) as f:
            return json.load(f)


def _is_float(w):
    try:
        float(w)
        return True
    except ValueError:
        return False


def read_ssr_full_csv(path, au=None):
    """An SSR full-state CSV -> (1440 x 8 table indexed by State_id, known mask).

    A state logged twice with different probabilities is an error. With `au`, each state's
    State_id is decoded with the authors' State and checked against its level columns."""
    table = np.full((N_FULL, N_ACTIONS), 1.0 / N_ACTIONS)
    known = np.zeros(N_FULL, dtype=bool)
    levels = ["hr_state", "sysbp_state", "oxygen_state", "glucose_state", "diabetes_idx",
              "antibiotic_state", "vaso_state", "vent_state"]
    seen = {}
    with open(path, newline="") as f:
        rows = csv.reader(f)
        header = next(rows, None) or []
        try:
            i_s, i_a = header.index("State_id"), header.index("Action_taken")
            i_p = [header.index(f"beh_p_{a}") for a in range(N_ACTIONS)]
            i_l = [header.index(c) for c in levels]
        except ValueError as e:
            raise InputError(f"{path}:1: {e} (not an SSR full-state CSV)") from e
        for line, row in enumerate(rows, start=2):
            try:
                if float(row[i_a]) < 0 or float(row[i_s]) < 0:
                    continue
                s = int(float(row[i_s]))
                probs = tuple(row[i] for i in i_p)
                if s in seen:
                    if seen[s] != probs:
                        raise InputError(f"{path}:{line}: State_id {s} logged two different action distributions")
                    continue
                seen[s] = probs
                table[s] = [float(x) for x in probs]
                known[s] = True
                want = [int(float(row[i])) for i in i_l]
            except (IndexError, ValueError) as e:
                raise InputError(f"{path}:{line}: a field is missing or malformed ({e})") from e
            if au is not None:
                st = au.State(state_idx=s, idx_type="full")
                got = [int(v) for v in (st.hr_state, st.sysbp_state, st.percoxyg_state, st.glucose_state,
                                        st.diabetic_idx, st.antibiotic_state, st.vaso_state, st.vent_state)]
                if got != want:
                    raise InputError(f"{path}:{line}: State_id {s} decodes to {got}, the row says {want}")
    return table, known


def evaluate_row(au, maps, label, table, known, truth, note=""):
    pol, pol_known, idx_type = to_authors(table, known, maps)
    value, se, their_sd, acted = authors_evaluate(au, pol, idx_type)
    rows = visited_rows(au, acted, idx_type)
    unknown = int(np.sum(~pol_known[rows]))
    row = {
        "policy": label, "rows": table.shape[0], "flow_exact": truth, "authors_mc": value,
        "se": se, "their_sd": their_sd, "unknown": unknown, "note": note,
    }
    if truth is not None:
        row["z"] = (value - truth) / se if se > 0 else (0.0 if value == truth else math.inf)
        row["ok"] = abs(row["z"]) <= 3
    print_row(row)
    return row


HEADER = "| policy | rows | flow exact | authors' MC ± SE | their sd | (MC - exact) / SE | within 3 SE | unknown |"


def print_row(r):
    fx = "-" if r["flow_exact"] is None else f"{r['flow_exact']:.4f}"
    z = "-" if "z" not in r else f"{r['z']:+.2f}"
    ok = "-" if "ok" not in r else ("yes" if r["ok"] else "**no**")
    print(f"| {r['policy']} | {r['rows']} | {fx} | {r['authors_mc']:.4f} ± {r['se']:.4f} | "
          f"{r['their_sd']:.4f} | {z} | {ok} | {r['unknown']} |", flush=True)


def pipeline_specs(flow, args, tmpdir):
    """(label, policy file, flow exact value) for the pipeline's requested policies, one
    per distinct training (a deployed policy is an all-data training: the label names the
    selectors that deployed it)."""
    plan = json.loads(flow.run("plan", args.pipeline, "--cache", flow.cache, "--json"))
    by_label = {(t["stage"], t["label"]): t for t in plan["tasks"]}
    by_key = {t["key"]: t for t in plan["tasks"]}
    pending = [t["label"] for t in plan["tasks"] if t["status"] != "cached"]
    if pending:
        raise InputError(f"{args.pipeline}: {len(pending)} tasks not cached in {flow.cache} "
                         f"(first: {pending[0]}); run `flow run {args.pipeline}` first")
    picked = {}  # train key -> [AH, flow's exact value, selectors that deployed it]

    def add(key, truth, selector=None):
        ah = by_key[key]["ah"] if key in by_key else key[:16]
        entry = picked.setdefault(key, [ah, truth, []])
        if abs(entry[1] - truth) > 1e-12:
            raise InputError(f"{args.pipeline}: two exact values for training {key[:16]}: {entry[1]}, {truth}")
        if selector:
            entry[2].append(selector)

    if args.selectors:
        wanted = None if args.selectors == "all" else args.selectors.split(",")
        found = set()
        for t in plan["tasks"]:
            if t["stage"] != "retrain":
                continue
            sel = t["label"].removeprefix("retrain ").removesuffix(" choice on all")
            if wanted is not None and sel not in wanted:
                continue
            with open(flow.export(t["key"], tmpdir)) as f:
                r = json.load(f)
            add(r["policy_task"], r["true_values"][0], sel)
            found.add(sel)
        missing = set(wanted or []) - found
        if missing:
            raise InputError(f"{args.pipeline}: no retrain task for selector(s) {sorted(missing)}")
    ahs = list(args.ah)
    if args.all_trained:
        ahs += sorted(t["ah"] for (stage, label), t in by_label.items()
                      if stage == "train" and label == f"train {t['ah']} on all")
    for ah in ahs:
        train = by_label.get(("train", f"train {ah} on all"))
        truth = by_label.get(("truth", f"truth of {ah} on all"))
        if train is None or truth is None:
            raise InputError(f"{args.pipeline}: no all-data training of AH `{ah}` (labels as in `flow plan --json`)")
        with open(flow.export(truth["key"], tmpdir)) as f:
            add(train["key"], json.load(f))
    specs = []
    for key, (ah, truth, sels) in picked.items():
        label = f"`{ah}`" + (f" (deployed by {', '.join(sels)})" if sels else "")
        specs.append((label, flow.export(key, tmpdir), truth))
    return specs


def check_behavior(au, maps, flow, args, tmpdir):
    """flow's behaviour rows against the authors' marginalized_005_policy.npz."""
    zpath = os.path.join(au.pkg_dir, "ens_ope.zip")
    try:
        with zipfile.ZipFile(zpath) as z:
            theirs = np.load(io.BytesIO(z.read("ens_ope/marginalized_005_policy.npz")))["policy"]
    except (OSError, KeyError, zipfile.BadZipFile) as e:
        raise InputError(f"{zpath}: cannot read ens_ope/marginalized_005_policy.npz: {e}") from e
    ours, known = flow.named_table("behavior", 0.05, args.sample, args.seeds, tmpdir, au)
    mine, mine_known, _ = to_authors(ours, known, maps)
    differ = mine_known & (np.abs(mine - theirs).max(axis=1) > 1e-9)
    obs = [au.State(state_idx=int(i), idx_type="full").get_state_idx("proj_obs") for i in range(N_FULL)]
    n_obs = len({obs[i] for i in np.flatnonzero(mine_known)})
    n_obs_differ = len({obs[i] for i in np.flatnonzero(differ)})
    diff = np.abs(mine - theirs)[mine_known]
    print(f"behaviour check: flow's `behavior` (epsilon 0.05) against the authors' marginalized_005_policy.npz "
          f"at the {int(mine_known.sum())} full states ({n_obs} observations) flow's sample visited: "
          f"{int(differ.sum())} rows ({n_obs_differ} observations) differ, max |difference| {diff.max():.3g}",
          flush=True)
    return theirs, float(diff.max())


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--authors", required=True, help="a checkout of StanfordAI4HI/Split-select-retrain")
    ap.add_argument("--flow", default=os.path.join("target", "release", "flow"), help="the flow binary")
    ap.add_argument("--cache", default=os.environ.get("FLOW_CACHE", ".flow"))
    ap.add_argument("--pipeline")
    ap.add_argument("--selectors", help="comma-separated selectors, or `all`")
    ap.add_argument("--ah", action="append", default=[])
    ap.add_argument("--all-trained", action="store_true")
    ap.add_argument("--named", action="append", default=[])
    ap.add_argument("--env", default="sepsis-pomdp", choices=["sepsis-pomdp", "sepsis-mdp"],
                    help="the env of --named's exact value")
    ap.add_argument("--epsilon", type=float, default=0.05)
    ap.add_argument("--sample", type=int, default=200000, help="trajectories sampled to tabulate a named policy")
    ap.add_argument("--sample-seed", type=int, default=1, help="seed of the first sample")
    ap.add_argument("--sample-rounds", type=int, default=1, help="samples (seeds --sample-seed, +1, ...) pooled per named policy")
    ap.add_argument("--policy", action="append", default=[], help="FILE[=VALUE]")
    ap.add_argument("--check-behavior", action="store_true")
    ap.add_argument("--csv")
    args = ap.parse_args(argv)
    if (args.selectors or args.ah or args.all_trained) and not args.pipeline:
        raise InputError("--selectors, --ah and --all-trained need --pipeline")

    if args.sample < 1 or args.sample_rounds < 1:
        raise InputError("--sample and --sample-rounds must be positive")
    args.seeds = range(args.sample_seed, args.sample_seed + args.sample_rounds)
    au = load_authors(args.authors)
    maps = index_maps(au)
    ident = all(np.array_equal(m, np.arange(len(m))) for m in maps)
    print(f"index map flow -> authors (proj_obs 144, full 1440, actions 8): "
          f"{'the identity' if ident else 'a permutation (applied)'}")
    print(f"authors' evaluate_policy: seed {SEED}, {N_TRAJECTORIES} trajectories, {N_STEPS} steps, "
          f"p_diabetes {P_DIABETES}\n", flush=True)
    flow = Flow(args.flow, args.cache)
    results = []
    with tempfile.TemporaryDirectory() as tmpdir:
        theirs = None
        if args.check_behavior:
            theirs, _ = check_behavior(au, maps, flow, args, tmpdir)
            print()
        print(HEADER)
        print("|---|---|---|---|---|---|---|---|", flush=True)
        for name in args.named:
            table, known = flow.named_table(name, args.epsilon, args.sample, args.seeds, tmpdir, au)
            truth = flow.named_value(args.env, name, args.epsilon)
            results.append(evaluate_row(au, maps, f"flow named `{name}` ({args.env})", table, known, truth))
        if theirs is not None:
            truth = flow.exact_of_table(theirs, tmpdir)
            results.append(evaluate_row(au, maps, "the authors' behaviour table (marginalized_005_policy.npz)", theirs,
                                        np.ones(N_FULL, dtype=bool), truth))
        specs = pipeline_specs(flow, args, tmpdir) if args.pipeline else []
        for spec in args.policy:
            path, _, v = spec.partition("=")
            specs.append((os.path.basename(path), path, float(v) if v else None))
        for label, path, truth in specs:
            table, known = read_policy_json(path)
            results.append(evaluate_row(au, maps, label, table, known, truth))
    judged = [r for r in results if "ok" in r]
    bad = [r for r in judged if not r["ok"]]
    print(f"\n{len(judged) - len(bad)} of {len(judged)} policies agree within 3 SE")
    if args.csv:
        keys = ["policy", "rows", "flow_exact", "authors_mc", "se", "their_sd", "z", "ok", "unknown", "note"]
        with open(args.csv, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=keys)
            w.writeheader()
            for r in results:
                w.writerow({k: r.get(k, "") for k in keys})
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except InputError as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
