//! `command`: a user's own training algorithm, run as an external program.
//!
//! # Protocol
//!
//! 0. **Inputs are hermetic.** `script:` and every `deps:` entry are paths relative to
//!    the pipeline file's folder (absolute paths, `..` components and flow's own file
//!    names below are refused). At load time the planner lists them with
//!    [`dependency_files`] (folders walked recursively, symbolic links followed) and
//!    records each file's bytes in the cache like a CSV dataset, as inputs of the train
//!    task: editing `train.py` changes the task's key, and nothing depends on the shell's
//!    working directory. Before the command runs, flow writes those bytes at the same
//!    relative paths inside the task's private, fresh work directory (mode 0755).
//! 1. flow writes the training data to `{train}` = `<workdir>/train.json`:
//!
//!    ```json
//!    {"domain": "sepsis-pomdp", "n_obs": 144, "n_actions": 8,
//!     "trajectories": [{"id": 0, "steps": [
//!         {"obs": 17, "features": [1.0, 0.0, ...], "action": 3, "reward": 0.0,
//!          "behavior": [0.01, ...], "full_state": 170}],
//!       "terminated": false, "truncated": true}]}
//!    ```
//!
//!    `domain` is `sepsis-pomdp`, `sepsis-mdp` or `chain`; `n_obs`/`n_actions` are the
//!    domain's table size; each trajectory lists its steps in time order, the next
//!    observation of a step is the following step's and the last step ends the episode.
//!    `full_state` appears only when known. This is the serde form of [`Dataset`]'s
//!    trajectories, plus how each ended: `terminated` (its last step reached a terminal
//!    state: a Sepsis patient died or was discharged) or `truncated` (cut at the
//!    domain's horizon: 20 Sepsis steps without either; every chain episode, 6
//!    decisions), exactly one of them true (Gymnasium's names; d3rlpy's `terminals` and
//!    `timeouts`).
//! 2. flow runs `sh -c <command>` **in the work directory**, stdin closed, stdout and
//!    stderr going to `<workdir>/stdout.log` and `<workdir>/stderr.log`. Before that,
//!    every placeholder in the template is replaced: `{train}` and `{policy}` by the
//!    absolute paths (single-quoted for the shell when they contain anything beyond
//!    `[A-Za-z0-9_./-]`), `{seed}` by the task's seed, `{script}` by the script's
//!    normalised relative path (so `python3 {script}` finds it in the work directory),
//!    and `{name}` by the AH pair's parameter `name`: numbers print canonically (`3`,
//!    `0.5`), booleans as `true`/`false`, strings as-is (so they may hold shell syntax).
//!    `{{` and `}}` give literal braces; `${...}` is left to the shell; braces that do
//!    not enclose a bare `[A-Za-z0-9_]+` name are copied unchanged. [`check`] refuses,
//!    at load time, an unknown placeholder, a parameter named `train`, `policy` or
//!    `seed`, an array, object or null parameter used as a placeholder, and `{timeout}`
//!    or `{deps}` (settings, not placeholders).
//!    `{threads}` is the pair's `threads` setting ([`CommandParams::threads`], 1 unless
//!    set), which the command also gets as `OMP_NUM_THREADS`, `MKL_NUM_THREADS` and
//!    `OPENBLAS_NUM_THREADS`; the scheduler counts the task as that many of `--jobs`.
//! 3. The command may run for `timeout` seconds ([`CommandParams::TIMEOUT_DEFAULT`] =
//!    3600 unless set; more than 0 and at most [`CommandParams::TIMEOUT_MAX`] = one
//!    week). It is the leader of its own process group. flow waits for it alone, not for
//!    what it leaves in the background; when it exits, times out, or the run is
//!    interrupted (first Ctrl-C), whatever is left of its group gets SIGTERM, then
//!    SIGKILL 2 s later (`process::GRACE`). A second Ctrl-C calls [`kill_running_commands`].
//! 4. A non-zero exit status is an error. Otherwise flow reads `{policy}`:
//!
//!    ```json
//!    {"n_obs": 144, "n_actions": 8, "probs": [[0.125, ...], ...]}
//!    ```
//!
//!    `probs` has `n_obs` rows (one per observation index, in order) of `n_actions`
//!    non-negative finite numbers summing to 1 within 1e-6; both sizes must equal the
//!    domain's. The values are kept exactly as written.
//! 5. The work directory is removed when the task ends, however it ends.
//!
//! Every failure is an [`Error::Command`] with the AH label and the tail (last 8 KiB) of
//! the command's standard error; only that tail is ever read into memory. TutorBot (flow's
//! simulator with continuous observations) is not supported. `examples/command/` holds a
//! reference script and the same description.
//!
//! # On a gymnasium dataset
//!
//! [`train_command_episodes`] runs the same steps 0-3 and 5 with other files: `{train}` is
//! `<workdir>/train.npz`, the subset as NumPy arrays ([`crate::data::npz`]), and
//! `{policy}` is `<workdir>/policy.out`, where the command writes a policy file of
//! `docs/continuous-protocol.md` (a JSON network or a d3rlpy learnable). Its bytes come
//! back unread; the `gym-train` kind has the Python worker check them (`check` verb)
//! before they are stored. `{python}` is the worker's interpreter on either kind of data.
//! `examples/d3rlpy/` trains d3rlpy's BCQ this way.

