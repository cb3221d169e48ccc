use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use flow_engine::spec::{SourceMap, SpecError, load_yaml};

use super::gym::{GYM_ROLLOUTS, GymSource, check_gym_truth};
use super::limits;
use super::spec::{DataFormat, EnvName, PipelineFile};
use crate::algo::{ALGORITHMS, AlgoConfig};
use crate::data::DomainKind;
use crate::data::csv::Format;
use crate::ope::Estimator;
use crate::select::Selector;
use crate::sim::Truth;
use crate::stage::{BcaParams, BehaviorPolicy, FileParams, FileRef, TrainParams};

/// Where a checked pipeline's data come from.
#[derive(Debug, Clone, PartialEq)]
pub enum Source {
    /// Simulated by `flow` itself.
    Simulated {
        /// Domain.
        domain: DomainKind,
        /// Number of trajectories.
        trajectories: usize,
        /// Behaviour policy.
        policy: BehaviorPolicy,
        /// Noise of the optimal behaviour policy.
        epsilon: f64,
        /// Chain only: exactly this many optimal episodes.
        optimal_episodes: Option<usize>,
    },
    /// Continuous-control episodes of a gymnasium environment, made or converted by the
    /// Python worker.
    Gym(GymSource),
    /// A logged-data file.
    Csv {
        /// Resolved path (relative paths are relative to the pipeline file).
        path: PathBuf,
        /// The file's layout.
        format: Format,
        /// Its bytes, read at planning time: the file's content is part of every key.
        bytes: Vec<u8>,
    },
}

/// One AH pair.
#[derive(Debug, Clone, PartialEq)]
pub struct Ah {
    /// Readable id, unique in the pipeline: `algo{param=value,...}` over non-default params.
    /// It identifies the pair in the score table (and so in keys); it is not what is shown.
    pub id: String,
    /// What results, reports and task labels show: `algo{param=value,...}` over the
    /// parameters the file writes for the pair, defaults included (`bcq{epochs=15,
    /// threshold=0.3}`), unique in the pipeline. Never part of a key.
    pub label: String,
    /// Complete configuration.
    pub config: AlgoConfig,
    /// User files its training reads (a `command` pair's `script` and `deps`), by content.
    pub files: Vec<FileRef>,
}

impl Ah {
    /// The parameters of its train tasks.
    pub fn train_params(&self) -> TrainParams {
        TrainParams {
            algo: self.config.clone(),
            files: self.files.clone(),
            seed: 0,
        }
    }
}

/// A checked pipeline: every name resolved, every default filled.
#[derive(Debug, Clone)]
pub struct Pipeline {
    /// Results directory name.
    pub name: String,
    /// The file it came from.
    pub file: PathBuf,
    /// Root seed.
    pub seed: u64,
    /// Data source.
    pub source: Source,
    /// RRS repeats and validation fraction.
    pub rrs: Option<(usize, f64)>,
    /// M-fold partitions (never 2: `cv-2` uses the first RRS split and its swap).
    pub cv: Vec<usize>,
    /// AH pairs sorted by id, without duplicates.
    pub ahs: Vec<Ah>,
    /// OPE estimator.
    pub ope: Estimator,
    /// Selectors in file order.
    pub selectors: Vec<Selector>,
    /// True-value computation.
    pub truth: Truth,
    /// BCa settings.
    pub bca: BcaParams,
    /// All-data retrainings per AH pair.
    pub retrain_seeds: u32,
    /// Dataset replicates.
    pub replicates: u32,
    /// The replicates a sitting runs (`flow run --replicates`), when not all of them.
    pub slice: Option<super::Slice>,
    /// What the figure procedure draws from.
    pub pool: crate::select::SplitPool,
    /// Draws per method and replicate in the figure procedure.
    pub draws: usize,
    /// The bytes of every user file an AH pair reads, read at load time; `flow run`
    /// records them in the cache before anything runs.
    pub user_files: Vec<(FileRef, Vec<u8>)>,
    /// Where `flow run` computes the tasks.
    pub executor: super::executor::ExecutorSpec,
}

