//! What a newcomer sees: closed pipes, colour, progress off a terminal, help, times and
//! counts that agree between commands.
use std::collections::HashSet;
use std::io::Read;
use std::process::{Command, ExitStatus, Stdio};

use serde_json::Value;

use super::util::{Sandbox, text};

/// Two P-MDP AHs, two RRS splits, no oracle: the retrain stage asks for trainings on all
/// data that are not in the plan. About a second of work.
const TINY: &str = "name: tiny
seed: 3
dataset:
  env: sepsis-pomdp
  trajectories: 40
  behavior: {policy: behavior, epsilon: 0.05}
splits:
  rrs: {repeats: 2, valid_fraction: 0.5}
algorithms:
  - algo: pmdp
    grid: {beta: [0, 0.5]}
ope: wis
selectors: [one-split, rrs-2]
truth: exact
";

/// One AH whose training fails, so the run logs an error (the only coloured output).
const FAILING: &str = "name: failing
seed: 1
dataset:
  env: sepsis-pomdp
  trajectories: 20
  behavior: {policy: behavior, epsilon: 0.05}
splits:
  rrs: {repeats: 1, valid_fraction: 0.5}
algorithms:
  - algo: command
    params: {command: \"echo no model >&2; exit 3\"}
ope: wis
selectors: [one-split]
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
    assert!(help.contains("--color <WHEN>"), "{help}");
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

/// `N results in M distinct artifacts` in `text`.
fn counts_in(text: &str) -> (usize, usize) {
    let at = text
        .find(" results in ")
        .unwrap_or_else(|| panic!("no counts in {text}"));
    let n = text[..at]
        .rsplit(|c: char| !c.is_ascii_digit())
        .next()
        .unwrap()
        .parse()
        .unwrap();
    let m = text[at + " results in ".len()..]
        .split_whitespace()
        .next()
        .unwrap()
        .parse()
        .unwrap();
    (n, m)
}

#[test]
fn status_and_verify_count_the_same_results_and_artifacts() {
    let sb = Sandbox::new();
    sb.write("p.yaml", TINY);
    ok(&sb, &["run", "p.yaml"]);
    let (status, _) = ok(&sb, &["status"]);
    let (verify, _) = ok(&sb, &["verify"]);
    let cache = flow_cache::Cache::open(&sb.path().join(".flow")).unwrap();
    let results = cache.index().all_results().unwrap();
    let distinct: HashSet<_> = results.iter().map(|r| r.artifact).collect();
    let want = (results.len(), distinct.len());
    assert_eq!(counts_in(&status), want, "{status}");
    assert_eq!(counts_in(&verify), want, "{verify}");
    let per_stage: usize = status
        .lines()
        .skip(1)
        .filter(|l| !l.contains("no result names"))
        .map(|l| {
            l.split_whitespace()
                .nth(1)
                .unwrap()
                .parse::<usize>()
                .unwrap()
        })
        .sum();
    assert_eq!(
        per_stage,
        results.len(),
        "the per-stage rows add up:\n{status}"
    );

    // Two results naming one artifact: one corrupt artifact forgets both.
    let twins: Vec<_> = results
        .iter()
        .filter(|r| results.iter().filter(|o| o.artifact == r.artifact).count() > 1)
        .collect();
    let victim = twins.first().copied().unwrap_or(&results[0]);
    let sharing = results
        .iter()
        .filter(|r| r.artifact == victim.artifact)
        .count();
    let artifact = victim.artifact;
    drop(cache);
    super::util::tamper(&sb.path().join(".flow"), &artifact, |b| {
        *b = b"garbage".to_vec()
    });
    let out = sb.run(&["verify"]);
    let (verify, _) = text(&out);
    assert_eq!(out.status.code(), Some(1), "{verify}");
    let s = if sharing == 1 { "" } else { "s" };
    assert!(
        verify.contains(&format!(": 1 corrupt, {sharing} result{s} forgotten")),
        "{verify}"
    );
    assert_eq!(counts_in(&verify), want, "{verify}");
    let (status, _) = ok(&sb, &["status"]);
    assert_eq!(
        counts_in(&status),
        (want.0 - sharing, want.1 - 1),
        "{status}"
    );
}

/// `(done, total)` from a progress line's `done/total tasks`.
fn done_of(line: &str) -> (usize, usize) {
    let counts = line
        .split_whitespace()
        .find(|w| w.contains('/'))
        .unwrap_or_else(|| panic!("no done/total in {line:?}"));
    let (d, t) = counts.split_once('/').unwrap();
    (d.parse().unwrap(), t.parse().unwrap())
}

#[test]
fn piped_progress_is_a_line_per_stage_with_a_fixed_total() {
    let sb = Sandbox::new();
    // Without true values the all-data trainings are found at run time (with them, every
    // AH's all-data training is planned, for the oracle): the line must count them apart.
    sb.write("p.yaml", &TINY.replace("truth: exact", "truth: none"));
    let p = plan(&sb, "p.yaml");
    let total = p["counts"]["total"].as_u64().unwrap() as usize;
    let stages: HashSet<&str> = p["tasks"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["stage"].as_str().unwrap())
        .collect();
    let t0 = std::time::Instant::now();
    let (out, err) = ok(&sb, &["run", "p.yaml", "-j", "2"]);
    let seconds = t0.elapsed().as_secs() as usize;
    let lines: Vec<&str> = err.lines().collect();
    assert_eq!(
        lines[0],
        format!("flow: {total} tasks, 0 cached, {total} to run on 2 jobs")
    );
    // One line per stage kind, plus at most one per 10 s.
    assert!(
        lines.len() <= 1 + stages.len() + seconds / 10,
        "{} lines:\n{err}",
        lines.len()
    );
    let mut done_stages = HashSet::new();
    let mut last = 0;
    for l in &lines[1..] {
        let rest = l.strip_prefix("flow: ").unwrap_or_else(|| panic!("{l:?}"));
        if let Some((stage, _)) = rest.split_once(" done; ") {
            assert!(done_stages.insert(stage), "{stage} done twice:\n{err}");
        }
        let (done, of) = done_of(rest);
        assert_eq!(of, total, "the total never grows:\n{err}");
        assert!(done >= last && done <= total, "{err}");
        last = done;
        let running: usize = rest
            .split(", ")
            .find_map(|f| f.strip_prefix("running "))
            .unwrap()
            .parse()
            .unwrap();
        assert!(running <= 2, "at most the jobs run: {l}");
    }
    assert_eq!(done_stages, stages, "a line for every stage kind:\n{err}");
    assert_eq!(last, total);
    // Retrain's trainings on all data are not in the plan: counted apart, and the run's
    // summary counts them on top of the plan.
    let last_line = lines.last().unwrap();
    let extra: usize = last_line
        .split(", +")
        .nth(1)
        .and_then(|s| s.split_whitespace().next())
        .unwrap_or_else(|| panic!("no run-time tasks in {last_line:?}"))
        .parse()
        .unwrap();
    assert!(
        last_line.contains(&format!("+{extra} found at run time ({extra} done)")),
        "{last_line}"
    );
    assert!(
        out.contains(&format!("{} tasks: 0 cached", total + extra)),
        "{out}"
    );
    assert!(
        !last_line.contains("ETA"),
        "no ETA when nothing is left: {last_line}"
    );

    // A cached run says so in one line.
    let (_, err) = ok(&sb, &["run", "p.yaml", "-j", "2"]);
    assert_eq!(
        err.trim_end(),
        format!("flow: {total} tasks, {total} cached, 0 to run on 2 jobs")
    );
    let (_, err) = ok(&sb, &["run", "p.yaml", "-q"]);
    assert_eq!(err, "", "-q prints no progress");
}

/// `flow ARGS` under a pseudo-terminal made by util-linux `script`, with extra
/// environment variables; `None` when `script` is not installed.
fn under_a_terminal(sb: &Sandbox, args: &[&str], env: &[(&str, &str)]) -> Option<String> {
    let ok = Command::new("script")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        return None;
    }
    let quote = |s: &str| format!("'{}'", s.replace('\'', r"'\''"));
    let line = std::iter::once(env!("CARGO_BIN_EXE_flow"))
        .chain(args.iter().copied())
        .map(quote)
        .collect::<Vec<_>>()
        .join(" ");
    let mut c = Command::new("script");
    c.args(["-qec", &line, "/dev/null"])
        .current_dir(sb.path())
        .stdin(Stdio::null())
        .env_remove("NO_COLOR")
        .env("FLOW_LOG", "error");
    for (k, _) in std::env::vars() {
        if k.starts_with("FLOW_") && k != "FLOW_LOG" {
            c.env_remove(k);
        }
    }
    for (k, v) in env {
        c.env(k, v);
    }
    let out = c.output().unwrap();
    Some(String::from_utf8_lossy(&out.stdout).into_owned())
}

