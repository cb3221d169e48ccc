//! What the Slurm executor is told: where to submit, how much at once, what each stage
//! requests, how often to retry.
//!
//! Every setting a user gives is one field of [`ExecutorSettings`]: the pipeline file's
//! `executor:` section deserialises into it and `flow run`'s flags fill it (clap derives
//! them from the same fields), each flag's parser is the check of its YAML value too
//! ([`ExecutorSettings::check`]), the layers are merged by the [`Overlay`] derived from the
//! same field list, and [`SlurmConfig::from_settings`] applies the defaults.

use std::collections::BTreeMap;
use std::time::Duration;

use serde::{Deserialize, Serialize};

pub use super::overlay::Overlay;

overlay! {
    /// What one job asks for, per stage (`resources: {train: {cpus: 1, memory: 4G, time:
    /// "2:00:00"}}`) or per variant of a stage (`train.bcq: {gres: "gpu:1"}`, see
    /// [`crate::TaskKind::variant`]). Unset fields are left to the cluster's defaults.
    #[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    pub struct Resources {
        /// `--cpus-per-task`.
        #[serde(default)]
        pub cpus: Option<u32>,
        /// `--mem`: a number of megabytes, or with a unit `K`, `M`, `G` or `T` (`4G`).
        #[serde(default)]
        pub memory: Option<String>,
        /// `--time`: `MM`, `MM:SS`, `HH:MM:SS`, `D-HH`, `D-HH:MM` or `D-HH:MM:SS`.
        #[serde(default)]
        pub time: Option<String>,
        /// `--gres`: generic resources, e.g. `gpu:1`.
        #[serde(default)]
        pub gres: Option<String>,
    }
}

/// Most CPUs one task may request.
pub const MAX_CPUS: u32 = 1024;

impl Resources {
    /// Checks the values; the error names the field (`memory`) and says what is wrong.
    pub fn check(&self) -> Result<(), (&'static str, String)> {
        if let Some(c) = self.cpus
            && !(1..=MAX_CPUS).contains(&c)
        {
            return Err(("cpus", format!("{c} is outside 1..={MAX_CPUS}")));
        }
        if let Some(m) = &self.memory {
            let digits = m.trim_end_matches(['K', 'M', 'G', 'T']);
            let unit_len = m.len() - digits.len();
            if digits.is_empty()
                || unit_len > 1
                || !digits.bytes().all(|b| b.is_ascii_digit())
                || digits.bytes().all(|b| b == b'0')
            {
                return Err((
                    "memory",
                    format!(
                        "`{m}` is not a memory size: a positive number of megabytes, or with K, M, G or T (`4G`)"
                    ),
                ));
            }
        }
        if let Some(t) = &self.time
            && !valid_time(t)
        {
            return Err((
                "time",
                format!(
                    "`{t}` is not a Slurm time limit: MM, MM:SS, HH:MM:SS, D-HH, D-HH:MM or D-HH:MM:SS"
                ),
            ));
        }
        if let Some(g) = &self.gres
            && (g.is_empty() || g.chars().any(|c| c.is_whitespace() || c.is_control()))
        {
            return Err((
                "gres",
                format!("`{g}` is not a Slurm generic resource (`gpu:1`)"),
            ));
        }
        Ok(())
    }

    /// These requests, with unset fields taken from `fallback`.
    pub fn or(&self, fallback: &Resources) -> Resources {
        self.clone().over(fallback.clone())
    }
}

fn valid_time(t: &str) -> bool {
    let num = |s: &str| !s.is_empty() && s.len() <= 6 && s.bytes().all(|b| b.is_ascii_digit());
    let (days, rest) = match t.split_once('-') {
        Some((d, r)) => (Some(d), r),
        None => (None, t),
    };
    if days.is_some_and(|d| !num(d)) {
        return false;
    }
    let parts: Vec<&str> = rest.split(':').collect();
    if !parts.iter().all(|p| num(p)) {
        return false;
    }
    (1..=3).contains(&parts.len())
}

/// The stage name under which [`SlurmConfig::resources`] holds every stage's defaults.
pub const DEFAULT_RESOURCES: &str = "default";

