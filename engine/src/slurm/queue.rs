//! The Slurm commands: `sbatch` to submit, `squeue` (then `sacct`, then the job-completion
//! log through `sacct -c`) to tell a job's state, `scancel` to cancel.

use std::collections::HashMap;
use std::path::Path;
use std::process::Command;

use super::config::Resources;
use crate::error::{Error, Result};

/// How a job ended, in Slurm's words.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Terminal {
    /// `COMPLETED`: exit code 0. Success only with a completion marker.
    Completed,
    /// `FAILED`: a non-zero exit.
    Failed,
    /// `CANCELLED`: `scancel`, or an administrator.
    Cancelled,
    /// `TIMEOUT`: the time limit was reached.
    Timeout,
    /// `OUT_OF_MEMORY`.
    OutOfMemory,
    /// `NODE_FAIL`.
    NodeFail,
    /// `PREEMPTED`.
    Preempted,
    /// `BOOT_FAIL`.
    BootFail,
    /// `DEADLINE`.
    Deadline,
}

impl Terminal {
    /// Slurm's name.
    pub fn name(self) -> &'static str {
        match self {
            Terminal::Completed => "COMPLETED",
            Terminal::Failed => "FAILED",
            Terminal::Cancelled => "CANCELLED",
            Terminal::Timeout => "TIMEOUT",
            Terminal::OutOfMemory => "OUT_OF_MEMORY",
            Terminal::NodeFail => "NODE_FAIL",
            Terminal::Preempted => "PREEMPTED",
            Terminal::BootFail => "BOOT_FAIL",
            Terminal::Deadline => "DEADLINE",
        }
    }
}

/// A job's state as the queue reports it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum JobState {
    /// Waiting to run (`PENDING`, `REQUEUED`, `SUSPENDED`, ...).
    Queued(String),
    /// `RUNNING` (or `CONFIGURING`, `COMPLETING`).
    Running,
    /// Ended.
    Ended(Terminal),
    /// A state this code does not know: never taken for success; waited on.
    Unknown(String),
}

/// Parses a state as `squeue %T` or `sacct -o State` prints it (`CANCELLED by 0`).
pub fn parse_state(s: &str) -> JobState {
    let word = s
        .split_whitespace()
        .next()
        .unwrap_or("")
        .trim_end_matches('+')
        .to_ascii_uppercase();
    use Terminal::*;
    match word.as_str() {
        "COMPLETED" | "CD" => JobState::Ended(Completed),
        "FAILED" | "F" => JobState::Ended(Failed),
        "CANCELLED" | "CA" => JobState::Ended(Cancelled),
        "TIMEOUT" | "TO" => JobState::Ended(Timeout),
        "OUT_OF_MEMORY" | "OOM" => JobState::Ended(OutOfMemory),
        "NODE_FAIL" | "NF" => JobState::Ended(NodeFail),
        "PREEMPTED" | "PR" => JobState::Ended(Preempted),
        "BOOT_FAIL" | "BF" => JobState::Ended(BootFail),
        "DEADLINE" | "DL" => JobState::Ended(Deadline),
        "RUNNING" | "R" | "CONFIGURING" | "CF" | "COMPLETING" | "CG" | "STAGE_OUT" | "SO"
        | "SIGNALING" | "SI" => JobState::Running,
        "PENDING" | "PD" | "REQUEUED" | "RQ" | "REQUEUE_HOLD" | "RH" | "REQUEUE_FED" | "RF"
        | "SUSPENDED" | "S" | "STOPPED" | "ST" | "RESIZING" | "RS" | "RESV_DEL_HOLD" | "RD"
        | "SPECIAL_EXIT" | "SE" => JobState::Queued(word),
        _ => JobState::Unknown(word),
    }
}

/// One poll's answer for one job: its state and, where the queue gave one, the id Slurm
/// uses for it in the job-completion log (an array element's own job id).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Seen {
    /// The state.
    pub state: JobState,
    /// `sacct`'s exit code (`1:0`), if it gave one.
    pub exit: Option<String>,
}

/// The Slurm client commands.
#[derive(Debug, Default)]
pub struct Queue {
    /// Array element (`12_3`) -> its own job id, learnt from `squeue`.
    raw_ids: HashMap<String, String>,
}

