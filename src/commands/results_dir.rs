//! The results folder `results/<name>/`: whose it is (the plan its `run.json` names),
//! how a run takes it over (an older plan's files moved aside, never a folder flow did not
//! write) and the leftovers of writers that are gone. Shared by `flow run` and
//! `flow report`, so neither command imports the other.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::Context;
use flow_engine::RunSummary;
use flow_stages::stage::ReportFiles;

use super::Failure;

/// What `run.json` says of the run.
#[derive(Clone, Copy)]
pub(super) enum Status {
    Running,
    Complete,
    Failed,
    Interrupted,
}

impl Status {
    fn as_str(self) -> &'static str {
        match self {
            Status::Running => "running",
            Status::Complete => "complete",
            Status::Failed => "failed",
            Status::Interrupted => "interrupted",
        }
    }
}

/// `results/<name>/`, kept so that every file in it belongs to the plan its `run.json`
/// names (`report`, the report task's key). Files of another plan are moved to
/// `results/<name>.previous/` before the run starts, so a run that fails, is interrupted
/// or is killed never leaves them beside its own `run.json`. Each file is written to a
/// hidden temporary name, synced and renamed into place, `run.json` last.
pub(super) struct ResultsDir {
    dir: std::path::PathBuf,
    report: flow_engine::TaskKey,
    /// Where an older plan's files are, if anywhere.
    previous: Option<std::path::PathBuf>,
    /// Written by `flow report` or `flow combine`, which ran no task: `run.json` says so
    /// and has no counts.
    written_by: Option<&'static str>,
    /// For `flow combine`: the slices' folders the files were combined from.
    combined: Vec<String>,
}

impl ResultsDir {
    /// Refuses, before anything is written, a results folder flow may not take: one that
    /// holds files but no `run.json` of flow's, or an older plan's folder whose
    /// `.previous` (which moving it aside would delete) is not flow's either. flow never
    /// moves or deletes a folder it did not write.
    pub(super) fn check(dir: &Path, report: &flow_engine::TaskKey) -> Result<(), Failure> {
        if dir.is_dir() {
            let theirs = flow_report_key(dir);
            if theirs.is_none() && !holds_only_leftovers(dir) {
                return Err(not_flows(dir));
            }
            let previous = previous_of(dir);
            if theirs.as_deref() != Some(report.to_hex().as_str()) && has_results(dir) {
                if previous.exists() && !previous.is_dir() {
                    return Err(Failure::BadInput(format!(
                        "error: {} is {} (flow moves the results of an \
                         older plan there): remove it, or pass another --out",
                        previous.display(),
                        a_file_or_not(&previous)
                    )));
                }
                if previous.is_dir()
                    && flow_report_key(&previous).is_none()
                    && !holds_only_leftovers(&previous)
                {
                    return Err(not_flows(&previous));
                }
            }
        }
        Ok(())
    }

    pub(super) fn prepare(
        dir: &Path,
        report: &flow_engine::TaskKey,
    ) -> Result<ResultsDir, Failure> {
        ResultsDir::check(dir, report)?;
        let previous = previous_of(dir);
        if dir.is_dir() {
            let theirs = flow_report_key(dir);
            // Writes cut short (a file, or a whole report folder) by a writer now gone.
            sweep_leftovers(dir, None);
            if has_results(dir) && theirs.as_deref() != Some(report.to_hex().as_str()) {
                if previous.exists() {
                    std::fs::remove_dir_all(&previous)
                        .with_context(|| format!("removing {}", previous.display()))?;
                }
                std::fs::rename(dir, &previous).with_context(|| {
                    format!("moving {} aside to {}", dir.display(), previous.display())
                })?;
                tracing::info!("results of another plan moved to {}", previous.display());
            }
        }
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let results = ResultsDir {
            dir: dir.to_path_buf(),
            report: *report,
            previous: previous.is_dir().then_some(previous),
            written_by: None,
            combined: Vec::new(),
        };
        results.write_run_json(&RunSummary::default(), Status::Running, None)?;
        Ok(results)
    }