mod deps;
mod params;
mod policy;
pub(crate) mod process;
mod template;

use std::path::{Path, PathBuf};
use std::time::Duration;

pub use deps::{DepFile, MAX_DEP_BYTES, MAX_DEP_FILES, dependency_files};
pub use params::CommandParams;
pub use process::kill_running_commands;

use super::hyperparams::Hyperparams;
use crate::data::{Dataset, Episodes, Policy};
use crate::error::{Error, Result};
use params::Invalid;

/// What a command task gets from the train stage.
pub struct CommandContext<'a> {
    /// A scratch directory owned by this task. It is emptied before the command runs and
    /// removed when [`train_command`] returns.
    pub workdir: PathBuf,
    /// The AH pair's label, for error messages.
    pub ah_label: String,
    /// Seed derived from the task key, offered to the command as `{seed}`.
    pub seed: u64,
    /// The interpreter of flow's Python worker, offered as `{python}`.
    pub python: PathBuf,
    /// The recorded dependency files as (path relative to the pipeline folder, bytes):
    /// the `rel` of each [`DepFile`] the planner listed, with the bytes of the matching
    /// `file` input of the task. Written at those paths in the work directory.
    pub deps: Vec<(String, &'a [u8])>,
    /// Whether the run is being interrupted (the train stage passes
    /// `TaskContext::cancelled`); polled every 50 ms while the command runs.
    pub cancelled: &'a dyn Fn() -> bool,
}

/// How a command task ended without failing.
#[derive(Debug)]
pub enum CommandOutcome<T = Policy> {
    /// The command wrote a policy: on a tabular domain a valid [`Policy::Table`] of the
    /// domain's size, on continuous-control episodes its file ([`WrittenPolicy`]).
    Trained(T),
    /// The run was interrupted; the command's group was killed and nothing is to be
    /// stored. The stage should report an interruption, not a failure.
    Cancelled,
}

/// The file names of the protocol inside the work directory (see [`deps::FLOW_FILES`]).
const TRAIN_FILE: &str = "train.json";
const POLICY_FILE: &str = "policy.json";
/// On continuous-control episodes: the training subset and the policy file.
const NPZ_FILE: &str = "train.npz";
const CONTINUOUS_POLICY_FILE: &str = "policy.out";
const STDOUT_FILE: &str = "stdout.log";
const STDERR_FILE: &str = "stderr.log";
/// How much of the command's stderr is kept in an error.
const STDERR_TAIL: u64 = 8 * 1024;

impl Hyperparams for CommandParams {
    const TABULAR_ONLY: bool = true;
    /// On a gymnasium dataset the command gets the episodes instead of a table.
    const GYMNASIUM: bool = true;
    /// The command line is long; the id carries a hash of it instead ([`Self::id_suffix`]).
    const ID_OMITS: &'static [&'static str] = &["command"];
    fn check(&self) -> Result<()> {
        check(self)
    }
    /// `@` and the first 6 hex digits of the command line's blake3.
    fn id_suffix(&self) -> String {
        format!("@{}", &blake3::hash(self.command.as_bytes()).to_hex()[..6])
    }
}

