#!/usr/bin/env python3
"""flow's continuous-control worker: one process per task, one verb per process.

    python flow_worker.py probe
    python flow_worker.py <generate|import|train|fqe|rollout|check> <request.json>

The contract (request fields, file formats, exit codes) is docs/continuous-protocol.md. This
file is self-contained: flow compiles it into its binary and writes it beside each task's
scratch files. Exit 0: every named output exists. Exit 2: the input is bad; the last stderr
line is `FLOW-ERROR {"file": ..., "field": ..., "message": ...}`. Anything else: the task
failed (a Python traceback on stderr).
"""

from __future__ import annotations

import json
import os
import struct
import sys

MAGIC = b"FLOWEPS1"
ALGOS = ("bcq", "cql", "awac")
FORMATS = ("d4rl", "minari", "robomimic")


class BadInput(Exception):
    """Bad input: reported as a located error, exit 2."""

    def __init__(self, file, field, message):
        super().__init__(message)
        self.file = None if file is None else str(file)
        self.field = field
        self.message = message


def log(msg: str) -> None:
    print(f"flow-worker: {msg}", file=sys.stderr, flush=True)


# ----------------------------------------------------------------------------------------
# Threads and determinism: set before numpy or torch is imported.


def set_threads(n: int) -> None:
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[var] = str(n)
    # MKL_CBWR=COMPATIBLE and ATEN_CPU_CAPABILITY=default (the same kernels on every x86 CPU)
    # are left to the caller's environment: they cost 2-3x (bench/continuous-costs.md).


def init_torch(seed: int, threads: int):
    import torch

    torch.set_num_threads(threads)
    try:
        torch.set_num_interop_threads(threads)
    except RuntimeError:  # already set once in this process
        pass
    torch.use_deterministic_algorithms(True)
    d3rlpy = import_d3rlpy()
    d3rlpy.seed(seed)
    return torch, d3rlpy


def import_d3rlpy():
    """d3rlpy imports the old gym, which prints a four-line deprecation notice to stderr on
    import; it would fill the stderr tail flow shows for a failed task. Only that import's
    prints are dropped; an exception still propagates."""
    import contextlib
    import io

    with contextlib.redirect_stderr(io.StringIO()):
        import d3rlpy
    return d3rlpy


# ----------------------------------------------------------------------------------------
# Requests.

_MISSING = object()


class Request:
    """A request file's object, with located checks of its fields."""

    def __init__(self, path: str, verb: str):
        self.path = path
        try:
            with open(path, "rb") as f:
                text = f.read().decode("utf-8")
        except OSError as e:
            raise BadInput(path, None, f"cannot read the request: {e.strerror}") from None
        except UnicodeDecodeError:
            raise BadInput(path, None, "the request is not UTF-8") from None
        try:
            self.obj = json.loads(text)
        except json.JSONDecodeError as e:
            raise BadInput(path, None, f"not JSON: {e.msg} at line {e.lineno} column {e.colno}") from None
        if not isinstance(self.obj, dict):
            raise BadInput(path, None, f"a `{verb}` request is a JSON object")
        self.used = set()

    def bad(self, field, message):
        return BadInput(self.path, field, message)

    def get(self, name, kind, default=_MISSING):
        self.used.add(name)
        if name not in self.obj:
            if default is _MISSING:
                raise self.bad(name, "missing")
            return default
        v = self.obj[name]
        if kind == "int":
            if isinstance(v, bool) or not isinstance(v, int):
                raise self.bad(name, f"must be an integer, got {json.dumps(v)}")
        elif kind == "num":
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise self.bad(name, f"must be a number, got {json.dumps(v)}")
            v = float(v)
        elif kind == "str":
            if not isinstance(v, str):
                raise self.bad(name, f"must be a string, got {json.dumps(v)}")
        elif kind == "obj":
            if not isinstance(v, dict):
                raise self.bad(name, f"must be an object, got {json.dumps(v)}")
        elif kind == "path":
            if not isinstance(v, str) or not v:
                raise self.bad(name, f"must be a path, got {json.dumps(v)}")
            if not os.path.isabs(v):
                raise self.bad(name, f"must be an absolute path, got {v}")
        elif kind == "str?":
            if v is not None and not isinstance(v, str):
                raise self.bad(name, f"must be a string or null, got {json.dumps(v)}")
        elif kind == "any":
            pass
        else:  # pragma: no cover
            raise AssertionError(kind)
        return v

    def count(self, name, lo=1, default=_MISSING):
        v = self.get(name, "int", default)
        if v < lo:
            raise self.bad(name, f"must be at least {lo}, got {v}")
        return v

    def seed(self):
        v = self.get("seed", "int")
        if not 0 <= v < 2**32:
            raise self.bad("seed", f"must be a 32-bit unsigned integer, got {v}")
        return v

    def threads(self):
        return self.count("threads", 1, 1)

    def finish(self):
        extra = sorted(set(self.obj) - self.used)
        if extra:
            raise self.bad(extra[0], "unknown request field")


# ----------------------------------------------------------------------------------------
# Output files: temporary name, fsync, rename.