/// Where tasks run, by the name users type (`executor: {kind: slurm}`, `--executor`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ExecutorKind {
    /// Threads of the `flow run` process.
    Local,
    /// `sbatch` job arrays on a Slurm cluster sharing the cache directory.
    Slurm,
}

impl ExecutorKind {
    /// Every value, in declaration order.
    pub const ALL: &'static [ExecutorKind] = &[ExecutorKind::Local, ExecutorKind::Slurm];
    /// Every name, in declaration order.
    pub const NAMES: &'static [&'static str] = &["local", "slurm"];

    /// The name users write.
    pub fn name(self) -> &'static str {
        match self {
            ExecutorKind::Local => "local",
            ExecutorKind::Slurm => "slurm",
        }
    }

    /// The value of a name, if it is one.
    pub fn from_name(s: &str) -> Option<ExecutorKind> {
        ExecutorKind::ALL.iter().copied().find(|k| k.name() == s)
    }
}

impl std::fmt::Display for ExecutorKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for ExecutorKind {
    type Err = String;
    fn from_str(s: &str) -> Result<ExecutorKind, String> {
        ExecutorKind::from_name(s).ok_or_else(|| {
            format!(
                "unknown executor `{s}`, expected one of {}",
                ExecutorKind::NAMES.join(", ")
            )
        })
    }
}

impl Serialize for ExecutorKind {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

impl<'de> Deserialize<'de> for ExecutorKind {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<ExecutorKind, D::Error> {
        struct Name;
        impl serde::de::Visitor<'_> for Name {
            type Value = ExecutorKind;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("a name")
            }
            // Inside the deserializer's own call, so the YAML loader locates it at the value.
            fn visit_str<E: serde::de::Error>(self, s: &str) -> Result<ExecutorKind, E> {
                s.parse().map_err(E::custom)
            }
        }
        d.deserialize_str(Name)
    }
}

/// `--executor`'s parser: the names, their listing in `--help`, and the error that lists
/// them.
#[derive(Clone)]
struct KindParser;

impl clap::builder::TypedValueParser for KindParser {
    type Value = ExecutorKind;

    fn parse_ref(
        &self,
        cmd: &clap::Command,
        _arg: Option<&clap::Arg>,
        value: &std::ffi::OsStr,
    ) -> Result<ExecutorKind, clap::Error> {
        let s = value.to_string_lossy();
        ExecutorKind::from_name(&s).ok_or_else(|| {
            clap::Error::raw(
                clap::error::ErrorKind::InvalidValue,
                format!(
                    "`{s}` is not a valid value, expected one of {}\n",
                    ExecutorKind::NAMES.join(", ")
                ),
            )
            .with_cmd(cmd)
        })
    }

    fn possible_values(
        &self,
    ) -> Option<Box<dyn Iterator<Item = clap::builder::PossibleValue> + '_>> {
        Some(Box::new(
            ExecutorKind::NAMES
                .iter()
                .map(|n| clap::builder::PossibleValue::new(*n)),
        ))
    }
}

/// Most tasks queued at once that `max_jobs` accepts.
pub const MAX_JOBS: usize = 100_000;
/// Most tasks per job array that `array_size` accepts.
pub const MAX_ARRAY_SIZE: usize = 10_000;
/// Most retries of a failed job.
pub const MAX_RETRIES: u32 = 10;

