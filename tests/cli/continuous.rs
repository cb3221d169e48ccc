//! Continuous control through the binary (issue 23): a tiny Hopper pipeline end to end
//! (FQE scores, MuJoCo rollout truth, a rerun that executes nothing, the same results
//! with one job and with two), a failing Python trainer, and the refusals that need no
//! Python at all.
//!
//! The pipelines need the interpreter of `scripts/python-env.sh`. Without it these tests
//! say `skipped` (a user's fresh clone); CI sets `FLOW_REQUIRE_PYTHON=1`, which turns the
//! skip into a failure.

use std::path::{Path, PathBuf};

use super::util::{Sandbox, text};

/// The interpreter flow would use (`flow_stages::python::interpreter`), or `None` with a
/// message.
pub(super) fn python() -> Option<PathBuf> {
    let p = flow_stages::python::interpreter();
    if p.is_file() {
        return Some(p);
    }
    assert!(
        std::env::var_os("FLOW_REQUIRE_PYTHON").is_none(),
        "no Python at {} and FLOW_REQUIRE_PYTHON is set (run scripts/python-env.sh)",
        p.display()
    );
    println!(
        "skipped: no Python at {} (scripts/python-env.sh)",
        p.display()
    );
    None
}

/// `flow ARGS` with the interpreter given explicitly.
pub(super) fn run(sb: &Sandbox, python: &Path, args: &[&str]) -> std::process::Output {
    sb.cmd(args).env("FLOW_PYTHON", python).output().unwrap()
}

/// Eight Hopper episodes of 30 steps, two BCQ pairs of 20 gradient steps, two random
/// splits: the smallest pipeline that exercises every continuous kind.
const TINY: &str = "name: hopper-tiny
seed: 5
dataset: {env: Hopper-v5, episodes: 8, max_steps: 30}
splits: {rrs: {repeats: 2, pool: splits}}
algorithms:
  - algo: d3rlpy-bcq
    grid: {hidden: [[16, 16], [8]]}
    params: {steps: 20, batch: 32}
ope: fqe
fqe: {steps: 20, hidden: [16, 16], batch: 32}
truth: {rollouts: 2}
selectors: [one-split, bca, rrs-2, oracle]
bca: {resamples: 50}
";

#[test]
fn a_tiny_hopper_pipeline_scores_by_fqe_values_by_rollouts_and_reruns_nothing() {
    let Some(py) = python() else { return };
    let sb = Sandbox::new();
    sb.write("p.yaml", TINY);
    let o = run(&sb, &py, &["run", "p.yaml", "-j", "2", "-q"]);
    let (out, err) = text(&o);
    assert!(o.status.success(), "{out}\n{err}");
    let summary =
        std::fs::read_to_string(sb.path().join("results/hopper-tiny/summary.md")).unwrap();
    assert!(summary.contains("| score (fqe) |"), "{summary}");
    for s in ["one-split", "bca", "rrs-2", "oracle"] {
        assert!(
            summary.contains(&format!("| {s} | `d3rlpy-bcq{{")),
            "{s}: {summary}"
        );
    }
    // Every true value is a mean return of Hopper rollouts: positive, at most 30 steps
    // of about 1 each (plus the healthy bonus), finite.
    let methods =
        std::fs::read_to_string(sb.path().join("results/hopper-tiny/methods.csv")).unwrap();
    let mut rows = csv::Reader::from_reader(methods.as_bytes());
    let header = rows.headers().unwrap().clone();
    let at = header.iter().position(|h| h == "deployed_mean").unwrap();
    for r in rows.records() {
        let v: f64 = r.unwrap()[at].parse().unwrap();
        assert!(v.is_finite() && v > 0.0 && v < 100.0, "{v}");
    }
    let scores = std::fs::read_to_string(sb.path().join("results/hopper-tiny/scores.csv")).unwrap();
    assert!(scores.lines().count() > 1, "{scores}");

    let again = run(&sb, &py, &["run", "p.yaml"]);
    let (out, err) = text(&again);
    assert!(again.status.success(), "{err}");
    assert!(
        out.lines()
            .last()
            .unwrap_or_default()
            .contains(" 0 run, 0 failed"),
        "{out}"
    );

    // One job, a fresh cache, another folder: the same bytes.
    let one = run(
        &sb,
        &py,
        &[
            "run", "p.yaml", "-j", "1", "-q", "--cache", "c1", "--out", "one",
        ],
    );
    assert!(one.status.success(), "{}", text(&one).1);
    for f in ["summary.md", "methods.csv", "scores.csv", "draws.csv"] {
        let a = std::fs::read(sb.path().join("results/hopper-tiny").join(f)).unwrap();
        let b = std::fs::read(sb.path().join("one/hopper-tiny").join(f)).unwrap();
        assert!(a == b, "{f} differs between -j 2 and -j 1");
    }
}

