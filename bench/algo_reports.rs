//! Exact Sepsis-POMDP values of P-MDP and MOPO policies over their grids on behaviour data
//! (N = 1000 and 5000, data seed 5): a report of what the implementations give, read when
//! their module docs were written, not a check and never used to choose an implementation.
//! They were `#[ignore]` tests beside the algorithms until issue 22 moved them here.
//!
//! Run (release profile, from the workspace root):
//!
//! ```text
//! cargo bench -p flow-stages --bench algo_reports -- [pmdp] [mopo]
//! ```

use std::error::Error as StdError;

use flow_stages::algo::{AlgoConfig, train};
use flow_stages::data::{DomainKind, Policy};
use flow_stages::sim::sepsis::{HORIZON, SepsisModel, exact_outcomes, full_state_table};
use flow_stages::sim::{NamedPolicy, Truth, named_policy, sample, true_value};
use rand::SeedableRng;
use rand_chacha::ChaCha20Rng;
use serde_json::{Map, Value, json};

type Res<T> = Result<T, Box<dyn StdError>>;

fn config(algo: &str, params: Value) -> Res<AlgoConfig> {
    let map: Map<String, Value> = params.as_object().cloned().ok_or("params")?;
    Ok(AlgoConfig::from_params(algo, &map)?)
}

fn exact(policy: &Policy) -> Res<f64> {
    Ok(true_value(
        DomainKind::SepsisPomdp,
        policy,
        Truth::Exact,
        0,
    )?)
}

/// The exact value with the death and discharge rates and the mean length behind it.
fn outcomes(policy: &Policy) -> Res<String> {
    let table = full_state_table(policy)?;
    let (death, discharge, len) = exact_outcomes(SepsisModel::cached(), &table, HORIZON);
    Ok(format!(
        "{:.3} (death {death:.3}, discharge {discharge:.3}, length {len:.1})",
        discharge - death
    ))
}

fn pmdp() -> Res<()> {
    for n in [1000usize, 5000] {
        let data = sample(DomainKind::SepsisPomdp, NamedPolicy::Behavior, 0.05, n, 5)?;
        for iterations in [1000, 5000, 10000] {
            for beta in [0.0, 0.1, 0.5] {
                let mut line = format!("pmdp N={n} iterations {iterations} beta {beta}:");
                for ensembles in [3, 5, 7] {
                    for temperature in [0.05, 0.1, 0.2] {
                        let cfg = config(
                            "pmdp",
                            json!({"iterations": iterations, "beta": beta,
                                   "ensembles": ensembles, "temperature": temperature}),
                        )?;
                        let pol = train(&cfg, &data, &mut ChaCha20Rng::seed_from_u64(1))?;
                        line += &format!(" {:.3}", exact(&pol)?);
                    }
                    line += " |";
                }
                println!("{line}");
            }
        }
    }
    Ok(())
}

fn mopo() -> Res<()> {
    for n in [1000usize, 5000] {
        let data = sample(DomainKind::SepsisPomdp, NamedPolicy::Behavior, 0.05, n, 5)?;
        for lambda in [0.0, 0.1, 0.3, 1.0] {
            let cfg = config("mopo", json!({"lambda": lambda, "iterations": 2000}))?;
            let pol = train(&cfg, &data, &mut ChaCha20Rng::seed_from_u64(1))?;
            println!("mopo N={n} lambda {lambda}: {}", outcomes(&pol)?);
        }
    }
    Ok(())
}

fn main() -> Res<()> {
    let which: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    let all = which.is_empty();
    let behaviour = named_policy(DomainKind::SepsisPomdp, NamedPolicy::Behavior, 0.05)?;
    println!("behaviour {}", outcomes(&behaviour)?);
    if all || which.iter().any(|w| w == "pmdp") {
        pmdp()?;
    }
    if all || which.iter().any(|w| w == "mopo") {
        mopo()?;
    }
    Ok(())
}
