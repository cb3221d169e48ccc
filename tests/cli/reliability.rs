//! Issue 26's adversary, through the binary: folders flow did not write, reports of
//! another plan, a command's odd outputs, unusable output paths, leftover temporary
//! folders, large data files.

use std::path::Path;

use super::run::ok_run;
use super::util::{Sandbox, refused, text};

/// One P-MDP pair on one split: about a second of work.
const TINY: &str = "name: tiny
seed: 3
dataset: {env: sepsis-pomdp, trajectories: 40}
splits: {rrs: {repeats: 1, valid_fraction: 0.5}}
algorithms:
  - algo: pmdp
    params: {iterations: 20}
ope: wis
selectors: [one-split]
truth: exact
";

/// [`TINY`] with another seed: another plan of the same name.
fn tiny_seed(seed: u32) -> String {
    TINY.replace("seed: 3", &format!("seed: {seed}"))
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap()
}

#[test]
fn a_folder_flow_did_not_write_is_never_moved_or_deleted() {
    let sb = Sandbox::new();
    std::fs::create_dir(sb.path().join("mydata")).unwrap();
    sb.write("mydata/notes.txt", "precious\n");
    sb.write("p.yaml", &TINY.replace("name: tiny", "name: mydata"));
    let err = refused(
        &sb,
        &["run", "p.yaml", "--out", "."],
        "was not written by flow",
    );
    assert!(err.contains("mydata"), "{err}");
    assert_eq!(read(&sb.path().join("mydata/notes.txt")), "precious\n");
    assert!(!sb.path().join("mydata.previous").exists());
    assert!(!sb.path().join("mydata/run.json").exists());
    assert!(!sb.path().join(".flow").exists(), "nothing cached");

    // A `.previous` flow did not write, which moving flow's own folder aside would
    // delete, is refused too.
    sb.write("a.yaml", TINY);
    sb.write("b.yaml", &tiny_seed(4));
    ok_run(&sb, &["run", "a.yaml", "-q"]);
    std::fs::create_dir(sb.path().join("results/tiny.previous")).unwrap();
    sb.write("results/tiny.previous/notes.txt", "precious\n");
    refused(
        &sb,
        &["run", "b.yaml", "-q"],
        "tiny.previous exists and was not written by flow",
    );
    assert_eq!(
        read(&sb.path().join("results/tiny.previous/notes.txt")),
        "precious\n"
    );
    assert!(sb.path().join("results/tiny/summary.md").is_file());

    // flow's own folders are still moved aside, and an empty folder is taken.
    std::fs::remove_dir_all(sb.path().join("results/tiny.previous")).unwrap();
    ok_run(&sb, &["run", "b.yaml", "-q"]);
    assert!(sb.path().join("results/tiny.previous/run.json").is_file());
    ok_run(&sb, &["run", "a.yaml", "-q"]);
    std::fs::create_dir(sb.path().join("empty")).unwrap();
    sb.write("e.yaml", &TINY.replace("name: tiny", "name: empty"));
    ok_run(&sb, &["run", "e.yaml", "-q", "--out", "."]);
    assert!(sb.path().join("empty/summary.md").is_file());
}

/// The key of the report task of `file`: the plan a results folder's `run.json` names.
fn report_key(sb: &Sandbox, file: &str) -> String {
    let (json, _) = ok_run(sb, &["plan", file, "--json"]);
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    v["tasks"]
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["stage"] == "report")
        .unwrap()["key"]
        .as_str()
        .unwrap()
        .to_string()
}

/// Every file under `dir`, by relative path.
fn tree(dir: &Path) -> std::collections::BTreeMap<String, Vec<u8>> {
    fn walk(root: &Path, dir: &Path, out: &mut std::collections::BTreeMap<String, Vec<u8>>) {
        for e in std::fs::read_dir(dir).unwrap().flatten() {
            let path = e.path();
            if path.is_dir() {
                walk(root, &path, out);
            } else {
                let rel = path
                    .strip_prefix(root)
                    .unwrap()
                    .to_string_lossy()
                    .into_owned();
                out.insert(rel, std::fs::read(&path).unwrap());
            }
        }
    }
    let mut out = std::collections::BTreeMap::new();
    walk(dir, dir, &mut out);
    out
}

