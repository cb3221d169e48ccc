//! The estimator registry (`estimators!`): each estimator's name, version and terms, one
//! line each. The one entry point is [`contributions`](super::contributions).
//!
//! # Adding an estimator
//! Write `<name>.rs` with its `terms` (the per-trajectory quantities of a [`Terms`]
//! variant; `contributions.rs` turns them into the estimate and the bootstrap's resample
//! estimates), declare the module in `ope/mod.rs` and add one line to `estimators!`
//! below. The pipeline schema, keys, the error message's list of names and the reports
//! pick it up; `dummy.rs`, registered in test builds only, is the proof.

use super::config::OpeConfig;
use super::terms::Terms;
use super::weights::PolicyPass;
use super::{cwpdis, fqe, is, pdis, wdr, wis};
use crate::Result;
use crate::data::{Dataset, Policy};

/// Declares every estimator: its variant, the name users type, its implementation version
/// (part of the key of every evaluation with it: bump it when its estimates change, and
/// only its own evaluations rerun) and how its per-trajectory [`Terms`] follow from the
/// data, the policy, the policy's pass over the data and the configuration.
macro_rules! estimators {
    ($(
        $(#[$doc:meta])*
        $variant:ident = $name:literal $(, cfg($cfg:meta))?, version $version:literal,
            terms $terms:expr;
    )*) => {
        named! {
            /// An off-policy estimator, by the name users type.
            pub enum Estimator ("estimator") {
                $( $(#[$doc])* $variant = $name $(if $cfg)?, )*
            }
        }

        impl Estimator {
            /// The estimator's implementation version, part of the key of every
            /// evaluation with it: bump it when its estimates change, and only its own
            /// evaluations rerun.
            pub fn version(self) -> &'static str {
                match self { $( $(#[cfg($cfg)])? Estimator::$variant => $version, )* }
            }

            /// The estimator's per-trajectory terms of `policy`'s `pass` over `data`.
            pub(super) fn terms(
                self,
                data: &Dataset,
                policy: &Policy,
                pass: PolicyPass,
                cfg: &OpeConfig,
            ) -> Result<Terms> {
                match self {
                    $( $(#[cfg($cfg)])? Estimator::$variant =>
                        terms_of($terms, data, policy, pass, cfg), )*
                }
            }
        }
    };
}

/// Calls one registry line's `terms`, giving its closure its argument types.
fn terms_of(
    terms: impl FnOnce(&Dataset, &Policy, PolicyPass, &OpeConfig) -> Result<Terms>,
    data: &Dataset,
    policy: &Policy,
    pass: PolicyPass,
    cfg: &OpeConfig,
) -> Result<Terms> {
    terms(data, policy, pass, cfg)
}

estimators! {
    /// Trajectory-wise importance sampling.
    Is = "is", version "1", terms |_, _, pass, cfg| Ok(is::terms(&pass, cfg.gamma));
    /// Weighted (self-normalised) importance sampling; the paper's default.
    Wis = "wis", version "1", terms |_, _, pass, cfg| Ok(wis::terms(&pass, cfg.gamma));
    /// Per-decision importance sampling.
    Pdis = "pdis", version "1", terms |_, _, pass, cfg| Ok(pdis::terms(&pass, cfg.gamma));
    /// Consistent weighted per-decision importance sampling.
    Cwpdis = "cwpdis", version "1", terms |_, _, pass, cfg| Ok(cwpdis::terms(pass, cfg.gamma));
    /// Weighted per-decision doubly robust with an FQE model.
    Wdr = "wdr", version "1", terms wdr::terms;
    /// Fitted Q evaluation.
    Fqe = "fqe", version "1", terms |data, policy, pass, cfg| fqe::terms(data, policy, &pass, cfg);
    /// A test-only estimator (`dummy.rs`): this line and its file are all it takes.
    Dummy = "dummy", cfg(test), version "1", terms super::dummy::terms;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for &e in Estimator::ALL {
            assert_eq!(e.to_string().parse::<Estimator>().unwrap(), e);
        }
        assert!("WIS".parse::<Estimator>().is_err());
        assert_eq!(
            serde_json::to_string(&Estimator::Cwpdis).unwrap(),
            "\"cwpdis\""
        );
    }
}