def write_atomic(path: str, data: bytes) -> None:
    tmp = f"{path}.tmp.{os.getpid()}"
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    try:
        fd = os.open(os.path.dirname(path) or ".", os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
    except OSError:
        pass


def write_json(path: str, obj) -> None:
    write_atomic(path, (json.dumps(obj, allow_nan=False) + "\n").encode())


# ----------------------------------------------------------------------------------------
# Episodes files.


class Episodes:
    """Episodes in flat arrays: obs/act/rew/nxt of T rows; lens and terminal per episode."""

    def __init__(self, env, obs, act, rew, nxt, lens, terminal):
        self.env = env
        self.obs, self.act, self.rew, self.nxt = obs, act, rew, nxt
        self.lens = [int(x) for x in lens]
        self.terminal = [bool(x) for x in terminal]

    @property
    def steps(self) -> int:
        return int(self.obs.shape[0])

    def starts(self):
        out, s = [], 0
        for n in self.lens:
            out.append(s)
            s += n
        return out

    def to_bytes(self) -> bytes:
        import numpy as np

        header = {
            "env": self.env,
            "obs_dim": int(self.obs.shape[1]),
            "act_dim": int(self.act.shape[1]),
            "steps": self.steps,
            "episodes": [{"len": n, "terminal": t} for n, t in zip(self.lens, self.terminal)],
        }
        h = json.dumps(header, separators=(",", ":")).encode()
        parts = [MAGIC, struct.pack("<Q", len(h)), h]
        for a in (self.obs, self.act, self.rew, self.nxt):
            parts.append(np.ascontiguousarray(a, dtype="<f4").tobytes())
        return b"".join(parts)


def check_finite(file, field, a, width=None):
    import numpy as np

    bad = ~np.isfinite(a)
    if bad.any():
        idx = np.argwhere(bad)[0]
        where = f"row {int(idx[0])}" + (f", column {int(idx[1])}" if a.ndim > 1 else "")
        kind = "NaN" if np.isnan(a[tuple(idx)]) else "infinite"
        raise BadInput(file, field, f"{kind} value at {where}")


def read_episodes(path: str) -> Episodes:
    import numpy as np

    try:
        with open(path, "rb") as f:
            data = f.read()
    except OSError as e:
        raise BadInput(path, None, f"cannot read the episodes file: {e.strerror}") from None
    if len(data) < 16 or data[:8] != MAGIC:
        raise BadInput(path, "magic", "not an episodes file (it does not start with FLOWEPS1)")
    (hlen,) = struct.unpack("<Q", data[8:16])
    if 16 + hlen > len(data):
        raise BadInput(path, "header", f"header length {hlen} runs past the end of the file")
    try:
        h = json.loads(data[16 : 16 + hlen].decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise BadInput(path, "header", f"not UTF-8 JSON: {e}") from None
    if not isinstance(h, dict):
        raise BadInput(path, "header", "must be a JSON object")
    for k in ("obs_dim", "act_dim", "steps"):
        v = h.get(k)
        if isinstance(v, bool) or not isinstance(v, int) or v < (0 if k == "steps" else 1):
            raise BadInput(path, f"header.{k}", f"must be a positive integer, got {json.dumps(v)}")
    env = h.get("env")
    if env is not None and not isinstance(env, str):
        raise BadInput(path, "header.env", "must be a string or null")
    eps = h.get("episodes")
    if not isinstance(eps, list) or not eps:
        raise BadInput(path, "header.episodes", "must be a non-empty list")
    lens, terms = [], []
    for i, e in enumerate(eps):
        if not isinstance(e, dict):
            raise BadInput(path, f"header.episodes[{i}]", "must be an object")
        n, t = e.get("len"), e.get("terminal")
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise BadInput(path, f"header.episodes[{i}].len", f"must be a positive integer, got {json.dumps(n)}")
        if not isinstance(t, bool):
            raise BadInput(path, f"header.episodes[{i}].terminal", f"must be true or false, got {json.dumps(t)}")
        lens.append(n)
        terms.append(t)
    T, od, ad = h["steps"], h["obs_dim"], h["act_dim"]
    if sum(lens) != T:
        raise BadInput(path, "header.episodes", f"lengths sum to {sum(lens)}, header.steps is {T}")
    want = 16 + hlen + 4 * T * (2 * od + ad + 1)
    if len(data) != want:
        raise BadInput(path, "data", f"{len(data)} bytes, the header implies {want}")
    off = 16 + hlen
    arrays = []
    for name, shape in (("observations", (T, od)), ("actions", (T, ad)), ("rewards", (T,)), ("next_observations", (T, od))):
        n = int(np.prod(shape))
        a = np.frombuffer(data, dtype="<f4", count=n, offset=off).reshape(shape).astype(np.float32)
        off += 4 * n
        check_finite(path, name, a)
        arrays.append(a)
    return Episodes(env, *arrays, lens, terms)


# ----------------------------------------------------------------------------------------
# Environments.


def make_env(env_id, max_steps=None, file=None, field="env"):
    import gymnasium

    try:
        if max_steps is None:
            env = gymnasium.make(env_id)
        else:
            env = gymnasium.make(env_id, max_episode_steps=max_steps)
    except gymnasium.error.Error as e:
        raise BadInput(file, field, f"gymnasium cannot make {env_id!r}: {e}") from None
    obs_space, act_space = env.observation_space, env.action_space
    if not isinstance(act_space, gymnasium.spaces.Box) or len(act_space.shape) != 1:
        raise BadInput(file, field, f"{env_id} has no continuous (Box) action vector: {act_space}")
    if not isinstance(obs_space, gymnasium.spaces.Box) or len(obs_space.shape) != 1:
        raise BadInput(file, field, f"{env_id} has no continuous (Box) observation vector: {obs_space}")
    return env


def env_dims(env_id, file, field="env"):
    env = make_env(env_id, file=file, field=field)
    dims = (env.observation_space.shape[0], env.action_space.shape[0])
    bounds = (env.action_space.low.astype("float64"), env.action_space.high.astype("float64"))
    env.close()
    return dims, bounds


# ----------------------------------------------------------------------------------------
# Policies: a d3rlpy learnable or a JSON MLP.


class MlpPolicy:
    """The protocol's JSON multilayer perceptron, evaluated in float64 with numpy."""

    ACTS = ("relu", "tanh", "linear")

    def __init__(self, path, spec):
        import numpy as np

        def bad(field, msg):
            return BadInput(path, field, msg)

        if spec.get("kind") != "mlp":
            raise bad("kind", f'must be "mlp", got {json.dumps(spec.get("kind"))}')
        extra = sorted(set(spec) - {"kind", "layers", "output", "action_low", "action_high", "meta"})
        if extra:
            raise bad(extra[0], "unknown field")
        layers = spec.get("layers")
        if not isinstance(layers, list) or not layers:
            raise bad("layers", "must be a non-empty list")
        self.layers = []
        width = None
        for i, layer in enumerate(layers):
            if not isinstance(layer, dict):
                raise bad(f"layers[{i}]", "must be an object")
            try:
                w = np.array(layer.get("weight"), dtype=np.float64)
                b = np.array(layer.get("bias"), dtype=np.float64)
            except (TypeError, ValueError):
                raise bad(f"layers[{i}]", "weight and bias must be numeric arrays") from None
            if w.ndim != 2 or w.size == 0:
                raise bad(f"layers[{i}].weight", f"must be a non-empty out x in matrix, got shape {list(w.shape)}")
            if b.shape != (w.shape[0],):
                raise bad(f"layers[{i}].bias", f"must have {w.shape[0]} entries (weight rows), got shape {list(b.shape)}")
            if width is not None and w.shape[1] != width:
                raise bad(f"layers[{i}].weight", f"has {w.shape[1]} columns, the layer before has {width} outputs")
            check_finite(path, f"layers[{i}].weight", w)
            check_finite(path, f"layers[{i}].bias", b)
            act = layer.get("activation", "linear")
            if act not in self.ACTS:
                raise bad(f"layers[{i}].activation", f"must be one of {', '.join(self.ACTS)}, got {json.dumps(act)}")
            self.layers.append((w, b, act))
            width = w.shape[0]
        self.obs_dim = self.layers[0][0].shape[1]
        self.act_dim = width
        self.output = spec.get("output", "tanh")
        if self.output not in ("tanh", "clip"):
            raise bad("output", f'must be "tanh" or "clip", got {json.dumps(self.output)}')
        lo, hi = spec.get("action_low"), spec.get("action_high")
        try:
            self.low = np.array(lo, dtype=np.float64)
            self.high = np.array(hi, dtype=np.float64)
        except (TypeError, ValueError):
            raise bad("action_low", "action_low and action_high must be numeric lists") from None
        for name, a in (("action_low", self.low), ("action_high", self.high)):
            if a.shape != (width,):
                raise bad(name, f"must have {width} entries (the output width), got shape {list(a.shape)}")
            check_finite(path, name, a)
        if not (self.low < self.high).all():
            raise bad("action_high", "must exceed action_low in every entry")

    def act_batch(self, obs):
        import numpy as np

        h = np.asarray(obs, dtype=np.float64)
        for w, b, act in self.layers:
            h = h @ w.T + b
            if act == "relu":
                h = np.maximum(h, 0.0)
            elif act == "tanh":
                h = np.tanh(h)
        if self.output == "tanh":
            h = self.low + (np.tanh(h) + 1.0) * 0.5 * (self.high - self.low)
        return np.clip(h, self.low, self.high)

    def act(self, obs):
        return self.act_batch(obs[None])[0]

    def fqe_target(self, bounds=None):
        """An object FQE can call for the policy's actions on a torch batch; with `bounds`
        (FQE's MinMaxActionScaler), the actions are mapped into its [-1, 1] as d3rlpy's are."""
        import numpy as np
        import torch

        mlp = self

        class Impl:
            def predict_best_action(self, x):
                a = mlp.act_batch(x.detach().cpu().numpy())
                if bounds is not None:
                    a = (a - bounds[0]) / (bounds[1] - bounds[0]) * 2.0 - 1.0
                return torch.from_numpy(a.astype(np.float32)).to(x.device)

        class Algo:
            impl = Impl()

        return Algo()


class D3Policy:
    """A d3rlpy learnable (LearnableBase.save): acts with its deterministic `predict`."""

    def __init__(self, path, algo):
        self.algo = algo
        self.obs_dim = int(algo.impl.observation_shape[0])
        self.act_dim = int(algo.impl.action_size)

    def act_batch(self, obs):
        import numpy as np

        return self.algo.predict(np.asarray(obs, dtype=np.float32)).astype(np.float64)

    def act(self, obs):
        return self.act_batch(obs[None])[0]

    def fqe_target(self, bounds=None):
        return self.algo  # acts in its own scaled space, as FQE's batches are


def load_policy(path, req=None, field="policy", seed=0, threads=1):
    """A JSON MLP (numpy only) or a d3rlpy learnable (imports torch, seeded and threaded)."""
    try:
        with open(path, "rb") as f:
            data = f.read()
    except OSError as e:
        raise BadInput(req.path if req else path, field, f"cannot read the policy file {path}: {e.strerror}") from None
    if data.lstrip()[:1] == b"{":
        try:
            spec = json.loads(data.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as e:
            raise BadInput(path, None, f"a JSON policy that does not parse: {e}") from None
        return MlpPolicy(path, spec)
    import pickle

    _, d3rlpy = init_torch(seed, threads)
    try:
        algo = d3rlpy.load_learnable(path, device="cpu:0")
    except (pickle.UnpicklingError, EOFError, KeyError, ValueError, TypeError) as e:
        raise BadInput(path, None, f"neither a JSON MLP nor a d3rlpy learnable: {type(e).__name__}: {e}") from None
    return D3Policy(path, algo)


def check_policy_fits(policy, path, obs_dim, act_dim, what):
    if policy.obs_dim != obs_dim or policy.act_dim != act_dim:
        raise BadInput(
            path,
            None,
            f"the policy maps {policy.obs_dim} observations to {policy.act_dim} actions; "
            f"{what} has {obs_dim} and {act_dim}",
        )


# ----------------------------------------------------------------------------------------
# probe


def verb_probe() -> int:
    # Versions from the installed packages' metadata, without importing them: flow probes at
    # every load of a continuous pipeline, and importing torch costs seconds.
    # scripts/python-env.sh checks that they import.
    import importlib.metadata
    import platform

    out = {"python": platform.python_version()}
    for mod in ("numpy", "gymnasium", "mujoco", "h5py", "torch", "d3rlpy"):
        try:
            out[mod] = importlib.metadata.version(mod)
        except importlib.metadata.PackageNotFoundError:  # missing: reported as null
            out[mod] = None
    print(json.dumps(out), flush=True)
    return 0


# ----------------------------------------------------------------------------------------
# generate and rollout: seeded gymnasium episodes.


def run_episodes(env, policy, episodes, seed, record, noise=0.0):
    """Episode i resets with seed + i. Random actions come from the action space seeded with
    `seed`; policy noise from numpy's PCG64 seeded with `seed`."""
    import numpy as np

    env.action_space.seed(seed)
    rng = np.random.default_rng(seed)
    low = env.action_space.low.astype(np.float64)
    high = env.action_space.high.astype(np.float64)
    cols = ([], [], [], []) if record else None
    lens, terms, returns = [], [], []
    for i in range(episodes):
        obs, _ = env.reset(seed=seed + i)
        total, n = 0.0, 0
        while True:
            if policy is None:
                act = env.action_space.sample().astype(np.float64)
            else:
                act = policy.act(np.asarray(obs, dtype=np.float64))
                if noise > 0.0:
                    act = act + noise * rng.standard_normal(act.shape)
                act = np.clip(act, low, high)
            nobs, r, term, trunc, _ = env.step(act.astype(env.action_space.dtype))
            if record:
                for c, v in zip(cols, (obs, act, r, nobs)):
                    c.append(v)
            total += float(r)
            n += 1
            obs = nobs
            if term or trunc:
                break
        lens.append(n)
        terms.append(bool(term))
        returns.append(total)
    return cols, lens, terms, returns


def verb_generate(req: Request) -> int:
    env_id = req.get("env", "str")
    pol = req.get("policy", "any")
    episodes = req.count("episodes")
    max_steps = req.count("max_steps")
    seed = req.seed()
    noise = req.get("noise", "num", 0.0)
    if noise < 0:
        raise req.bad("noise", f"must be at least 0, got {noise}")
    out = req.get("out", "path")
    req.finish()
    set_threads(1)
    import numpy as np

    policy = None
    if pol == "random":
        if noise:
            raise req.bad("noise", "applies to a policy file, not to random actions")
    elif isinstance(pol, dict) and set(pol) == {"file"} and isinstance(pol["file"], str) and os.path.isabs(pol["file"]):
        policy = load_policy(pol["file"], req, "policy.file", seed, 1)
    else:
        raise req.bad("policy", f'must be "random" or {{"file": ABSOLUTE_PATH}}, got {json.dumps(pol)}')
    env = make_env(env_id, max_steps, req.path)
    od, ad = env.observation_space.shape[0], env.action_space.shape[0]
    if policy is not None:
        check_policy_fits(policy, pol["file"], od, ad, env_id)
    cols, lens, terms, returns = run_episodes(env, policy, episodes, seed, True, noise)
    env.close()
    obs, act, rew, nxt = (np.asarray(c, dtype=np.float32) for c in cols)
    eps = Episodes(env_id, obs.reshape(-1, od), act.reshape(-1, ad), rew, nxt.reshape(-1, od), lens, terms)
    write_atomic(out, eps.to_bytes())
    log(f"generate: {episodes} episodes, {eps.steps} steps, mean return {np.mean(returns):.2f}")
    return 0


def verb_rollout(req: Request) -> int:
    pol = req.get("policy", "path")
    env_id = req.get("env", "str")
    episodes = req.count("episodes")
    max_steps = req.count("max_steps")
    seed = req.seed()
    threads = req.threads()
    out = req.get("out", "path")
    req.finish()
    set_threads(threads)
    policy = load_policy(pol, req, "policy", seed, threads)
    env = make_env(env_id, max_steps, req.path)
    check_policy_fits(policy, pol, env.observation_space.shape[0], env.action_space.shape[0], env_id)
    _, lens, _, returns = run_episodes(env, policy, episodes, seed, False)
    env.close()
    write_json(out, {"returns": returns, "lengths": lens})
    log(f"rollout: {episodes} episodes, mean return {sum(returns) / episodes:.2f}")
    return 0


# ----------------------------------------------------------------------------------------
# import: D4RL, Minari and robomimic HDF5 files.


def h5_open(path):
    import h5py

    if not os.path.exists(path):
        raise BadInput(path, None, "no such file")
    try:
        return h5py.File(path, "r")
    except OSError as e:
        raise BadInput(path, None, f"not an HDF5 file: {e}") from None


def h5_array(f, file, key, ndim, dtype="float32"):
    import h5py
    import numpy as np

    key = f"{f.name}/{key}".strip("/")  # the full path inside the file names the field
    if key not in f.file:
        raise BadInput(file, key, "missing")
    d = f.file[key]
    if not isinstance(d, h5py.Dataset):
        raise BadInput(file, key, "is a group, not a dataset")
    a = np.asarray(d[()])
    if ndim == 1 and a.ndim == 2 and a.shape[1] == 1:
        a = a[:, 0]
    if a.ndim != ndim:
        want = "a vector (one value per step)" if ndim == 1 else "a matrix (one row per step)"
        raise BadInput(file, key, f"must be {want}, got shape {list(a.shape)}")
    if dtype == "bool":
        if a.dtype.kind not in "biuf":
            raise BadInput(file, key, f"must be boolean or 0/1, got dtype {a.dtype}")
        if a.dtype.kind == "f":
            check_finite(file, key, a)
        if not np.isin(a, (0, 1)).all():
            i = int(np.argwhere(~np.isin(a, (0, 1)))[0][0])
            raise BadInput(file, key, f"must be 0 or 1, row {i} is {a[i]}")
        return a.astype(bool)
    if a.dtype.kind not in "biuf":
        raise BadInput(file, key, f"must be numeric, got dtype {a.dtype}")
    a = a.astype(np.float64)
    check_finite(file, key, a)
    return a


def same_len(file, key, a, n, other):
    if a.shape[0] != n:
        raise BadInput(file, key, f"has {a.shape[0]} rows, {other} has {n}")


def import_d4rl(path):
    """observations, actions, rewards, terminals, timeouts (N rows each), optional
    next_observations. An episode ends where terminals or timeouts is set; a trailing
    unfinished episode ends timeout-style. Without next_observations, the successor of a
    timeout's last step is unknown: that step is dropped."""
    import numpy as np

    with h5_open(path) as f:
        obs = h5_array(f, path, "observations", 2)
        n = obs.shape[0]
        act = h5_array(f, path, "actions", 2)
        same_len(path, "actions", act, n, "observations")
        rew = h5_array(f, path, "rewards", 1)
        same_len(path, "rewards", rew, n, "observations")
        term = h5_array(f, path, "terminals", 1, "bool")
        same_len(path, "terminals", term, n, "observations")
        tout = h5_array(f, path, "timeouts", 1, "bool")
        same_len(path, "timeouts", tout, n, "observations")
        nxt = None
        if "next_observations" in f:
            nxt = h5_array(f, path, "next_observations", 2)
            same_len(path, "next_observations", nxt, n, "observations")
            if nxt.shape[1] != obs.shape[1]:
                raise BadInput(path, "next_observations", f"has {nxt.shape[1]} columns, observations has {obs.shape[1]}")
    if n == 0:
        raise BadInput(path, "observations", "no steps")
    ends = term | tout
    bounds, start = [], 0
    for t in np.flatnonzero(ends):
        bounds.append((start, int(t) + 1, bool(term[t])))
        start = int(t) + 1
    if start < n:
        bounds.append((start, n, False))
    return assemble(path, obs, act, rew, nxt, bounds)


def assemble(path, obs, act, rew, nxt, bounds):
    """Episodes from [start, end) row ranges of flat arrays. Without `nxt`, the successor of
    a step is the next row; a terminal's is zeros; a timeout's last step is dropped."""
    import numpy as np

    keep, lens, terms, nexts = [], [], [], []
    dropped = 0
    for s, e, terminal in bounds:
        if nxt is None:
            nx = np.zeros((e - s, obs.shape[1]))
            nx[:-1] = obs[s + 1 : e]
            if not terminal:
                e -= 1
                nx = nx[:-1]
                dropped += 1
            nexts.append(nx)
        else:
            nexts.append(nxt[s:e])
        if e > s:
            keep.append(np.arange(s, e))
            lens.append(e - s)
            terms.append(terminal)
        else:
            nexts.pop()
    if not lens:
        raise BadInput(path, None, "no episode with a known successor state in the file")
    idx = np.concatenate(keep)
    if dropped:
        log(f"import: {dropped} timeout-ended episodes lost their last step (no next_observations)")
    return obs[idx], act[idx], rew[idx], np.concatenate(nexts), lens, terms


def flat_obs(group, file, key, keys=None):
    """A dataset, or a group of per-step vectors concatenated in sorted key order."""
    import h5py
    import numpy as np

    if key not in group:
        raise BadInput(file, f"{group.name.strip('/')}/{key}".strip("/"), "missing")
    g = group[key]
    if isinstance(g, h5py.Dataset):
        return h5_array(group, file, key, 2), None
    names = keys if keys is not None else sorted(k for k in g if isinstance(g[k], h5py.Dataset) and g[k].ndim <= 2)
    if not names:
        raise BadInput(file, g.name.strip("/"), "no vector observation keys")
    parts = []
    for k in names:
        full = f"{g.name.strip('/')}/{k}"
        if k not in g:
            raise BadInput(file, full, "missing (the first episode has it)")
        a = np.asarray(g[k][()])
        if a.ndim == 1:
            a = a[:, None]
        if a.ndim != 2:
            raise BadInput(file, full, f"must be one vector per step, got shape {list(a.shape)}")
        if a.dtype.kind not in "biuf":
            raise BadInput(file, full, f"must be numeric, got dtype {a.dtype}")
        a = a.astype(np.float64)
        check_finite(file, full, a)
        if parts and a.shape[0] != parts[0].shape[0]:
            raise BadInput(file, full, f"has {a.shape[0]} rows, {g.name.strip('/')}/{names[0]} has {parts[0].shape[0]}")
        parts.append(a)
    return np.concatenate(parts, axis=1), names


def numbered(f, file, prefix, where):
    import re

    pat = re.compile(re.escape(prefix) + r"(\d+)$")
    found = []
    for k in f:
        m = pat.match(k)
        if m:
            found.append((int(m.group(1)), k))
    if not found:
        raise BadInput(file, where or None, f"no {prefix}<i> groups")
    return [k for _, k in sorted(found)]


def import_minari(path):
    """The main_data.hdf5 of a Minari dataset (HDF5 backend): groups episode_<i> (in numeric
    order) with observations (one more row than actions), actions, rewards, terminations,
    truncations. Dict observations are concatenated in sorted key order."""
    import numpy as np

    if os.path.isdir(path):
        for cand in (os.path.join(path, "data", "main_data.hdf5"), os.path.join(path, "main_data.hdf5")):
            if os.path.exists(cand):
                path = cand
                break
        else:
            raise BadInput(path, None, "a directory without data/main_data.hdf5 (Minari's HDF5 backend)")
    O, A, R, N, lens, terms = [], [], [], [], [], []
    keys = None
    with h5_open(path) as f:
        for name in numbered(f, path, "episode_", None):
            g = f[name]
            obs, k = flat_obs(g, path, "observations", keys)
            keys = keys or k
            act = h5_array(g, path, "actions", 2)
            L = act.shape[0]
            if L == 0:
                raise BadInput(path, f"{name}/actions", "no steps")
            if obs.shape[0] != L + 1:
                raise BadInput(path, f"{name}/observations", f"has {obs.shape[0]} rows, must be one more than actions ({L})")
            rew = h5_array(g, path, "rewards", 1)
            same_len(path, f"{name}/rewards", rew, L, f"{name}/actions")
            te = h5_array(g, path, "terminations", 1, "bool")
            same_len(path, f"{name}/terminations", te, L, f"{name}/actions")
            tr = h5_array(g, path, "truncations", 1, "bool")
            same_len(path, f"{name}/truncations", tr, L, f"{name}/actions")
            for field, flag in (("terminations", te), ("truncations", tr)):
                if flag[:-1].any():
                    i = int(np.flatnonzero(flag[:-1])[0])
                    raise BadInput(path, f"{name}/{field}", f"set at step {i}, before the episode's last step {L - 1}")
            if O and obs.shape[1] != O[0].shape[1]:
                raise BadInput(path, f"{name}/observations", f"has {obs.shape[1]} columns, the first episode has {O[0].shape[1]}")
            if A and act.shape[1] != A[0].shape[1]:
                raise BadInput(path, f"{name}/actions", f"has {act.shape[1]} columns, the first episode has {A[0].shape[1]}")
            O.append(obs[:-1])
            N.append(obs[1:])
            A.append(act)
            R.append(rew)
            lens.append(L)
            terms.append(bool(te[-1]))
    return np.concatenate(O), np.concatenate(A), np.concatenate(R), np.concatenate(N), lens, terms


def import_robomimic(path, obs_keys=None):
    """data/demo_<i> groups (numeric order): obs/<key> (all vector keys, sorted, unless
    `obs_keys` names them; image keys are skipped), actions, rewards, dones; optional
    next_obs/<key>. An episode is a demo, terminal when its last `dones` is 1."""
    import numpy as np

    O, A, R, N, lens, terms = [], [], [], [], [], []
    keys = obs_keys
    with h5_open(path) as f:
        if "data" not in f:
            raise BadInput(path, "data", "missing")
        data = f["data"]
        for name in numbered(data, path, "demo_", "data"):
            g = data[name]
            obs, k = flat_obs(g, path, "obs", keys)
            keys = keys or k
            act = h5_array(g, path, "actions", 2)
            L = act.shape[0]
            if L == 0:
                raise BadInput(path, f"data/{name}/actions", "no steps")
            same_len(path, f"data/{name}/obs", obs, L, f"data/{name}/actions")
            rew = h5_array(g, path, "rewards", 1)
            same_len(path, f"data/{name}/rewards", rew, L, f"data/{name}/actions")
            done = h5_array(g, path, "dones", 1, "bool")
            same_len(path, f"data/{name}/dones", done, L, f"data/{name}/actions")
            if O and obs.shape[1] != O[0].shape[1]:
                raise BadInput(path, f"data/{name}/obs", f"has {obs.shape[1]} columns, the first demo has {O[0].shape[1]}")
            nxt = None
            if "next_obs" in g:
                nxt, _ = flat_obs(g, path, "next_obs", keys)
                same_len(path, f"data/{name}/next_obs", nxt, L, f"data/{name}/actions")
            o, a, r, n, ln, tm = assemble(path, obs, act, rew, nxt, [(0, L, bool(done[-1]))])
            O.append(o)
            A.append(a)
            R.append(r)
            N.append(n)
            lens += ln
            terms += tm
    if len({a.shape[1] for a in A}) > 1:
        raise BadInput(path, "actions", "demos disagree on the action width")
    log(f"import: robomimic observation keys {', '.join(keys)}")
    return np.concatenate(O), np.concatenate(A), np.concatenate(R), np.concatenate(N), lens, terms


def verb_import(req: Request) -> int:
    file = req.get("file", "path")
    fmt = req.get("format", "str")
    if fmt not in FORMATS:
        raise req.bad("format", f"must be one of {', '.join(FORMATS)}, got {json.dumps(fmt)}")
    env_id = req.get("env", "str?", None)
    obs_keys = req.get("obs_keys", "any", None)
    if obs_keys is not None:
        if fmt != "robomimic":
            raise req.bad("obs_keys", "applies to the robomimic format only")
        if not isinstance(obs_keys, list) or not obs_keys or not all(isinstance(k, str) for k in obs_keys):
            raise req.bad("obs_keys", "must be a non-empty list of strings")
    out = req.get("out", "path")
    req.finish()
    set_threads(1)
    import numpy as np

    if fmt == "d4rl":
        arrays = import_d4rl(file)
    elif fmt == "minari":
        arrays = import_minari(file)
    else:
        arrays = import_robomimic(file, obs_keys)
    obs, act, rew, nxt, lens, terms = arrays
    if env_id is not None:
        (od, ad), _ = env_dims(env_id, req.path)
        if obs.shape[1] != od:
            raise BadInput(file, "observations", f"has {obs.shape[1]} columns, {env_id} observes {od}")
        if act.shape[1] != ad:
            raise BadInput(file, "actions", f"has {act.shape[1]} columns, {env_id} acts with {ad}")
    eps = Episodes(env_id, obs.astype(np.float32), act.astype(np.float32), rew.astype(np.float32), nxt.astype(np.float32), lens, terms)
    for name, a in (("observations", eps.obs), ("actions", eps.act), ("rewards", eps.rew), ("next_observations", eps.nxt)):
        check_finite(file, name, a)  # a float64 value beyond float32's range
    write_atomic(out, eps.to_bytes())
    rets = [float(eps.rew[s : s + n].sum()) for s, n in zip(eps.starts(), eps.lens)]
    log(f"import: {len(lens)} episodes, {eps.steps} steps, mean return {np.mean(rets):.2f}")
    return 0


# ----------------------------------------------------------------------------------------
# train and fqe: d3rlpy updates on mini-batches drawn from an episodes file.


class Batches:
    """Uniform mini-batches with replacement over every step of the episodes (the same
    distribution as d3rlpy's ReplayBuffer, vectorised, and with the file's own
    next_observations, so a timeout's last step is a transition too), drawn from numpy's
    PCG64 seeded with `seed`."""

    def __init__(self, eps: Episodes, seed: int):
        import numpy as np

        T = eps.steps
        self.eps = eps
        self.terminals = np.zeros((T, 1), np.float32)
        self.next_actions = np.zeros_like(eps.act)
        s = 0
        for n, t in zip(eps.lens, eps.terminal):
            if t:
                self.terminals[s + n - 1, 0] = 1.0
            self.next_actions[s : s + n - 1] = eps.act[s + 1 : s + n]
            s += n
        self.rewards = eps.rew.reshape(-1, 1)
        self.rng = np.random.default_rng(seed)

    def sample(self, size):
        import numpy as np
        from d3rlpy.dataset import TransitionMiniBatch

        i = self.rng.integers(0, self.eps.steps, size=size)
        return TransitionMiniBatch(
            observations=self.eps.obs[i],
            actions=self.eps.act[i],
            rewards=self.rewards[i],
            next_observations=self.eps.nxt[i],
            next_actions=self.next_actions[i],
            terminals=self.terminals[i],
            intervals=np.ones((size, 1), np.float32),
            transitions=[],
        )


# Hyperparameters a request may set: d3rlpy config fields (scalars) and hidden-layer sizes.
HIDDEN = {
    "bcq": {"actor_hidden": "actor_encoder_factory", "critic_hidden": "critic_encoder_factory", "imitator_hidden": "imitator_encoder_factory"},
    "cql": {"actor_hidden": "actor_encoder_factory", "critic_hidden": "critic_encoder_factory"},
    "awac": {"actor_hidden": "actor_encoder_factory", "critic_hidden": "critic_encoder_factory"},
    "fqe": {"hidden": "encoder_factory"},
}
NOT_PARAMS = {"observation_scaler", "action_scaler", "reward_scaler", "compile_graph"}  # FQE: and gamma


def config_class(algo):
    import d3rlpy

    return {
        "bcq": d3rlpy.algos.BCQConfig,
        "cql": d3rlpy.algos.CQLConfig,
        "awac": d3rlpy.algos.AWACConfig,
        "fqe": d3rlpy.ope.FQEConfig,
    }[algo]


def build_config(algo, params, req, extra):
    """A d3rlpy config from the request's params; unknown names and wrong types are exit 2."""
    import dataclasses

    import d3rlpy

    cls = config_class(algo)
    defaults = cls()
    scalars = {}
    for f in dataclasses.fields(cls):
        v = getattr(defaults, f.name)
        skip = f.name in NOT_PARAMS or (algo == "fqe" and f.name == "gamma")
        if not skip and isinstance(v, (bool, int, float)):
            scalars[f.name] = type(v)
    kwargs = dict(extra)
    for name in sorted(params):
        v = params[name]
        field = f"params.{name}"
        if name in HIDDEN[algo]:
            if not isinstance(v, list) or not v or not all(isinstance(x, int) and not isinstance(x, bool) and x > 0 for x in v):
                raise req.bad(field, f"must be a non-empty list of positive integers, got {json.dumps(v)}")
            kwargs[HIDDEN[algo][name]] = d3rlpy.models.VectorEncoderFactory(hidden_units=list(v))
        elif name in scalars:
            t = scalars[name]
            if t is bool:
                ok = isinstance(v, bool)
            elif t is int:
                ok = isinstance(v, int) and not isinstance(v, bool)
            else:
                ok = isinstance(v, (int, float)) and not isinstance(v, bool)
            if not ok:
                raise req.bad(field, f"must be {t.__name__}, got {json.dumps(v)}")
            if t is not bool and v < 0:
                raise req.bad(field, f"must not be negative, got {v}")
            if name == "batch_size" and v < 1:
                raise req.bad(field, f"must be at least 1, got {v}")
            kwargs[name] = t(v)
        else:
            known = ", ".join(sorted(list(scalars) + list(HIDDEN[algo])))
            raise req.bad(field, f"unknown {algo} parameter (known: {known})")
    return cls(**kwargs)


def action_scaler_for(env_id, file):
    """d3rlpy policies act in [-1, 1]; other bounds of a known env get MinMaxActionScaler."""
    import numpy as np

    if env_id is None:
        return {}
    _, (low, high) = env_dims(env_id, file, "header.env")
    if np.all(low == -1.0) and np.all(high == 1.0):
        return {}
    import d3rlpy

    return {"action_scaler": d3rlpy.preprocessing.MinMaxActionScaler(minimum=low, maximum=high)}


def check_finite_params(modules, what):
    import torch

    for name, p in modules.named_parameters():
        if not torch.isfinite(p).all():
            raise RuntimeError(f"{what} diverged: parameter {name} is not finite")


def verb_train(req: Request) -> int:
    algo = req.get("algo", "str")
    if algo not in ALGOS:
        raise req.bad("algo", f"must be one of {', '.join(ALGOS)}, got {json.dumps(algo)}")
    params = req.get("params", "obj", {})
    steps = req.count("steps")
    dataset = req.get("dataset", "path")
    seed = req.seed()
    threads = req.threads()
    device = req.get("device", "str", "cpu")
    out = req.get("out", "path")
    req.finish()
    set_threads(threads)
    torch, d3rlpy = init_torch(seed, threads)
    cfg = build_config(algo, params, req, {})
    eps = read_episodes(dataset)
    scaler = action_scaler_for(eps.env, dataset)
    if scaler:
        import dataclasses

        cfg = dataclasses.replace(cfg, **scaler)
    learner = cfg.create(device=device_arg(device, req))
    learner.create_impl((eps.obs.shape[1],), eps.act.shape[1])
    batches = Batches(eps, seed)
    for _ in range(steps):
        learner.update(batches.sample(cfg.batch_size))
    for name in ("policy", "q_funcs"):
        if hasattr(learner.impl.modules, name):
            check_finite_params(getattr(learner.impl.modules, name), f"{algo} training")
    tmp = f"{out}.tmp.{os.getpid()}"
    try:
        learner.save(tmp)
        with open(tmp, "rb") as f:
            data = f.read()
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    write_atomic(out, data)
    log(f"train: {algo} {steps} steps on {eps.steps} transitions of {len(eps.lens)} episodes")
    return 0


def device_arg(device, req):
    if device == "cpu":
        return "cpu:0"
    if device.startswith("cuda"):
        return device if ":" in device else "cuda:0"
    raise req.bad("device", f'must be "cpu", "cuda" or "cuda:N", got {json.dumps(device)}')


def verb_fqe(req: Request) -> int:
    pol = req.get("policy", "path")
    dataset = req.get("dataset", "path")
    params = req.get("params", "obj", {})
    steps = req.count("steps")
    gamma = req.get("gamma", "num")
    if not 0.0 <= gamma <= 1.0:
        raise req.bad("gamma", f"must be in [0, 1], got {gamma}")
    seed = req.seed()
    threads = req.threads()
    device = req.get("device", "str", "cpu")
    out = req.get("out", "path")
    req.finish()
    set_threads(threads)
    torch, d3rlpy = init_torch(seed, threads)
    import numpy as np

    cfg = build_config("fqe", params, req, {"gamma": gamma})
    eps = read_episodes(dataset)
    policy = load_policy(pol, req, "policy", seed, threads)
    check_policy_fits(policy, pol, eps.obs.shape[1], eps.act.shape[1], f"the dataset {dataset}")
    scaler = action_scaler_for(eps.env, dataset)
    if scaler:
        import dataclasses

        cfg = dataclasses.replace(cfg, **scaler)
    bounds = None
    if scaler:
        sc = scaler["action_scaler"]
        bounds = (np.asarray(sc.minimum, dtype=np.float64), np.asarray(sc.maximum, dtype=np.float64))
    fqe = d3rlpy.ope.FQE(algo=policy.fqe_target(bounds), config=cfg, device=device_arg(device, req))
    fqe.create_impl((eps.obs.shape[1],), eps.act.shape[1])
    batches = Batches(eps, seed)
    for _ in range(steps):
        fqe.update(batches.sample(cfg.batch_size))
    s0 = eps.obs[eps.starts()]
    a0 = policy.act_batch(s0).astype(np.float32)
    values = np.asarray(fqe.predict_value(s0, a0), dtype=np.float64).reshape(-1)
    if not np.isfinite(values).all():
        raise RuntimeError("FQE diverged: an initial-state value is not finite")
    contributions = [float(v) for v in values]
    estimate = float(np.mean(values))
    write_json(out, {"estimate": estimate, "contributions": contributions})
    log(f"fqe: {steps} steps on {eps.steps} transitions, estimate {estimate:.4f}")
    return 0


# ----------------------------------------------------------------------------------------
# check: a policy file a user's program (a `command` pair) wrote.


def verb_check(req: Request) -> int:
    pol = req.get("policy", "path")
    dataset = req.get("dataset", "path")
    seed = req.seed()
    threads = req.threads()
    req.finish()
    set_threads(threads)
    import numpy as np

    eps = read_episodes(dataset)
    policy = load_policy(pol, None, "policy", seed, threads)
    check_policy_fits(policy, pol, eps.obs.shape[1], eps.act.shape[1], "the training data")
    acts = np.asarray(policy.act_batch(eps.obs[eps.starts()]))
    if acts.shape != (len(eps.lens), eps.act.shape[1]) or not np.isfinite(acts).all():
        raise BadInput(pol, None, f"its actions on the episodes' first observations are not finite {eps.act.shape[1]}-vectors")
    log(f"check: a policy of {policy.obs_dim} observations to {policy.act_dim} actions")
    return 0


# ----------------------------------------------------------------------------------------

VERBS = {"generate": verb_generate, "import": verb_import, "train": verb_train, "fqe": verb_fqe, "rollout": verb_rollout, "check": verb_check}


def main(argv) -> int:
    usage = "usage: flow_worker.py probe | flow_worker.py <generate|import|train|fqe|rollout|check> <request.json>"
    try:
        if len(argv) == 2 and argv[1] == "probe":
            return verb_probe()
        if len(argv) != 3 or argv[1] not in VERBS:
            raise BadInput(None, None, usage)
        req = Request(argv[2], argv[1])
        return VERBS[argv[1]](req)
    except BadInput as e:
        print(f"flow-worker: error: {e.file}: {e.field}: {e.message}", file=sys.stderr)
        print("FLOW-ERROR " + json.dumps({"file": e.file, "field": e.field, "message": e.message}), file=sys.stderr, flush=True)
        return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv))
