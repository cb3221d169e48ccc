//! `command`: a user's own training algorithm, run as an external program.
//!
//! # Protocol
//!
//! 1. flow writes the training data to `{train}` = `<workdir>/train.json`:
//!
//!    ```json
//!    {"domain": "sepsis-pomdp", "n_obs": 144, "n_actions": 8,
//!     "trajectories": [{"id": 0, "steps": [
//!         {"obs": 17, "features": [1.0, 0.0, ...], "action": 3, "reward": 0.0,
//!          "behavior": [0.01, ...], "full_state": 170}]}]}
//!    ```
//!
//!    `domain` is `sepsis-pomdp`, `sepsis-mdp` or `chain`; `n_obs`/`n_actions` are the
//!    domain's table size; each trajectory lists its steps in time order, the next
//!    observation of a step is the following step's and the last step ends the episode.
//!    `full_state` appears only when known. This is the serde form of [`Dataset`]'s
//!    trajectories.
//! 2. flow removes any old `<workdir>/policy.json`, then runs `sh -c <command>` in the
//!    directory `flow` was started in (so relative script paths work as typed), stdin
//!    closed. Before that, every placeholder in the template
//!    is replaced: `{train}` and `{policy}` by the absolute paths (single-quoted for the
//!    shell when they contain anything beyond `[A-Za-z0-9_./-]`), `{seed}` by the task's
//!    seed, and `{name}` by the AH pair's parameter `name`: numbers print canonically
//!    (`3`, `0.5`), booleans as `true`/`false`, strings as-is (so they may hold shell
//!    syntax). `{{` and `}}` give literal braces; `${...}` is left to the shell; braces
//!    that do not enclose a bare `[A-Za-z0-9_]+` name are copied unchanged. An unknown
//!    placeholder is an error naming it, before anything runs.
//! 3. A non-zero exit status is an error. Otherwise flow reads `{policy}`:
//!
//!    ```json
//!    {"n_obs": 144, "n_actions": 8, "probs": [[0.125, ...], ...]}
//!    ```
//!
//!    `probs` has `n_obs` rows (one per observation index, in order) of `n_actions`
//!    non-negative finite numbers summing to 1 within 1e-6; both sizes must equal the
//!    domain's. The values are kept exactly as written.
//!
//! Every failure is an [`Error::Command`] with the AH label and the tail (last 8 KiB) of
//! the command's standard error. Continuous domains (TutorBot) are not supported: a
//! command would have to return a network, which this protocol does not describe.
//! `examples/command/` holds a reference script and the same description.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use serde::{Deserialize, Serialize};

use super::params::CommandParams;
use crate::data::{Dataset, DomainKind, Policy, Trajectory};
use crate::error::{Error, Result};

/// Where an external command runs and how its AH pair is named in errors.
#[derive(Debug, Clone)]
pub struct CommandContext {
    /// A fresh scratch directory owned by this task.
    pub workdir: PathBuf,
    /// The AH pair's label, for error messages.
    pub ah_label: String,
    /// Seed derived from the task key, offered to the command as `{seed}`.
    pub seed: u64,
}

/// The file name of the training data inside the working directory.
const TRAIN_FILE: &str = "train.json";
/// The file name the command must write its policy to.
const POLICY_FILE: &str = "policy.json";
/// Placeholders flow fills itself; parameters may not use these names.
const RESERVED: &[&str] = &["train", "policy", "seed"];
/// How much of the command's stderr is kept in an error.
const STDERR_TAIL: usize = 8 * 1024;

/// The JSON written to `{train}`.
#[derive(Serialize)]
struct TrainFile<'a> {
    domain: DomainKind,
    n_obs: Option<usize>,
    n_actions: usize,
    trajectories: &'a [Trajectory],
}

/// The JSON read back from `{policy}`.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PolicyFile {
    n_obs: usize,
    n_actions: usize,
    probs: Vec<Vec<f64>>,
}