#[test]
fn a_failing_python_trainer_fails_its_task_with_the_error() {
    let Some(py) = python() else { return };
    let sb = Sandbox::new();
    sb.write("p.yaml", TINY);
    // The real interpreter for every verb but `train`, which raises.
    let fake = sb.write(
        "python.sh",
        &format!(
            "#!/bin/sh\ncase \"$2\" in\n  train) echo 'Traceback (most recent call last):' >&2; \
             echo 'RuntimeError: the trainer broke on purpose' >&2; exit 1;;\n  *) exec '{}' \"$@\";;\nesac\n",
            py.display()
        ),
    );
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&fake, std::fs::Permissions::from_mode(0o755)).unwrap();
    let o = run(&sb, &fake, &["run", "p.yaml", "-q"]);
    let (out, err) = text(&o);
    assert_eq!(o.status.code(), Some(1), "{out}\n{err}");
    let all = format!("{out}\n{err}");
    assert!(
        all.contains("RuntimeError: the trainer broke on purpose"),
        "{all}"
    );
    assert!(all.contains("`train` ended with exit status 1"), "{all}");
    assert!(!sb.path().join("results/hopper-tiny/summary.md").exists());
}

#[test]
fn importance_sampling_on_gymnasium_data_is_refused_naming_fqe() {
    let sb = Sandbox::new();
    sb.write("p.yaml", &TINY.replace("ope: fqe", "ope: wis"));
    let o = sb.run(&["plan", "p.yaml"]);
    let (_, err) = text(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("p.yaml:"), "{err}");
    assert!(err.contains("use `ope: fqe`"), "{err}");
}

#[test]
fn a_missing_interpreter_is_refused_before_anything_runs_saying_what_to_run() {
    let sb = Sandbox::new();
    sb.write("p.yaml", TINY);
    let o = sb
        .cmd(&["run", "p.yaml"])
        .env("FLOW_PYTHON", "/nonexistent/bin/python")
        .output()
        .unwrap();
    let (_, err) = text(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("scripts/python-env.sh"), "{err}");
    assert!(!sb.path().join(".flow").exists(), "nothing may be cached");
}

#[test]
fn tabular_and_continuous_algorithms_stay_on_their_own_data() {
    let sb = Sandbox::new();
    sb.write(
        "p.yaml",
        "name: t\ndataset: {env: sepsis-pomdp, trajectories: 20}\nsplits: {rrs: {repeats: 1}}\n\
         algorithms:\n  - algo: d3rlpy-cql\nselectors: [one-split]\n",
    );
    let o = sb.run(&["plan", "p.yaml"]);
    let (_, err) = text(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("needs a gymnasium dataset"), "{err}");
    let sb = Sandbox::new();
    // A tabular BCQ with no parameters on Hopper (its own parameters differ).
    let tabular = TINY
        .replace("d3rlpy-bcq", "bcq")
        .replace("    params: {steps: 20, batch: 32}\n", "")
        .replace(
            "grid: {hidden: [[16, 16], [8]]}",
            "grid: {hidden: [[16, 16]]}",
        );
    sb.write("p.yaml", &tabular);
    let o = sb.run(&["plan", "p.yaml"]);
    let (_, err) = text(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("d3rlpy-bcq, d3rlpy-cql, d3rlpy-awac"), "{err}");
}

