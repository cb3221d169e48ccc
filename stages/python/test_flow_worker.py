"""Tests of flow_worker.py, every verb on tiny inputs. Run with the environment's interpreter:

    <venv python> -m unittest stages/python/test_flow_worker.py

Each test runs the worker as flow does, a subprocess with a request file, and checks the exit
code, the files and, for bad input, the FLOW-ERROR line.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import shutil
import struct
import subprocess
import sys
import tempfile
import unittest

import h5py
import numpy as np

WORKER = os.path.join(os.path.dirname(os.path.abspath(__file__)), "flow_worker.py")
TMP = None


def setUpModule():
    global TMP
    TMP = tempfile.mkdtemp(prefix="flow-worker-test-")


def tearDownModule():
    shutil.rmtree(TMP, ignore_errors=True)


def path(name):
    return os.path.join(TMP, name)


def run(verb, request=None, name=None, inproc=False):
    """Runs the worker as flow does, a subprocess (or, for the quick bad-input cases, its
    main() in this process); returns (exit code, stderr, parsed FLOW-ERROR or None, stdout)."""
    args = [sys.executable, WORKER, verb]
    if request is not None:
        req = path(name or f"{verb}-request.json")
        with open(req, "w") as f:
            json.dump(request, f)
        args.append(req)
    if inproc:
        sys.dont_write_bytecode = True  # no __pycache__ in the checkout
        sys.path.insert(0, os.path.dirname(WORKER))
        import flow_worker

        buf = io.StringIO()
        with contextlib.redirect_stderr(buf):
            rc = flow_worker.main(args[1:])
        p = subprocess.CompletedProcess(args, rc, "", buf.getvalue())
    else:
        p = subprocess.run(args, capture_output=True, text=True, timeout=300)
    err = None
    lines = p.stderr.strip().splitlines()
    if lines and lines[-1].startswith("FLOW-ERROR "):
        err = json.loads(lines[-1][len("FLOW-ERROR ") :])
    return p.returncode, p.stderr, err, p.stdout


def read_bytes(p):
    with open(p, "rb") as f:
        return f.read()


def header(p):
    data = read_bytes(p)
    assert data[:8] == b"FLOWEPS1"
    (n,) = struct.unpack("<Q", data[8:16])
    return json.loads(data[16 : 16 + n]), data[16 + n :]


_EPISODES = {}


def random_episodes():
    """A shared tiny Hopper dataset: 4 random episodes of at most 30 steps."""
    if "p" not in _EPISODES:
        p = path("random.eps")
        req = {"env": "Hopper-v5", "policy": "random", "episodes": 4, "max_steps": 30, "seed": 11, "out": p}
        rc, err, _, _ = run("generate", req, "shared-gen.json")
        assert rc == 0, err
        _EPISODES["p"] = p
    return _EPISODES["p"]


def mlp_file(name, obs_dim=11, act_dim=3, seed=0):
    rng = np.random.default_rng(seed)
    spec = {
        "kind": "mlp",
        "layers": [
            {"weight": (0.3 * rng.standard_normal((8, obs_dim))).tolist(), "bias": [0.0] * 8, "activation": "relu"},
            {"weight": (0.3 * rng.standard_normal((act_dim, 8))).tolist(), "bias": [0.1] * act_dim, "activation": "linear"},
        ],
        "output": "tanh",
        "action_low": [-1.0] * act_dim,
        "action_high": [1.0] * act_dim,
    }
    p = path(name)
    with open(p, "w") as f:
        json.dump(spec, f)
    return p


class Probe(unittest.TestCase):
    def test_probe_prints_versions(self):
        rc, err, _, out = run("probe")
        self.assertEqual(rc, 0, err)
        v = json.loads(out.strip().splitlines()[-1])
        for k in ("python", "numpy", "gymnasium", "mujoco", "h5py", "torch", "d3rlpy"):
            self.assertIsInstance(v[k], str, k)


class Generate(unittest.TestCase):
    def test_random_is_seeded_and_deterministic(self):
        req = {"env": "Hopper-v5", "policy": "random", "episodes": 3, "max_steps": 20, "seed": 5, "out": path("g1.eps")}
        self.assertEqual(run("generate", req)[0], 0)
        run("generate", dict(req, out=path("g2.eps")))
        self.assertEqual(read_bytes(path("g1.eps")), read_bytes(path("g2.eps")))
        run("generate", dict(req, seed=6, out=path("g3.eps")))
        self.assertNotEqual(read_bytes(path("g1.eps")), read_bytes(path("g3.eps")))
        h, body = header(path("g1.eps"))
        self.assertEqual((h["env"], h["obs_dim"], h["act_dim"]), ("Hopper-v5", 11, 3))
        self.assertEqual(sum(e["len"] for e in h["episodes"]), h["steps"])
        self.assertEqual(len(body), 4 * h["steps"] * (11 + 3 + 1 + 11))
        for e in h["episodes"]:
            self.assertTrue(e["terminal"] or e["len"] == 20)
        # within an episode next_observations[t] == observations[t + 1]
        T = h["steps"]
        a = np.frombuffer(body, "<f4")
        obs = a[: T * 11].reshape(T, 11)
        nxt = a[T * 15 :].reshape(T, 11)
        n0 = h["episodes"][0]["len"]
        np.testing.assert_array_equal(nxt[: n0 - 1], obs[1:n0])

    def test_policy_file_with_noise(self):
        pol = mlp_file("gen-pol.json")
        req = {"env": "Hopper-v5", "policy": {"file": pol}, "episodes": 2, "max_steps": 15, "seed": 1, "noise": 0.1, "out": path("gp1.eps")}
        rc, err, _, _ = run("generate", req)
        self.assertEqual(rc, 0, err)
        run("generate", dict(req, out=path("gp2.eps")))
        self.assertEqual(read_bytes(path("gp1.eps")), read_bytes(path("gp2.eps")))

    def test_unknown_env_and_field(self):
        req = {"env": "NoSuchEnv-v0", "policy": "random", "episodes": 1, "max_steps": 5, "seed": 1, "out": path("x.eps")}
        rc, _, err, _ = run("generate", req, inproc=True)
        self.assertEqual(rc, 2)
        self.assertEqual(err["field"], "env")
        rc, _, err, _ = run("generate", dict(req, env="Hopper-v5", colour="red"), inproc=True)
        self.assertEqual((rc, err["field"]), (2, "colour"))
        self.assertFalse(os.path.exists(path("x.eps")))


class Import(unittest.TestCase):
    def d4rl(self, name, n=40, drop=None, **override):
        rng = np.random.default_rng(0)
        term = np.zeros(n, bool)
        tout = np.zeros(n, bool)
        term[9] = True
        tout[24] = True
        data = {
            "observations": rng.standard_normal((n, 11)),
            "actions": rng.uniform(-1, 1, (n, 3)),
            "rewards": rng.standard_normal(n),
            "terminals": term,
            "timeouts": tout,
        }
        data.update(override)
        p = path(name)
        with h5py.File(p, "w") as f:
            for k, v in data.items():
                if k != drop:
                    f[k] = v
        return p

    def imp(self, file, fmt, env="Hopper-v5", inproc=False, **extra):
        out = path(os.path.basename(file) + ".eps")
        req = {"file": file, "format": fmt, "env": env, "out": out}
        req.update(extra)
        rc, stderr, err, _ = run("import", req, os.path.basename(file) + ".req.json", inproc)
        return rc, err, out, stderr

    def test_d4rl_episodes(self):
        rc, err, out, stderr = self.imp(self.d4rl("ok.hdf5"), "d4rl")
        self.assertEqual(rc, 0, stderr)
        h, _ = header(out)
        # terminal at 9 (10 steps), timeout at 24 (15 steps, last dropped: no successor),
        # trailing 15 steps cut timeout-style (last dropped too)
        self.assertEqual([(e["len"], e["terminal"]) for e in h["episodes"]], [(10, True), (14, False), (14, False)])

    def test_d4rl_with_next_observations_keeps_every_step(self):
        rng = np.random.default_rng(1)
        p = self.d4rl("next.hdf5", next_observations=rng.standard_normal((40, 11)))
        rc, err, out, stderr = self.imp(p, "d4rl")
        self.assertEqual(rc, 0, stderr)
        h, _ = header(out)
        self.assertEqual([e["len"] for e in h["episodes"]], [10, 15, 15])

    def test_d4rl_located_errors(self):
        cases = [
            (self.d4rl("missing.hdf5", drop="timeouts"), "timeouts", "missing"),
            (self.d4rl("shape.hdf5", rewards=np.zeros((40, 2))), "rewards", "shape"),
            (self.d4rl("len.hdf5", actions=np.zeros((39, 3))), "actions", "39 rows"),
            (self.d4rl("nan.hdf5", observations=np.where(np.arange(440).reshape(40, 11) == 57, np.nan, 0.0)), "observations", "row 5, column 2"),
            (self.d4rl("flag.hdf5", terminals=np.full(40, 2)), "terminals", "0 or 1"),
            (self.d4rl("dim.hdf5", observations=np.zeros((40, 17))), "observations", "Hopper-v5 observes 11"),
        ]
        for p, field, text in cases:
            with self.subTest(file=os.path.basename(p)):
                rc, err, out, _ = self.imp(p, "d4rl", inproc=True)
                self.assertEqual(rc, 2)
                self.assertEqual(err["file"], p)
                self.assertEqual(err["field"], field)
                self.assertIn(text, err["message"])
                self.assertFalse(os.path.exists(out))
        rc, err, _, _ = self.imp(path("nowhere.hdf5"), "d4rl", inproc=True)
        self.assertEqual((rc, err["message"]), (2, "no such file"))

    def minari(self, name, bad=None):
        rng = np.random.default_rng(2)
        d = path(name)
        os.makedirs(os.path.join(d, "data"), exist_ok=True)
        p = os.path.join(d, "data", "main_data.hdf5")
        with h5py.File(p, "w") as f:
            for i, (L, term) in enumerate([(12, True), (8, False)]):
                g = f.create_group(f"episode_{i}")
                g["observations"] = rng.standard_normal((L + 1, 11))
                g["actions"] = rng.uniform(-1, 1, (L, 3))
                g["rewards"] = rng.standard_normal(L)
                te = np.zeros(L, bool)
                tr = np.zeros(L, bool)
                (te if term else tr)[-1] = True
                g["terminations"] = te
                g["truncations"] = tr
                g.create_group("infos")
            if bad == "obs_rows":
                del f["episode_1/observations"]
                f["episode_1/observations"] = np.zeros((8, 11))
            elif bad == "missing":
                del f["episode_1/rewards"]
            elif bad == "early":
                del f["episode_0/terminations"]
                t = np.zeros(12, bool)
                t[3] = True
                f["episode_0/terminations"] = t
            elif bad == "nan":
                r = np.zeros(8)
                r[4] = np.nan
                del f["episode_1/rewards"]
                f["episode_1/rewards"] = r
        return d, p

    def test_minari_dataset_dir(self):
        d, _ = self.minari("minari-ok")
        rc, err, out, stderr = self.imp(d, "minari")
        self.assertEqual(rc, 0, stderr)
        h, _ = header(out)
        self.assertEqual([(e["len"], e["terminal"]) for e in h["episodes"]], [(12, True), (8, False)])

    def test_minari_located_errors(self):
        cases = [
            ("obs_rows", "episode_1/observations", "one more than actions"),
            ("missing", "episode_1/rewards", "missing"),
            ("early", "episode_0/terminations", "step 3"),
            ("nan", "episode_1/rewards", "NaN value at row 4"),
        ]
        for bad, field, text in cases:
            with self.subTest(bad=bad):
                d, p = self.minari(f"minari-{bad}", bad)
                rc, err, _, _ = self.imp(p, "minari", inproc=True)
                self.assertEqual(rc, 2)
                self.assertEqual((err["file"], err["field"]), (p, field))
                self.assertIn(text, err["message"])

    def robomimic(self, name, bad=None):
        rng = np.random.default_rng(3)
        p = path(name)
        with h5py.File(p, "w") as f:
            for i, L in [(0, 10), (1, 6), (10, 7)]:
                g = f.create_group(f"data/demo_{i}")
                g["obs/robot0_eef_pos"] = rng.standard_normal((L, 3))
                g["obs/object"] = rng.standard_normal((L, 5))
                g["obs/agentview_image"] = np.zeros((L, 4, 4, 3), np.uint8)
                g["next_obs/robot0_eef_pos"] = rng.standard_normal((L, 3))
                g["next_obs/object"] = rng.standard_normal((L, 5))
                g["actions"] = rng.uniform(-1, 1, (L, 7))
                g["rewards"] = np.zeros(L)
                dn = np.zeros(L, np.int64)
                dn[-1] = 1
                g["dones"] = dn
            if bad == "key":
                del f["data/demo_1/obs/object"]
            elif bad == "len":
                del f["data/demo_10/dones"]
                f["data/demo_10/dones"] = np.zeros(6)
            elif bad == "shape":
                del f["data/demo_0/actions"]
                f["data/demo_0/actions"] = np.zeros(10)
        return p

    def test_robomimic_sorted_vector_keys(self):
        rc, err, out, stderr = self.imp(self.robomimic("robo.hdf5"), "robomimic", env=None)
        self.assertEqual(rc, 0, stderr)
        self.assertIn("observation keys object, robot0_eef_pos", stderr)
        h, _ = header(out)
        self.assertEqual((h["obs_dim"], h["act_dim"]), (8, 7))
        self.assertEqual([e["len"] for e in h["episodes"]], [10, 6, 7])  # demo_0, demo_1, demo_10
        rc, _, out, stderr = self.imp(self.robomimic("robo-keys.hdf5"), "robomimic", env=None, obs_keys=["robot0_eef_pos"])
        self.assertEqual(rc, 0, stderr)
        self.assertEqual(header(out)[0]["obs_dim"], 3)

    def test_robomimic_located_errors(self):
        cases = [
            ("key", "data/demo_1/obs/object", "missing"),
            ("len", "data/demo_10/dones", "6 rows"),
            ("shape", "data/demo_0/actions", "matrix"),
        ]
        for bad, field, text in cases:
            with self.subTest(bad=bad):
                p = self.robomimic(f"robo-{bad}.hdf5", bad)
                rc, err, _, _ = self.imp(p, "robomimic", env=None, inproc=True)
                self.assertEqual(rc, 2)
                self.assertEqual((err["file"], err["field"]), (p, field))
                self.assertIn(text, err["message"])


TRAIN_PARAMS = {
    "bcq": {"actor_hidden": [64, 64], "actor_learning_rate": 1e-3, "batch_size": 16},
    "cql": {"actor_hidden": [64, 64, 64], "actor_learning_rate": 1e-4, "batch_size": 16},
    "awac": {"actor_hidden": [64, 64, 64, 64], "actor_learning_rate": 1e-4, "batch_size": 16},
}


class TrainFqeRollout(unittest.TestCase):
    def train(self, algo, out, seed=1, inproc=False, **params):
        req = {
            "algo": algo,
            "params": dict(TRAIN_PARAMS[algo], **params),
            "steps": 10,
            "dataset": random_episodes(),
            "seed": seed,
            "threads": 1,
            "out": out,
        }
        return run("train", req, f"train-{os.path.basename(out)}.json", inproc)

    def test_train_each_algo_deterministic_then_fqe_and_rollout(self):
        for algo in ("bcq", "cql", "awac"):
            with self.subTest(algo=algo):
                a, b = path(f"{algo}-a.d3"), path(f"{algo}-b.d3")
                rc, stderr, _, _ = self.train(algo, a)
                self.assertEqual(rc, 0, stderr)
                self.train(algo, b)
                self.assertEqual(read_bytes(a), read_bytes(b), f"{algo}: two trainings differ")
        pol = path("bcq-a.d3")
        fq = {"policy": pol, "dataset": random_episodes(), "params": {"hidden": [32], "learning_rate": 1e-4, "batch_size": 16},
              "steps": 20, "gamma": 0.99, "seed": 3, "threads": 1, "out": path("est1.json")}
        rc, stderr, _, _ = run("fqe", fq, "fqe1.json")
        self.assertEqual(rc, 0, stderr)
        run("fqe", dict(fq, out=path("est2.json")), "fqe2.json")
        self.assertEqual(read_bytes(path("est1.json")), read_bytes(path("est2.json")))
        est = json.loads(read_bytes(path("est1.json")))
        self.assertEqual(len(est["contributions"]), 4)
        self.assertAlmostEqual(est["estimate"], float(np.mean(est["contributions"])), places=12)
        ro = {"policy": pol, "env": "Hopper-v5", "episodes": 3, "max_steps": 40, "seed": 100, "threads": 1, "out": path("ret1.json")}
        rc, stderr, _, _ = run("rollout", ro, "ro1.json")
        self.assertEqual(rc, 0, stderr)
        run("rollout", dict(ro, out=path("ret2.json")), "ro2.json")
        self.assertEqual(read_bytes(path("ret1.json")), read_bytes(path("ret2.json")))
        ret = json.loads(read_bytes(path("ret1.json")))
        self.assertEqual(len(ret["returns"]), 3)
        self.assertTrue(all(1 <= n <= 40 for n in ret["lengths"]))

    def test_fqe_and_rollout_of_a_json_mlp(self):
        pol = mlp_file("mlp.json")
        fq = {"policy": pol, "dataset": random_episodes(), "params": {"batch_size": 16}, "steps": 10, "gamma": 0.9,
              "seed": 3, "threads": 1, "out": path("mlp-est.json")}
        rc, stderr, _, _ = run("fqe", fq, "mlp-fqe.json")
        self.assertEqual(rc, 0, stderr)
        ro = {"policy": pol, "env": "Hopper-v5", "episodes": 2, "max_steps": 30, "seed": 0, "threads": 1, "out": path("mlp-ret.json")}
        rc, stderr, _, _ = run("rollout", ro, "mlp-ro.json")
        self.assertEqual(rc, 0, stderr)

    def test_bad_param_is_exit_2(self):
        out = path("bad.d3")
        rc, _, err, _ = self.train("bcq", out, inproc=True, colour=3)
        self.assertEqual(rc, 2)
        self.assertEqual(err["field"], "params.colour")
        self.assertIn("unknown bcq parameter", err["message"])
        rc, _, err, _ = self.train("cql", out, inproc=True, actor_learning_rate="fast")
        self.assertEqual((rc, err["field"]), (2, "params.actor_learning_rate"))
        rc, _, err, _ = self.train("awac", out, inproc=True, actor_hidden=[])
        self.assertEqual((rc, err["field"]), (2, "params.actor_hidden"))
        self.assertFalse(os.path.exists(out))

    def test_bad_episodes_file_and_policy(self):
        bad = path("bad.eps")
        data = bytearray(read_bytes(random_episodes()))
        with open(bad, "wb") as f:
            f.write(data[:-4])
        req = {"algo": "bcq", "params": {}, "steps": 1, "dataset": bad, "seed": 1, "threads": 1, "out": path("x.d3")}
        rc, _, err, _ = run("train", req, "bad-eps.json", inproc=True)
        self.assertEqual((rc, err["file"], err["field"]), (2, bad, "data"))
        pol = mlp_file("wide.json", obs_dim=5)
        ro = {"policy": pol, "env": "Hopper-v5", "episodes": 1, "max_steps": 5, "seed": 0, "out": path("y.json")}
        rc, _, err, _ = run("rollout", ro, "bad-ro.json", inproc=True)
        self.assertEqual((rc, err["file"]), (2, pol))
        self.assertIn("5 observations", err["message"])


class Check(unittest.TestCase):
    def test_a_fitting_policy_passes_and_a_bad_one_is_located(self):
        req = {"policy": mlp_file("ok.json"), "dataset": random_episodes(), "seed": 0, "threads": 1}
        rc, stderr, _, _ = run("check", req, "check-ok.json", inproc=True)
        self.assertEqual(rc, 0, stderr)
        wide = mlp_file("wide-check.json", obs_dim=5)
        rc, _, err, _ = run("check", dict(req, policy=wide), "check-wide.json", inproc=True)
        self.assertEqual((rc, err["file"]), (2, wide))
        self.assertIn("5 observations", err["message"])
        spec = json.loads(read_bytes(mlp_file("bias.json")))
        spec["layers"][0]["bias"] = spec["layers"][0]["bias"][:-1]
        bias = path("bias-bad.json")
        with open(bias, "w") as f:
            json.dump(spec, f)
        rc, _, err, _ = run("check", dict(req, policy=bias), "check-bias.json", inproc=True)
        self.assertEqual((rc, err["file"], err["field"]), (2, bias, "layers[0].bias"))
        junk = path("junk.out")
        with open(junk, "wb") as f:
            f.write(b"not a policy")
        rc, _, err, _ = run("check", dict(req, policy=junk), "check-junk.json", inproc=True)
        self.assertEqual((rc, err["file"]), (2, junk))
        self.assertIn("neither a JSON MLP nor a d3rlpy learnable", err["message"])


if __name__ == "__main__":
    unittest.main()