impl Pipeline {
    /// The simulator or CSV domain of the data (`None` for a gymnasium dataset).
    pub fn domain(&self) -> Option<DomainKind> {
        match &self.source {
            Source::Simulated { domain, .. } => Some(*domain),
            Source::Csv { format, .. } => Some(format.domain()),
            Source::Gym(_) => None,
        }
    }

    /// Whether swaps are built: for the figure pool of halves, whatever the selectors, or
    /// for a selector that reads them.
    pub fn needs_swaps(&self) -> bool {
        (self.rrs.is_some() && self.pool == crate::select::SplitPool::Halves)
            || self.selectors.iter().any(|s| s.needs_swaps())
    }
}

/// Reads and checks a pipeline file. Every error names the file, line, column and field.
pub fn load(path: &Path) -> Result<Pipeline, SpecError> {
    let (file, map): (PipelineFile, SourceMap) = load_yaml(path)?;
    check(path, file, &map)
}

fn check(path: &Path, f: PipelineFile, map: &SourceMap) -> Result<Pipeline, SpecError> {
    let err = |field: &str, msg: String| map.error(field, msg);
    check_name(&f.name).map_err(|m| err("name", m))?;

    let (domain, source, n_trajectories) = check_dataset(path, &f, map)?;
    let (rrs, cv) = check_splits(&f, map, n_trajectories)?;
    let (ahs, user_files) = check_algorithms(path, &f, map, domain)?;
    let truth = match f.truth {
        Some(t) => t,
        None => match source {
            Source::Csv { .. } => Truth::None,
            Source::Simulated { .. } => Truth::Exact,
            Source::Gym(_) => Truth::Rollouts(GYM_ROLLOUTS),
        },
    };
    if let Source::Gym(_) = &source {
        check_gym_truth(map, truth)?;
    } else if f.fqe.is_some() {
        return Err(err(
            "fqe",
            "`fqe` sets FQE on a gymnasium dataset; a tabular pipeline's FQE has no settings"
                .into(),
        ));
    } else if f.threads.is_some() {
        return Err(err(
            "threads",
            "`threads` sets torch's threads on a gymnasium dataset; flow's own algorithms \
             use one thread each (a `command` pair has its own `threads` parameter)"
                .into(),
        ));
    }
    // A CSV left without `truth` has none: its file comes with no simulator.
    let csv_default = match source {
        Source::Csv { format, .. } if f.truth.is_none() => Some(format.domain()),
        _ => None,
    };
    let selectors = check_selectors(&f, map, rrs, &cv, truth, csv_default)?;
    if let Source::Gym(_) = &source
        && let Some(i) = f.selectors.iter().position(|s| s.needs().bvft.is_some())
    {
        return Err(err(
            &format!("selectors[{i}]"),
            format!(
                "`{}` runs on tabular and TutorBot pipelines only (its FQE is flow's own)",
                f.selectors[i]
            ),
        ));
    }

    if f.bca.resamples < 2 {
        return Err(err("bca.resamples", "needs at least 2 resamples".into()));
    }
    limits::at_most("resamples", f.bca.resamples, limits::MAX_RESAMPLES)
        .map_err(|m| err("bca.resamples", m))?;
    if let Truth::Rollouts(r) = truth {
        limits::at_most("rollouts", r, limits::MAX_ROLLOUTS).map_err(|m| err("truth", m))?;
    }
    if !(f.bca.alpha > 0.0 && f.bca.alpha < 0.5) {
        return Err(err("bca.alpha", "must be in (0, 0.5)".into()));
    }
    super::executor::check(&f.executor, map)?;

    let count = |field: &str, n: usize, max: usize, what: &str| -> Result<u32, SpecError> {
        if n == 0 {
            return Err(err(field, "must be at least 1".into()));
        }
        limits::at_most(what, n, max).map_err(|m| err(field, m))?;
        Ok(n as u32)
    };
    let retrain_seeds = count(
        "retrain.seeds",
        f.retrain.seeds,
        limits::MAX_RETRAIN_SEEDS,
        "retrain seeds",
    )?;
    let replicates = count(
        "replicates",
        f.replicates,
        limits::MAX_REPLICATES,
        "replicates",
    )?;
    count("figure.draws", f.figure.draws, limits::MAX_DRAWS, "draws")?;
    let pool = f.splits.rrs.as_ref().map(|r| r.pool).unwrap_or_default();

    Ok(Pipeline {
        name: f.name,
        file: path.to_path_buf(),
        seed: f.seed,
        source,
        rrs,
        cv,
        ahs,
        ope: f.ope,
        selectors,
        truth,
        bca: f.bca,
        retrain_seeds,
        replicates,
        slice: None,
        pool,
        draws: f.figure.draws,
        user_files,
        executor: f.executor,
    })
}