overlay! {
    /// Where and how `flow run` computes the tasks: the pipeline file's `executor: {kind,
    /// partition, account, max_jobs, array_size, retries, sbatch_args, resources}` and
    /// `flow run`'s flags of the same names (`--executor` for `kind`, `--sbatch-arg` once
    /// per argument), which override it. Every field is optional; the defaults are
    /// [`SlurmConfig::new`]'s. A field's `value_parser` is the check of both its flag and
    /// its YAML value ([`ExecutorSettings::check`]). Nothing here enters a task key, so one
    /// file gives the same results locally and on a cluster.
    #[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize, clap::Args)]
    #[serde(deny_unknown_fields)]
    #[command(next_help_heading = "Executor")]
    pub struct ExecutorSettings {
        /// `local` (threads of this process) or `slurm` (sbatch job arrays on a cluster that
        /// shares the cache directory). Default: the pipeline's `executor.kind`, else local.
        #[serde(default)]
        #[arg(long = "executor", value_name = "EXECUTOR", value_parser = KindParser)]
        pub kind: Option<ExecutorKind>,
        /// Slurm partition.
        #[serde(default)]
        #[arg(long, value_parser = flag(|v: &String| slurm_name("partition", v)))]
        pub partition: Option<String>,
        /// Slurm account.
        #[serde(default)]
        #[arg(long, value_parser = flag(|v: &String| slurm_name("account", v)))]
        pub account: Option<String>,
        /// Most tasks queued or running at once (default 100).
        #[serde(default)]
        #[arg(long, value_parser = flag(|n: &usize| within(*n, 1, MAX_JOBS)))]
        pub max_jobs: Option<usize>,
        /// Most tasks per job array (default 100).
        #[serde(default)]
        #[arg(long, value_parser = flag(|n: &usize| within(*n, 1, MAX_ARRAY_SIZE)))]
        pub array_size: Option<usize>,
        /// How often a failed job is submitted again before its task fails (default 1).
        #[serde(default)]
        #[arg(long, value_parser = flag(|r: &u32| at_most(*r, MAX_RETRIES)))]
        pub retries: Option<u32>,
        /// A further `sbatch` argument, verbatim (repeatable): `--sbatch-arg=--qos=low`.
        #[serde(default)]
        #[arg(long = "sbatch-arg", value_name = "ARG", allow_hyphen_values = true)]
        pub sbatch_args: Vec<String>,
        /// Requests per stage name, `<stage>.<variant>` (`train.<algorithm>`), or
        /// [`DEFAULT_RESOURCES`] for every stage. Only in the pipeline file: a map per
        /// stage has no flag.
        #[serde(default)]
        #[arg(skip)]
        pub resources: BTreeMap<String, Resources>,
    }
}

/// The settings' fields that have no flag (each says why in its doc); a test fails for any
/// other field that is not both in the file and a flag.
pub const FILE_ONLY: &[&str] = &["resources"];

/// A flag's parser: its text parsed as a `T` (a whole number, for a number) and checked.
fn flag<T, C>(check: C) -> impl Fn(&str) -> Result<T, String> + Clone + Send + Sync + 'static
where
    T: std::str::FromStr,
    C: Fn(&T) -> Result<(), String> + Clone + Send + Sync + 'static,
{
    move |s: &str| {
        let v: T = s
            .parse()
            .map_err(|_| format!("`{s}` is not a whole number"))?;
        check(&v).map(|()| v)
    }
}

fn within(n: usize, min: usize, max: usize) -> Result<(), String> {
    if (min..=max).contains(&n) {
        Ok(())
    } else {
        Err(format!("{n} is outside {min}..={max}"))
    }
}

fn at_most(n: u32, max: u32) -> Result<(), String> {
    if n > max {
        Err(format!("{n} is above {max}"))
    } else {
        Ok(())
    }
}

fn slurm_name(what: &str, v: &str) -> Result<(), String> {
    if v.is_empty() || v.chars().any(char::is_whitespace) {
        Err(format!("`{v}` is not a Slurm {what} name"))
    } else {
        Ok(())
    }
}

