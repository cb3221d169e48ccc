use flow_stages::data::DatasetStats;
use flow_stages::data::csv::Format;

use super::{Failure, Outcome, emit, errln};
use crate::cli::{EnvCommand, EnvPolicy};

fn bad(e: flow_stages::Error) -> Failure {
    Failure::BadInput(format!("error: {e}"))
}

/// `flow env value|sample|stats`.
pub fn env(cmd: EnvCommand) -> Outcome {
    match cmd {
        EnvCommand::Value {
            what:
                EnvPolicy {
                    env,
                    policy: p,
                    epsilon,
                },
            rollouts,
            seed,
        } => {
            let d = env;
            let v = match rollouts {
                Some(n) => {
                    let pol = flow_stages::sim::named_policy(d, p, epsilon).map_err(bad)?;
                    flow_stages::sim::rollout_value(d, &pol, n, seed).map_err(bad)?
                }
                None => flow_stages::sim::exact_value(d, p, epsilon).map_err(bad)?,
            };
            emit(&format!("{v}\n"));
        }
        EnvCommand::Sample {
            what:
                EnvPolicy {
                    env,
                    policy: p,
                    epsilon,
                },
            trajectories,
            seed,
            out,
        } => {
            let d = env;
            if trajectories == 0 {
                return Err(Failure::BadInput(
                    "error: --trajectories must be at least 1".into(),
                ));
            }
            let format = Format::for_domain(d).ok_or_else(|| {
                Failure::BadInput(format!("error: {} has no CSV format", d.name()))
            })?;
            let data = flow_stages::sim::sample(d, p, epsilon, trajectories, seed).map_err(bad)?;
            flow_stages::data::csv::write(&out, &data, format).map_err(bad)?;
            errln!(
                "wrote {} trajectories to {} ({})",
                data.trajectories.len(),
                out.display(),
                format.name()
            );
        }
        EnvCommand::Stats { file, format } => {
            let format = match format {
                Some(f) => f,
                None => guess_format(&file)?,
            };
            let data = flow_stages::data::csv::read(&file, format).map_err(bad)?;
            emit(&format!("{}\n", DatasetStats::of(&data)));
        }
    }
    Ok(crate::exit_code::OK)
}

/// The format from a file's header line.
fn guess_format(file: &std::path::Path) -> Result<Format, Failure> {
    let text = std::fs::read_to_string(file)
        .map_err(|e| Failure::BadInput(format!("error: {}: {e}", file.display())))?;
    let header = text.lines().next().unwrap_or_default();
    if header.contains("p_encourage") {
        Ok(Format::SsrTutorbot)
    } else if header.contains("glucose_state") {
        Ok(Format::SsrSepsisFull)
    } else if header.contains("hr_state") {
        Ok(Format::SsrSepsis)
    } else {
        Err(Failure::BadInput(format!(
            "error: {}: cannot tell the format from the header; pass --format",
            file.display()
        )))
    }
}