/// The `dataset:` section: its domain, where its data come from, and how many
/// trajectories it holds (a CSV is read and parsed here, before the cache is opened).
fn check_dataset(
    path: &Path,
    f: &PipelineFile,
    map: &SourceMap,
) -> Result<(Option<DomainKind>, Source, usize), SpecError> {
    let err = |field: &str, msg: String| map.error(field, msg);
    let d = &f.dataset;
    if let Some(EnvName::Gym(env)) = &d.env {
        let (source, n) = super::gym::gym_source(path, f, map, env)?;
        return Ok((None, Source::Gym(source), n));
    }
    for (field, set) in [
        ("episodes", d.episodes.is_some()),
        ("max_steps", d.max_steps.is_some()),
        ("file", d.file.is_some()),
        ("mixture", d.mixture.is_some()),
    ] {
        if set {
            return Err(err(
                &format!("dataset.{field}"),
                format!("`{field}` goes with a gymnasium `env` (such as Hopper-v5)"),
            ));
        }
    }
    let mut n_trajectories = d.trajectories.unwrap_or(0);
    let (domain, source) = match (&d.env, &d.csv) {
        (Some(_), Some(_)) => {
            return Err(err(
                "dataset.csv",
                "give either `env` or `csv`, not both".into(),
            ));
        }
        (None, None) => {
            return Err(err(
                "dataset",
                "needs `env` (a simulator) or `csv` (a data file)".into(),
            ));
        }
        (Some(env), None) => {
            let domain = match env {
                EnvName::Domain(d) => *d,
                EnvName::Gym(_) => unreachable!("a gymnasium env returned above"),
            };
            if d.format.is_some() {
                return Err(err(
                    "dataset.format",
                    "`format` goes with `csv`, not `env`".into(),
                ));
            }
            let n = d
                .trajectories
                .ok_or_else(|| err("dataset", "a simulated dataset needs `trajectories`".into()))?;
            if n < 2 {
                return Err(err(
                    "dataset.trajectories",
                    "needs at least 2 trajectories".into(),
                ));
            }
            limits::at_most("trajectories", n, limits::MAX_TRAJECTORIES)
                .map_err(|m| err("dataset.trajectories", m))?;
            let b = d.behavior.clone().unwrap_or_default();
            let policy = match b.policy.as_str() {
                "optimal" => {
                    let at = map.error("dataset.behavior.policy", "");
                    tracing::warn!(
                        "{}:{}: `policy: optimal` is deprecated; write `policy: behavior` (the paper's behaviour policy, the same name as in `flow env value --policy`)",
                        at.file.display(),
                        at.line
                    );
                    BehaviorPolicy::Behavior
                }
                other => other
                    .parse::<BehaviorPolicy>()
                    .map_err(|e| err("dataset.behavior.policy", e.to_string()))?,
            };
            if policy == BehaviorPolicy::Uniform && b.epsilon.is_some() {
                return Err(err(
                    "dataset.behavior.epsilon",
                    "the uniform policy has no noise to set: remove `epsilon` (it goes with `policy: behavior`)".into(),
                ));
            }
            let epsilon = b.epsilon.unwrap_or(super::spec::DEFAULT_EPSILON);
            if !(0.0..=1.0).contains(&epsilon) {
                return Err(err("dataset.behavior.epsilon", "must be in [0, 1]".into()));
            }
            if let Some(k) = d.optimal_episodes {
                if domain != DomainKind::Chain {
                    return Err(err(
                        "dataset.optimal_episodes",
                        format!("only the chain has optimal episodes to count, not {domain}"),
                    ));
                }
                if policy != BehaviorPolicy::Uniform {
                    return Err(err(
                        "dataset.optimal_episodes",
                        "Theorem 1's dataset is logged by the uniform policy: set `behavior: {policy: uniform}`".into(),
                    ));
                }
                if k > n {
                    return Err(err(
                        "dataset.optimal_episodes",
                        format!("{k} optimal episodes do not fit in {n} trajectories"),
                    ));
                }
            }
            (
                domain,
                Source::Simulated {
                    domain,
                    trajectories: n,
                    policy,
                    epsilon,
                    optimal_episodes: d.optimal_episodes,
                },
            )
        }
        (None, Some(csv)) => csv_source(path, d, map, csv, &mut n_trajectories)?,
    };

    Ok((Some(domain), source, n_trajectories))
}