    pub(super) fn write_files(&self, files: &BTreeMap<String, String>) -> anyhow::Result<()> {
        for (name, content) in files {
            self.write(name, content.as_bytes())?;
        }
        Ok(())
    }

    /// `run.json`: the counts, the status, and the plan the folder's files belong to.
    pub(super) fn write_run_json(
        &self,
        s: &RunSummary,
        status: Status,
        error: Option<&str>,
    ) -> anyhow::Result<()> {
        let pick = |f: fn(&flow_engine::StageCounts) -> usize| -> BTreeMap<&str, usize> {
            s.stages
                .iter()
                .map(|(k, c)| (k.as_str(), f(c)))
                .filter(|(_, n)| *n > 0)
                .collect()
        };
        let mut v = serde_json::json!({
            "status": status.as_str(),
            "complete": matches!(status, Status::Complete),
            "report": self.report.to_hex(),
            "tasks": s.tasks,
            "cached": pick(|c| c.cached),
            "executed": pick(|c| c.executed),
            "failed": pick(|c| c.failed),
            "skipped": s.skipped,
            "interrupted": s.interrupted,
        });
        if let Some(p) = &self.previous {
            v["previous"] = p.display().to_string().into();
        }
        if let Some(by) = self.written_by
            && let Some(m) = v.as_object_mut()
        {
            for k in [
                "tasks",
                "cached",
                "executed",
                "failed",
                "skipped",
                "interrupted",
            ] {
                m.remove(k);
            }
            m.insert("written_by".into(), by.into());
            if !self.combined.is_empty() {
                m.insert("combined".into(), self.combined.clone().into());
            }
        }
        if let Some(e) = error {
            v["error"] = e.into();
        }
        self.write(
            "run.json",
            (serde_json::to_string_pretty(&v)? + "\n").as_bytes(),
        )
    }

    /// Write to a temporary name, sync, rename, sync the folder: a reader (or a crash)
    /// sees the old file or the whole new one, never a torn one.
    fn write(&self, name: &str, bytes: &[u8]) -> anyhow::Result<()> {
        use std::io::Write;
        let dest = self.dir.join(name);
        // A rerun writes the same files: leave them (and spare two syncs each).
        if std::fs::read(&dest).is_ok_and(|old| old == bytes) {
            return Ok(());
        }
        let tmp = self.dir.join(format!(".{name}.tmp-{}", std::process::id()));
        let written = std::fs::File::create(&tmp)
            .and_then(|mut f| f.write_all(bytes).and_then(|()| f.sync_all()))
            .and_then(|()| std::fs::rename(&tmp, &dest))
            .and_then(|()| std::fs::File::open(&self.dir).and_then(|d| d.sync_all()));
        if written.is_err() {
            let _ = std::fs::remove_file(&tmp);
        }
        written.with_context(|| format!("writing {}", dest.display()))
    }
}

/// What `flow report` may do with a pipeline's results folder.
pub(super) enum ReportTarget {
    /// Its `run.json` names this plan: only `report/` is (re)drawn.
    Own,
    /// Absent or empty: the whole folder is written, `run.json` too.
    Fresh,
}

/// Where `flow report` of the plan `report` (of `file`) may draw into `dir`, or why not:
/// every file of a results folder belongs to the plan its `run.json` names, so a folder
/// of another plan, or one flow did not write, is refused (exit 2), never mixed.
pub(super) fn report_target(
    dir: &Path,
    report: &flow_engine::TaskKey,
    file: &Path,
    out: &Path,
) -> Result<ReportTarget, Failure> {
    if !dir.exists() {
        return Ok(ReportTarget::Fresh);
    }
    match flow_report_key(dir) {
        Some(theirs) if theirs == report.to_hex() => Ok(ReportTarget::Own),
        Some(theirs) => Err(Failure::BadInput(format!(
            "error: {} holds the results of another plan (its run.json names report {}, \
             {} plans report {}); flow report never mixes two plans in one folder: \
             `flow run {} --out {}` replaces them, or pass another --out",
            dir.display(),
            &theirs[..12],
            file.display(),
            &report.to_hex()[..12],
            file.display(),
            out.display()
        ))),
        None if holds_only_leftovers(dir) => Ok(ReportTarget::Fresh),
        None => Err(not_flows(dir)),
    }
}

