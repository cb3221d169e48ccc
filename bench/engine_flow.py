#!/usr/bin/env python3
"""flow's side of the engine comparison in bench/compare.sh: plan, cold run (--jobs 1 and
2), no-op rerun and the +10% AH incremental run of bench/ssr_shape.py pipelines, each under
/usr/bin/time; one JSON line per measurement on stdout.

usage: engine_flow.py FLOW H H2 S RUNS WORKDIR
"""
import json, os, re, shutil, subprocess, sys

flow, H, H2, S, runs, work = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5]), sys.argv[6]
here = os.path.dirname(os.path.abspath(__file__))
shutil.rmtree(work, ignore_errors=True)
os.makedirs(work)
name = f"ssr-shape-h{H}"
for h, f in ((H, "p.yaml"), (H2, "p2.yaml")):
    with open(os.path.join(work, f), "w") as out:
        subprocess.run([sys.executable, f"{here}/ssr_shape.py", str(h), str(S), "--name", name], stdout=out, check=True)


def measure(label, args, cache, extra=None):
    tfile = os.path.join(work, "time.txt")
    p = subprocess.run(["/usr/bin/time", "-f", "%e %M", "-o", tfile, flow] + args + ["--cache", cache],
                       cwd=work, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    wall, rss = open(tfile).read().split()[-2:]
    m = re.search(r"(\d+) tasks: (\d+) cached, (\d+) run, (\d+) failed", p.stdout)
    m2 = re.search(r"(\d+) tasks: (\d+) cached, (\d+) pending", p.stdout)
    rec = dict(engine="flow", H=H, S=S, label=label, rc=p.returncode, wall_s=float(wall),
               maxrss_mb=round(int(rss) / 1024, 1),
               tasks=int((m or m2).group(1)) if (m or m2) else None,
               ran=int(m.group(3)) if m else 0, **(extra or {}))
    if p.returncode != 0:
        print(p.stdout[-2000:], file=sys.stderr)
    print(json.dumps(rec), flush=True)


c = os.path.join(work, "cache")
for r in range(runs):
    shutil.rmtree(c, ignore_errors=True)
    measure("plan_cold", ["plan", "p.yaml"], c)
for jobs in (1, 2):
    for r in range(runs):
        shutil.rmtree(c, ignore_errors=True)
        shutil.rmtree(os.path.join(work, "results"), ignore_errors=True)
        measure(f"cold_j{jobs}", ["-q", "run", "p.yaml", "--out", "results", "-j", str(jobs)], c, {"jobs": jobs})
for r in range(runs):
    measure("noop_run", ["-q", "run", "p.yaml", "--out", "results", "-j", "2"], c)
    measure("noop_plan", ["plan", "p.yaml"], c)
snap = os.path.join(work, "cache.snap")
shutil.copytree(c, snap)
for r in range(runs):
    shutil.rmtree(c)
    shutil.copytree(snap, c)
    measure("incr_run", ["-q", "run", "p2.yaml", "--out", "results", "-j", "2"], c, {"H_new": H2})