impl ExecutorSettings {
    /// Checks each value given by the check of its flag (so a value is valid in the file
    /// exactly when it is as a flag); the error names the field (`max_jobs`) and says what
    /// is wrong. [`Resources::check`] checks the requests.
    pub fn check(&self) -> Result<(), (String, String)> {
        use clap::Args;
        let value = serde_json::to_value(self).map_err(|e| ("executor".into(), e.to_string()))?;
        let cmd = ExecutorSettings::augment_args(clap::Command::new("flow").no_binary_name(true));
        for arg in cmd.get_arguments() {
            let field = arg.get_id().as_str();
            let given = match value.get(field) {
                Some(serde_json::Value::Array(items)) => items.clone(),
                Some(serde_json::Value::Null) | None => Vec::new(),
                Some(v) => vec![v.clone()],
            };
            for v in given {
                let text = match v {
                    serde_json::Value::String(s) => s,
                    v => v.to_string(),
                };
                let Some(long) = arg.get_long() else { continue };
                let parsed = cmd
                    .clone()
                    .try_get_matches_from([format!("--{long}={text}")]);
                if let Err(e) = parsed {
                    let msg = match std::error::Error::source(&e) {
                        Some(inner) => inner.to_string(),
                        None => e.to_string(),
                    };
                    return Err((field.to_string(), msg));
                }
            }
        }
        Ok(())
    }
}

/// Everything the [`super::SlurmExecutor`] needs.
#[derive(Debug, Clone)]
pub struct SlurmConfig {
    /// The command a job runs, to which the task key is appended: e.g.
    /// `["/shared/bin/flow", "worker", "--cache", "/shared/cache"]`. Absolute paths: the
    /// job runs on another node.
    pub worker_command: Vec<String>,
    /// `--partition`.
    pub partition: Option<String>,
    /// `--account`.
    pub account: Option<String>,
    /// Most tasks queued or running at once (array elements count one each).
    pub max_jobs: usize,
    /// Most tasks per job array.
    pub array_size: usize,
    /// How often a failed job is submitted again before its task fails.
    pub retries: u32,
    /// Further `sbatch` arguments, verbatim.
    pub sbatch_args: Vec<String>,
    /// Requests by stage name, by `<stage>.<variant>`, and [`DEFAULT_RESOURCES`] for
    /// every stage.
    pub resources: BTreeMap<String, Resources>,
    /// Keep running independent tasks after a failure.
    pub keep_going: bool,
    /// Least time between two queue polls (`squeue`).
    pub poll_interval: Duration,
    /// Least time between two submissions (`sbatch`).
    pub submit_interval: Duration,
}

impl SlurmConfig {
    /// Defaults for everything: [`SlurmConfig::from_settings`] of no settings.
    pub fn new(worker_command: Vec<String>) -> SlurmConfig {
        SlurmConfig::from_settings(worker_command, ExecutorSettings::default())
    }

    /// The settings given (flags over the file, already merged) and the defaults for the
    /// rest: 100 jobs at once, arrays of up to 100, one retry, polls every 2 s.
    pub fn from_settings(worker_command: Vec<String>, settings: ExecutorSettings) -> SlurmConfig {
        // Destructured whole: a setting added to `ExecutorSettings` and not used here is a
        // compile error. `kind` chose this executor.
        let ExecutorSettings {
            kind: _,
            partition,
            account,
            max_jobs,
            array_size,
            retries,
            sbatch_args,
            resources,
        } = settings;
        SlurmConfig {
            worker_command,
            partition,
            account,
            max_jobs: max_jobs.unwrap_or(100),
            array_size: array_size.unwrap_or(100),
            retries: retries.unwrap_or(1),
            sbatch_args,
            resources,
            keep_going: false,
            poll_interval: Duration::from_secs(2),
            submit_interval: Duration::from_millis(200),
        }
    }

    /// The requests of a stage: its own, then the defaults.
    pub fn resources_of(&self, stage: &str) -> Resources {
        self.resources_of_variant(stage, None)
    }