/// Every load-time rule of a command pair, without touching the disk or running
/// anything: a non-empty command; `timeout` in (0, [`CommandParams::TIMEOUT_MAX`]];
/// `script`/`deps` relative paths inside the pipeline folder; and the template rules of
/// the protocol (step 2). Errors are [`Error::Param`] whose `field` is the parameter at
/// fault (`command` for the template itself, `script`, `deps`, `timeout`, or the name
/// of a reserved or unsubstitutable parameter). `AlgoConfig::check` calls it, so every
/// `AlgoConfig::from_params` of a command pair does.
pub fn check(p: &CommandParams) -> Result<()> {
    if p.command.trim().is_empty() {
        return Err(Invalid::new("command", "must not be empty".into()).into());
    }
    if !(p.timeout.is_finite() && p.timeout > 0.0 && p.timeout <= CommandParams::TIMEOUT_MAX) {
        return Err(Invalid::new(
            "timeout",
            format!(
                "must be more than 0 and at most {} seconds (one week), got {}",
                CommandParams::TIMEOUT_MAX,
                p.timeout
            ),
        )
        .into());
    }
    if !(1..=CommandParams::THREADS_MAX).contains(&p.threads) {
        return Err(Invalid::new(
            "threads",
            format!(
                "must be between 1 and {}, got {}",
                CommandParams::THREADS_MAX,
                p.threads
            ),
        )
        .into());
    }
    deps::check_paths(p)?;
    template::check(p)?;
    Ok(())
}

/// Runs the user's command on `data` (see the module docs) and reads back its policy, a
/// [`Policy::Table`] of `(domain n_obs, domain n_actions)`.
pub fn train_command(
    p: &CommandParams,
    data: &Dataset,
    ctx: &CommandContext<'_>,
) -> Result<CommandOutcome> {
    let Some(n_obs) = data.n_obs() else {
        return Err(ctx.fail(
            format!(
                "domain {} has continuous observations; commands can only return tables",
                data.domain.name()
            ),
            String::new(),
        ));
    };
    let n_actions = data.n_actions();
    let write = |path: &Path| policy::write_train(path, data, n_obs, n_actions);
    let Some(ran) = run_program(p, ctx, (TRAIN_FILE, POLICY_FILE), &write)? else {
        return Ok(CommandOutcome::Cancelled);
    };
    match policy::read_policy(&ran.policy, n_obs, n_actions) {
        Ok(policy) => Ok(CommandOutcome::Trained(policy)),
        Err(msg) => Err(ctx.fail(msg, ran.stderr)),
    }
}

/// What a command on continuous-control episodes wrote: the bytes of its policy file (not
/// checked here: the Python worker, which reads policies, checks them) and the tail of its
/// stderr, to show beside a refusal of that file.
#[derive(Debug)]
pub struct WrittenPolicy {
    /// The file at `{policy}`, as written.
    pub bytes: Vec<u8>,
    /// The last [`STDERR_TAIL`] bytes of the command's stderr.
    pub stderr: String,
}

/// Runs the user's command on continuous-control episodes: `{train}` is
/// `<workdir>/train.npz` ([`crate::data::npz`]), `{policy}` is `<workdir>/policy.out`, which
/// the command fills with a policy file of `docs/continuous-protocol.md` (a JSON network
/// or a d3rlpy learnable), read back as it is, at most [`CONTINUOUS_POLICY_MAX`] bytes.
pub fn train_command_episodes(
    p: &CommandParams,
    data: &Episodes,
    ctx: &CommandContext<'_>,
) -> Result<CommandOutcome<WrittenPolicy>> {
    let write = |path: &Path| {
        let bytes = crate::data::npz::to_npz(data)?;
        std::fs::write(path, bytes).map_err(|source| Error::Io {
            path: path.to_path_buf(),
            source,
        })
    };
    let Some(ran) = run_program(p, ctx, (NPZ_FILE, CONTINUOUS_POLICY_FILE), &write)? else {
        return Ok(CommandOutcome::Cancelled);
    };
    match process::read_output("the policy", &ran.policy, CONTINUOUS_POLICY_MAX) {
        Ok(bytes) => Ok(CommandOutcome::Trained(WrittenPolicy {
            bytes,
            stderr: ran.stderr,
        })),
        Err(msg) => Err(ctx.fail(msg, ran.stderr)),
    }
}