#[test]
fn no_color_and_the_color_flag_are_obeyed() {
    let sb = Sandbox::new();
    sb.write("p.yaml", FAILING);
    let run = ["run", "p.yaml", "-j", "1"];
    let Some(plain) = under_a_terminal(&sb, &run, &[("NO_COLOR", "1")]) else {
        println!("skipped: util-linux `script` is not installed");
        return;
    };
    assert!(plain.contains("no model"), "the error is shown:\n{plain}");
    assert!(
        !plain.contains('\x1b'),
        "NO_COLOR=1 on a terminal: no escape codes, not even the bar's:\n{plain:?}"
    );
    let never = under_a_terminal(&sb, &["--color", "never", "run", "p.yaml", "-q"], &[]).unwrap();
    assert!(
        never.contains("no model") && !never.contains('\x1b'),
        "{never:?}"
    );
    // The same terminal without NO_COLOR is coloured: the checks above can fail.
    let coloured = under_a_terminal(&sb, &["run", "p.yaml", "-q"], &[]).unwrap();
    assert!(coloured.contains("\x1b["), "{coloured:?}");
    let empty = under_a_terminal(&sb, &["run", "p.yaml", "-q"], &[("NO_COLOR", "")]).unwrap();
    assert!(
        empty.contains("\x1b["),
        "an empty NO_COLOR is unset: {empty:?}"
    );

    let piped = sb.run(&["run", "p.yaml", "-q", "--color", "always"]);
    let (_, err) = text(&piped);
    assert_eq!(piped.status.code(), Some(1), "{err}");
    assert!(
        err.contains("\x1b["),
        "--color always colours a pipe: {err:?}"
    );
    let piped = sb.run(&["run", "p.yaml", "-q"]);
    assert!(
        !text(&piped).1.contains('\x1b'),
        "a pipe is not coloured by default"
    );
}
