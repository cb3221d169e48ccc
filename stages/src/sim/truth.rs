//! Entry points for the command line (`flow env value|sample|stats`) and the pipeline's
//! truth stage: named policies, exact values, sampling and rollouts for every domain.

use super::{chain, sepsis, tutorbot};
use crate::data::{Dataset, DomainKind, Policy};
use crate::error::{Error, Result};

named! {
    /// A policy known by name.
    pub enum NamedPolicy ("policy") {
        /// Sepsis: the full-state optimal policy without noise (a 1440-row table). Chain:
        /// always up. TutorBot: the authors' near-optimal rule as a small network
        /// ([`tutorbot::near_optimal_policy`]).
        Optimal = "optimal",
        /// The optimal policy mixed with noise: `(1 - eps) * pi + eps / n_actions`. Sepsis:
        /// the full-state behaviour policy (1440 rows).
        NoisyOptimal = "noisy-optimal",
        /// The policy that generated the paper's data. Sepsis (both domains, as the shipped
        /// POMDP and full-state files hold the same trajectories): the marginalised optimal
        /// policy over the 144 observations with noise `eps`. TutorBot and chain: uniform.
        Behavior = "behavior",
        /// Uniform over actions.
        Uniform = "uniform",
        /// Sepsis only: always action 0.
        NoTreatment = "no-treatment",
    }
}

/// How a policy's true value is computed: `truth: exact | none | {rollouts: N}` in a
/// pipeline file, the same words in JSON.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Truth {
    /// Exact dynamic programming on the simulator's model.
    Exact,
    /// Mean return of N simulated episodes.
    Rollouts(usize),
    /// No true values (logged data of unknown origin).
    None,
}

/// Written by hand: YAML's externally tagged enums use `!tags`, but users write a map,
/// and an untagged enum would only say "did not match any variant".
impl<'de> serde::Deserialize<'de> for Truth {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = Truth;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("`exact`, `none` or `{rollouts: N}`")
            }
            fn visit_str<E: serde::de::Error>(self, s: &str) -> std::result::Result<Truth, E> {
                match s {
                    "exact" => Ok(Truth::Exact),
                    "none" => Ok(Truth::None),
                    other => Err(E::custom(format!(
                        "unknown truth `{other}`, expected `exact`, `none` or `{{rollouts: N}}`"
                    ))),
                }
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(
                self,
                mut m: A,
            ) -> std::result::Result<Truth, A::Error> {
                let mut n = None;
                while let Some(k) = m.next_key::<String>()? {
                    if k != "rollouts" {
                        return Err(serde::de::Error::unknown_field(&k, &["rollouts"]));
                    }
                    n = Some(m.next_value::<usize>()?);
                }
                match n {
                    Some(0) => Err(serde::de::Error::custom("rollouts must be positive")),
                    Some(n) => Ok(Truth::Rollouts(n)),
                    None => Err(serde::de::Error::missing_field("rollouts")),
                }
            }
        }
        d.deserialize_any(V)
    }
}

fn check_epsilon(epsilon: f64) -> Result<()> {
    if !(0.0..=1.0).contains(&epsilon) {
        return Err(Error::Param {
            field: "epsilon".into(),
            msg: format!("{epsilon} is outside [0, 1]"),
        });
    }
    Ok(())
}

fn unknown(env: DomainKind, policy: NamedPolicy) -> Error {
    Error::Param {
        field: "policy".into(),
        msg: format!("no `{}` policy for {}", policy.name(), env.name()),
    }
}

