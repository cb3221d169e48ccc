//! Command-line definition. Validated into plain values before any engine code runs.

use std::path::PathBuf;

use flow_stages::data::DomainKind;
use flow_stages::pipeline::Slice;
use flow_stages::sim::NamedPolicy;

use clap::{Args, Parser, Subcommand, ValueEnum};

/// Declarative, content-hashed, caching workflows for offline-RL model selection.
#[derive(Debug, Parser)]
#[command(name = "flow", version, about, propagate_version = true)]
pub struct Cli {
    /// More log output (repeat for more).
    #[arg(short, long, global = true, action = clap::ArgAction::Count)]
    pub verbose: u8,
    /// Only errors.
    #[arg(short, long, global = true)]
    pub quiet: bool,
    /// Colour: `auto` colours a terminal unless NO_COLOR is set. Without colour, progress
    /// on a terminal is one line redrawn in place, with no escape codes.
    #[arg(
        long,
        global = true,
        value_enum,
        default_value = "auto",
        value_name = "WHEN"
    )]
    pub color: ColorChoice,
    #[command(subcommand)]
    pub command: Command,
}

/// When to colour output.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ColorChoice {
    /// On a terminal, unless NO_COLOR is set.
    Auto,
    /// Always, even into a pipe.
    Always,
    /// Never.
    Never,
}

/// Where the cache lives.
#[derive(Debug, Clone, Args)]
pub struct CacheArgs {
    /// Cache directory.
    #[arg(long, env = "FLOW_CACHE", default_value = ".flow")]
    pub cache: PathBuf,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run a pipeline: plan its tasks, compute what is not cached, write results/<name>/.
    Run(RunArgs),
    /// Draw the paper's figures and tables of pipelines already run: results/<name>/report/
    /// (PNG, SVG, CSV, Markdown, LaTeX, index.html), and results/combined/ for several.
    Report(ReportArgs),
    /// Show every task of a pipeline and whether it is cached, without running anything.
    Plan(PlanArgs),
    /// Join the results of a pipeline's replicates run in separate sittings
    /// (`flow run --replicates A-B`, in DIR/<name>.replicates-A-B/) into DIR/<name>/: the
    /// files one run of those replicates writes, and their report.
    Combine(CombineArgs),
    /// Print a pipeline's task graph.
    Dag(DagArgs),
    /// Show a task's provenance: parameters, inputs, artifact, timings.
    Show(ShowArgs),
    /// Write a task's artifact (a trained policy, a dataset, a score table) to a file.
    Export(ExportArgs),
    /// Cache size and entries per stage.
    Status(CacheOnly),
    /// Rehash every artifact; corrupt ones are forgotten so the next run recomputes them.
    Verify(CacheOnly),
    /// Drop cached results and artifacts that none of the given pipelines reach.
    Gc(GcArgs),
    /// Run one task from the description the Slurm coordinator wrote beside the cache's
    /// objects (what a cluster job runs; it never opens the index).
    Worker(WorkerArgs),
    /// Simulators: exact values, samples, dataset statistics.
    #[command(subcommand)]
    Env(EnvCommand),
}

/// `flow run`.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// The pipeline file.
    pub pipeline: PathBuf,
    /// Worker threads, 1 to 256 (default: all cores).
    #[arg(short, long, env = "FLOW_JOBS", value_parser = jobs)]
    pub jobs: Option<usize>,
    #[command(flatten)]
    pub cache: CacheArgs,
    /// Results go to DIR/<name>/.
    #[arg(long, default_value = "results")]
    pub out: PathBuf,
    /// Keep running independent tasks after a failure.
    #[arg(long)]
    pub keep_going: bool,
    /// Run only these replicates of the pipeline's `replicates` (from 1: `4-6`, or `4`),
    /// in a sitting of their own; results go to DIR/<name>.replicates-4-6/, and
    /// `flow combine` joins consecutive slices into DIR/<name>/.
    #[arg(long, value_name = "A-B", value_parser = slice)]
    pub replicates: Option<Slice>,
    // Where the tasks are computed: each flag overrides the pipeline's `executor:` field of
    // the same name (one definition for both, in the engine).
    #[command(flatten)]
    pub executor: flow_engine::slurm::ExecutorSettings,
}