/// Runs the user's command on `data` and reads back its policy, a
/// [`Policy::Table`] of `(domain n_obs, domain n_actions)`.
pub fn train_command(p: &CommandParams, data: &Dataset, ctx: &CommandContext) -> Result<Policy> {
    let fail = |msg: String, stderr: String| Error::Command {
        ah: ctx.ah_label.clone(),
        msg,
        stderr,
    };
    let Some(n_obs) = data.n_obs() else {
        return Err(fail(
            format!(
                "domain {} has continuous observations; commands can only return tables",
                data.domain.name()
            ),
            String::new(),
        ));
    };
    let n_actions = data.n_actions();

    std::fs::create_dir_all(&ctx.workdir).map_err(|source| Error::Io {
        path: ctx.workdir.clone(),
        source,
    })?;
    let workdir = std::path::absolute(&ctx.workdir).map_err(|source| Error::Io {
        path: ctx.workdir.clone(),
        source,
    })?;
    let train_path = workdir.join(TRAIN_FILE);
    let policy_path = workdir.join(POLICY_FILE);

    let cmdline = expand_template(p, &train_path, &policy_path, ctx.seed)
        .map_err(|msg| fail(msg, String::new()))?;

    write_train(&train_path, data, n_obs, n_actions)?;
    match std::fs::remove_file(&policy_path) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(source) => {
            return Err(Error::Io {
                path: policy_path,
                source,
            });
        }
    }

    let out = Command::new("sh")
        .arg("-c")
        .arg(&cmdline)
        .stdin(Stdio::null())
        .output()
        .map_err(|e| {
            fail(
                format!("could not start `sh -c {cmdline}`: {e}"),
                String::new(),
            )
        })?;
    let stderr = stderr_tail(&out.stderr);
    if !out.status.success() {
        let status = match out.status.code() {
            Some(c) => format!("exit status {c}"),
            None => "a signal".to_string(),
        };
        return Err(fail(format!("`{cmdline}` ended with {status}"), stderr));
    }

    let text = match std::fs::read_to_string(&policy_path) {
        Ok(t) => t,
        Err(e) => {
            return Err(fail(
                format!("could not read the policy {}: {e}", policy_path.display()),
                stderr,
            ));
        }
    };
    let file: PolicyFile = match serde_json::from_str(&text) {
        Ok(f) => f,
        Err(e) => {
            return Err(fail(
                format!("policy {} is not valid: {e}", policy_path.display()),
                stderr,
            ));
        }
    };
    match table_from_file(file, n_obs, n_actions) {
        Ok(policy) => Ok(policy),
        Err(msg) => Err(fail(
            format!("policy {}: {msg}", policy_path.display()),
            stderr,
        )),
    }
}

/// Writes the documented train JSON.
fn write_train(path: &Path, data: &Dataset, n_obs: usize, n_actions: usize) -> Result<()> {
    let io = |source| Error::Io {
        path: path.to_path_buf(),
        source,
    };
    let file = std::fs::File::create(path).map_err(io)?;
    let mut w = std::io::BufWriter::new(file);
    let body = TrainFile {
        domain: data.domain,
        n_obs: Some(n_obs),
        n_actions,
        trajectories: &data.trajectories,
    };
    serde_json::to_writer(&mut w, &body).map_err(|e| io(std::io::Error::other(e)))?;
    std::io::Write::flush(&mut w).map_err(io)
}

/// Checks the policy file's shape and rows and flattens it row-major.
fn table_from_file(
    file: PolicyFile,
    n_obs: usize,
    n_actions: usize,
) -> std::result::Result<Policy, String> {
    if file.n_obs != n_obs || file.n_actions != n_actions {
        return Err(format!(
            "declares {} x {} but the domain needs {n_obs} observations x {n_actions} actions",
            file.n_obs, file.n_actions
        ));
    }
    if file.probs.len() != n_obs {
        return Err(format!(
            "`probs` has {} rows, expected {n_obs}",
            file.probs.len()
        ));
    }
    let mut probs = Vec::with_capacity(n_obs * n_actions);
    for (o, row) in file.probs.iter().enumerate() {
        if row.len() != n_actions {
            return Err(format!(
                "row {o} has {} entries, expected {n_actions}",
                row.len()
            ));
        }
        if let Some(p) = row.iter().find(|p| !p.is_finite() || **p < 0.0) {
            return Err(format!("row {o} holds {p}, not a probability"));
        }
        let sum: f64 = row.iter().sum();
        if (sum - 1.0).abs() > 1e-6 {
            return Err(format!("row {o} sums to {sum}, not 1 (tolerance 1e-6)"));
        }
        probs.extend_from_slice(row);
    }
    Ok(Policy::Table {
        n_obs,
        n_actions,
        probs,
    })
}

/// The last [`STDERR_TAIL`] bytes of the command's stderr, as text.
fn stderr_tail(bytes: &[u8]) -> String {
    let start = bytes.len().saturating_sub(STDERR_TAIL);
    let text = String::from_utf8_lossy(&bytes[start..]).into_owned();
    if start > 0 {
        format!("[... {start} bytes cut ...]\n{text}")
    } else {
        text
    }
}

