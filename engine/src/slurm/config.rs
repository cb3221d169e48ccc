//! What the Slurm executor is told: where to submit, how much at once, what each stage
//! requests, how often to retry.

use std::collections::BTreeMap;
use std::time::Duration;

use serde::{Deserialize, Serialize};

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
        Resources {
            cpus: self.cpus.or(fallback.cpus),
            memory: self.memory.clone().or_else(|| fallback.memory.clone()),
            time: self.time.clone().or_else(|| fallback.time.clone()),
            gres: self.gres.clone().or_else(|| fallback.gres.clone()),
        }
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
    /// Defaults: 100 jobs at once, arrays of up to 100, one retry, polls every 2 s.
    pub fn new(worker_command: Vec<String>) -> SlurmConfig {
        SlurmConfig {
            worker_command,
            partition: None,
            account: None,
            max_jobs: 100,
            array_size: 100,
            retries: 1,
            sbatch_args: Vec::new(),
            resources: BTreeMap::new(),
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