/// A `dataset: {csv, format}` source: the file read, parsed (so a malformed row stops the
/// run before the cache is touched) and counted.
fn csv_source(
    path: &Path,
    d: &super::spec::DatasetSpec,
    map: &SourceMap,
    csv: &Path,
    n_trajectories: &mut usize,
) -> Result<(DomainKind, Source), SpecError> {
    let err = |field: &str, msg: String| map.error(field, msg);
    for (field, set) in [
        ("trajectories", d.trajectories.is_some()),
        ("behavior", d.behavior.is_some()),
        ("optimal_episodes", d.optimal_episodes.is_some()),
    ] {
        if set {
            return Err(err(
                &format!("dataset.{field}"),
                format!("`{field}` goes with `env`, not `csv`"),
            ));
        }
    }
    let format = match d.format {
        Some(DataFormat::Csv(f)) => f,
        Some(DataFormat::Gym(g)) => {
            return Err(err(
                "dataset.format",
                format!("`{g}` is the format of a gymnasium `file`, not of a `csv`"),
            ));
        }
        None => return Err(err("dataset", "a csv dataset needs `format`".into())),
    };
    let domain = format.domain();
    let resolved = if csv.is_absolute() {
        csv.to_path_buf()
    } else {
        path.parent().unwrap_or(Path::new(".")).join(csv)
    };
    // Parsed now, as it is read, so a malformed row or too few trajectories stop
    // the run before the cache is touched, and a bad file is read no further than
    // its first bad line.
    let (data, bytes) =
        crate::data::csv::read_keeping_bytes(&resolved, format).map_err(|e| match e {
            crate::error::Error::Io { source, .. } => err(
                "dataset.csv",
                format!("cannot read {}: {source}", resolved.display()),
            ),
            e => err("dataset.csv", e.to_string()),
        })?;
    *n_trajectories = data.trajectories.len();
    if *n_trajectories < 2 {
        return Err(err(
            "dataset.csv",
            format!(
                "{} holds {} trajectory; a split needs at least 2",
                resolved.display(),
                data.trajectories.len()
            ),
        ));
    }
    Ok((
        domain,
        Source::Csv {
            path: resolved,
            format,
            bytes,
        },
    ))
}

/// The RRS repeats and validation fraction, if any, and the M-fold partitions.
type Splits = (Option<(usize, f64)>, Vec<usize>);

/// The `splits:` section: the RRS repeats and validation fraction, and the M-fold
/// partitions (`cv-2` is the first RRS split and its swap, so it adds none).
#[allow(clippy::type_complexity)]
fn check_splits(
    f: &PipelineFile,
    map: &SourceMap,
    n_trajectories: usize,
) -> Result<Splits, SpecError> {
    let err = |field: &str, msg: String| map.error(field, msg);
    let rrs = match &f.splits.rrs {
        None => None,
        Some(r) => {
            if r.repeats == 0 {
                return Err(err("splits.rrs.repeats", "must be at least 1".into()));
            }
            limits::at_most("repeats", r.repeats, limits::MAX_REPEATS)
                .map_err(|m| err("splits.rrs.repeats", m))?;
            if !(r.valid_fraction > 0.0 && r.valid_fraction < 1.0) {
                return Err(err(
                    "splits.rrs.valid_fraction",
                    "must be strictly between 0 and 1".into(),
                ));
            }
            Some((r.repeats, r.valid_fraction))
        }
    };
    let mut cv = Vec::new();
    for (i, &m) in f.splits.cv.iter().enumerate() {
        if m < 2 {
            return Err(err(
                &format!("splits.cv[{i}]"),
                format!("{m}-fold CV needs at least 2 folds"),
            ));
        }
        limits::at_most("folds", m, limits::MAX_FOLDS)
            .map_err(|msg| err(&format!("splits.cv[{i}]"), msg))?;
        if m > n_trajectories {
            return Err(err(
                &format!("splits.cv[{i}]"),
                format!(
                    "{m}-fold CV needs at least {m} trajectories, the data have {n_trajectories}"
                ),
            ));
        }
        if m == 2 && rrs.is_none() {
            return Err(err(
                &format!("splits.cv[{i}]"),
                "2-fold CV uses the first RRS split and its swap: add `rrs`".into(),
            ));
        }
        if m != 2 && !cv.contains(&m) {
            cv.push(m);
        }
    }

    Ok((rrs, cv))
}