/// A submission.
#[derive(Debug)]
pub struct Submission<'a> {
    /// `--job-name`.
    pub name: &'a str,
    /// The batch script.
    pub script: &'a Path,
    /// Array elements `0..n`.
    pub n: usize,
    /// `--output` pattern.
    pub output: &'a Path,
    /// `--partition`.
    pub partition: Option<&'a str>,
    /// `--account`.
    pub account: Option<&'a str>,
    /// Per-stage requests.
    pub resources: &'a Resources,
    /// Further `sbatch` arguments, verbatim.
    pub extra: &'a [String],
}

fn run(cmd: &mut Command) -> Result<(bool, String, String)> {
    let what = format!("{cmd:?}");
    let out = cmd.output().map_err(|e| {
        Error::Slurm(format!(
            "running {what}: {e} (is this a Slurm login node? is SLURM_CONF set?)"
        ))
    })?;
    Ok((
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).trim().to_string(),
    ))
}

impl Queue {
    /// Whether the Slurm commands answer: `sinfo` reaches the controller.
    pub fn check_available() -> Result<()> {
        let (ok, _, err) = run(Command::new("sinfo").args(["-h", "-o", "%P"]))?;
        if ok {
            Ok(())
        } else {
            Err(Error::Slurm(format!("`sinfo` failed: {err}")))
        }
    }

    /// The `sbatch` arguments of a submission, script last.
    pub fn sbatch_args(s: &Submission<'_>) -> Vec<String> {
        let mut a = vec![
            "--parsable".to_string(),
            format!("--job-name={}", s.name),
            format!("--array=0-{}", s.n.saturating_sub(1)),
            format!("--output={}", s.output.display()),
        ];
        if let Some(p) = s.partition {
            a.push(format!("--partition={p}"));
        }
        if let Some(acc) = s.account {
            a.push(format!("--account={acc}"));
        }
        if let Some(c) = s.resources.cpus {
            a.push(format!("--cpus-per-task={c}"));
        }
        if let Some(m) = &s.resources.memory {
            a.push(format!("--mem={m}"));
        }
        if let Some(t) = &s.resources.time {
            a.push(format!("--time={t}"));
        }
        if let Some(g) = &s.resources.gres {
            a.push(format!("--gres={g}"));
        }
        a.extend(s.extra.iter().cloned());
        a.push(s.script.display().to_string());
        a
    }

    /// Submits a job array; returns its job id.
    pub fn submit(&self, s: &Submission<'_>) -> Result<String> {
        let (ok, out, err) = run(Command::new("sbatch").args(Self::sbatch_args(s)))?;
        let id = out
            .trim()
            .split(';')
            .next()
            .unwrap_or("")
            .trim()
            .to_string();
        if !ok || id.is_empty() || !id.bytes().all(|b| b.is_ascii_digit()) {
            return Err(Error::Slurm(format!(
                "sbatch failed: {}",
                if err.is_empty() { out.trim() } else { &err }
            )));
        }
        Ok(id)
    }

    /// The states of these jobs (`12_3`). A job missing from the answer is in neither the
    /// queue nor any accounting this cluster keeps.
    pub fn states(&mut self, jobs: &[String]) -> Result<HashMap<String, Seen>> {
        let mut seen = HashMap::new();
        let mut bases: Vec<&str> = jobs.iter().map(|j| base_id(j)).collect();
        bases.sort_unstable();
        bases.dedup();
        for chunk in bases.chunks(200) {
            let (ok, out, err) = run(Command::new("squeue").args([
                "-h",
                "-r",
                "-t",
                "all",
                "-o",
                "%i|%T|%A",
                &format!("--jobs={}", chunk.join(",")),
            ]))?;
            if !ok && !err.contains("Invalid job id") {
                return Err(Error::Slurm(format!("squeue failed: {err}")));
            }
            for line in out.lines() {
                let f: Vec<&str> = line.trim().split('|').collect();
                if let [id, state, raw] = f[..] {
                    self.raw_ids.insert(id.to_string(), raw.to_string());
                    seen.insert(
                        id.to_string(),
                        Seen {
                            state: parse_state(state),
                            exit: None,
                        },
                    );
                }
            }
        }
        let missing: Vec<&String> = jobs.iter().filter(|j| !seen.contains_key(*j)).collect();
        if missing.is_empty() {
            return Ok(seen);
        }
        // Gone from the queue: ask accounting, or else the job-completion log.
        let ids: Vec<&str> = missing.iter().map(|s| s.as_str()).collect();
        let (ok, out, _) = run(Command::new("sacct").args([
            "-n",
            "-P",
            "-X",
            "-o",
            "JobID,State,ExitCode",
            &format!("--jobs={}", ids.join(",")),
        ]))?;
        if ok {
            for (id, state, exit) in sacct_rows(&out) {
                seen.insert(id, Seen { state, exit });
            }
        } else {
            let by_raw: HashMap<&str, &str> = missing
                .iter()
                .filter_map(|j| self.raw_ids.get(*j).map(|r| (r.as_str(), j.as_str())))
                .collect();
            if !by_raw.is_empty() {
                let (ok, out, _) = run(Command::new("sacct").args([
                    "-c",
                    "-n",
                    "-P",
                    "-o",
                    "JobID,State,ExitCode",
                ]))?;
                if ok {
                    for (raw, state, exit) in sacct_rows(&out) {
                        if let Some(j) = by_raw.get(raw.as_str()) {
                            seen.insert(j.to_string(), Seen { state, exit });
                        }
                    }
                }
            }
        }
        Ok(seen)
    }

