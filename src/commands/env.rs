use flow_stages::data::csv::Format;
use flow_stages::data::{DatasetStats, DomainKind};
use flow_stages::sim::NamedPolicy;

use super::{Failure, Outcome, emit, errln};
use crate::cli::{EnvCommand, EnvName, EnvPolicy, NamedPolicyArg};

fn domain(e: EnvName) -> DomainKind {
    match e {
        EnvName::SepsisPomdp => DomainKind::SepsisPomdp,
        EnvName::SepsisMdp => DomainKind::SepsisMdp,
        EnvName::Tutorbot => DomainKind::Tutorbot,
        EnvName::Chain => DomainKind::Chain,
    }
}

fn policy(p: NamedPolicyArg) -> NamedPolicy {
    match p {
        NamedPolicyArg::Optimal => NamedPolicy::Optimal,
        NamedPolicyArg::Behavior => NamedPolicy::Behavior,
        NamedPolicyArg::Uniform => NamedPolicy::Uniform,
    }
}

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
            let d = domain(env);
            let v = match rollouts {
                Some(n) => {
                    let pol = flow_stages::sim::named_policy(d, policy(p), epsilon).map_err(bad)?;
                    flow_stages::sim::rollout_value(d, &pol, n, seed).map_err(bad)?
                }
                None if d == DomainKind::Tutorbot => {
                    return Err(Failure::BadInput(
                        "error: TutorBot has no exact model: pass --rollouts N".into(),
                    ));
                }
                None => flow_stages::sim::exact_value(d, policy(p), epsilon).map_err(bad)?,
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
            let d = domain(env);
            if trajectories == 0 {
                return Err(Failure::BadInput(
                    "error: --trajectories must be at least 1".into(),
                ));
            }
            let format = Format::for_domain(d).ok_or_else(|| {
                Failure::BadInput(format!("error: {} has no CSV format", d.name()))
            })?;
            let data =
                flow_stages::sim::sample(d, policy(p), epsilon, trajectories, seed).map_err(bad)?;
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
                Some(f) => Format::from_name(&f).ok_or_else(|| {
                    Failure::BadInput(format!("error: unknown format `{f}`, expected ssr-sepsis, ssr-sepsis-full or ssr-tutorbot"))
                })?,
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