/// The `algorithms:` section: every AH pair of every grid, with the user files its
/// training reads, sorted by id.
#[allow(clippy::type_complexity)]
fn check_algorithms(
    path: &Path,
    f: &PipelineFile,
    map: &SourceMap,
    domain: Option<DomainKind>,
) -> Result<(Vec<Ah>, Vec<(FileRef, Vec<u8>)>), SpecError> {
    let err = |field: &str, msg: String| map.error(field, msg);
    if f.algorithms.is_empty() {
        return Err(err("algorithms", "lists no algorithm".into()));
    }
    let mut ahs: Vec<Ah> = Vec::new();
    let mut user_files: Vec<(FileRef, Vec<u8>)> = Vec::new();
    for (i, entry) in f.algorithms.iter().enumerate() {
        let at = format!("algorithms[{i}]");
        if !ALGORITHMS.contains(&entry.algo.as_str()) {
            return Err(err(
                &format!("{at}.algo"),
                format!(
                    "unknown algorithm `{}`, expected one of {}",
                    entry.algo,
                    ALGORITHMS.join(", ")
                ),
            ));
        }
        for (k, values) in &entry.grid {
            if values.is_empty() {
                return Err(err(
                    &format!("{at}.grid.{k}"),
                    format!("grid for `{k}` is empty"),
                ));
            }
            if entry.params.contains_key(k) {
                return Err(err(
                    &format!("{at}.params.{k}"),
                    format!("`{k}` is both in `grid` and in `params`"),
                ));
            }
        }
        let points = entry
            .grid
            .values()
            .try_fold(1usize, |acc, v| acc.checked_mul(v.len()))
            .unwrap_or(usize::MAX);
        if ahs.len().saturating_add(points) > limits::MAX_AH_PAIRS {
            return Err(err(
                &format!("{at}.grid"),
                format!(
                    "the grids expand to more than {} AH pairs (this entry alone: {points})",
                    limits::MAX_AH_PAIRS
                ),
            ));
        }
        // Where a parameter of this entry is written: its grid list or its params.
        let param_at = |field: &str| {
            if entry.grid.contains_key(field) {
                format!("{at}.grid.{field}")
            } else {
                format!("{at}.params.{field}")
            }
        };
        for point in grid_points(&entry.grid) {
            let mut params: serde_json::Map<String, serde_json::Value> = entry
                .params
                .iter()
                .map(|(k, v)| (k.clone(), v.clone()))
                .collect();
            params.extend(point.iter().map(|(k, v)| (k.clone(), v.clone())));
            let config = AlgoConfig::from_params(&entry.algo, &params).map_err(|e| {
                let (field, msg) = match &e {
                    crate::Error::Param { field, msg } if field != &entry.algo => {
                        (field.clone(), msg.clone())
                    }
                    crate::Error::Param { msg, .. } => {
                        (unknown_field(msg).unwrap_or_default(), msg.clone())
                    }
                    other => (String::new(), other.to_string()),
                };
                let where_ = if field.is_empty() {
                    at.clone()
                } else {
                    param_at(&field)
                };
                if msg.starts_with("unknown field") {
                    map.key_error(&where_, format!("{}: {msg}", entry.algo))
                } else {
                    err(&where_, format!("{}: {msg}", entry.algo))
                }
            })?;
            super::gym::check_algorithm_domain(&config, domain)
                .map_err(|m| err(&format!("{at}.algo"), m))?;
            if let Some(domain) = domain
                && config.tabular_only()
                && domain.n_obs().is_none()
            {
                return Err(err(
                    &format!("{at}.algo"),
                    format!(
                        "`{}` needs a tabular domain; {domain} has continuous observations",
                        entry.algo
                    ),
                ));
            }
            let id = config.id();
            if ahs.iter().any(|a| a.id == id) {
                continue;
            }
            let mut files = Vec::new();
            if let AlgoConfig::Command(c) = &config {
                let dir = path.parent().unwrap_or(Path::new("."));
                let located = |e: crate::Error| match e {
                    crate::Error::Param { field, msg } => err(&param_at(&field), msg),
                    other => err(&format!("{at}.params"), other.to_string()),
                };
                for dep in crate::algo::dependency_files(dir, c).map_err(located)? {
                    let bytes = std::fs::read(&dep.abs).map_err(|e| {
                        err(
                            &format!("{at}.params"),
                            format!("cannot read {}: {e}", dep.abs.display()),
                        )
                    })?;
                    let file = FileRef {
                        path: dep.rel,
                        file: FileParams::of(&bytes),
                    };
                    if !user_files.iter().any(|(f, _)| f == &file) {
                        user_files.push((file.clone(), bytes));
                    }
                    files.push(file);
                }
            }
            let label = written_label(&config, &params);
            ahs.push(Ah {
                id,
                label,
                config,
                files,
            });
        }
    }
    unique_labels(&mut ahs);

    // File order must not enter any key (the score table's layout lists AH pairs).
    ahs.sort_by(|a, b| a.id.cmp(&b.id));

    Ok((ahs, user_files))
}

