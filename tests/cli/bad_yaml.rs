//! Every file in `tests/bad_yaml/` must be refused with exit code 2, a message naming the
//! file, line and column (given on its first line, `# expect: LINE:COL text`), no panic,
//! and no cache written.

use super::util::{Sandbox, text};

#[test]
fn every_bad_pipeline_is_refused_with_a_located_message() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/bad_yaml");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .collect();
    files.sort();
    assert!(
        files.len() >= 15,
        "expected the bad-YAML corpus, found {}",
        files.len()
    );
    let mut problems = Vec::new();
    for f in files {
        let body = std::fs::read_to_string(&f).unwrap();
        let expect = body
            .lines()
            .next()
            .and_then(|l| l.strip_prefix("# expect: "))
            .unwrap()
            .to_string();
        let (loc, needle) = expect.split_once(' ').unwrap();
        let name = f.file_name().unwrap().to_string_lossy().to_string();
        for cmd in ["run", "plan"] {
            let sb = Sandbox::new();
            sb.write(&name, &body);
            let out = sb.run(&[cmd, &name]);
            let (_, err) = text(&out);
            let want = format!("{name}:{loc}");
            if out.status.code() != Some(2)
                || !err.contains(&want)
                || !err.contains(needle.trim())
                || err.contains("panicked")
            {
                problems.push(format!(
                    "flow {cmd} {name}: exit {:?}, wanted `{want}` and `{needle}` in:\n{err}",
                    out.status.code()
                ));
            }
            if sb.path().join(".flow").exists() || sb.path().join("results").exists() {
                problems.push(format!("flow {cmd} {name}: wrote a cache or results"));
            }
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n\n"));
}

#[test]
fn bad_flags_exit_2() {
    let sb = Sandbox::new();
    assert_eq!(sb.run(&["run"]).status.code(), Some(2));
    assert_eq!(
        sb.run(&["run", "x.yaml", "--jobs", "many"]).status.code(),
        Some(2)
    );
    assert_eq!(sb.run(&["frobnicate"]).status.code(), Some(2));
    let out = sb.run(&["run", "missing.yaml"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(text(&out).1.contains("missing.yaml"));
    assert!(!sb.path().join(".flow").exists());
}

#[test]
fn a_malformed_data_file_is_refused_before_the_cache_is_touched() {
    let sb = Sandbox::new();
    let header = ",Trajectory,State_id,hr_state,sysbp_state,oxygen_state,antibiotic_state,vaso_state,vent_state,Reward,Action_taken,beh_p_0,beh_p_1,beh_p_2,beh_p_3,beh_p_4,beh_p_5,beh_p_6,beh_p_7,difficulty";
    let row = "0,0,136,0,1,1,0,0,0,0.0,2,0.5,0.5,0.5,0,0,0,0,0,";
    sb.write("data.csv", &format!("{header}\n{row}\n"));
    sb.write(
        "p.yaml",
        "name: logged\ndataset: {csv: data.csv, format: ssr-sepsis}\nsplits: {rrs: {repeats: 2}}\n\
         algorithms: [{algo: pmdp}]\nselectors: [rrs-2]\n",
    );
    for cmd in ["run", "plan"] {
        let out = sb.run(&[cmd, "p.yaml"]);
        let (_, err) = text(&out);
        assert_eq!(out.status.code(), Some(2), "{err}");
        assert!(err.contains("data.csv:2"), "names the file and row: {err}");
        assert!(!sb.path().join(".flow").exists());
    }
}

/// A pipeline that `flow plan` accepts; the cases below break one thing in it. Lines:
/// 1 name, 2 seed, 3 dataset, 6 splits, 9 algorithms, 11 grid, 13 selectors.
const GOOD: &str = "name: good
seed: 1
dataset:
  env: sepsis-pomdp
  trajectories: 40
splits:
  rrs: {repeats: 2, valid_fraction: 0.5}
  cv: [5]
algorithms:
  - algo: pmdp
    grid: {beta: [0, 0.1]}
ope: wis
selectors: [one-split, rrs-2, cv-5, oracle]
";

/// Runs `flow run` and `flow plan` on `body` and checks exit 2, `p.yaml:LOC` on the first
/// line, `needle` in the message, a source snippet without escape codes, and no cache.
fn refused(case: &str, body: &[u8], loc: &str, needle: &str) -> Vec<String> {
    let mut problems = Vec::new();
    for cmd in ["run", "plan"] {
        let sb = Sandbox::new();
        std::fs::write(sb.path().join("p.yaml"), body).unwrap();
        let out = sb.run(&[cmd, "p.yaml"]);
        let (_, err) = text(&out);
        let first = err.lines().next().unwrap_or_default();
        let want = format!("error: p.yaml:{loc}");
        if out.status.code() != Some(2)
            || !first.starts_with(&want)
            || !err.contains(needle)
            || err.contains("panicked")
            || err.contains('\x1b')
        {
            problems.push(format!(
                "{case}: flow {cmd}: exit {:?}, wanted `{want}` first and `{needle}` in:\n{err}",
                out.status.code()
            ));
        }
        if sb.path().join(".flow").exists() || sb.path().join("results").exists() {
            problems.push(format!("{case}: flow {cmd}: wrote a cache or results"));
        }
    }
    problems
}

#[test]
fn yaml_structure_errors_are_located() {
    let deep = format!("name: good\nseed: {}\n", "[".repeat(100_000));
    let cases: Vec<(&str, Vec<u8>, &str, &str)> = vec![
        (
            "duplicate key",
            GOOD.replace("seed: 1\n", "seed: 1\nseed: 2\n").into_bytes(),
            "3:1:",
            "duplicate key `seed` (first given on line 2)",
        ),
        (
            "two documents",
            format!("{GOOD}---\nname: other\n").into_bytes(),
            "14:1:",
            "a second YAML document starts here",
        ),
        ("empty file", Vec::new(), "1:1:", "holds no YAML document"),
        (
            "only a comment",
            b"# nothing yet\n".to_vec(),
            "1:1:",
            "holds no YAML document",
        ),
        (
            "top-level list",
            b"- name: good\n- seed: 1\n".to_vec(),
            "1:1:",
            "invalid type: sequence",
        ),
        (
            "tab indentation",
            GOOD.replace("  env: sepsis-pomdp", "\tenv: sepsis-pomdp")
                .into_bytes(),
            "4:2:",
            "tabs disallowed",
        ),
        (
            "unterminated quote",
            GOOD.replace("name: good", "name: \"good").into_bytes(),
            "1:7:",
            "is a closing quote missing?",
        ),
        (
            "deep nesting",
            deep.into_bytes(),
            "2:70:",
            "nesting deeper than 64 levels",
        ),
        (
            "not UTF-8",
            GOOD.replace("ope: wis", "ope: w\u{7f}s")
                .bytes()
                .map(|b| if b == 0x7f { 0xff } else { b })
                .collect(),
            "12:7:",
            "not valid UTF-8",
        ),
    ];
    let mut problems = Vec::new();
    for (case, body, loc, needle) in &cases {
        problems.extend(refused(case, body, loc, needle));
    }
    assert!(problems.is_empty(), "{}", problems.join("\n\n"));
}

#[test]
fn a_byte_order_mark_is_accepted() {
    let sb = Sandbox::new();
    sb.write("p.yaml", &format!("\u{feff}{GOOD}"));
    let out = sb.run(&["plan", "p.yaml"]);
    let (stdout, err) = text(&out);
    assert_eq!(out.status.code(), Some(0), "{err}");
    assert!(!err.contains("missing field"), "{err}");
    assert!(!stdout.is_empty());
}

#[test]
fn a_wrong_type_deep_in_a_grid_names_the_grid_key_and_its_line() {
    let body = GOOD.replace("beta: [0, 0.1]", "beta: [[0, 0.1]]");
    let problems = refused(
        "nested grid value",
        body.as_bytes(),
        "11:",
        "algorithms[0].grid.beta",
    );
    assert!(problems.is_empty(), "{}", problems.join("\n\n"));
}

#[test]
fn an_oversized_file_is_refused_before_parsing() {
    let sb = Sandbox::new();
    let big = format!("{GOOD}#{}\n", "x".repeat(16 << 20));
    sb.write("p.yaml", &big);
    for cmd in ["run", "plan"] {
        let out = sb.run(&[cmd, "p.yaml"]);
        let (_, err) = text(&out);
        assert_eq!(out.status.code(), Some(2), "{err}");
        assert!(err.starts_with("error: p.yaml: "), "{err}");
        assert!(err.contains("larger than 16 MiB"), "{err}");
        assert!(!sb.path().join(".flow").exists());
    }
}

#[test]
fn the_message_shows_the_line_with_a_label_under_the_value() {
    let sb = Sandbox::new();
    sb.write("p.yaml", &GOOD.replace("seed: 1", "seed: lots"));
    let out = sb.run(&["plan", "p.yaml"]);
    let (_, err) = text(&out);
    assert_eq!(out.status.code(), Some(2), "{err}");
    let lines: Vec<&str> = err.lines().collect();
    assert!(
        lines[0].starts_with("error: p.yaml:2:7: `seed`: invalid type"),
        "{err}"
    );
    assert!(
        err.contains("[p.yaml:2:7]"),
        "the snippet names the file: {err}"
    );
    let src = lines.iter().position(|l| l.contains("2 │ seed: lots"));
    let src = src.unwrap_or_else(|| panic!("no source line in:\n{err}"));
    let label = lines[src + 1];
    let col = label
        .find('─')
        .unwrap_or_else(|| panic!("no label under the line:\n{err}"));
    assert_eq!(
        label.chars().count() - label[col..].chars().count(),
        lines[src].chars().count() - "lots".chars().count(),
        "the label starts under `lots`:\n{err}"
    );
    assert!(!err.contains('\x1b'), "no colour off a terminal: {err}");
}

/// `flow run` of [`GOOD`] with `args`: exit 2, `needle` in the message, and no cache.
fn refused_run(sb: &Sandbox, args: &[&str], needle: &str) -> Vec<String> {
    let mut all = vec!["run", "p.yaml"];
    all.extend_from_slice(args);
    let out = sb.run(&all);
    let (_, err) = text(&out);
    let mut problems = Vec::new();
    if out.status.code() != Some(2) || !err.contains(needle) || err.contains("panicked") {
        problems.push(format!(
            "flow {all:?}: exit {:?}, wanted `{needle}` in:\n{err}",
            out.status.code()
        ));
    }
    if sb.path().join(".flow").exists() {
        problems.push(format!("flow {all:?}: wrote a cache"));
    }
    problems
}

#[test]
fn unusable_output_paths_are_refused_before_the_cache_is_touched() {
    let sb = Sandbox::new();
    sb.write("p.yaml", GOOD);
    sb.write("file", "not a folder\n");
    let mut problems = Vec::new();
    for (args, needle) in [
        (
            vec!["--out", "/dev/null"],
            "--out /dev/null is not a directory",
        ),
        (vec!["--out", "file"], "--out file is not a directory"),
        (
            vec!["--out", "file/sub"],
            "--out file/sub: file is not a directory",
        ),
    ] {
        problems.extend(refused_run(&sb, &args, needle));
    }
    std::fs::create_dir(sb.path().join("results")).unwrap();
    sb.write("results/good", "x\n");
    problems.extend(refused_run(
        &sb,
        &[],
        "results/good is a file, expected a directory",
    ));
    // An older plan's folder (as flow writes it) whose `.previous` is a file.
    std::fs::remove_file(sb.path().join("results/good")).unwrap();
    std::fs::create_dir(sb.path().join("results/good")).unwrap();
    sb.write(
        "results/good/run.json",
        &format!(
            r#"{{"status": "complete", "report": "{}"}}"#,
            "0".repeat(64)
        ),
    );
    sb.write("results/good/summary.md", "older\n");
    sb.write("results/good.previous", "x\n");
    problems.extend(refused_run(
        &sb,
        &[],
        "results/good.previous is a file, expected a directory",
    ));
    assert_eq!(
        std::fs::read_to_string(sb.path().join("results/good/summary.md")).unwrap(),
        "older\n"
    );
    // A folder flow did not write, at results/<name>.
    std::fs::remove_dir_all(sb.path().join("results")).unwrap();
    std::fs::create_dir_all(sb.path().join("results/good")).unwrap();
    sb.write("results/good/notes.txt", "precious\n");
    problems.extend(refused_run(
        &sb,
        &[],
        "results/good exists and was not written by flow",
    ));
    assert!(sb.path().join("results/good/notes.txt").is_file());
    assert!(problems.is_empty(), "{}", problems.join("\n\n"));
}

/// Issue 26: a 2 GiB sparse data file (a header, then NUL bytes) was read whole, and
/// aborted on the allocation under a memory limit. It is refused at its first bad line.
#[test]
fn a_huge_data_file_of_zeros_is_refused_at_its_first_bad_line() {
    use std::io::Write;
    let sb = Sandbox::new();
    let header = ",Trajectory,State_id,hr_state,sysbp_state,oxygen_state,antibiotic_state,vaso_state,vent_state,Reward,Action_taken,beh_p_0,beh_p_1,beh_p_2,beh_p_3,beh_p_4,beh_p_5,beh_p_6,beh_p_7,difficulty";
    let mut f = std::fs::File::create(sb.path().join("data.csv")).unwrap();
    writeln!(f, "{header}").unwrap();
    f.set_len(2 << 30).unwrap(); // sparse: no disk space taken
    drop(f);
    sb.write(
        "p.yaml",
        "name: logged\ndataset: {csv: data.csv, format: ssr-sepsis}\nsplits: {rrs: {repeats: 2}}\n\
         algorithms: [{algo: pmdp}]\nselectors: [rrs-2]\n",
    );
    for cmd in ["run", "plan"] {
        // Within 1 GiB of address space: reading the file whole would need 2 GiB.
        let mut c = std::process::Command::new("sh");
        c.current_dir(sb.path())
            .args(["-c", "ulimit -v 1048576 && exec \"$0\" \"$@\""])
            .arg(env!("CARGO_BIN_EXE_flow"))
            .args([cmd, "p.yaml"]);
        for (k, _) in std::env::vars() {
            if k.starts_with("FLOW_") {
                c.env_remove(k);
            }
        }
        let start = std::time::Instant::now();
        let out = c.env("FLOW_LOG", "warn").output().unwrap();
        let (_, err) = text(&out);
        assert_eq!(out.status.code(), Some(2), "flow {cmd}: {err}");
        assert!(err.contains("data.csv:2"), "names the file and line: {err}");
        assert!(err.contains("NUL byte"), "{err}");
        assert!(
            start.elapsed() < std::time::Duration::from_secs(20),
            "{:?}",
            start.elapsed()
        );
        assert!(!sb.path().join(".flow").exists());
    }
}