    /// Cancels jobs (`scancel`), quietly: a job that already ended is no error.
    pub fn cancel(&self, jobs: &[String]) {
        for chunk in jobs.chunks(200) {
            match run(Command::new("scancel").args(chunk)) {
                Ok((true, _, _)) => {}
                Ok((false, _, err)) => tracing::warn!("scancel: {err}"),
                Err(e) => tracing::warn!("{e}"),
            }
        }
    }
}

/// `12` of `12_3`.
fn base_id(job: &str) -> &str {
    job.split('_').next().unwrap_or(job)
}

/// `JobID|State|ExitCode` lines; the last row of an id wins (a requeued job's latest).
fn sacct_rows(out: &str) -> Vec<(String, JobState, Option<String>)> {
    out.lines()
        .filter_map(|l| {
            let f: Vec<&str> = l.trim().split('|').collect();
            match f[..] {
                [id, state, exit, ..] if !id.is_empty() => Some((
                    id.to_string(),
                    parse_state(state),
                    Some(exit.to_string()).filter(|e| !e.is_empty()),
                )),
                _ => None,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_terminal_state_is_mapped_and_unknown_is_not_success() {
        for t in [
            Terminal::Completed,
            Terminal::Failed,
            Terminal::Cancelled,
            Terminal::Timeout,
            Terminal::OutOfMemory,
            Terminal::NodeFail,
            Terminal::Preempted,
            Terminal::BootFail,
            Terminal::Deadline,
        ] {
            assert_eq!(parse_state(t.name()), JobState::Ended(t));
        }
        assert_eq!(
            parse_state("CANCELLED by 0"),
            JobState::Ended(Terminal::Cancelled)
        );
        assert_eq!(parse_state("RUNNING"), JobState::Running);
        assert_eq!(parse_state("PENDING"), JobState::Queued("PENDING".into()));
        assert_eq!(
            parse_state("SOMETHING_NEW"),
            JobState::Unknown("SOMETHING_NEW".into())
        );
        assert_eq!(parse_state(""), JobState::Unknown("".into()));
    }

    #[test]
    fn sacct_rows_parse() {
        let rows = sacct_rows("3|FAILED|3:0\n2|COMPLETED|0:0\n\n");
        assert_eq!(
            rows[0],
            (
                "3".to_string(),
                JobState::Ended(Terminal::Failed),
                Some("3:0".into())
            )
        );
        assert_eq!(rows.len(), 2);
    }

    #[test]
    fn sbatch_arguments_carry_the_requests() {
        let r = Resources {
            cpus: Some(2),
            memory: Some("4G".into()),
            time: Some("1:00:00".into()),
            gres: Some("gpu:1".into()),
        };
        let a = Queue::sbatch_args(&Submission {
            name: "flow-train",
            script: Path::new("/c/s.sh"),
            n: 3,
            output: Path::new("/c/%A_%a.out"),
            partition: Some("short"),
            account: None,
            resources: &r,
            extra: &["--qos=low".to_string()],
        });
        assert_eq!(
            a,
            [
                "--parsable",
                "--job-name=flow-train",
                "--array=0-2",
                "--output=/c/%A_%a.out",
                "--partition=short",
                "--cpus-per-task=2",
                "--mem=4G",
                "--time=1:00:00",
                "--gres=gpu:1",
                "--qos=low",
                "/c/s.sh"
            ]
        );
    }
}
