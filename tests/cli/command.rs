//! `algo: command` through the binary: load-time refusals, the work directory as the
//! command's folder, timeouts, background children, and both Ctrl-Cs.
//!
//! Hermetic inputs: `script:` and `deps:` resolve against the pipeline file's folder from
//! any shell folder, their bytes are part of the train keys (edit one, its pairs rerun),
//! and a `deps` folder appears, walked, at its relative path in the work directory.
//!
//! Commands here leave evidence (pids, folders) at absolute paths in the sandbox, since
//! they run inside `.flow/work/<task>/`. One job (`-j 1`) keeps one command at a time.

use std::path::Path;
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

use super::util::{Sandbox, text};

/// A one-split Sepsis pipeline whose only pair is `command` with the given `params:`
/// lines (YAML, indented by six spaces).
fn pipeline(params: &str) -> String {
    format!(
        "name: cmd
seed: 3
dataset: {{env: sepsis-pomdp, trajectories: 40}}
splits: {{rrs: {{repeats: 1, valid_fraction: 0.5}}}}
algorithms:
  - algo: command
    params:
{params}
ope: wis
selectors: [one-split]
"
    )
}

/// A uniform Sepsis-POMDP policy file in the sandbox, for commands to copy.
fn uniform_policy(sb: &Sandbox) -> String {
    let probs = vec![vec![0.125; 8]; 144];
    let json = serde_json::json!({"n_obs": 144, "n_actions": 8, "probs": probs});
    let p = sb.write("uniform.json", &json.to_string());
    p.to_string_lossy().into_owned()
}

/// An absolute path in the sandbox, as commands must use.
fn abs(sb: &Sandbox, name: &str) -> String {
    sb.path().join(name).to_string_lossy().into_owned()
}

/// Whether `pid` runs (a zombie does not: this machine's pid 1 may never reap orphans).
fn alive(pid: i32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|s| {
        let state = s[s.rfind(')').map_or(0, |i| i + 1)..]
            .split_whitespace()
            .next();
        !matches!(state, Some("Z" | "X") | None)
    })
}

