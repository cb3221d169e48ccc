//! One file per subcommand; [`main`] dispatches and maps failures to exit codes.

mod dag;
mod env;
mod gc;
mod plan;
mod run;
mod show;
mod status;
mod verify;
mod worker;

use std::path::Path;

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

/// Prints to stdout; a closed pipe (`flow plan | head`) ends the process quietly instead
/// of panicking.
pub fn emit(text: &str) {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    if let Err(e) = out.write_all(text.as_bytes()).and_then(|_| out.flush()) {
        if e.kind() == std::io::ErrorKind::BrokenPipe {
            std::process::exit(crate::exit_code::OK);
        }
        eprintln!("error: writing to stdout: {e}");
    }
}

/// Outcome of a command: the exit code.
pub type Outcome = Result<i32, Failure>;

/// Parses flags, runs the command, returns the exit code.
pub fn main() -> i32 {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() {
                exit_code::BAD_INPUT
            } else {
                exit_code::OK
            };
        }
    };
    crate::reporter::init_tracing(cli.verbose, cli.quiet);
    let result = match cli.command {
        Command::Run(a) => run::run(a, cli.quiet),
        Command::Plan(a) => plan::plan(a),
        Command::Dag(a) => dag::dag(a),
        Command::Show(a) => show::show(a),
        Command::Status(a) => status::status(a),
        Command::Verify(a) => verify::verify(a),
        Command::Gc(a) => gc::gc(a),
        Command::Worker(a) => worker::worker(a),
        Command::Env(a) => env::env(a),
    };
    match result {
        Ok(code) => code,
        Err(Failure::BadInput(msg)) => {
            eprintln!("{msg}");
            exit_code::BAD_INPUT
        }
        Err(Failure::Other(e)) => {
            eprintln!("error: {e:#}");
            exit_code::TASKS_FAILED
        }
    }
}

/// Loads and checks a pipeline, and parses its data file if it has one, so bad input is
/// reported before anything touches the cache.
pub fn load_pipeline(path: &Path) -> Result<flow_stages::pipeline::Pipeline, Failure> {
    let p = flow_stages::pipeline::load(path)?;
    if let flow_stages::pipeline::Source::Csv {
        path,
        format,
        bytes,
    } = &p.source
    {
        flow_stages::stage::read_csv_bytes(bytes, format, &path.display().to_string())
            .map_err(|e| Failure::BadInput(format!("error: {e}")))?;
    }
    Ok(p)
}

/// Opens the cache for commands that only read: `None` when it does not exist yet, so
/// that reading never creates it.
pub fn open_existing_cache(dir: &Path) -> anyhow::Result<Option<flow_engine::Cache>> {
    if !dir.join("index.sqlite").is_file() {
        return Ok(None);
    }
    Ok(Some(flow_engine::Cache::open(dir)?))
}