    /// The requests of a task of `stage` and `variant`: the variant's
    /// (`<stage>.<variant>`), then the stage's, then the defaults.
    pub fn resources_of_variant(&self, stage: &str, variant: Option<&str>) -> Resources {
        let none = Resources::default();
        let default = self.resources.get(DEFAULT_RESOURCES).unwrap_or(&none);
        let of_stage = self.resources.get(stage).unwrap_or(&none).or(default);
        match variant.and_then(|v| self.resources.get(&format!("{stage}.{v}"))) {
            Some(r) => r.or(&of_stage),
            None => of_stage,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The names the file's `executor:` section accepts, as serde's derive lists them.
    fn yaml_fields() -> &'static [&'static str] {
        use serde::de::{self, Visitor};
        struct Fields<'a>(&'a mut &'static [&'static str]);
        impl<'de> de::Deserializer<'de> for Fields<'_> {
            type Error = de::value::Error;
            fn deserialize_any<V: Visitor<'de>>(self, _: V) -> Result<V::Value, Self::Error> {
                Err(de::Error::custom("not a struct"))
            }
            fn deserialize_struct<V: Visitor<'de>>(
                self,
                _: &'static str,
                fields: &'static [&'static str],
                _: V,
            ) -> Result<V::Value, Self::Error> {
                *self.0 = fields;
                Err(de::Error::custom("fields read"))
            }
            serde::forward_to_deserialize_any! {
                bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string bytes
                byte_buf option unit unit_struct newtype_struct seq tuple tuple_struct map
                enum identifier ignored_any
            }
        }
        let mut fields: &'static [&'static str] = &[];
        let _ = ExecutorSettings::deserialize(Fields(&mut fields));
        fields
    }

    fn flags() -> clap::Command {
        use clap::Args;
        ExecutorSettings::augment_args(clap::Command::new("flow").no_binary_name(true))
    }

    /// A setting in the file but not on the command line, or the reverse, fails here:
    /// only [`FILE_ONLY`] fields lack a flag.
    #[test]
    fn every_setting_is_a_field_of_the_file_and_a_flag() {
        let yaml: Vec<&str> = yaml_fields().to_vec();
        assert!(
            yaml.contains(&"max_jobs") && yaml.contains(&"resources"),
            "{yaml:?}"
        );
        let cmd = flags();
        let cli: Vec<&str> = cmd.get_arguments().map(|a| a.get_id().as_str()).collect();
        let mut expected: Vec<&str> = yaml
            .iter()
            .copied()
            .filter(|f| !FILE_ONLY.contains(f))
            .collect();
        expected.sort_unstable();
        let mut got = cli.clone();
        got.sort_unstable();
        assert_eq!(got, expected, "flags {cli:?}, file fields {yaml:?}");
        for f in FILE_ONLY {
            assert!(yaml.contains(f), "{f} is no field of the file");
        }
    }

    #[test]
    fn a_value_is_checked_alike_in_the_file_and_as_a_flag() {
        let bad = [
            ("max_jobs", "0", "0 is outside 1..=100000"),
            ("array_size", "10001", "10001 is outside 1..=10000"),
            ("retries", "11", "11 is above 10"),
            ("partition", "a b", "`a b` is not a Slurm partition name"),
            ("account", "", "`` is not a Slurm account name"),
        ];
        for (field, text, msg) in bad {
            let yaml = if text.parse::<u64>().is_ok() {
                format!("{{\"{field}\": {text}}}")
            } else {
                format!("{{\"{field}\": \"{text}\"}}")
            };
            let s: ExecutorSettings = serde_json::from_str(&yaml).unwrap();
            assert_eq!(
                s.check(),
                Err((field.to_string(), msg.to_string())),
                "{yaml}"
            );
            let flag = format!("--{}={text}", field.replace('_', "-"));
            let e = flags().try_get_matches_from([flag.as_str()]).unwrap_err();
            assert!(e.to_string().contains(msg), "{flag}: {e}");
        }
        let ok: ExecutorSettings = serde_json::from_str(
            r#"{"kind": "slurm", "partition": "short", "max_jobs": 5, "retries": 0, "sbatch_args": ["--qos=low"]}"#,
        )
        .unwrap();
        assert_eq!(ok.check(), Ok(()));
        let e = flags().try_get_matches_from(["--max-jobs=x"]).unwrap_err();
        assert!(e.to_string().contains("`x` is not a whole number"), "{e}");
        let e = flags()
            .try_get_matches_from(["--executor=pbs"])
            .unwrap_err();
        assert!(
            e.to_string()
                .contains("`pbs` is not a valid value, expected one of local, slurm"),
            "{e}"
        );
    }

    #[test]
    fn flags_override_the_file_and_the_rest_are_defaults() {
        use clap::FromArgMatches;
        let file: ExecutorSettings = serde_json::from_str(
            r#"{"kind": "slurm", "partition": "long", "max_jobs": 5, "sbatch_args": ["--qos=low"],
                "resources": {"train": {"cpus": 2}}}"#,
        )
        .unwrap();
        let m = flags()
            .try_get_matches_from([
                "--partition",
                "short",
                "--retries",
                "3",
                "--sbatch-arg=--begin=now",
            ])
            .unwrap();
        let cli = ExecutorSettings::from_arg_matches(&m).unwrap();
        let merged = cli.over(file);
        assert_eq!(merged.kind, Some(ExecutorKind::Slurm));
        let c = SlurmConfig::from_settings(vec!["flow".into()], merged);
        assert_eq!(c.partition.as_deref(), Some("short"));
        assert_eq!((c.max_jobs, c.array_size, c.retries), (5, 100, 3));
        assert_eq!(c.sbatch_args, ["--qos=low", "--begin=now"]);
        assert_eq!(c.resources["train"].cpus, Some(2));
        // The defaults the flags' help states are the ones applied.
        let d = SlurmConfig::new(vec![]);
        for (flag, n) in [
            ("max_jobs", d.max_jobs),
            ("array_size", d.array_size),
            ("retries", d.retries as usize),
        ] {
            let cmd = flags();
            let arg = cmd.get_arguments().find(|a| a.get_id() == flag).unwrap();
            let help = arg.get_help().unwrap().to_string();
            assert!(help.contains(&format!("(default {n})")), "{flag}: {help}");
        }
    }

    #[test]
    fn requests_are_checked() {
        let r = |cpus, memory: &str, time: &str| Resources {
            cpus,
            memory: Some(memory.into()),
            time: Some(time.into()),
            gres: None,
        };
        for ok in [
            r(Some(1), "4G", "30"),
            r(None, "512", "1:30"),
            r(Some(8), "100M", "12:00:00"),
            r(None, "1T", "2-12"),
            r(None, "1T", "2-12:30:00"),
        ] {
            assert_eq!(ok.check(), Ok(()), "{ok:?}");
        }
        assert_eq!(r(Some(0), "4G", "30").check().unwrap_err().0, "cpus");
        for m in ["", "G", "4GB", "-1", "0", "4 G", "1.5G"] {
            assert_eq!(r(None, m, "30").check().unwrap_err().0, "memory", "{m}");
        }
        for t in ["", "1h", "1:2:3:4", "a-1", "-1", "1-", "1::2"] {
            assert_eq!(r(None, "1G", t).check().unwrap_err().0, "time", "{t}");
        }
    }

    #[test]
    fn a_stage_falls_back_to_the_defaults() {
        let mut c = SlurmConfig::new(vec!["flow".into()]);
        c.resources.insert(
            "default".into(),
            Resources {
                cpus: Some(1),
                memory: Some("1G".into()),
                time: None,
                gres: None,
            },
        );
        c.resources.insert(
            "train".into(),
            Resources {
                cpus: None,
                memory: Some("4G".into()),
                time: Some("60".into()),
                gres: None,
            },
        );
        c.resources.insert(
            "train.bcq".into(),
            Resources {
                gres: Some("gpu:1".into()),
                time: Some("90".into()),
                ..Resources::default()
            },
        );
        assert_eq!(
            c.resources_of("train"),
            Resources {
                cpus: Some(1),
                memory: Some("4G".into()),
                time: Some("60".into()),
                gres: None,
            }
        );
        assert_eq!(c.resources_of("split"), c.resources["default"]);
        assert_eq!(
            c.resources_of_variant("train", Some("bcq")),
            Resources {
                cpus: Some(1),
                memory: Some("4G".into()),
                time: Some("90".into()),
                gres: Some("gpu:1".into()),
            }
        );
        assert_eq!(
            c.resources_of_variant("train", Some("bc")),
            c.resources_of("train")
        );
        let bad = Resources {
            gres: Some("gpu 1".into()),
            ..Resources::default()
        };
        assert_eq!(bad.check().unwrap_err().0, "gres");
    }
}