/// A D4RL-layout file of 6 Hopper-shaped episodes written by h5py; `edit` is Python run on
/// the open file `f` before it closes (to break it).
fn d4rl_file(py: &Path, path: &Path, edit: &str) {
    let script = format!(
        "import h5py, numpy as np
rng = np.random.default_rng(0)
n, T = 6, 12
f = h5py.File({path:?}, 'w')
f['observations'] = rng.normal(size=(n * T, 11)).astype('float32')
f['next_observations'] = rng.normal(size=(n * T, 11)).astype('float32')
f['actions'] = rng.uniform(-1, 1, size=(n * T, 3)).astype('float32')
f['rewards'] = rng.uniform(0, 1, size=n * T).astype('float32')
term = np.zeros(n * T, bool); tout = np.zeros(n * T, bool)
term[T - 1::2 * T] = True; tout[2 * T - 1::2 * T] = True
f['terminals'] = term; f['timeouts'] = tout
{edit}
f.close()
"
    );
    let o = std::process::Command::new(py)
        .args(["-c", &script])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn a_d4rl_file_is_imported_and_a_malformed_one_refused_naming_its_field() {
    let Some(py) = python() else { return };
    let sb = Sandbox::new();
    d4rl_file(&py, &sb.path().join("good.hdf5"), "");
    d4rl_file(&py, &sb.path().join("bad.hdf5"), "del f['rewards']");
    let pipeline = |file: &str| {
        TINY.replace(
            "dataset: {env: Hopper-v5, episodes: 8, max_steps: 30}",
            &format!("dataset: {{env: Hopper-v5, file: {file}, format: d4rl, max_steps: 30}}"),
        )
    };
    sb.write("good.yaml", &pipeline("good.hdf5"));
    let o = run(&sb, &py, &["plan", "good.yaml"]);
    let (out, err) = text(&o);
    assert!(o.status.success(), "{err}");
    assert!(out.contains("import good.hdf5 (d4rl)"), "{out}");
    sb.write("bad.yaml", &pipeline("bad.hdf5"));
    let o = run(&sb, &py, &["plan", "bad.yaml"]);
    let (_, err) = text(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("bad.yaml:") && err.contains("rewards"),
        "{err}"
    );
}

#[test]
fn the_python_workers_own_tests_pass() {
    let Some(py) = python() else { return };
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let o = std::process::Command::new(&py)
        .args(["-m", "unittest", "stages/python/test_flow_worker.py"])
        .current_dir(root)
        .output()
        .unwrap();
    let (out, err) = text(&o);
    assert!(o.status.success(), "{out}\n{err}");
}

#[test]
fn a_minari_dataset_is_imported_and_a_malformed_one_refused_naming_its_episode() {
    let Some(py) = python() else { return };
    let sb = Sandbox::new();
    // Minari's HDF5 backend: one group per episode, observations one row longer.
    let write = |name: &str, edit: &str| {
        let path = sb.path().join(name);
        let script = format!(
            "import h5py, numpy as np
rng = np.random.default_rng(1)
f = h5py.File({path:?}, 'w')
for i in range(5):
    L = 7 + i
    g = f.create_group(f'episode_{{i}}')
    g['observations'] = rng.normal(size=(L + 1, 11)).astype('float32')
    g['actions'] = rng.uniform(-1, 1, size=(L, 3)).astype('float32')
    g['rewards'] = rng.uniform(0, 1, size=L).astype('float32')
    t = np.zeros(L, bool); t[-1] = i % 2 == 0
    g['terminations'] = t; g['truncations'] = ~t & (np.arange(L) == L - 1)
{edit}
f.close()
"
        );
        let o = std::process::Command::new(&py)
            .args(["-c", &script])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    write("good.hdf5", "");
    write("bad.hdf5", "del f['episode_3/actions']");
    let pipeline = |file: &str| {
        TINY.replace(
            "dataset: {env: Hopper-v5, episodes: 8, max_steps: 30}",
            &format!("dataset: {{env: Hopper-v5, file: {file}, format: minari}}"),
        )
    };
    sb.write("good.yaml", &pipeline("good.hdf5"));
    let o = run(&sb, &py, &["plan", "good.yaml"]);
    let (out, err) = text(&o);
    assert!(o.status.success(), "{err}");
    assert!(out.contains("import good.hdf5 (minari)"), "{out}");
    sb.write("bad.yaml", &pipeline("bad.hdf5"));
    let o = run(&sb, &py, &["plan", "bad.yaml"]);
    let (_, err) = text(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("episode_3"), "{err}");
}
