//! The two files of the protocol: the train JSON flow writes and the policy JSON the
//! command writes back.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::data::{Dataset, DomainKind, Policy, Trajectory};
use crate::error::{Error, Result};
use crate::sim::{chain, sepsis};

/// The JSON written to `{train}`.
#[derive(Serialize)]
struct TrainFile<'a> {
    domain: DomainKind,
    n_obs: Option<usize>,
    n_actions: usize,
    trajectories: Vec<TrainTrajectory<'a>>,
}

/// A trajectory as written to `{train}`: its id and steps, and how it ended, as
/// Gymnasium's `terminated`/`truncated` (d3rlpy's `terminals`/`timeouts`): exactly one
/// of the two is true.
#[derive(Serialize)]
struct TrainTrajectory<'a> {
    #[serde(flatten)]
    trajectory: &'a Trajectory,
    /// The last step reached a terminal state (a Sepsis patient died or was discharged).
    terminated: bool,
    /// The episode was cut at the domain's horizon (20 Sepsis steps; the chain's 6
    /// decisions always are).
    truncated: bool,
}

/// Whether `t` was cut at its domain's horizon rather than ended in a terminal state. A
/// Sepsis episode ends at its first non-zero reward (death or discharge) or is cut after
/// [`sepsis::HORIZON`] steps; a chain episode is always [`chain::HORIZON`] decisions long.
fn truncated(domain: DomainKind, t: &Trajectory) -> bool {
    match domain {
        DomainKind::Chain => t.steps.len() >= chain::HORIZON,
        DomainKind::SepsisPomdp | DomainKind::SepsisMdp => {
            t.steps.len() >= sepsis::HORIZON && t.steps.last().is_some_and(|s| s.reward == 0.0)
        }
        // Not a command domain (continuous observations); an episode ends when done.
        DomainKind::Tutorbot => false,
    }
}

/// The JSON read back from `{policy}`.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct PolicyFile {
    n_obs: usize,
    n_actions: usize,
    probs: Vec<Vec<f64>>,
}

/// Writes the documented train JSON, streamed (a large dataset is not built as text).
pub(super) fn write_train(
    path: &Path,
    data: &Dataset,
    n_obs: usize,
    n_actions: usize,
) -> Result<()> {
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
        trajectories: data
            .trajectories
            .iter()
            .map(|t| {
                let cut = truncated(data.domain, t);
                TrainTrajectory {
                    trajectory: t,
                    terminated: !cut,
                    truncated: cut,
                }
            })
            .collect(),
    };
    serde_json::to_writer(&mut w, &body).map_err(|e| io(std::io::Error::other(e)))?;
    std::io::Write::flush(&mut w).map_err(io)
}

/// Reads the policy file and checks it against the domain's table size.
pub(super) fn read_policy(
    path: &Path,
    n_obs: usize,
    n_actions: usize,
) -> std::result::Result<Policy, String> {
    let bytes = super::process::read_output("the policy", path, super::process::OUTPUT_MAX)?;
    let text = String::from_utf8(bytes)
        .map_err(|e| format!("policy {} is not valid: {e}", path.display()))?;
    let file: PolicyFile = serde_json::from_str(&text)
        .map_err(|e| format!("policy {} is not valid: {e}", path.display()))?;
    table_from_file(file, n_obs, n_actions)
        .map_err(|msg| format!("policy {}: {msg}", path.display()))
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
