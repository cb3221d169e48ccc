//! Issue 26's adversary, through the binary: folders flow did not write, reports of
//! another plan, a command's odd outputs, unusable output paths, leftover temporary
//! folders, large data files.

use std::path::Path;

use super::run::ok_run;
use super::util::{Sandbox, text};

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

/// Runs `flow ARGS`, expects exit 2 and `needle` in stderr, no panic; returns stderr.
fn refused(sb: &Sandbox, args: &[&str], needle: &str) -> String {
    let out = sb.run(args);
    let (_, err) = text(&out);
    assert_eq!(out.status.code(), Some(2), "flow {args:?}: {err}");
    assert!(
        err.contains(needle),
        "flow {args:?}: wanted `{needle}` in:\n{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    err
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