/// Writes a [`ReportTarget::Fresh`] folder for `flow report`: `run.json` first (saying
/// the folder is being written), the report task's files, the figures (`draw`), then
/// `run.json` complete. Like a run's, the folder always names the plan its files belong to.
pub(super) fn write_for_report(
    dir: &Path,
    report: &flow_engine::TaskKey,
    files: &BTreeMap<String, String>,
    draw: impl FnOnce() -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let results = ResultsDir {
        dir: dir.to_path_buf(),
        report: *report,
        previous: None,
        written_by: Some("flow report"),
        combined: Vec::new(),
    };
    results.write_run_json(&RunSummary::default(), Status::Running, None)?;
    results.write_files(files)?;
    draw()?;
    results.write_run_json(&RunSummary::default(), Status::Complete, None)
}

impl ResultsDir {
    /// [`ResultsDir::prepare`] for `flow combine`: `run.json` names the plan of the
    /// replicates combined and the slices' folders they came from.
    pub(super) fn prepare_combined(
        dir: &Path,
        report: &flow_engine::TaskKey,
        slices: Vec<String>,
    ) -> Result<ResultsDir, Failure> {
        let mut d = ResultsDir::prepare(dir, report)?;
        d.written_by = Some("flow combine");
        d.combined = slices;
        d.write_run_json(&RunSummary::default(), Status::Running, None)?;
        Ok(d)
    }
}

/// The `run.json` of `dir`, when it is a regular file holding a JSON object.
pub(super) fn run_json(dir: &Path) -> Option<serde_json::Map<String, serde_json::Value>> {
    let path = dir.join("run.json");
    if !std::fs::symlink_metadata(&path).is_ok_and(|m| m.is_file()) {
        return None;
    }
    match serde_json::from_slice(&std::fs::read(&path).ok()?).ok()? {
        serde_json::Value::Object(m) => Some(m),
        _ => None,
    }
}

/// The report task's files a results folder holds: every regular file but `run.json`
/// and flow's temporary ones (`report/`, a folder, is not one of them).
pub(super) fn read_files(dir: &Path) -> anyhow::Result<ReportFiles> {
    let mut files = BTreeMap::new();
    for e in std::fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))? {
        let e = e.with_context(|| format!("reading {}", dir.display()))?;
        let name = e.file_name().to_string_lossy().into_owned();
        if name == "run.json" || name.starts_with('.') || !e.file_type()?.is_file() {
            continue;
        }
        let text = std::fs::read_to_string(e.path())
            .with_context(|| format!("reading {}", e.path().display()))?;
        files.insert(name, text);
    }
    Ok(ReportFiles { files })
}

/// Refuses (exit 2) an output folder flow cannot write into: `out` (`--out`), or the
/// nearest of its ancestors that exists, is not a directory (`--out /dev/null`,
/// `--out FILE`, `--out FILE/sub`), or `dir` (`<out>/<name>`) exists and is not one.
pub(super) fn check_out(out: &Path, dir: &Path) -> Result<(), Failure> {
    for p in out.ancestors().filter(|p| !p.as_os_str().is_empty()) {
        match std::fs::metadata(p) {
            Ok(m) if m.is_dir() => break,
            Ok(_) if p == out => {
                return Err(Failure::BadInput(format!(
                    "error: --out {} is not a directory",
                    out.display()
                )));
            }
            Ok(_) => {
                return Err(Failure::BadInput(format!(
                    "error: --out {}: {} is not a directory",
                    out.display(),
                    p.display()
                )));
            }
            Err(_) => {} // absent (created later), or below a file found further up
        }
    }
    if dir.exists() && !dir.is_dir() {
        return Err(Failure::BadInput(format!(
            "error: {} is {} (flow writes the pipeline's results \
             there): remove it, or pass another --out",
            dir.display(),
            a_file_or_not(dir)
        )));
    }
    Ok(())
}

/// What `p`, which is not a directory, is instead.
fn a_file_or_not(p: &Path) -> &'static str {
    if p.is_file() {
        "a file, expected a directory"
    } else {
        "not a directory"
    }
}