/// `flow report`.
#[derive(Debug, Args)]
pub struct ReportArgs {
    /// The pipeline files (each must have been run on this cache).
    #[arg(required = true)]
    pub pipelines: Vec<PathBuf>,
    #[command(flatten)]
    pub cache: CacheArgs,
    /// Reports go to DIR/<name>/report/ (and DIR/combined/ for several pipelines).
    #[arg(long, default_value = "results")]
    pub out: PathBuf,
}

/// `flow plan`.
#[derive(Debug, Args)]
pub struct PlanArgs {
    /// The pipeline file.
    pub pipeline: PathBuf,
    #[command(flatten)]
    pub cache: CacheArgs,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// For each pending task, say what changed since a comparable task was computed:
    /// its version, a parameter (old -> new) or an input, down to the first cause.
    #[arg(long)]
    pub why: bool,
    /// Plan only these replicates (from 1: `4-6`), as `flow run --replicates` runs them.
    #[arg(long, value_name = "A-B", value_parser = slice)]
    pub replicates: Option<Slice>,
}

/// `flow combine`.
#[derive(Debug, Args)]
pub struct CombineArgs {
    /// The pipeline file whose slices were run (`flow run --replicates A-B`).
    pub pipeline: PathBuf,
    /// Where the slices' folders are (DIR/<name>.replicates-A-B/); the combined results
    /// go to DIR/<name>/.
    #[arg(long, default_value = "results")]
    pub out: PathBuf,
}

/// A replicate or a range of them, from 1.
fn slice(s: &str) -> Result<Slice, String> {
    s.parse()
}

/// Graph output formats.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum DagFormat {
    /// Graphviz.
    Dot,
    /// Mermaid flowchart.
    Mermaid,
}

/// `flow dag`.
#[derive(Debug, Args)]
pub struct DagArgs {
    /// The pipeline file.
    pub pipeline: PathBuf,
    /// Output format.
    #[arg(long, value_enum, default_value = "dot")]
    pub format: DagFormat,
    /// One node per task kind (with its number of tasks) instead of one per task, and an
    /// edge wherever a kind reads another: the stage-level view.
    #[arg(long)]
    pub stages: bool,
}

/// `flow show`.
#[derive(Debug, Args)]
pub struct ShowArgs {
    /// A task key or a unique prefix of at least 6 hex digits; with a second key, the
    /// differences between the two tasks' fingerprints.
    #[arg(num_args = 1..=2, required = true)]
    pub keys: Vec<String>,
    #[command(flatten)]
    pub cache: CacheArgs,
}

/// `flow export`.
#[derive(Debug, Args)]
pub struct ExportArgs {
    /// A task key or a unique prefix of at least 6 hex digits.
    pub key: String,
    /// The file to write (replaced whole: written to a temporary name, synced, renamed).
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub cache: CacheArgs,
}

/// Commands that need only the cache.
#[derive(Debug, Args)]
pub struct CacheOnly {
    #[command(flatten)]
    pub cache: CacheArgs,
}

/// `flow gc`.
#[derive(Debug, Args)]
pub struct GcArgs {
    /// Pipelines whose tasks to keep.
    #[arg(required = true)]
    pub pipelines: Vec<PathBuf>,
    /// Print what would be dropped, and change nothing.
    #[arg(long)]
    pub dry_run: bool,
    /// The results folder `flow run --out` wrote to: gc names (and never deletes) the
    /// folders in it whose plan it drops.
    #[arg(long, default_value = "results")]
    pub out: PathBuf,
    #[command(flatten)]
    pub cache: CacheArgs,
}