#[test]
fn flow_report_never_mixes_two_plans_in_one_folder() {
    let sb = Sandbox::new();
    sb.write("seed3.yaml", TINY);
    sb.write("seed4.yaml", &tiny_seed(4));
    ok_run(&sb, &["run", "seed3.yaml", "--out", "rp", "-q"]);
    ok_run(&sb, &["run", "seed4.yaml", "--out", "rq", "-q"]);
    let before = tree(&sb.path().join("rp"));
    let err = refused(
        &sb,
        &["report", "seed4.yaml", "--out", "rp"],
        "holds the results of another plan",
    );
    assert!(err.contains("flow run seed4.yaml --out rp"), "{err}");
    assert_eq!(tree(&sb.path().join("rp")), before, "rp changed");

    // Its own plan's folder gets the same report a run draws.
    let drawn = tree(&sb.path().join("rq/tiny/report"));
    std::fs::remove_dir_all(sb.path().join("rq/tiny/report")).unwrap();
    ok_run(&sb, &["report", "seed4.yaml", "--out", "rq"]);
    assert_eq!(tree(&sb.path().join("rq/tiny/report")), drawn);

    // A fresh folder gets the whole results folder, with a run.json naming the plan, so a
    // later run of another plan moves it aside whole.
    ok_run(&sb, &["report", "seed4.yaml", "--out", "fresh"]);
    let fresh = tree(&sb.path().join("fresh/tiny"));
    let run = tree(&sb.path().join("rq/tiny"));
    for (name, bytes) in &run {
        if name != "run.json" {
            assert_eq!(fresh.get(name), Some(bytes), "{name}");
        }
    }
    let v: serde_json::Value = serde_json::from_slice(&fresh["run.json"]).unwrap();
    assert_eq!(v["report"], report_key(&sb, "seed4.yaml").as_str(), "{v}");
    assert_eq!(v["status"], "complete", "{v}");
    ok_run(&sb, &["run", "seed3.yaml", "--out", "fresh", "-q"]);
    assert_eq!(
        tree(&sb.path().join("fresh/tiny.previous")).len(),
        fresh.len()
    );
}

#[test]
fn flow_report_of_two_pipelines_of_one_name_is_refused() {
    let sb = Sandbox::new();
    sb.write("a.yaml", TINY);
    sb.write("b.yaml", &tiny_seed(4));
    let err = refused(
        &sb,
        &["report", "a.yaml", "b.yaml"],
        "both name their pipeline `tiny`",
    );
    assert!(err.contains("a.yaml") && err.contains("b.yaml"), "{err}");
    assert!(!sb.path().join("results").exists());
    assert!(!sb.path().join(".flow").exists());
    sb.write("c.yaml", &TINY.replace("name: tiny", "name: combined"));
    refused(&sb, &["report", "a.yaml", "c.yaml"], "combined report");
}

/// [`TINY`] with one `command` pair running `cmd` (YAML-quoted by the caller).
fn with_command(cmd: &str) -> String {
    TINY.replace(
        "    params: {iterations: 20}\n",
        &format!("    params: {{iterations: 20}}\n  - algo: command\n    params: {{command: {cmd}, timeout: 10}}\n"),
    )
}

