//! What a newcomer sees: closed pipes, colour, progress off a terminal, help, times and
//! counts that agree between commands.
use std::io::Read;
use std::process::{ExitStatus, Stdio};

use serde_json::Value;

use super::util::{Sandbox, text};

/// Two P-MDP AHs, two RRS splits, no oracle: the retrain stage asks for trainings on all
/// data that are not in the plan. About a second of work.
const TINY: &str = "name: tiny
seed: 3
dataset:
  env: sepsis-pomdp
  trajectories: 40
  behavior: {policy: optimal, epsilon: 0.05}
splits:
  rrs: {repeats: 2, valid_fraction: 0.5}
algorithms:
  - algo: pmdp
    grid: {beta: [0, 0.5]}
ope: wis
selectors: [one-split, rrs-2]
truth: exact
";

fn ok(sb: &Sandbox, args: &[&str]) -> (String, String) {
    let out = sb.run(args);
    let (o, e) = text(&out);
    assert_eq!(
        out.status.code(),
        Some(0),
        "flow {args:?}\nstdout:\n{o}\nstderr:\n{e}"
    );
    (o, e)
}

fn plan(sb: &Sandbox, file: &str) -> Value {
    serde_json::from_str(&ok(sb, &["plan", file, "--json"]).0).unwrap()
}

/// The key of the first task of `stage` in the plan.
fn key_of(plan: &Value, stage: &str) -> String {
    plan["tasks"]
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["stage"] == stage)
        .unwrap()["key"]
        .as_str()
        .unwrap()
        .to_string()
}

/// Runs `flow ARGS` with stdout a pipe whose reading end is closed at once, as `head`
/// does once it has its lines. Closing before the first write, rather than after reading
/// one line, makes every write fail: these outputs fit in the pipe's buffer, so a reader
/// that first read a line would often close a pipe that has nothing more to carry.
fn with_closed_stdout(sb: &Sandbox, args: &[&str]) -> (ExitStatus, String) {
    let mut child = sb
        .cmd(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let mut err = String::new();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    (child.wait().unwrap(), err)
}

#[test]
fn every_command_survives_a_closed_pipe() {
    let sb = Sandbox::new();
    sb.write("p.yaml", TINY);
    ok(&sb, &["run", "p.yaml", "-j", "2"]);
    let p = plan(&sb, "p.yaml");
    let train = key_of(&p, "train");
    ok(
        &sb,
        &[
            "env",
            "sample",
            "sepsis-pomdp",
            "--trajectories",
            "5",
            "--out",
            "d.csv",
        ],
    );
    let commands: &[&[&str]] = &[
        &["show", &train],
        &["show", &train[..8]],
        &["plan", "p.yaml"],
        &["plan", "p.yaml", "--json"],
        &["dag", "p.yaml"],
        &["dag", "p.yaml", "--format", "mermaid"],
        &["status"],
        &["verify"],
        &["run", "p.yaml"],
        &["worker", &train],
        &["env", "value", "sepsis-pomdp"],
        &["env", "stats", "d.csv"],
        &["--help"],
        &["run", "--help"],
    ];
    for args in commands {
        let (status, err) = with_closed_stdout(&sb, args);
        assert!(
            status.success() && !err.contains("panicked") && !err.contains("error"),
            "flow {args:?} into a closed pipe: {status}\n{err}"
        );
    }
    // Closing the pipe changes nothing else: the cache is still whole.
    let (out, _) = ok(&sb, &["verify"]);
    assert!(out.contains(" 0 corrupt"), "{out}");
}

#[test]
fn a_full_disk_is_an_error_and_not_a_closed_pipe() {
    if !std::path::Path::new("/dev/full").exists() {
        println!("skipped: no /dev/full");
        return;
    }
    let sb = Sandbox::new();
    sb.write("p.yaml", TINY);
    let out = sb
        .cmd(&["dag", "p.yaml"])
        .stdout(std::fs::File::create("/dev/full").unwrap())
        .output()
        .unwrap();
    let (_, err) = text(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("writing to stdout") && !err.contains("panicked"),
        "{err}"
    );
}

#[test]
fn help_names_each_flag_once() {
    let sb = Sandbox::new();
    let (help, _) = ok(&sb, &["run", "--help"]);
    assert!(help.contains("-j, --jobs"), "{help}");
    assert!(!help.contains("alias"), "{help}");
    assert_eq!(help.matches("--jobs").count(), 1, "{help}");
}

/// Whether `s` is `YYYY-MM-DDTHH:MM:SSZ`.
fn is_rfc3339_utc(s: &str) -> bool {
    let b = s.as_bytes();
    b.len() == 20
        && b.iter().enumerate().all(|(i, c)| match i {
            4 | 7 => *c == b'-',
            10 => *c == b'T',
            13 | 16 => *c == b':',
            19 => *c == b'Z',
            _ => c.is_ascii_digit(),
        })
}

#[test]
fn show_prints_readable_times() {
    let sb = Sandbox::new();
    sb.write("p.yaml", TINY);
    let before = flow_cache::now();
    ok(&sb, &["run", "p.yaml"]);
    let key = key_of(&plan(&sb, "p.yaml"), "train");
    let (show, _) = ok(&sb, &["show", &key]);
    let line = show
        .lines()
        .find(|l| l.starts_with("computed: "))
        .unwrap_or_else(|| panic!("{show}"));
    assert!(!line.contains("unix"), "{line}");
    let (head, when) = line.rsplit_once(", finished ").unwrap();
    assert!(is_rfc3339_utc(when), "{line}");
    // The year and day are today's (UTC), not some other epoch.
    let secs = before as i64;
    let year = 1970 + secs / 31_556_952;
    assert!(
        when.starts_with(&year.to_string()) || when.starts_with(&(year + 1).to_string()),
        "{line}"
    );
    let took = head.strip_prefix("computed: ").unwrap();
    assert!(
        [" ms on ", " s on ", " min on "]
            .iter()
            .any(|u| took.contains(u)),
        "a duration with a unit: {line}"
    );
}