/// The named policy of a domain as a [`Policy`]. Shapes: Sepsis `Optimal`/`NoisyOptimal`
/// `(1440, 8)`, other Sepsis policies `(144, 8)`; chain `(6, 2)`; TutorBot `(1, 3)`
/// tables, or a 4-input network for TutorBot `Optimal`.
pub fn named_policy(env: DomainKind, policy: NamedPolicy, epsilon: f64) -> Result<Policy> {
    check_epsilon(epsilon)?;
    use NamedPolicy::*;
    match env {
        DomainKind::SepsisPomdp | DomainKind::SepsisMdp => Ok(match policy {
            Optimal => sepsis::full_state_behavior(0.0),
            NoisyOptimal => sepsis::full_state_behavior(epsilon),
            Behavior => sepsis::pomdp_behavior(epsilon),
            Uniform => Policy::uniform_table(sepsis::N_OBS, sepsis::N_ACTIONS),
            NoTreatment => sepsis::no_treatment(),
        }),
        DomainKind::Chain => match policy {
            Optimal | NoisyOptimal => {
                let eps = if policy == Optimal { 0.0 } else { epsilon };
                let Policy::Table {
                    n_obs,
                    n_actions,
                    probs,
                } = chain::optimal_policy()
                else {
                    unreachable!("chain::optimal_policy is a table")
                };
                let probs = probs
                    .iter()
                    .map(|p| (1.0 - eps) * p + eps / n_actions as f64)
                    .collect();
                Ok(Policy::Table {
                    n_obs,
                    n_actions,
                    probs,
                })
            }
            Behavior | Uniform => Ok(chain::uniform_policy()),
            NoTreatment => Err(unknown(env, policy)),
        },
        DomainKind::Tutorbot => match policy {
            Optimal => Ok(tutorbot::near_optimal_policy()),
            Behavior | Uniform => Ok(tutorbot::uniform_policy()),
            _ => Err(unknown(env, policy)),
        },
    }
}

/// Exact value of a named policy (Sepsis: 20 steps, undiscounted; chain: 6 steps;
/// TutorBot: one episode of 2 to 8 steps, by dynamic programming over its finite model).
pub fn exact_value(env: DomainKind, policy: NamedPolicy, epsilon: f64) -> Result<f64> {
    let p = named_policy(env, policy, epsilon)?;
    true_value(env, &p, Truth::Exact, 0)
}

/// `n` trajectories of the named policy, seeded (identical for any thread count).
pub fn sample(
    env: DomainKind,
    policy: NamedPolicy,
    epsilon: f64,
    n: usize,
    seed: u64,
) -> Result<Dataset> {
    let p = named_policy(env, policy, epsilon)?;
    match env {
        DomainKind::SepsisPomdp | DomainKind::SepsisMdp => sepsis::generate(env, &p, n, seed),
        DomainKind::Tutorbot => tutorbot::generate(&p, n, seed),
        DomainKind::Chain => chain::generate(&p, n, seed),
    }
}

/// Mean return of `n` simulated episodes of any policy of the domain, seeded.
pub fn rollout_value(env: DomainKind, policy: &Policy, n: usize, seed: u64) -> Result<f64> {
    if n == 0 {
        return Err(Error::Param {
            field: "rollouts".into(),
            msg: "need at least one rollout".into(),
        });
    }
    match env {
        DomainKind::SepsisPomdp | DomainKind::SepsisMdp => sepsis::rollout_value(policy, n, seed),
        DomainKind::Tutorbot => tutorbot::rollout_value(policy, n, seed),
        DomainKind::Chain => {
            let d = chain::generate(policy, n, seed)?;
            Ok(d.trajectories.iter().map(|t| t.ret()).sum::<f64>() / n as f64)
        }
    }
}