/// The `selectors:` list: each one's splits, folds and true values exist, in file order
/// without repeats.
fn check_selectors(
    f: &PipelineFile,
    map: &SourceMap,
    rrs: Option<(usize, f64)>,
    cv: &[usize],
    truth: Truth,
    csv_default: Option<DomainKind>,
) -> Result<Vec<Selector>, SpecError> {
    let err = |field: &str, msg: String| map.error(field, msg);
    if f.selectors.is_empty() {
        return Err(err("selectors", "lists no selector".into()));
    }
    let mut selectors = Vec::new();
    for (i, &sel) in f.selectors.iter().enumerate() {
        let at = format!("selectors[{i}]");
        let have = rrs.map(|r| r.0).unwrap_or(0);
        if sel.rrs_needed() > have {
            return Err(err(
                &at,
                format!(
                    "`{sel}` needs {} RRS split(s), the file builds {have}",
                    sel.rrs_needed()
                ),
            ));
        }
        if let Some(m) = sel.folds_needed()
            && !cv.contains(&m)
        {
            return Err(err(
                &at,
                format!("`{sel}` needs a {m}-fold partition: add {m} to `splits.cv`"),
            ));
        }
        if sel.needs_truth() && truth == Truth::None {
            let msg = match csv_default {
                Some(domain) => format!(
                    "`{sel}` needs true values, but a CSV dataset has no simulator of its own, so `truth` is none: drop `{sel}` from `selectors`, or set `truth: exact` (or `{{rollouts: N}}`) if the file was logged in the {domain} simulator"
                ),
                None => format!(
                    "`{sel}` needs true values, but `truth` is none: drop `{sel}` from `selectors`, or set `truth`"
                ),
            };
            return Err(err(&at, msg));
        }
        if !selectors.contains(&sel) {
            selectors.push(sel);
        }
    }

    Ok(selectors)
}

/// A pipeline name becomes a folder under `results/`: ASCII letters, digits, `.`, `_` and
/// `-`, not starting with `.`, at most [`limits::MAX_NAME_LEN`] characters. ASCII only:
/// a folder named `é` is two different byte strings (NFC on Linux, NFD from macOS), so one
/// name could mean two folders, and shells, Slurm log paths and LaTeX tables take it as is.
fn check_name(name: &str) -> Result<(), String> {
    if name.is_empty() {
        return Err("must not be empty".into());
    }
    if name.chars().count() > limits::MAX_NAME_LEN {
        return Err(format!(
            "is {} characters long, the limit is {}",
            name.chars().count(),
            limits::MAX_NAME_LEN
        ));
    }
    if name.starts_with('.') {
        return Err("must not start with `.` (it names a folder under results/)".into());
    }
    if let Some(c) = name
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-')))
    {
        return Err(format!(
            "{c:?} is not allowed: use ASCII letters (a-z, A-Z), digits, `.`, `_` and `-` (it names a folder under results/)"
        ));
    }
    Ok(())
}

