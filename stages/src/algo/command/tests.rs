//! `train_command` end to end: materialised dependencies, the work directory, the policy
//! checks and every way a command can end.

use std::collections::BTreeMap;
use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use super::process::{group_alive, process_alive};
use super::*;
use crate::data::{DomainKind, Step, Trajectory};

/// Chain-domain data: obs 0 takes action 1 three times and action 0 once, obs 1 takes
/// action 0 twice; the other observations are never seen.
fn chain_data() -> Dataset {
    let step = |obs: u32, action: u32| Step {
        obs,
        features: (0..6).map(|i| f64::from(u8::from(i == obs))).collect(),
        action,
        reward: 0.0,
        behavior: vec![0.5, 0.5],
        full_state: None,
    };
    Dataset {
        domain: DomainKind::Chain,
        trajectories: vec![
            Trajectory {
                id: 0,
                steps: vec![step(0, 1), step(1, 0), step(0, 1)],
            },
            Trajectory {
                id: 1,
                steps: vec![step(0, 1), step(1, 0), step(0, 0)],
            },
        ],
    }
}

fn params(command: &str, vars: &[(&str, serde_json::Value)]) -> CommandParams {
    let mut p = CommandParams::new(command);
    p.vars = vars
        .iter()
        .map(|(k, v)| (k.to_string(), v.clone()))
        .collect::<BTreeMap<_, _>>();
    p
}

fn never() -> bool {
    false
}

/// A temporary folder with the task's work directory at `work/` inside it.
struct Task {
    dir: tempfile::TempDir,
}

impl Task {
    fn new() -> Task {
        Task {
            dir: tempfile::tempdir().unwrap(),
        }
    }
    fn work(&self) -> PathBuf {
        self.dir.path().join("work")
    }
    /// A path outside the work directory, where commands leave evidence.
    fn outside(&self, name: &str) -> String {
        self.dir.path().join(name).to_string_lossy().into_owned()
    }
    fn ctx<'a>(
        &self,
        deps: Vec<(String, &'a [u8])>,
        cancelled: &'a dyn Fn() -> bool,
    ) -> CommandContext<'a> {
        CommandContext {
            workdir: self.work(),
            ah_label: "command#7".into(),
            seed: 42,
            python: PathBuf::from("python3"),
            deps,
            cancelled,
        }
    }
    fn train(&self, p: &CommandParams) -> Result<CommandOutcome> {
        train_command(p, &chain_data(), &self.ctx(Vec::new(), &never))
    }
    /// Waits up to 10 s for a pid a command wrote to `name`.
    fn pid(&self, name: &str) -> i32 {
        for _ in 0..1000 {
            if let Some(pid) = std::fs::read_to_string(self.outside(name))
                .ok()
                .and_then(|s| s.trim().parse().ok())
            {
                return pid;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        panic!("{name} never appeared");
    }
}

fn has_python() -> bool {
    Command::new("python3")
        .arg("--version")
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false)
}

fn example_script() -> Vec<u8> {
    std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/command/train.py"))
        .unwrap()
}

/// A command that writes `json` as the policy.
fn writes(json: &str) -> CommandParams {
    params(&format!("printf '%s' '{json}' > {{policy}}"), &[])
}

fn trained(r: Result<CommandOutcome>) -> Policy {
    match r {
        Ok(CommandOutcome::Trained(p)) => p,
        other => panic!("expected a policy, got {other:?}"),
    }
}

fn command_error(r: Result<CommandOutcome>) -> (String, String, String) {
    match r {
        Err(Error::Command { ah, msg, stderr }) => (ah, msg, stderr),
        other => panic!("expected a command error, got {other:?}"),
    }
}

