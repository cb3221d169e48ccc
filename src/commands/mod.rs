//! One file per subcommand; [`main`] dispatches and maps failures to exit codes.

mod combine;
mod dag;
mod env;
mod executor;
mod export;
mod gc;
mod plan;
mod report;
mod results_dir;
mod run;
mod show;
mod slices;
mod status;
mod verify;
mod worker;

use std::io::{IsTerminal, Write};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};

use clap::Parser;
use flow_engine::spec::SpecError;

use crate::cli::{Cli, Command};
use crate::exit_code;

/// A failure the user can act on (exit 2), or anything else (exit 1).
pub enum Failure {
    /// Bad input: a message already naming file, line and field.
    BadInput(String),
    /// Something went wrong while running.
    Other(anyhow::Error),
}

impl From<anyhow::Error> for Failure {
    fn from(e: anyhow::Error) -> Self {
        Failure::Other(e)
    }
}

impl From<SpecError> for Failure {
    fn from(e: SpecError) -> Self {
        Failure::BadInput(render_spec_error(&e))
    }
}

/// `error: file:line:col: field: message` (the line scripts and tests grep for), then
/// miette's graphical snippet of the file with a label at the span. Colour only when
/// stderr is a terminal and `NO_COLOR` is unset, so logs and pipes get plain text.
pub fn render_spec_error(e: &SpecError) -> String {
    use std::io::IsTerminal;
    let head = format!("error: {e}");
    // No snippet for an unread file, or for a line too long to show (`[[[[...`).
    let line_len = e
        .source_text
        .lines()
        .nth(e.line.saturating_sub(1))
        .map_or(0, str::len);
    if e.line == 0 || line_len > 300 || e.source_text.trim().is_empty() {
        return head;
    }
    let colour = std::io::stderr().is_terminal()
        && std::env::var_os("NO_COLOR").is_none_or(|v| v.is_empty());
    let theme = if colour {
        miette::GraphicalTheme::unicode()
    } else {
        miette::GraphicalTheme::unicode_nocolor()
    };
    let handler = miette::GraphicalReportHandler::new_themed(theme)
        .with_links(false)
        .with_wrap_lines(false)
        .with_context_lines(1);
    let mut report = String::new();
    if handler.render_report(&mut report, e).is_err() {
        return head;
    }
    // miette's own header repeats the message as `  × ...`; `head` replaces it.
    let snippet: Vec<&str> = report
        .lines()
        .skip(e.to_string().lines().count())
        .skip_while(|l| l.trim().is_empty())
        .collect();
    format!("{head}\n{}", snippet.join("\n").trim_end())
}

/// Set once a write to stdout failed; later output is dropped.
static STDOUT_CLOSED: AtomicBool = AtomicBool::new(false);
/// Set when that failure was more than a closed pipe (a full disk): the exit code says so.
static STDOUT_FAILED: AtomicBool = AtomicBool::new(false);

/// The one path every command writes stdout through. A reader that stops early
/// (`flow plan | head -1`) closes the pipe: that is not an error, so the rest of the output is
/// dropped quietly and the command still finishes its work (`flow verify` keeps forgetting
/// corrupt entries) and returns its own exit code, instead of panicking with exit 101 as
/// `println!` does.
pub fn emit(text: &str) {
    if STDOUT_CLOSED.load(Ordering::Relaxed) {
        return;
    }
    let mut out = std::io::stdout().lock();
    if let Err(e) = out.write_all(text.as_bytes()).and_then(|_| out.flush()) {
        STDOUT_CLOSED.store(true, Ordering::Relaxed);
        if e.kind() != std::io::ErrorKind::BrokenPipe {
            STDOUT_FAILED.store(true, Ordering::Relaxed);
            emit_err(&format!("error: writing to stdout: {e}\n"));
        }
    }
}

pub use crate::term::emit_err;