/// A pair's label: its algorithm and every parameter the file writes for it (grid point
/// and `params`), sorted by name, defaults included, as written (`hidden=32`); an
/// algorithm's [`AlgoConfig::id`] omissions and suffix apply (a `command` pair's hash).
fn written_label(
    config: &AlgoConfig,
    written: &serde_json::Map<String, serde_json::Value>,
) -> String {
    let mut parts: Vec<(&String, String)> = written
        .iter()
        .filter(|(k, _)| !config.id_omits().contains(&k.as_str()))
        .map(|(k, v)| {
            let v = match v {
                serde_json::Value::String(s) => s.clone(),
                other => other.to_string(),
            };
            (k, v)
        })
        .collect();
    parts.sort();
    let mut label = config.name().to_string();
    if !parts.is_empty() {
        let inner: Vec<String> = parts.iter().map(|(k, v)| format!("{k}={v}")).collect();
        label.push_str(&format!("{{{}}}", inner.join(",")));
    }
    label.push_str(&config.id_suffix());
    label
}

/// Two distinct pairs may read alike as written (a string `"1"` and a number `1`): those
/// are shown by their ids instead, and if that is still ambiguous, every pair is.
fn unique_labels(ahs: &mut [Ah]) {
    let count = |ahs: &[Ah], l: &str| ahs.iter().filter(|a| a.label == l).count();
    let clashing: Vec<usize> = (0..ahs.len())
        .filter(|&i| count(ahs, &ahs[i].label) > 1)
        .collect();
    for i in clashing {
        ahs[i].label = ahs[i].id.clone();
    }
    if (0..ahs.len()).any(|i| count(ahs, &ahs[i].label) > 1) {
        for a in ahs.iter_mut() {
            a.label = a.id.clone();
        }
    }
}

/// The field name inside serde's "unknown field `x`" message.
fn unknown_field(msg: &str) -> Option<String> {
    let rest = msg.strip_prefix("unknown field `")?;
    Some(rest[..rest.find('`')?].to_string())
}