/// The most bytes of a continuous-control command's policy file (a d3rlpy learnable holds
/// its networks and their optimisers: a few MiB for the paper's sizes).
pub const CONTINUOUS_POLICY_MAX: u64 = 1 << 30;

impl CommandContext<'_> {
    /// An [`Error::Command`] of this pair.
    fn fail(&self, msg: String, stderr: String) -> Error {
        Error::Command {
            ah: self.ah_label.clone(),
            msg,
            stderr,
        }
    }
}

/// A command that exited 0: where its policy is (inside `work`, removed on drop) and the
/// tail of its stderr.
struct Ran {
    /// Kept alive until the policy is read.
    _work: WorkDir,
    policy: PathBuf,
    stderr: String,
}

/// The protocol's steps 0-3 and 5 (module docs): the recorded files laid out in a fresh
/// work directory, the training file written there by `write` at `names.0`, the template
/// filled (`{policy}` is `names.1`), the command run; `None` when the run was cancelled.
fn run_program(
    p: &CommandParams,
    ctx: &CommandContext<'_>,
    (train_name, policy_name): (&str, &str),
    write: &dyn Fn(&Path) -> Result<()>,
) -> Result<Option<Ran>> {
    let fail = |msg: String, stderr: String| ctx.fail(msg, stderr);
    check(p).map_err(|e| fail(e.to_string(), String::new()))?;
    if let Some(script) = &p.script {
        let rel = deps::rel_path(script).unwrap_or_default();
        if !ctx
            .deps
            .iter()
            .any(|(d, _)| deps::rel_path(d).is_ok_and(|d| d == rel))
        {
            return Err(fail(
                format!(
                    "the script `{script}` is not among the task's recorded files; the \
                     planner must ingest it (see `dependency_files`)"
                ),
                String::new(),
            ));
        }
    }

    let work = WorkDir::fresh(&ctx.workdir)?;
    deps::materialise(work.path(), &ctx.deps).map_err(|m| fail(m, String::new()))?;
    let train_path = work.path().join(train_name);
    let policy_path = work.path().join(policy_name);
    let stderr_path = work.path().join(STDERR_FILE);
    write(&train_path)?;
    let cmdline = template::expand(p, &train_path, &policy_path, &ctx.python, ctx.seed)
        .map_err(|e| fail(Error::from(e).to_string(), String::new()))?;

    let ended = process::run(
        &process::REGISTRY,
        &cmdline,
        work.path(),
        (&work.path().join(STDOUT_FILE), &stderr_path),
        &thread_env(p.threads),
        Duration::from_secs_f64(p.timeout),
        ctx.cancelled,
    )
    .map_err(|e| {
        fail(
            format!("could not start `sh -c {cmdline}`: {e}"),
            String::new(),
        )
    })?;
    let stderr = process::tail(&stderr_path, STDERR_TAIL);
    match ended {
        process::Ended::Cancelled => Ok(None),
        process::Ended::TimedOut => Err(fail(
            format!(
                "`{cmdline}` was still running after {} s (`timeout`); its process \
                 group was killed",
                p.timeout
            ),
            stderr,
        )),
        process::Ended::Exited(status) if !status.success() => {
            let status = match status.code() {
                Some(c) => format!("exit status {c}"),
                None => "a signal".to_string(),
            };
            Err(fail(format!("`{cmdline}` ended with {status}"), stderr))
        }
        process::Ended::Exited(_) => Ok(Some(Ran {
            _work: work,
            policy: policy_path,
            stderr,
        })),
    }
}

/// The variables that tell the common numeric libraries how many threads to use.
fn thread_env(threads: usize) -> Vec<(&'static str, String)> {
    ["OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"]
        .into_iter()
        .map(|v| (v, threads.to_string()))
        .collect()
}

/// The task's work directory, created empty and removed on drop, however the task ends.
struct WorkDir(PathBuf);

impl WorkDir {
    fn fresh(dir: &Path) -> Result<WorkDir> {
        let io = |source| Error::Io {
            path: dir.to_path_buf(),
            source,
        };
        let abs = std::path::absolute(dir).map_err(io)?;
        match std::fs::remove_dir_all(&abs) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(io(e)),
        }
        std::fs::create_dir_all(&abs).map_err(io)?;
        Ok(WorkDir(abs))
    }

    fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for WorkDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

#[cfg(test)]
mod tests;