/// `println!` through [`emit`].
macro_rules! outln {
    ($($arg:tt)*) => {
        $crate::commands::emit(&format!("{}\n", format_args!($($arg)*)))
    };
}
pub(crate) use outln;

/// `eprintln!` through [`emit_err`].
macro_rules! errln {
    ($($arg:tt)*) => {
        $crate::commands::emit_err(&format!("{}\n", format_args!($($arg)*)))
    };
}
pub(crate) use errln;

/// Outcome of a command: the exit code.
pub type Outcome = Result<i32, Failure>;

/// Parses flags, runs the command, returns the exit code.
pub fn main() -> i32 {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            // Returns an error on a closed pipe rather than panicking.
            let _ = e.print();
            return if e.use_stderr() {
                exit_code::BAD_INPUT
            } else {
                exit_code::OK
            };
        }
    };
    let color = crate::logging::use_color(
        cli.color,
        std::io::stderr().is_terminal(),
        std::env::var_os("NO_COLOR").as_deref(),
    );
    crate::logging::init_tracing(cli.verbose, cli.quiet, color);
    let result = match cli.command {
        Command::Run(a) => run::run(a, cli.quiet, color),
        Command::Report(a) => report::report(a),
        Command::Plan(a) => plan::plan(a),
        Command::Combine(a) => combine::combine(a),
        Command::Dag(a) => dag::dag(a),
        Command::Show(a) => show::show(a),
        Command::Export(a) => export::export(a),
        Command::Status(a) => status::status(a),
        Command::Verify(a) => verify::verify(a),
        Command::Gc(a) => gc::gc(a),
        Command::Worker(a) => worker::worker(a),
        Command::Env(a) => env::env(a),
    };
    match result {
        Ok(exit_code::OK) if STDOUT_FAILED.load(Ordering::Relaxed) => exit_code::TASKS_FAILED,
        Ok(code) => code,
        Err(Failure::BadInput(msg)) => {
            errln!("{msg}");
            exit_code::BAD_INPUT
        }
        Err(Failure::Other(e)) => {
            errln!("error: {e:#}");
            exit_code::TASKS_FAILED
        }
    }
}

/// Ends the life of a plan without freeing it node by node. Only at the end of a
/// command, right before the process exits and the OS takes the memory back at once:
/// dropping the 54,612 tasks of the paper's grid took a tenth of a second.
pub fn leak_at_exit<T>(plan: T) {
    std::mem::forget(plan);
}

/// Loads and checks a pipeline (its data file included), so bad input is reported before
/// anything touches the cache.
pub fn load_pipeline(path: &Path) -> Result<flow_stages::pipeline::Pipeline, Failure> {
    Ok(flow_stages::pipeline::load(path)?)
}

/// [`load_pipeline`], cut to the replicates of `--replicates` when given.
pub fn load_slice(
    path: &Path,
    slice: Option<flow_stages::pipeline::Slice>,
) -> Result<flow_stages::pipeline::Pipeline, Failure> {
    let p = load_pipeline(path)?;
    match slice {
        Some(s) => p
            .only(s)
            .map_err(|e| Failure::BadInput(format!("error: {e}"))),
        None => Ok(p),
    }
}

/// How every command counts the cache, in the same words: a *result* is a finished task's
/// row in the index; an *artifact* is a stored object, and tasks whose outputs are
/// byte-identical share one. So there are at most as many artifacts as results.
pub fn results_in_artifacts(results: &[flow_cache::ResultRow]) -> String {
    let distinct: std::collections::HashSet<_> = results.iter().map(|r| r.artifact).collect();
    format!(
        "{} results in {} distinct artifacts",
        results.len(),
        distinct.len()
    )
}

/// Opens the cache for commands that only read: `None` when it does not exist yet, so
/// that reading never creates it; read-only when it cannot be written.
pub fn open_existing_cache(dir: &Path) -> Result<Option<flow_engine::Cache>, Failure> {
    flow_engine::Cache::open_existing(dir).map_err(|e| run::cache_failure(dir, e))
}
