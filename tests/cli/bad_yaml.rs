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
