#!/usr/bin/env python3
"""Markdown tables and ratios for bench/compare.sh, from the JSON lines of one invocation.

usage: compare_summary.py train FLOW_TRAIN.jsonl TORCH_TRAIN.jsonl
       compare_summary.py engine FLOW_ENGINE.jsonl SNAKEMAKE_RESULTS.jsonl
"""
import json, math, statistics as st, sys


def lines(path):
    out = []
    for l in open(path):
        l = l.strip()
        if l.startswith("{"):
            out.append(json.loads(l))
    return out


def train(flow_path, torch_path):
    flow = {r["case"]: r for r in lines(flow_path) if "case" in r}
    meta = next(r["meta"] for r in lines(flow_path) if "meta" in r)
    torch = lines(torch_path)
    n_rows, n_trajs = meta["train_transitions"], meta["train_trajectories"]

    def tcase(alg, hidden, epochs):
        for r in torch:
            if r.get("alg") == alg and r.get("hidden") == hidden and r.get("epochs") == epochs:
                return r
        return None

    def tdiag(r):
        return st.median(i.get("diag_s", 0.0) for i in r["infos"])

    print(f"train half: {n_trajs} trajectories, {n_rows} transitions (flow f64 ReLU, torch "
          f"{torch[0].get('torch', '?')} f32 GELU; torch times include per-epoch diagnostics, "
          "the 'w/o diag.' column subtracts them)\n")
    print("| training | flow s | torch s | torch s w/o diag. | torch / flow | w/o diag. / flow | optimiser steps (both) |")
    print("|---|---:|---:|---:|---:|---:|---:|")

    def row(name, f, t, td, steps):
        print(f"| {name} | {f:.4f} | {t:.3f} | {td:.3f} | {t / f:.1f}x | {td / f:.1f}x | {steps} |")

    for h in (32, 64, 128):
        for ep in (15, 25):
            f = flow.get(f"bc [{h},{h}] {ep}")
            t = tcase("bc", [h, h], ep)
            if f and t:
                row(f"BC [{h},{h}] {ep} epochs, batch 16, lr 1e-3", f["median_s"], t["median_s"],
                    t["median_s"] - tdiag(t), f["steps"])
    f, t = flow.get("pois [64,64] 15"), tcase("pois", [64, 64], 15)
    if f and t:
        row("POIS [64,64] 15 full-batch epochs, lr 1e-4", f["median_s"], t["median_s"], t["median_s"] - tdiag(t), 15)
    f, tb, tp = flow.get("bc_pois [64,64] 15+15"), tcase("bc_pretrain", [64, 64], 15), tcase("pois", [64, 64], 15)
    if f and tb and tp:
        t = tb["median_s"] + tp["median_s"]
        td = t - tdiag(tb) - tdiag(tp)
        print(f"| BC+POIS [64,64] 15+15 (flow BC phase: batch 64, lr 1e-4; torch: batch 16, lr 1e-3) | "
              f"{f['median_s']:.4f} | {t:.3f} | {td:.3f} | {t / f['median_s']:.1f}x | {td / f['median_s']:.1f}x | "
              f"flow {f['steps']}, torch {15 * math.ceil(n_rows / 16) + 15} |")
    f, fb, t = flow.get("bc_mini_pois [64,64] 15+15"), flow.get("bc_mini_pois bc phase"), tcase("bc+minipois", [64, 64], 15)
    if f and fb and t:
        i = t["infos"][0]
        flow_mini = f["median_s"] - fb["median_s"]
        flow_steps = 15 * math.ceil(n_trajs / 4)
        torch_mini = i["minipois_phase_s"] - i["minipois_diag_s"]
        print(f"| BC+mini-POIS [64,64] 15+15, whole training (different step counts) | {f['median_s']:.4f} | "
              f"{t['median_s']:.3f} | {t['median_s'] - i['diag_s']:.3f} | {t['median_s'] / f['median_s']:.1f}x | "
              f"{(t['median_s'] - i['diag_s']) / f['median_s']:.1f}x | flow {f['steps']}, torch {15 * math.ceil(n_rows / 16) + i['steps']} |")
        fs, ts = flow_mini / flow_steps, torch_mini / i["steps"]
        print(f"| mini-POIS phase, per step (4 trajectories; flow 4 drawn ids, torch 4 row-sampled ids) | "
              f"{fs * 1e3:.4f} ms | - | {ts * 1e3:.3f} ms | - | {ts / fs:.1f}x | flow {flow_steps}, torch {i['steps']} |")


def engine(flow_path, sm_path):
    flow = lines(flow_path)
    sm = lines(sm_path)

    def med(rows, H, label, key="wall_s"):
        v = [r[key] for r in rows if r["H"] == H and r["label"] == label and r.get("rc", 0) == 0]
        return (st.median(v), len(v)) if v else (None, 0)

    def ran(rows, H, label, key):
        v = [r.get(key) or 0 for r in rows if r["H"] == H and r["label"] == label]
        return max(v) if v else 0

    print("| H | tasks flow / snakemake | phase | flow s | snakemake s | snakemake / flow | flow ms per task run | snakemake ms per task run |")
    print("|---:|---|---|---:|---:|---:|---:|---:|")
    for H in sorted({r["H"] for r in flow}):
        ft = ran(flow, H, "cold_j2", "ran")
        stasks = next((r["tasks"] for r in sm if r["H"] == H), None)
        for name, fl, sl in (("plan (empty cache / dry run)", "plan_cold", "plan_dry"),
                             ("cold run", "cold_j2", "cold"),
                             ("no-op rerun", "noop_run", "noop_run"),
                             ("no-op plan / dry run", "noop_plan", "noop_dry"),
                             ("+10% AH pairs", "incr_run", "incr_run")):
            (f, nf), (s, ns) = med(flow, H, fl), med(sm, H, sl)
            fr = ran(flow, H, fl, "ran")
            sr = ran(sm, H, sl, "outputs_written")
            fms = f"{1e3 * f / fr:.2f}" if f and fr else "-"
            sms = f"{1e3 * s / sr:.2f}" if s and sr else "-"
            ratio = f"{s / f:.1f}x" if f and s else "-"
            fs = f"{f:.3f} (n={nf})" if f is not None else "-"
            ss = f"{s:.3f} (n={ns})" if s is not None else "-"
            print(f"| {H} | {ft} / {stasks} | {name} | {fs} | {ss} | {ratio} | {fms} | {sms} |")
        (j1, _), (j2, _) = med(flow, H, "cold_j1"), med(flow, H, "cold_j2")
        if j1 and j2:
            print(f"\nH={H}: flow cold --jobs 1 {j1:.3f} s, --jobs 2 {j2:.3f} s: {j1 / j2:.2f}x; "
                  f"{1e3 * j1 / ft:.2f} vs {1e3 * j2 / ft:.2f} ms per task (wall)\n")


if __name__ == "__main__":
    {"train": train, "engine": engine}[sys.argv[1]](*sys.argv[2:])