/// `flow worker`.
#[derive(Debug, Args)]
pub struct WorkerArgs {
    /// The task key: its description is `<cache>/slurm/tasks/<key>.json`.
    pub key: String,
    #[command(flatten)]
    pub cache: CacheArgs,
}

/// An environment and one of its named policies.
#[derive(Debug, Args)]
pub struct EnvPolicy {
    /// Environment.
    #[arg(value_parser = NamedParser::<DomainKind>::new())]
    pub env: DomainKind,
    /// Policy (`optimal`: the optimal policy; `behavior`: the one that logged the paper's
    /// data, as in a pipeline's `behavior: {policy: behavior}`).
    #[arg(long, value_parser = NamedParser::<NamedPolicy>::new(), default_value = "behavior")]
    pub policy: NamedPolicy,
    /// Noise of the behaviour policy.
    #[arg(long, default_value_t = 0.05)]
    pub epsilon: f64,
}

/// `flow env ...`.
#[derive(Debug, Subcommand)]
pub enum EnvCommand {
    /// Print a policy's true value (exact, or by rollouts for TutorBot).
    Value {
        #[command(flatten)]
        what: EnvPolicy,
        /// Rollouts (TutorBot).
        #[arg(long)]
        rollouts: Option<usize>,
        /// Seed of the rollouts.
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
    /// Simulate trajectories and write them in the matching SSR CSV format.
    Sample {
        #[command(flatten)]
        what: EnvPolicy,
        /// Number of trajectories (at most 200000).
        #[arg(long, value_parser = trajectories)]
        trajectories: usize,
        /// Seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Output CSV.
        #[arg(long)]
        out: PathBuf,
    },
    /// Statistics of a dataset file.
    Stats {
        /// The CSV file.
        file: PathBuf,
        /// Its format (default: guessed from the header).
        #[arg(long, value_parser = NamedParser::<flow_stages::data::csv::Format>::new())]
        format: Option<flow_stages::data::csv::Format>,
    },
}

/// Most worker threads `--jobs` accepts.
pub const MAX_JOBS: usize = 256;

fn bounded(s: &str, min: usize, max: usize) -> Result<usize, String> {
    let n: usize = s
        .parse()
        .map_err(|_| format!("`{s}` is not a whole number"))?;
    if n < min || n > max {
        return Err(format!("{n} is outside {min}..={max}"));
    }
    Ok(n)
}

fn jobs(s: &str) -> Result<usize, String> {
    bounded(s, 1, MAX_JOBS)
}

fn trajectories(s: &str) -> Result<usize, String> {
    bounded(s, 1, flow_stages::pipeline::limits::MAX_TRAJECTORIES)
}

/// A clap parser for a [`flow_stages::Named`] enum: the names, their help listing and the
/// error all come from the enum's one definition.
#[derive(Clone)]
pub struct NamedParser<T>(std::marker::PhantomData<T>);

impl<T> NamedParser<T> {
    /// The parser.
    pub fn new() -> Self {
        NamedParser(std::marker::PhantomData)
    }
}

impl<T: flow_stages::Named + Clone + Send + Sync + 'static> clap::builder::TypedValueParser
    for NamedParser<T>
{
    type Value = T;

    fn parse_ref(
        &self,
        cmd: &clap::Command,
        _arg: Option<&clap::Arg>,
        value: &std::ffi::OsStr,
    ) -> Result<T, clap::Error> {
        let s = value.to_string_lossy();
        T::from_name(&s).ok_or_else(|| {
            clap::Error::raw(
                clap::error::ErrorKind::InvalidValue,
                format!(
                    "`{s}` is not a valid value, expected one of {}\n",
                    T::NAMES.join(", ")
                ),
            )
            .with_cmd(cmd)
        })
    }

    fn possible_values(
        &self,
    ) -> Option<Box<dyn Iterator<Item = clap::builder::PossibleValue> + '_>> {
        Some(Box::new(
            T::NAMES
                .iter()
                .map(|n| clap::builder::PossibleValue::new(*n)),
        ))
    }
}