#[test]
fn example_script_runs_from_its_relative_path_and_clones_counts() {
    if !has_python() {
        println!(
            "skipped example_script_runs_from_its_relative_path_and_clones_counts: no python3"
        );
        return;
    }
    let t = Task::new();
    let copy = t.outside("train-copy.json");
    let mut p = params(
        &format!(
            "cp {{train}} {copy} && python3 {{script}} --train {{train}} --policy {{policy}} \
             --smoothing {{smoothing}} --seed {{seed}}"
        ),
        &[("smoothing", serde_json::json!(0.5))],
    );
    p.script = Some("bin/train.py".into());
    let script = example_script();
    let deps = vec![("./bin/train.py".to_string(), script.as_slice())];
    let policy = trained(train_command(&p, &chain_data(), &t.ctx(deps, &never)));
    policy.validate(2).unwrap();
    // obs 0: counts [1, 3] + 0.5 -> [1.5, 3.5] / 5; obs 1: [2, 0] + 0.5 -> [2.5, 0.5] / 3.
    let row0 = policy.probs(0, &[], 2).unwrap();
    let row1 = policy.probs(1, &[], 2).unwrap();
    assert!(
        (row0[0] - 0.3).abs() < 1e-12 && (row0[1] - 0.7).abs() < 1e-12,
        "{row0:?}"
    );
    assert!((row1[0] - 2.5 / 3.0).abs() < 1e-12, "{row1:?}");
    // Unseen observations get the smoothed (uniform) row.
    assert_eq!(policy.probs(5, &[], 2).unwrap(), vec![0.5, 0.5]);
    // The train file follows the documented schema.
    let train: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&copy).unwrap()).unwrap();
    assert_eq!(train["domain"], "chain");
    assert_eq!(train["n_obs"], 6);
    assert_eq!(train["n_actions"], 2);
    assert_eq!(train["trajectories"][1]["steps"][2]["action"], 0);
    assert!(!t.work().exists(), "the work directory outlived the task");
}

#[test]
fn example_script_without_smoothing_is_plain_bc() {
    if !has_python() {
        println!("skipped example_script_without_smoothing_is_plain_bc: no python3");
        return;
    }
    let t = Task::new();
    let mut p = params(
        "python3 {script} --train {train} --policy {policy} --smoothing {smoothing}",
        &[("smoothing", serde_json::json!(0))],
    );
    p.script = Some("train.py".into());
    let script = example_script();
    let deps = vec![("train.py".to_string(), script.as_slice())];
    let policy = trained(train_command(&p, &chain_data(), &t.ctx(deps, &never)));
    assert_eq!(policy.probs(0, &[], 2).unwrap(), vec![0.25, 0.75]);
    assert_eq!(policy.probs(1, &[], 2).unwrap(), vec![1.0, 0.0]);
    assert_eq!(policy.probs(3, &[], 2).unwrap(), vec![0.5, 0.5]);
}