/// Quotes a path for `sh` when it holds characters outside `[A-Za-z0-9_./-]`.
fn shell_path(path: &Path) -> String {
    let s = path.to_string_lossy();
    if !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '.' | '/' | '-'))
    {
        s.into_owned()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

/// The text a parameter value is substituted as, or why it cannot be.
fn value_text(name: &str, v: &serde_json::Value) -> std::result::Result<String, String> {
    match v {
        serde_json::Value::Number(n) => Ok(n.to_string()),
        serde_json::Value::String(s) => Ok(s.clone()),
        serde_json::Value::Bool(b) => Ok(b.to_string()),
        _ => Err(format!(
            "parameter `{name}` is {v}; only numbers, strings and booleans can be substituted"
        )),
    }
}

/// Fills the command template (see the module docs for the rules).
fn expand_template(
    p: &CommandParams,
    train: &Path,
    policy: &Path,
    seed: u64,
) -> std::result::Result<String, String> {
    if let Some(name) = RESERVED.iter().find(|n| p.vars.contains_key(**n)) {
        return Err(format!(
            "parameter `{name}` clashes with the placeholder flow fills itself"
        ));
    }
    let lookup = |name: &str| -> std::result::Result<String, String> {
        match name {
            "train" => Ok(shell_path(train)),
            "policy" => Ok(shell_path(policy)),
            "seed" => Ok(seed.to_string()),
            _ => match p.vars.get(name) {
                Some(v) => value_text(name, v),
                None => {
                    let mut known: Vec<&str> = RESERVED.to_vec();
                    known.extend(p.vars.keys().map(String::as_str));
                    Err(format!(
                        "unknown placeholder `{{{name}}}` in the command; known: {}",
                        known.join(", ")
                    ))
                }
            },
        }
    };
    let chars: Vec<char> = p.command.chars().collect();
    let mut out = String::with_capacity(p.command.len() + 64);
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        let next = chars.get(i + 1).copied();
        match (c, next) {
            ('{', Some('{')) | ('}', Some('}')) => {
                out.push(c);
                i += 2;
            }
            ('$', Some('{')) => {
                out.push_str("${");
                i += 2;
            }
            ('{', _) => {
                let end = chars[i + 1..]
                    .iter()
                    .position(|ch| !(ch.is_ascii_alphanumeric() || *ch == '_'))
                    .map(|k| i + 1 + k);
                match end {
                    Some(e) if e > i + 1 && chars[e] == '}' => {
                        let name: String = chars[i + 1..e].iter().collect();
                        let _ = write!(out, "{}", lookup(&name)?);
                        i = e + 1;
                    }
                    _ => {
                        out.push(c);
                        i += 1;
                    }
                }
            }
            _ => {
                out.push(c);
                i += 1;
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;

    use super::*;
    use crate::data::Step;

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
        CommandParams {
            command: command.into(),
            vars: vars
                .iter()
                .map(|(k, v)| (k.to_string(), v.clone()))
                .collect::<BTreeMap<_, _>>(),
        }
    }

    fn ctx(dir: &Path) -> CommandContext {
        CommandContext {
            workdir: dir.join("work"),
            ah_label: "command#7".into(),
            seed: 42,
        }
    }

    fn has_python() -> bool {
        Command::new("python3")
            .arg("--version")
            .output()
            .map(|o| o.status.success())
            .unwrap_or(false)
    }

    fn script() -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../examples/command/train.py")
    }

    /// A command that writes `json` as the policy.
    fn writes(json: &str) -> CommandParams {
        params(&format!("printf '%s' '{json}' > {{policy}}"), &[])
    }

    fn command_error(r: Result<Policy>) -> (String, String, String) {
        match r {
            Err(Error::Command { ah, msg, stderr }) => (ah, msg, stderr),
            other => panic!("expected a command error, got {other:?}"),
        }
    }

    #[test]
    fn example_script_clones_counts_with_smoothing() {
        if !has_python() {
            println!("skipped example_script_clones_counts_with_smoothing: no python3");
            return;
        }
        let dir = tempfile::tempdir().unwrap();
        let p = params(
            "python3 {script} --train {train} --policy {policy} --smoothing {smoothing} --seed {seed}",
            &[
                ("script", serde_json::json!(script().to_string_lossy())),
                ("smoothing", serde_json::json!(0.5)),
            ],
        );
        let policy = train_command(&p, &chain_data(), &ctx(dir.path())).unwrap();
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
        let train: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.path().join("work/train.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(train["domain"], "chain");
        assert_eq!(train["n_obs"], 6);
        assert_eq!(train["n_actions"], 2);
        assert_eq!(train["trajectories"][1]["steps"][2]["action"], 0);
    }

    #[test]
    fn example_script_without_smoothing_is_plain_bc() {
        if !has_python() {
            println!("skipped example_script_without_smoothing_is_plain_bc: no python3");
            return;
        }
        let dir = tempfile::tempdir().unwrap();
        let p = params(
            "python3 {script} --train {train} --policy {policy} --smoothing {smoothing}",
            &[
                ("script", serde_json::json!(script().to_string_lossy())),
                ("smoothing", serde_json::json!(0)),
            ],
        );
        let policy = train_command(&p, &chain_data(), &ctx(dir.path())).unwrap();
        assert_eq!(policy.probs(0, &[], 2).unwrap(), vec![0.25, 0.75]);
        assert_eq!(policy.probs(1, &[], 2).unwrap(), vec![1.0, 0.0]);
        assert_eq!(policy.probs(3, &[], 2).unwrap(), vec![0.5, 0.5]);
    }

    #[test]
    fn template_fills_numbers_strings_seed_and_braces() {
        let p = params(
            "run {a} {b} {flag} {seed} {{x}} ${HOME} awk '{ print $1 }' {}",
            &[
                ("a", serde_json::json!(3)),
                ("b", serde_json::json!("two words")),
                ("flag", serde_json::json!(true)),
            ],
        );
        let s = expand_template(&p, Path::new("/t"), Path::new("/p q"), 9).unwrap();
        assert_eq!(
            s,
            "run 3 two words true 9 {x} ${HOME} awk '{ print $1 }' {}"
        );
        let p = params("cat {train} > {policy}", &[]);
        let s = expand_template(&p, Path::new("/a/t.json"), Path::new("/p q/x"), 0).unwrap();
        assert_eq!(s, "cat /a/t.json > '/p q/x'");
    }

    #[test]
    fn unknown_placeholder_is_named_and_nothing_runs() {
        let dir = tempfile::tempdir().unwrap();
        let p = params(
            "touch ran; echo {lr}",
            &[("smoothing", serde_json::json!(1))],
        );
        let (ah, msg, _) = command_error(train_command(&p, &chain_data(), &ctx(dir.path())));
        assert_eq!(ah, "command#7");
        assert!(msg.contains("`{lr}`") && msg.contains("smoothing"), "{msg}");
        assert!(!dir.path().join("work/ran").exists());
        let p = params("echo {seed}", &[("seed", serde_json::json!(1))]);
        let (_, msg, _) = command_error(train_command(&p, &chain_data(), &ctx(dir.path())));
        assert!(msg.contains("`seed`"), "{msg}");
    }

    #[test]
    fn failing_command_reports_status_and_stderr() {
        let dir = tempfile::tempdir().unwrap();
        let p = params("echo 'model exploded' >&2; exit 3", &[]);
        let (_, msg, stderr) = command_error(train_command(&p, &chain_data(), &ctx(dir.path())));
        assert!(msg.contains("exit status 3"), "{msg}");
        assert_eq!(stderr.trim(), "model exploded");
        let full = Error::Command {
            ah: "a".into(),
            msg,
            stderr,
        }
        .to_string();
        assert!(full.contains("model exploded"));
    }

    #[test]
    fn missing_policy_file_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        // A stale policy from an earlier run must not be picked up.
        std::fs::create_dir_all(dir.path().join("work")).unwrap();
        std::fs::write(
            dir.path().join("work/policy.json"),
            r#"{"n_obs":6,"n_actions":2,"probs":[[1,0],[1,0],[1,0],[1,0],[1,0],[1,0]]}"#,
        )
        .unwrap();
        let p = params("echo note >&2", &[]);
        let (_, msg, stderr) = command_error(train_command(&p, &chain_data(), &ctx(dir.path())));
        assert!(msg.contains("could not read the policy"), "{msg}");
        assert_eq!(stderr.trim(), "note");
    }

    #[test]
    fn bad_shapes_are_errors() {
        let dir = tempfile::tempdir().unwrap();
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
            let (_, msg, _) = command_error(train_command(
                &writes(json),
                &chain_data(),
                &ctx(dir.path()),
            ));
            assert!(msg.contains(want), "{json}: {msg}");
        }
    }

    #[test]
    fn bad_probabilities_are_errors() {
        let dir = tempfile::tempdir().unwrap();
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
            let (_, msg, _) = command_error(train_command(
                &writes(json),
                &chain_data(),
                &ctx(dir.path()),
            ));
            assert!(msg.contains(want), "{json}: {msg}");
        }
        // Within 1e-6 is accepted as written.
        let ok =
            r#"{"n_obs":6,"n_actions":2,"probs":[[0.5,0.5000005],[1,0],[1,0],[1,0],[1,0],[1,0]]}"#;
        let p = train_command(&writes(ok), &chain_data(), &ctx(dir.path())).unwrap();
        assert_eq!(p.probs(0, &[], 2).unwrap(), vec![0.5, 0.5000005]);
    }

    #[test]
    fn continuous_domain_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let mut data = chain_data();
        data.domain = DomainKind::Tutorbot;
        let (_, msg, _) = command_error(train_command(&writes("{}"), &data, &ctx(dir.path())));
        assert!(msg.contains("continuous"), "{msg}");
    }
}