/// The cross product of a grid, in a fixed order (keys sorted, values in file order).
fn grid_points(
    grid: &BTreeMap<String, Vec<serde_json::Value>>,
) -> Vec<Vec<(String, serde_json::Value)>> {
    let mut points = vec![Vec::new()];
    for (k, values) in grid {
        points = points
            .into_iter()
            .flat_map(|p| {
                values.iter().map(move |v| {
                    let mut q = p.clone();
                    q.push((k.clone(), v.clone()));
                    q
                })
            })
            .collect();
    }
    points
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(text: &str) -> (tempfile::TempDir, PathBuf) {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("p.yaml");
        std::fs::write(&p, text).unwrap();
        (dir, p)
    }

    const GOOD: &str = "name: t
seed: 7
dataset:
  env: sepsis-pomdp
  trajectories: 200
  behavior: {policy: behavior, epsilon: 0.05}
splits:
  rrs: {repeats: 5, valid_fraction: 0.5}
  cv: [2, 5]
algorithms:
  - algo: bc
    grid: {hidden: [[32, 32], [64, 64]], epochs: [15, 25]}
    params: {safety: 0.01}
  - algo: pmdp
    grid: {beta: [0, 0.1]}
ope: wis
selectors: [one-split, bca, cv-2, cv-5, nested-cv-5, rrs-2, rrs-5, oracle]
truth: exact
";

    #[test]
    fn the_issue_example_loads() {
        let (_d, p) = write(GOOD);
        let pl = load(&p).unwrap();
        assert_eq!(pl.ahs.len(), 6);
        assert_eq!(pl.cv, vec![5]);
        assert_eq!(pl.selectors.len(), 8);
        assert_eq!(pl.truth, Truth::Exact);
    }

    fn bad(edit: (&str, &str), line: usize, needle: &str) {
        let (_d, p) = write(&GOOD.replace(edit.0, edit.1));
        let e = load(&p).unwrap_err();
        assert_eq!(e.line, line, "{e}");
        assert!(e.to_string().contains(needle), "{e}");
    }

    #[test]
    fn the_old_behaviour_spelling_is_an_alias() {
        let (_d, p) = write(GOOD);
        let new = load(&p).unwrap();
        let (_d2, p2) = write(&GOOD.replace("policy: behavior", "policy: optimal"));
        let old = load(&p2).unwrap();
        assert_eq!(old.source, new.source);
        bad(
            ("policy: behavior", "policy: greedy"),
            6,
            "unknown behaviour policy `greedy`",
        );
    }

    #[test]
    fn errors_are_located() {
        bad(("algo: pmdp", "algo: dqn"), 14, "unknown algorithm `dqn`");
        bad(("epochs: [15, 25]", "epochs: []"), 12, "empty");
        bad(
            ("params: {safety: 0.01}", "params: {safety: 2}"),
            13,
            "safety",
        );
        bad(
            ("params: {safety: 0.01}", "params: {saftey: 0.01}"),
            13,
            "saftey",
        );
        bad(("ope: wis", "ope: magic"), 16, "unknown estimator");
        bad(("rrs-5, oracle", "rrs-9, oracle"), 17, "needs 9 RRS");
        bad(("cv: [2, 5]", "cv: [2]"), 17, "5-fold");
        bad(("seed: 7", "seed: seven"), 2, "seed");
        bad(("seed: 7", "seed: 7\ncolour: red"), 3, "colour");
        bad(("env: sepsis-pomdp", "env: atari"), 4, "unknown env");
        bad(("truth: exact", "truth: {rolouts: 3}"), 18, "rolouts");
    }

    /// Epsilon means nothing for the uniform policy, and would silently move its data
    /// (it is part of the dataset's key): refused where it is written. Left out, the key
    /// is the one it always was.
    #[test]
    fn epsilon_goes_with_the_behaviour_policy_only() {
        let uniform = GOOD.replace(
            "{policy: behavior, epsilon: 0.05}",
            "{policy: uniform, epsilon: 0.3}",
        );
        let (_d, p) = write(&uniform);
        let e = load(&p).unwrap_err().to_string();
        assert!(
            e.contains("dataset.behavior.epsilon") && e.contains("uniform"),
            "{e}"
        );
        assert!(e.contains(":6:"), "located at its line: {e}");
        let plain = GOOD.replace("{policy: behavior, epsilon: 0.05}", "{policy: uniform}");
        let (_d, p) = write(&plain);
        let pl = load(&p).unwrap();
        let Source::Simulated { epsilon, .. } = pl.source else {
            panic!("simulated")
        };
        assert_eq!(epsilon, 0.05);
        let (_d, p) = write(&GOOD.replace("epsilon: 0.05}", "epsilon: 1.5}"));
        assert!(load(&p).unwrap_err().to_string().contains("[0, 1]"));
    }

    /// Labels show what the file writes, defaults included; two pairs that read alike as
    /// written (a string and a number) are told apart by their ids.
    #[test]
    fn labels_are_as_written_and_unique() {
        let cfg =
            |m: serde_json::Value| AlgoConfig::from_params("bcq", m.as_object().unwrap()).unwrap();
        let written = serde_json::json!({"threshold": 0.3, "epochs": 15, "hidden": 32});
        let c = cfg(written.clone());
        assert_eq!(
            written_label(&c, written.as_object().unwrap()),
            "bcq{epochs=15,hidden=32,threshold=0.3}"
        );
        assert_eq!(c.id(), "bcq{epochs=15,hidden=[32,32]}");
        let ah = |id: &str, label: &str| Ah {
            id: id.into(),
            label: label.into(),
            config: c.clone(),
            files: Vec::new(),
        };
        let mut ahs = vec![
            ah("x{a=1}", "x{a=1}"),
            ah("x{a=\"1\"}", "x{a=1}"),
            ah("y", "y{b=2}"),
        ];
        unique_labels(&mut ahs);
        let labels: Vec<&str> = ahs.iter().map(|a| a.label.as_str()).collect();
        assert_eq!(labels, ["x{a=1}", "x{a=\"1\"}", "y{b=2}"]);
    }
}