/// Runs `flow run p.yaml` with a deadline; its exit code and stderr.
fn run_within(sb: &Sandbox, limit: std::time::Duration) -> (Option<i32>, String) {
    let mut child = sb
        .cmd(&["run", "p.yaml", "-j", "1", "--keep-going"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let start = std::time::Instant::now();
    while child.try_wait().unwrap().is_none() {
        if start.elapsed() > limit {
            child.kill().unwrap();
            let out = child.wait_with_output().unwrap();
            panic!("still running after {limit:?}:\n{}", text(&out).1);
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    let out = child.wait_with_output().unwrap();
    (out.status.code(), text(&out).1)
}

#[test]
fn a_fifo_or_a_link_to_a_device_at_policy_fails_the_task() {
    for (cmd, what) in [
        ("'mkfifo {policy}'", "a FIFO"),
        ("'ln -s /dev/zero {policy}'", "a symbolic link"),
    ] {
        let sb = Sandbox::new();
        sb.write("p.yaml", &with_command(cmd));
        let (code, err) = run_within(&sb, std::time::Duration::from_secs(120));
        assert_eq!(code, Some(1), "{cmd}: {err}");
        assert!(
            err.contains(what) && err.contains("regular file"),
            "{cmd}: {err}"
        );
        let work = sb.path().join(".flow/work");
        let left: Vec<_> = std::fs::read_dir(&work)
            .map(|d| d.flatten().map(|e| e.file_name()).collect())
            .unwrap_or_default();
        assert!(left.is_empty(), "{cmd}: work folders left: {left:?}");
    }
}

#[test]
fn a_commands_escape_sequences_never_reach_the_terminal() {
    let sb = Sandbox::new();
    sb.write(
        "p.yaml",
        &with_command(r#""printf '\\033]0;pwned\\007\\033[2J\\033c' >&2; exit 1""#),
    );
    let (code, err) = run_within(&sb, std::time::Duration::from_secs(120));
    assert_eq!(code, Some(1), "{err}");
    assert!(!err.contains('\x1b') && !err.contains('\x07'), "{err:?}");
    assert!(err.contains(r"\x1b]0;pwned\x07"), "{err}");
}

#[test]
fn partial_report_folders_of_dead_runs_are_cleaned() {
    let sb = Sandbox::new();
    sb.write("a.yaml", TINY);
    sb.write("b.yaml", &TINY.replace("name: tiny", "name: other"));
    ok_run(&sb, &["run", "a.yaml", "-q"]);
    ok_run(&sb, &["run", "b.yaml", "-q"]);
    // What a kill -9 or a full disk leaves, from a process long gone (no pid is this
    // large), and a live writer's folder (this test's pid), which must stay.
    let dead = 999_999_999;
    let live = std::process::id();
    let dir = sb.path().join("results/tiny");
    for name in [
        format!(".report.tmp-{dead}"),
        format!(".report.old-{dead}"),
        format!(".report.tmp-{live}"),
    ] {
        std::fs::create_dir(dir.join(&name)).unwrap();
        std::fs::write(dir.join(&name).join("index.html"), "partial").unwrap();
    }
    std::fs::write(dir.join(format!(".summary.md.tmp-{dead}")), "partial").unwrap();
    std::fs::create_dir(sb.path().join(format!("results/.combined.tmp-{dead}"))).unwrap();
    ok_run(&sb, &["run", "a.yaml", "-q"]);
    let mut left: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.'))
        .collect();
    left.sort();
    assert_eq!(left, vec![format!(".report.tmp-{live}")]);
    ok_run(&sb, &["report", "a.yaml", "b.yaml"]);
    assert!(
        !sb.path()
            .join(format!("results/.combined.tmp-{dead}"))
            .exists()
    );
    assert!(sb.path().join("results/combined/index.html").is_file());
}

#[test]
fn seed32_fits_32_bits_and_is_the_low_half_of_seed() {
    let sb = Sandbox::new();
    let probs = vec![vec![0.125; 8]; 144];
    let policy = sb.write(
        "uniform.json",
        &serde_json::json!({"n_obs": 144, "n_actions": 8, "probs": probs}).to_string(),
    );
    let seeds = sb.path().join("seeds");
    let cmd = format!(
        "'echo {{seed}} {{seed32}} >> {}; test {{seed32}} -le 4294967295 && cp {} {{policy}}'",
        seeds.display(),
        policy.display()
    );
    sb.write("p.yaml", &with_command(&cmd));
    ok_run(&sb, &["run", "p.yaml", "-q"]);
    let lines = read(&seeds);
    assert!(!lines.is_empty());
    for line in lines.lines() {
        let (seed, seed32) = line.split_once(' ').unwrap();
        let (seed, seed32): (u64, u64) = (seed.parse().unwrap(), seed32.parse().unwrap());
        assert_eq!(seed32, seed & 0xFFFF_FFFF, "{line}");
    }
}

#[test]
fn a_combined_folder_flow_did_not_write_is_never_replaced() {
    let sb = Sandbox::new();
    sb.write("a.yaml", TINY);
    sb.write("b.yaml", &TINY.replace("name: tiny", "name: other"));
    ok_run(&sb, &["run", "a.yaml", "-q"]);
    ok_run(&sb, &["run", "b.yaml", "-q"]);
    std::fs::create_dir(sb.path().join("results/combined")).unwrap();
    sb.write("results/combined/notes.txt", "precious\n");
    refused(
        &sb,
        &["report", "a.yaml", "b.yaml"],
        "results/combined exists and was not written by flow",
    );
    assert_eq!(
        read(&sb.path().join("results/combined/notes.txt")),
        "precious\n"
    );
    std::fs::remove_file(sb.path().join("results/combined/notes.txt")).unwrap();
    ok_run(&sb, &["report", "a.yaml", "b.yaml"]);
    ok_run(&sb, &["report", "a.yaml", "b.yaml"]);
    assert!(sb.path().join("results/combined/alldomains.md").is_file());
}