#[test]
fn dependencies_appear_in_the_work_directory_where_the_command_runs() {
    let t = Task::new();
    let seen = t.outside("seen");
    let mut p =
        writes(r#"{"n_obs":6,"n_actions":2,"probs":[[1,0],[1,0],[1,0],[1,0],[1,0],[1,0]]}"#);
    p.command = format!(
        "pwd > {seen}.cwd; cat lib/a.txt data/b.txt > {seen}; ./run.sh >> {seen}; {}",
        p.command
    );
    p.script = Some("run.sh".into());
    p.deps = vec!["lib".into(), "data/b.txt".into()];
    let deps: Vec<(String, &[u8])> = vec![
        ("run.sh".into(), b"#!/bin/sh\necho script ran\n"),
        ("lib/a.txt".into(), b"A\n"),
        ("data/b.txt".into(), b"B\n"),
    ];
    trained(train_command(&p, &chain_data(), &t.ctx(deps, &never)));
    assert_eq!(
        std::fs::read_to_string(&seen).unwrap(),
        "A\nB\nscript ran\n"
    );
    let cwd = std::fs::read_to_string(format!("{seen}.cwd")).unwrap();
    assert_eq!(
        Path::new(cwd.trim()),
        std::path::absolute(t.work()).unwrap()
    );
    assert!(!t.work().exists());
}

#[test]
fn escaping_or_missing_dependencies_are_refused_before_anything_runs() {
    let t = Task::new();
    let marker = t.outside("ran");
    let p = params(&format!("touch {marker}"), &[]);
    for bad in [
        "/etc/passwd",
        "../escape",
        "lib/../../escape",
        "policy.json",
    ] {
        let deps = vec![(bad.to_string(), b"x".as_slice())];
        let (_, msg, _) = command_error(train_command(&p, &chain_data(), &t.ctx(deps, &never)));
        assert!(msg.contains(&format!("`{bad}`")), "{bad}: {msg}");
        assert!(!Path::new(&marker).exists());
        assert!(!t.dir.path().join("escape").exists());
        assert!(!t.work().exists());
    }
    // A script the planner did not record is a wiring error, not a silent empty run.
    let mut p = p;
    p.script = Some("train.py".into());
    let deps = vec![("other.py".to_string(), b"x".as_slice())];
    let (_, msg, _) = command_error(train_command(&p, &chain_data(), &t.ctx(deps, &never)));
    assert!(
        msg.contains("`train.py`") && msg.contains("ingest"),
        "{msg}"
    );
    assert!(!Path::new(&marker).exists());
}

#[test]
fn load_time_check_names_placeholder_or_parameter() {
    let field = |p: &CommandParams| match check(p) {
        Err(Error::Param { field, msg }) => (field, msg),
        other => panic!("expected a parameter error, got {other:?}"),
    };
    let (f, m) = field(&params("echo {lr}", &[("smoothing", serde_json::json!(1))]));
    assert_eq!(f, "command");
    assert!(m.contains("`{lr}`"), "{m}");
    let (f, _) = field(&params("echo", &[("train", serde_json::json!("x"))]));
    assert_eq!(f, "train");
    let (f, m) = field(&params(
        "echo {hidden}",
        &[("hidden", serde_json::json!([64, 64]))],
    ));
    assert_eq!(f, "hidden");
    assert!(m.contains("array"), "{m}");
    let mut p = params("echo", &[]);
    for bad in [0.0, -1.0, CommandParams::TIMEOUT_MAX + 1.0] {
        p.timeout = bad;
        let (f, m) = field(&p);
        assert_eq!(f, "timeout");
        assert!(m.contains("one week"), "{m}");
    }
    p.timeout = CommandParams::TIMEOUT_MAX;
    check(&p).unwrap();
    p.deps = vec!["../up".into()];
    assert_eq!(field(&p).0, "deps");
    p.deps.clear();
    p.script = Some("/abs/train.py".into());
    assert_eq!(field(&p).0, "script");
    assert_eq!(field(&params("  ", &[])).0, "command");
}

#[test]
fn from_params_runs_the_check_and_keeps_settings_out_of_the_vars() {
    use super::super::AlgoConfig;
    let obj = |v: serde_json::Value| v.as_object().unwrap().clone();
    let e = AlgoConfig::from_params("command", &obj(serde_json::json!({"command": "echo {x}"})))
        .unwrap_err();
    assert!(e.to_string().contains("`{x}`"), "{e}");
    let cfg = AlgoConfig::from_params(
        "command",
        &obj(serde_json::json!({
            "command": "python3 {script} {s}", "script": "train.py", "deps": ["lib"],
            "timeout": 5, "s": 1
        })),
    )
    .unwrap();
    let AlgoConfig::Command(p) = &cfg else {
        panic!("{cfg:?}")
    };
    assert_eq!(p.script.as_deref(), Some("train.py"));
    assert_eq!(p.deps, ["lib"]);
    assert_eq!(p.timeout, 5.0);
    assert_eq!(p.vars.keys().collect::<Vec<_>>(), ["s"]);
    // The canonical form round-trips; the default timeout is left out of it.
    let canon = cfg.canonical_params();
    let again = AlgoConfig::from_params("command", canon.as_object().unwrap()).unwrap();
    assert_eq!(again, cfg);
    let plain = AlgoConfig::from_params("command", &obj(serde_json::json!({"command": "true"})))
        .unwrap()
        .canonical_params();
    assert_eq!(plain, serde_json::json!({"command": "true"}));
    for bad in [
        serde_json::json!({"command": "true", "timeout": -1}),
        serde_json::json!({"command": "true", "deps": "lib"}),
    ] {
        assert!(
            AlgoConfig::from_params("command", &obj(bad.clone())).is_err(),
            "{bad}"
        );
    }
}

#[test]
fn unknown_placeholder_is_named_and_nothing_runs() {
    let t = Task::new();
    let p = params(
        "touch ran; echo {lr}",
        &[("smoothing", serde_json::json!(1))],
    );
    let (ah, msg, _) = command_error(t.train(&p));
    assert_eq!(ah, "command#7");
    assert!(msg.contains("`{lr}`") && msg.contains("smoothing"), "{msg}");
    assert!(!t.work().exists());
    let p = params("echo {seed}", &[("seed", serde_json::json!(1))]);
    let (_, msg, _) = command_error(t.train(&p));
    assert!(msg.contains("`seed`"), "{msg}");
}

#[test]
fn failing_command_reports_status_and_stderr_and_leaves_nothing() {
    let t = Task::new();
    let p = params(
        &format!(
            "echo $$ > {}; (sleep 30 &); echo 'model exploded' >&2; exit 3",
            t.outside("pid")
        ),
        &[],
    );
    let (_, msg, stderr) = command_error(t.train(&p));
    assert!(msg.contains("exit status 3"), "{msg}");
    assert_eq!(stderr.trim(), "model exploded");
    assert!(
        !group_alive(t.pid("pid")),
        "the failed command's group survived"
    );
    assert!(!t.work().exists());
    let full = Error::Command {
        ah: "a".into(),
        msg,
        stderr,
    }
    .to_string();
    assert!(full.contains("model exploded"));
}

#[test]
fn large_output_goes_to_files_and_only_the_stderr_tail_is_kept() {
    let t = Task::new();
    // 20 MB on stdout, 100 kB then a last line on stderr.
    let p = params(
        "head -c 20000000 /dev/zero; head -c 100000 /dev/zero | tr '\\0' e >&2; echo LAST >&2; exit 1",
        &[],
    );
    let (_, msg, stderr) = command_error(t.train(&p));
    assert!(msg.contains("exit status 1"), "{msg}");
    assert!(stderr.starts_with("[... "), "{}", &stderr[..40]);
    assert!(
        stderr.ends_with("eeeLAST\n"),
        "{}",
        &stderr[stderr.len() - 20..]
    );
    assert!(stderr.len() < 8 * 1024 + 64, "{}", stderr.len());
    let p = params(
        "[ -f /proc/self/fd/1 ] && [ -f /proc/self/fd/2 ] && echo files >&2; exit 1",
        &[],
    );
    assert_eq!(command_error(t.train(&p)).2, "files\n");
    assert!(!t.work().exists());
}

#[test]
fn timeout_kills_the_group_and_names_the_setting() {
    let t = Task::new();
    let mut p = params(
        &format!("sleep 100 & echo $! > {}; wait", t.outside("pid")),
        &[],
    );
    p.timeout = 1.0;
    let start = Instant::now();
    let (_, msg, _) = command_error(t.train(&p));
    assert!(msg.contains("after 1 s (`timeout`)"), "{msg}");
    assert!(
        start.elapsed() < Duration::from_secs(8),
        "{:?}",
        start.elapsed()
    );
    assert!(!process_alive(t.pid("pid")), "sleep survived the timeout");
    assert!(!t.work().exists());
}

#[test]
fn a_backgrounded_child_does_not_hold_the_task() {
    let t = Task::new();
    let mut p =
        writes(r#"{"n_obs":6,"n_actions":2,"probs":[[1,0],[1,0],[1,0],[1,0],[1,0],[1,0]]}"#);
    p.command = format!("(sleep 30 & echo $! > {}); {}", t.outside("bg"), p.command);
    let start = Instant::now();
    trained(t.train(&p));
    assert!(
        start.elapsed() < Duration::from_secs(8),
        "{:?}",
        start.elapsed()
    );
    assert!(
        !process_alive(t.pid("bg")),
        "the backgrounded sleep survived"
    );
    assert!(!t.work().exists());
}

#[test]
fn cancellation_stops_the_command_promptly_and_removes_the_work() {
    let t = Task::new();
    let stop = AtomicBool::new(false);
    let p = params(
        &format!("echo $$ > {}; sleep 100000", t.outside("pid")),
        &[],
    );
    let cancelled = || stop.load(Ordering::SeqCst);
    std::thread::scope(|s| {
        let h = s.spawn(|| train_command(&p, &chain_data(), &t.ctx(Vec::new(), &cancelled)));
        let pid = t.pid("pid");
        let start = Instant::now();
        stop.store(true, Ordering::SeqCst);
        let out = h.join().unwrap();
        assert!(matches!(out, Ok(CommandOutcome::Cancelled)), "{out:?}");
        assert!(
            start.elapsed() < Duration::from_secs(2),
            "{:?}",
            start.elapsed()
        );
        assert!(!group_alive(pid));
    });
    assert!(!t.work().exists());
}

#[test]
fn stale_files_in_the_work_directory_are_gone_before_the_command_runs() {
    let t = Task::new();
    std::fs::create_dir_all(t.work()).unwrap();
    std::fs::write(
        t.work().join("policy.json"),
        r#"{"n_obs":6,"n_actions":2,"probs":[[1,0],[1,0],[1,0],[1,0],[1,0],[1,0]]}"#,
    )
    .unwrap();
    let p = params("echo note >&2", &[]);
    let (_, msg, stderr) = command_error(t.train(&p));
    assert!(msg.contains("could not read the policy"), "{msg}");
    assert_eq!(stderr.trim(), "note");
}

#[test]
fn bad_shapes_are_errors() {
    let t = Task::new();
    let cases = [
        (
            r#"{"n_obs":5,"n_actions":2,"probs":[[1,0],[1,0],[1,0],[1,0],[1,0]]}"#,
            "declares 5 x 2",
        ),
        (
            r#"{"n_obs":6,"n_actions":2,"probs":[[1,0],[1,0],[1,0],[1,0],[1,0]]}"#,
            "5 rows",
        ),
        (
            r#"{"n_obs":6,"n_actions":2,"probs":[[1,0],[1,0],[1,0],[1,0],[1,0],[1]]}"#,
            "row 5 has 1 entries",
        ),
        (r#"{"n_obs":6,"n_actions":2}"#, "not valid"),
        ("not json", "not valid"),
    ];
    for (json, want) in cases {
        let (_, msg, _) = command_error(t.train(&writes(json)));
        assert!(msg.contains(want), "{json}: {msg}");
    }
}

#[test]
fn bad_probabilities_are_errors() {
    let t = Task::new();
    let cases = [
        (
            r#"{"n_obs":6,"n_actions":2,"probs":[[1,0],[1,0],[0.5,0.6],[1,0],[1,0],[1,0]]}"#,
            "row 2 sums to",
        ),
        (
            r#"{"n_obs":6,"n_actions":2,"probs":[[1,0],[1,0],[1,0],[1.5,-0.5],[1,0],[1,0]]}"#,
            "row 3 holds -0.5",
        ),
    ];
    for (json, want) in cases {
        let (_, msg, _) = command_error(t.train(&writes(json)));
        assert!(msg.contains(want), "{json}: {msg}");
    }
    // Within 1e-6 is accepted as written.
    let ok = r#"{"n_obs":6,"n_actions":2,"probs":[[0.5,0.5000005],[1,0],[1,0],[1,0],[1,0],[1,0]]}"#;
    let p = trained(t.train(&writes(ok)));
    assert_eq!(p.probs(0, &[], 2).unwrap(), vec![0.5, 0.5000005]);
}

#[test]
fn continuous_domain_is_an_error() {
    let t = Task::new();
    let mut data = chain_data();
    data.domain = DomainKind::Tutorbot;
    let (_, msg, _) = command_error(train_command(
        &writes("{}"),
        &data,
        &t.ctx(Vec::new(), &never),
    ));
    assert!(msg.contains("continuous"), "{msg}");
}

/// Issue 26: a FIFO at `{policy}` blocked the read in `open()` for good; a link to
/// `/dev/zero` was read until memory ran out. Neither is read: the task fails at once.
#[test]
fn a_policy_that_is_not_a_regular_file_fails_at_once() {
    let t = Task::new();
    let good = t.outside("good.json");
    std::fs::write(
        &good,
        r#"{"n_obs":6,"n_actions":2,"probs":[[1,0],[1,0],[1,0],[1,0],[1,0],[1,0]]}"#,
    )
    .unwrap();
    let cases = [
        ("mkfifo {policy}".to_string(), "a FIFO"),
        // A writer holding the FIFO open does not make it readable either.
        (
            "mkfifo {policy}; (exec 3<>{policy}; sleep 30) &".to_string(),
            "a FIFO",
        ),
        ("ln -s /dev/zero {policy}".to_string(), "a symbolic link"),
        (format!("ln -s {good} {{policy}}"), "a symbolic link"),
        ("mkdir {policy}".to_string(), "a folder"),
    ];
    for (cmd, want) in cases {
        let start = Instant::now();
        let (_, msg, _) = command_error(t.train(&params(&cmd, &[])));
        assert!(
            msg.contains(want) && msg.contains("regular file"),
            "{cmd}: {msg}"
        );
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "{cmd}: {:?}",
            start.elapsed()
        );
        assert!(!t.work().exists(), "{cmd}: the work directory is left");
    }
}

#[test]
fn a_policy_larger_than_the_cap_is_not_read() {
    let t = Task::new();
    let p = params(
        &format!("truncate -s {} {{policy}}", super::process::OUTPUT_MAX + 1),
        &[],
    );
    let (_, msg, _) = command_error(t.train(&p));
    assert!(msg.contains("larger than 64 MiB"), "{msg}");
}

/// Issue 26 item 13: a command's stderr reached the terminal raw, escape sequences and
/// all (retitling the window, clearing the screen).
#[test]
fn escape_sequences_in_stderr_are_neutralised() {
    let t = Task::new();
    let p = params(
        r"printf 'a\033]0;pwned\007b\033[2Jc\rd\r\ne\tf\342\200\256g\302\233h\n' >&2; exit 1",
        &[],
    );
    let (_, _, stderr) = command_error(t.train(&p));
    assert_eq!(
        stderr,
        "a\\x1b]0;pwned\\x07b\\x1b[2Jc\\x0dd\ne\tf\\u{202e}g\\x9bh\n"
    );
    assert!(
        !stderr
            .chars()
            .any(|c| c.is_control() && c != '\n' && c != '\t')
    );
}

/// `threads` reaches the command as `{threads}` and in the variables the numeric
/// libraries read; it is refused outside 1..=THREADS_MAX, and it enters the canonical
/// form (hence the key) only when it is not 1.
#[test]
fn threads_reach_the_command_and_the_key_only_when_set() {
    let t = Task::new();
    let seen = t.outside("seen");
    let mut p = writes(
        r#"{"n_obs": 6, "n_actions": 2, "probs": [[0.5,0.5],[0.5,0.5],[0.5,0.5],[0.5,0.5],[0.5,0.5],[0.5,0.5]]}"#,
    );
    p.command = format!(
        "echo \"$OMP_NUM_THREADS $MKL_NUM_THREADS $OPENBLAS_NUM_THREADS {{threads}}\" > {seen} && {}",
        p.command
    );
    for (threads, want) in [(1, "1 1 1 1"), (3, "3 3 3 3")] {
        p.threads = threads;
        trained(t.train(&p));
        assert_eq!(std::fs::read_to_string(&seen).unwrap().trim(), want);
    }
    for bad in [0, CommandParams::THREADS_MAX + 1] {
        p.threads = bad;
        let e = check(&p).unwrap_err();
        assert!(
            matches!(&e, Error::Param { field, .. } if field == "threads"),
            "{e}"
        );
    }
    use super::super::AlgoConfig;
    let canon = |v: serde_json::Value| {
        AlgoConfig::from_params("command", v.as_object().unwrap())
            .unwrap()
            .canonical_params()
    };
    assert_eq!(
        canon(serde_json::json!({"command": "true", "threads": 1})),
        serde_json::json!({"command": "true"})
    );
    assert_eq!(
        canon(serde_json::json!({"command": "true", "threads": 2})),
        serde_json::json!({"command": "true", "threads": 2})
    );
}