/// The true value of a trained policy for the pipeline's truth stage; `seed` only matters
/// for rollouts.
pub fn true_value(domain: DomainKind, policy: &Policy, truth: Truth, seed: u64) -> Result<f64> {
    match (truth, domain) {
        (Truth::Exact, DomainKind::SepsisPomdp | DomainKind::SepsisMdp) => {
            sepsis::exact_value(policy)
        }
        (Truth::Exact, DomainKind::Chain) => chain::exact_value(policy),
        (Truth::Exact, DomainKind::Tutorbot) => tutorbot::exact_value(policy),
        (Truth::Rollouts(n), _) => rollout_value(domain, policy, n, seed),
        (Truth::None, _) => Err(Error::Param {
            field: "truth".into(),
            msg: "`none` has no value".into(),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn named_values_and_errors() {
        let v = exact_value(DomainKind::SepsisPomdp, NamedPolicy::NoisyOptimal, 0.05).unwrap();
        assert!((v - 0.324).abs() < 0.0015);
        let v = exact_value(DomainKind::SepsisMdp, NamedPolicy::NoTreatment, 0.05).unwrap();
        assert!((v + 0.809).abs() < 0.0015);
        let v = exact_value(DomainKind::Chain, NamedPolicy::Optimal, 0.0).unwrap();
        assert!((v - 201.0 - 1.0 / 6.0).abs() < 1e-9);
        // TutorBot's exact values (issue 24): its uniform behaviour and the near-optimal
        // rule, about the paper's 1.246 and 1.43 (`tutorbot`'s tests check them against
        // rollouts).
        let u = exact_value(DomainKind::Tutorbot, NamedPolicy::Uniform, 0.0).unwrap();
        let o = exact_value(DomainKind::Tutorbot, NamedPolicy::Optimal, 0.0).unwrap();
        assert!(
            (u - 1.246).abs() < 0.15 && (o - 1.43).abs() < 0.1,
            "{u} {o}"
        );
        assert!(named_policy(DomainKind::Tutorbot, NamedPolicy::NoisyOptimal, 0.0).is_err());
        assert!(named_policy(DomainKind::Tutorbot, NamedPolicy::Optimal, 0.0).is_ok());
        assert!(named_policy(DomainKind::SepsisPomdp, NamedPolicy::Behavior, 1.5).is_err());
        assert_eq!(
            NamedPolicy::from_name("no-treatment"),
            Some(NamedPolicy::NoTreatment)
        );
        let t = serde_json::to_string(&Truth::Rollouts(5)).unwrap();
        assert_eq!(
            serde_json::from_str::<Truth>(&t).unwrap(),
            Truth::Rollouts(5)
        );
    }

    #[test]
    fn sampling_and_rollouts_for_every_domain() {
        for env in [
            DomainKind::SepsisPomdp,
            DomainKind::SepsisMdp,
            DomainKind::Tutorbot,
            DomainKind::Chain,
        ] {
            let d = sample(env, NamedPolicy::Behavior, 0.05, 50, 3).unwrap();
            assert_eq!(d.trajectories.len(), 50);
            assert_eq!(d.domain, env);
            assert_eq!(d, sample(env, NamedPolicy::Behavior, 0.05, 50, 3).unwrap());
            let p = named_policy(env, NamedPolicy::Uniform, 0.0).unwrap();
            let v = true_value(env, &p, Truth::Rollouts(200), 1).unwrap();
            assert!(v.is_finite());
        }
        let p = named_policy(DomainKind::Tutorbot, NamedPolicy::Uniform, 0.0).unwrap();
        let exact = true_value(DomainKind::Tutorbot, &p, Truth::Exact, 0).unwrap();
        assert_eq!(
            exact,
            true_value(DomainKind::Tutorbot, &p, Truth::Exact, 9).unwrap()
        );
    }

    /// Generation speed, printed (no assertion on wall time).
    #[test]
    fn time_5000_sepsis_trajectories() {
        let p = sepsis::pomdp_behavior(0.05); // builds and caches the model and policy
        let t0 = std::time::Instant::now();
        let d = sepsis::generate(DomainKind::SepsisPomdp, &p, 5000, 1).unwrap();
        println!(
            "5000 sepsis trajectories ({} steps) in {:?}",
            d.transitions(),
            t0.elapsed()
        );
        let t0 = std::time::Instant::now();
        let m = sepsis::SepsisModel::build();
        let pi = sepsis::policy_iteration(&m);
        println!(
            "model ({} transitions) + policy iteration in {:?}",
            m.nnz(),
            t0.elapsed()
        );
        assert_eq!(pi.0.as_slice(), sepsis::optimal_actions());
    }

    #[test]
    fn truth_reads_yaml_and_round_trips_json() {
        for (yaml, t) in [
            ("exact", Truth::Exact),
            ("none", Truth::None),
            ("{rollouts: 7}", Truth::Rollouts(7)),
        ] {
            let v: Truth = serde_norway::from_str(yaml).unwrap();
            assert_eq!(v, t);
            let j = serde_json::to_string(&t).unwrap();
            assert_eq!(serde_json::from_str::<Truth>(&j).unwrap(), t);
        }
        assert!(serde_norway::from_str::<Truth>("{rollouts: 0}").is_err());
    }
}