/// `results/<name>.previous`, beside `results/<name>`.
fn previous_of(dir: &Path) -> std::path::PathBuf {
    let name = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    dir.with_file_name(format!("{name}.previous"))
}

/// The report key that the `run.json` in `dir` names, if flow wrote it: a regular file
/// holding a JSON object with a `status` and a 64-digit hexadecimal `report`.
pub(super) fn flow_report_key(dir: &Path) -> Option<String> {
    let path = dir.join("run.json");
    if !std::fs::symlink_metadata(&path).is_ok_and(|m| m.is_file()) {
        return None;
    }
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&path).ok()?).ok()?;
    v["status"].as_str()?;
    let report = v["report"].as_str()?;
    (report.len() == 64 && report.bytes().all(|b| b.is_ascii_hexdigit()))
        .then(|| report.to_string())
}

/// Whether `dir` holds anything besides `run.json` and flow's temporary files.
fn has_results(dir: &Path) -> bool {
    std::fs::read_dir(dir).is_ok_and(|entries| {
        entries.flatten().any(|e| {
            let n = e.file_name().to_string_lossy().into_owned();
            n != "run.json" && leftover_pid(&n).is_none()
        })
    })
}

/// Whether `dir` is empty but for what a flow killed while writing its first `run.json`
/// leaves (`.run.json.tmp-PID`).
fn holds_only_leftovers(dir: &Path) -> bool {
    std::fs::read_dir(dir).is_ok_and(|entries| {
        entries.flatten().all(|e| {
            let n = e.file_name().to_string_lossy().into_owned();
            n.strip_prefix(".run.json.tmp-")
                .is_some_and(|pid| !pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit()))
                && e.file_type().is_ok_and(|t| t.is_file())
        })
    })
}

/// The refusal to take a folder flow did not write.
fn not_flows(dir: &Path) -> Failure {
    Failure::BadInput(format!(
        "error: {} exists and was not written by flow (it holds no run.json of flow's); \
         flow never moves or deletes a folder it did not write: move it away, or pick \
         another --out or pipeline `name`",
        dir.display()
    ))
}

/// The writer's pid in the name of a temporary file or folder flow writes beside its
/// destination: `.<name>.tmp-<pid>` (a file or `report/` being written) or
/// `.<name>.old-<pid>` (a replaced `report/` not yet removed).
pub(super) fn leftover_pid(name: &str) -> Option<u32> {
    let rest = name.strip_prefix('.')?;
    let (_, pid) = rest
        .rsplit_once(".tmp-")
        .or_else(|| rest.rsplit_once(".old-"))?;
    if pid.is_empty() || !pid.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    pid.parse().ok()
}

/// Removes, from `dir`, the temporary files and folders ([`leftover_pid`]) of writers
/// that no longer run: what a `kill -9` or a full disk leaves. With `base`, only those of
/// `<base>` (`.report.tmp-PID`, not a stranger's `.x.tmp-PID` in a shared folder). A
/// writer still running (this process too) keeps its own; nothing is removed when
/// `/proc` cannot tell.
pub(super) fn sweep_leftovers(dir: &Path, base: Option<&str>) {
    if !Path::new("/proc/self").exists() {
        return;
    }
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let Some(pid) = leftover_pid(&name) else {
            continue;
        };
        let ours = base.is_none_or(|b| {
            name.strip_prefix('.')
                .and_then(|n| n.strip_prefix(b))
                .is_some_and(|n| n.starts_with(".tmp-") || n.starts_with(".old-"))
        });
        let running =
            pid == std::process::id() || Path::new("/proc").join(pid.to_string()).exists();
        if !ours || running {
            continue;
        }
        let path = e.path();
        // A folder is removed whole; a file or a link (never followed) by itself.
        let removed = match e.file_type() {
            Ok(t) if t.is_dir() => std::fs::remove_dir_all(&path),
            _ => std::fs::remove_file(&path),
        };
        match removed {
            Ok(()) => tracing::info!("removed {}, left by process {pid}", path.display()),
            Err(err) => tracing::warn!("could not remove {}: {err}", path.display()),
        }
    }
}