/// Waits up to `limit` for `pid` to stop running; whether it did.
fn dies_within(pid: i32, limit: Duration) -> bool {
    let deadline = Instant::now() + limit;
    while alive(pid) {
        if Instant::now() > deadline {
            return false;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    true
}

/// The pids commands appended to `name`, waiting up to 60 s for the first.
fn pids(sb: &Sandbox, name: &str) -> Vec<i32> {
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let found: Vec<i32> = std::fs::read_to_string(sb.path().join(name))
            .unwrap_or_default()
            .lines()
            .filter_map(|l| l.trim().parse().ok())
            .collect();
        if !found.is_empty() {
            return found;
        }
        assert!(Instant::now() < deadline, "no command wrote {name}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Task folders left in `.flow/work/`.
fn work_left(sb: &Sandbox) -> Vec<String> {
    std::fs::read_dir(sb.path().join(".flow/work"))
        .map(|rd| {
            rd.flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default()
}

fn sigint(child: &Child) {
    let status = std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
}

/// Waits up to `limit` for `child` to exit, killing it and failing the test otherwise.
fn exit_code_within(child: &mut Child, limit: Duration) -> Option<i32> {
    let deadline = Instant::now() + limit;
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return status.code();
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            panic!("flow did not exit within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn template_and_setting_mistakes_exit_2_before_any_cache_exists() {
    let cases = [
        ("      command: 'echo {lr}'\n      smoothing: 1", "`{lr}`"),
        (
            "      command: 'echo {train}'\n      train: x.json",
            "`train`",
        ),
        ("      command: 'echo {seed}'\n      seed: 4", "`seed`"),
        (
            "      command: 'run {layers}'\n      layers: [64, 64]",
            "`layers` is an array",
        ),
        (
            "      command: 'sleep {timeout}'",
            "`{timeout}` is not a placeholder",
        ),
        ("      command: 'python3 {script}'", "set `script:`"),
        ("      command: 'true'\n      timeout: 0", "timeout"),
        ("      command: 'true'\n      timeout: -5", "timeout"),
        ("      command: 'true'\n      timeout: 700000", "one week"),
        (
            "      command: 'true'\n      script: /abs/train.py",
            "absolute",
        ),
        ("      command: 'true'\n      deps: [../outside]", "`..`"),
        (
            "      command: 'true'\n      deps: [policy.json]",
            "flow's own",
        ),
    ];
    for (params, want) in cases {
        let sb = Sandbox::new();
        sb.write("p.yaml", &pipeline(params));
        let out = sb.run(&["run", "p.yaml"]);
        let (_, err) = text(&out);
        assert_eq!(out.status.code(), Some(2), "{params}: {err}");
        assert!(err.contains(want), "{params}: expected {want:?} in\n{err}");
        assert!(
            !sb.path().join(".flow").exists(),
            "{params}: a cache was created"
        );
    }
}

#[test]
fn commands_run_in_their_own_work_folder_which_is_removed() {
    let sb = Sandbox::new();
    let policy = uniform_policy(&sb);
    let cwd = abs(&sb, "cwd");
    sb.write(
        "p.yaml",
        &pipeline(&format!(
            "      command: 'pwd >> {cwd}; ls >> {cwd}.ls; cp {policy} {{policy}}'"
        )),
    );
    let out = sb.run(&["run", "p.yaml", "-j", "1"]);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out).1);
    let work = sb.path().canonicalize().unwrap().join(".flow/work");
    let dirs: Vec<String> = std::fs::read_to_string(&cwd)
        .unwrap()
        .lines()
        .map(str::to_string)
        .collect();
    assert!(dirs.len() >= 2, "one line per train task: {dirs:?}");
    for d in &dirs {
        let d = Path::new(d)
            .canonicalize()
            .unwrap_or_else(|_| Path::new(d).to_path_buf());
        assert_eq!(d.parent(), Some(work.as_path()), "ran in {}", d.display());
    }
    // The work folder held flow's files, and is gone.
    let ls = std::fs::read_to_string(format!("{cwd}.ls")).unwrap();
    assert!(
        ls.contains("train.json") && ls.contains("stderr.log"),
        "{ls}"
    );
    assert!(work_left(&sb).is_empty(), "{:?}", work_left(&sb));
}

#[test]
fn a_timeout_kills_the_command_and_its_children() {
    let sb = Sandbox::new();
    let pidfile = abs(&sb, "pids");
    sb.write(
        "p.yaml",
        &pipeline(&format!(
            "      command: 'sleep 100000 & echo $! >> {pidfile}; echo $$ >> {pidfile}; wait'\n      timeout: 1"
        )),
    );
    let start = Instant::now();
    let out = sb.run(&["run", "p.yaml", "-j", "1"]);
    let (_, err) = text(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("after 1 s (`timeout`)"), "{err}");
    assert!(
        start.elapsed() < Duration::from_secs(60),
        "{:?}",
        start.elapsed()
    );
    for pid in pids(&sb, "pids") {
        assert!(
            dies_within(pid, Duration::from_secs(1)),
            "pid {pid} survived the timeout"
        );
    }
    assert!(work_left(&sb).is_empty(), "{:?}", work_left(&sb));
}

#[test]
fn a_backgrounded_child_does_not_hold_the_run() {
    let sb = Sandbox::new();
    let policy = uniform_policy(&sb);
    let pidfile = abs(&sb, "bg");
    sb.write(
        "p.yaml",
        &pipeline(&format!(
            "      command: '(sleep 100000 & echo $! >> {pidfile}); cp {policy} {{policy}}'"
        )),
    );
    let start = Instant::now();
    let out = sb.run(&["run", "p.yaml", "-j", "2"]);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out).1);
    assert!(
        start.elapsed() < Duration::from_secs(60),
        "{:?}",
        start.elapsed()
    );
    let bg = pids(&sb, "bg");
    assert!(bg.len() >= 2, "one per train task: {bg:?}");
    for pid in bg {
        assert!(
            dies_within(pid, Duration::from_secs(1)),
            "background pid {pid} survived"
        );
    }
}

#[test]
fn the_first_ctrl_c_stops_a_running_command_promptly() {
    let sb = Sandbox::new();
    let pidfile = abs(&sb, "pids");
    sb.write(
        "p.yaml",
        &pipeline(&format!(
            "      command: 'echo $$ >> {pidfile}; sleep 100000'"
        )),
    );
    let mut child = sb
        .cmd(&["run", "p.yaml", "-j", "1", "-q"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let pid = pids(&sb, "pids")[0];
    sigint(&child);
    assert_eq!(
        exit_code_within(&mut child, Duration::from_secs(10)),
        Some(130)
    );
    assert!(
        dies_within(pid, Duration::from_secs(1)),
        "the command survived Ctrl-C"
    );
    assert!(work_left(&sb).is_empty(), "{:?}", work_left(&sb));
}

#[test]
fn the_second_ctrl_c_kills_a_command_that_ignores_sigterm() {
    let sb = Sandbox::new();
    let pidfile = abs(&sb, "pids");
    // SIGTERM is ignored by the shell and the sleep, so after the first Ctrl-C flow would
    // wait its grace period before SIGKILL; the second must not leave them behind.
    sb.write(
        "p.yaml",
        &pipeline(&format!(
            "      command: 'trap \"\" TERM; sleep 100000 & echo $! >> {pidfile}; echo $$ >> {pidfile}; wait'"
        )),
    );
    let mut child = sb
        .cmd(&["run", "p.yaml", "-j", "1", "-q"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let found = pids(&sb, "pids");
    while pids(&sb, "pids").len() < 2 {
        std::thread::sleep(Duration::from_millis(20));
    }
    sigint(&child);
    std::thread::sleep(Duration::from_millis(300));
    sigint(&child);
    assert_eq!(
        exit_code_within(&mut child, Duration::from_secs(10)),
        Some(130)
    );
    for pid in pids(&sb, "pids") {
        assert!(
            dies_within(pid, Duration::from_millis(500)),
            "pid {pid} outlived flow (first seen {found:?})"
        );
    }
    assert!(work_left(&sb).is_empty(), "{:?}", work_left(&sb));
}

/// A pipeline in `sb/proj/` whose command pair runs `proj/bin/train.sh`, which reads
/// `proj/lib/table.json` (a `deps` folder) and copies it as the policy.
fn project(sb: &Sandbox) -> std::path::PathBuf {
    let dir = sb.path().join("proj");
    std::fs::create_dir_all(dir.join("bin")).unwrap();
    std::fs::create_dir_all(dir.join("lib/more")).unwrap();
    std::fs::write(
        dir.join("bin/train.sh"),
        "#!/bin/sh\ntest -f lib/more/note.txt || exit 7\ncp lib/table.json \"$1\"\n",
    )
    .unwrap();
    std::fs::write(dir.join("lib/more/note.txt"), "hello\n").unwrap();
    let policy = uniform_policy(sb);
    std::fs::copy(&policy, dir.join("lib/table.json")).unwrap();
    std::fs::write(
        dir.join("p.yaml"),
        pipeline(
            "      command: sh {script} {policy}\n      script: bin/train.sh\n      deps: [lib]",
        ),
    )
    .unwrap();
    dir
}

fn executed_trains(dir: &Path) -> u64 {
    let j: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("results/cmd/run.json")).unwrap()).unwrap();
    j["executed"]["train"].as_u64().unwrap_or(0)
}

#[test]
fn script_and_deps_resolve_against_the_pipeline_folder_and_their_content_is_in_the_key() {
    let sb = Sandbox::new();
    let dir = project(&sb);
    // From the project's own folder, as `cd examples/command && flow run pipeline.yaml`.
    let cache = sb.path().join(".flow");
    let run = |cwd: &Path| {
        let o = sb
            .cmd(&[
                "run",
                "p.yaml",
                "--cache",
                cache.to_str().unwrap(),
                "-j",
                "1",
            ])
            .current_dir(cwd)
            .output()
            .unwrap();
        let (out, err) = text(&o);
        assert!(o.status.success(), "{out}\n{err}");
    };
    run(&dir);
    // The split's two halves (the figure pool holds its swap) and all data.
    assert_eq!(executed_trains(&dir), 3, "both halves and all data");
    run(&dir);
    assert_eq!(executed_trains(&dir), 0, "unchanged files: cached");

    // Editing a file inside the deps folder reruns the pair's trainings.
    std::fs::write(dir.join("lib/more/note.txt"), "changed\n").unwrap();
    run(&dir);
    assert_eq!(executed_trains(&dir), 3);
    // So does editing the script; --why names the file's hash.
    std::fs::write(
        dir.join("bin/train.sh"),
        "#!/bin/sh\n# edited\ntest -f lib/more/note.txt || exit 7\ncp lib/table.json \"$1\"\n",
    )
    .unwrap();
    let o = sb
        .cmd(&[
            "plan",
            "p.yaml",
            "--why",
            "--cache",
            cache.to_str().unwrap(),
        ])
        .current_dir(&dir)
        .output()
        .unwrap();
    let (plan, err) = text(&o);
    assert!(o.status.success(), "{err}");
    assert!(plan.contains("files[0].file.blake3"), "{plan}");
    run(&dir);
    assert_eq!(executed_trains(&dir), 3);
}
