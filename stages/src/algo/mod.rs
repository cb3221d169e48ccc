//! The offline RL algorithms. Each file trains one algorithm family into a [`Policy`];
//! the registry below ([`AlgoConfig`]) names them, versions them and dispatches to them.
//!
//! Contract shared by every algorithm: `train(params, data, rng)` is a pure function of its
//! arguments (all randomness from `rng`, no threads inside), and for tabular domains it
//! returns a [`Policy::Table`] over every observation.
//!
//! # Adding an algorithm
//! Write `<name>.rs` with its hyperparameter struct (serde, `deny_unknown_fields`, the
//! paper's defaults, an [`Hyperparams`] impl for range checks) and its `train`, declare
//! the module (`mod <name>;`) and add one line to the `algorithms!` registry below, with
//! its pretraining (`pretrain`) if it starts from the shared softmax fit and its own
//! parameter defaults (`defaults`) if a name shares another's struct. The pipeline
//! schema, validation, keys, plan and reports pick it up; `dummy.rs`, registered in test
//! builds only, is the proof.
//!
//! # Versions
//! Each algorithm has its own implementation version, part of the key of every training
//! of that algorithm (`train` tasks are versioned `<stage>+<algo>.<version>`). Bump it
//! whenever the algorithm's output for the same data, parameters and seed changes: only
//! its own pairs are retrained.

mod bc;
mod bcq;
pub(crate) mod command;
pub mod d3rlpy;
#[cfg(test)]
mod dummy;
mod horizon;
pub(crate) mod hyperparams;
mod mbsqi;
mod mopo;
mod params;
mod pmdp;
mod pois;
pub mod pretrain;
mod q_export;
mod recipe;
mod softmax;
mod state_vae;

use rand_chacha::ChaCha20Rng;
use serde::{Deserialize, Serialize};

pub use bc::BcParams;
pub use bcq::BcqParams;
pub use command::{
    CommandContext, CommandOutcome, CommandParams, DepFile, MAX_DEP_BYTES, MAX_DEP_FILES,
    WrittenPolicy, check as check_command, dependency_files, kill_running_commands, train_command,
    train_command_episodes,
};
pub use horizon::HorizonParams;
pub use hyperparams::{
    Hyperparams, MAX_BATCH, MAX_ENSEMBLES, MAX_EPOCHS, MAX_ITERATIONS, MAX_LAYERS,
};
pub use mbsqi::MbsqiParams;
pub use mopo::MopoParams;
pub use pmdp::PmdpParams;
pub use pois::PoisParams;
pub use q_export::Export;
pub use recipe::Recipe;

use crate::data::{Dataset, Policy};
use crate::error::Result;
use crate::nn::Mlp;
pub use pretrain::{Pretraining, Targets};

/// Declares every algorithm: its enum variant (with the parameter type), the name users
/// write, optionally a `cfg` it is built under, its implementation version, optionally
/// its own parameter `defaults` (a `fn(&mut Map)` run on the parameter object before it
/// is decoded) and its `pretrain`ing (a `fn(&Params, seed) -> Pretraining`, for pairs
/// that start from the shared softmax fit), and the function that trains it.
macro_rules! algorithms {
    (@pretrain $p:ident, $seed:ident) => {{
        let _ = ($p, $seed);
        None
    }};
    (@pretrain $p:ident, $seed:ident, $pretrain:expr) => {
        Some(($pretrain)($p, $seed))
    };
    ($(
        $(#[$doc:meta])*
        $variant:ident($params:ty) = $name:literal $(, cfg($cfg:meta))?, version $version:literal
            $(, defaults $defaults:expr)? $(, pretrain $pretrain:expr)?, train $train:expr;
    )*) => {
        /// One algorithm with complete, checked hyperparameters: an AH pair. Serialised as
        /// `{"algo": NAME, ...parameters}`.
        #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
        #[serde(tag = "algo")]
        pub enum AlgoConfig {
            $( $(#[cfg($cfg)])? $(#[$doc])* #[serde(rename = $name)] $variant($params), )*
        }

        /// Every algorithm name users may write, in registry order.
        pub const ALGORITHMS: &[&str] = &[$( $(#[cfg($cfg)])? $name ),*];

        impl AlgoConfig {
            /// The name users write.
            pub fn name(&self) -> &'static str {
                match self { $( $(#[cfg($cfg)])? AlgoConfig::$variant(_) => $name, )* }
            }

            /// The algorithm's implementation version.
            pub fn version(&self) -> &'static str {
                match self { $( $(#[cfg($cfg)])? AlgoConfig::$variant(_) => $version, )* }
            }

            /// Whether the algorithm needs a tabular domain.
            pub fn tabular_only(&self) -> bool {
                match self {
                    $( $(#[cfg($cfg)])? AlgoConfig::$variant(_) =>
                        <$params as Hyperparams>::TABULAR_ONLY, )*
                }
            }

            /// Whether the algorithm trains on continuous-control episodes.
            pub fn continuous(&self) -> bool {
                match self {
                    $( $(#[cfg($cfg)])? AlgoConfig::$variant(_) =>
                        <$params as Hyperparams>::CONTINUOUS, )*
                }
            }

            /// Whether the algorithm trains on a gymnasium dataset ([`Hyperparams::GYMNASIUM`]).
            pub fn gymnasium(&self) -> bool {
                match self {
                    $( $(#[cfg($cfg)])? AlgoConfig::$variant(_) =>
                        <$params as Hyperparams>::GYMNASIUM, )*
                }
            }

            /// The parameters left out of the readable id ([`Hyperparams::ID_OMITS`]).
            pub(crate) fn id_omits(&self) -> &'static [&'static str] {
                match self {
                    $( $(#[cfg($cfg)])? AlgoConfig::$variant(_) =>
                        <$params as Hyperparams>::ID_OMITS, )*
                }
            }

            /// What the readable id ends with ([`Hyperparams::id_suffix`]).
            pub(crate) fn id_suffix(&self) -> String {
                match self {
                    $( $(#[cfg($cfg)])? AlgoConfig::$variant(p) => Hyperparams::id_suffix(p), )*
                }
            }

            /// The softmax fit this pair starts from, if any: a `pretrain` task of its
            /// own, shared by every pair with the same fit on the same subset (module
            /// [`pretrain`]). `seed` is the training's retrain seed (`TrainParams::seed`).
            pub fn pretraining(&self, seed: u32) -> Option<Pretraining> {
                match self {
                    $( $(#[cfg($cfg)])? AlgoConfig::$variant(p) =>
                        algorithms!(@pretrain p, seed $(, $pretrain)?), )*
                }
            }

            /// Decodes the parameter object of the algorithm named `name`, its own
            /// `defaults` filled in first. A wrong type names the parameter at fault (its
            /// first path segment), decoding the algorithm's own struct rather than the
            /// tagged enum, which forgets the path.
            fn decode(
                name: &str,
                mut params: serde_json::Map<String, serde_json::Value>,
            ) -> std::result::Result<AlgoConfig, crate::Error> {
                fn at<T: serde::de::DeserializeOwned>(
                    name: &str,
                    params: serde_json::Map<String, serde_json::Value>,
                ) -> std::result::Result<T, crate::Error> {
                    serde_path_to_error::deserialize(serde_json::Value::Object(params)).map_err(|e| {
                        let path = e.path().to_string();
                        let first = path.split(['.', '[']).next().unwrap_or_default();
                        crate::Error::Param {
                            field: if first.is_empty() { name.to_string() } else { first.to_string() },
                            msg: e.into_inner().to_string(),
                        }
                    })
                }
                match name {
                    $( $(#[cfg($cfg)])? $name => {
                        $( ($defaults)(&mut params); )?
                        at(name, params).map(AlgoConfig::$variant)
                    } )*
                    other => Err(crate::Error::Param {
                        field: other.to_string(),
                        msg: format!("unknown algorithm `{other}`, expected one of {}", ALGORITHMS.join(", ")),
                    }),
                }
            }

            /// Range checks of the hyperparameters.
            pub fn check(&self) -> Result<()> {
                match self { $( $(#[cfg($cfg)])? AlgoConfig::$variant(p) => Hyperparams::check(p), )* }
            }
        }

        /// Trains one AH pair on `data` from its fitted [`AlgoConfig::pretraining`]
        /// (`None` when it has none). `command` pairs need a [`CommandContext`] and go
        /// through [`train_command`]; passing one here is an error.
        pub fn train_from(
            cfg: &AlgoConfig,
            data: &Dataset,
            pretrained: Option<Mlp>,
            rng: &mut ChaCha20Rng,
        ) -> Result<Policy> {
            if cfg.pretraining(0).is_some() != pretrained.is_some() {
                return Err(crate::Error::Algo {
                    algo: cfg.name(),
                    msg: match pretrained {
                        Some(_) => "has no pretraining, but was given a pretrained network",
                        None => "starts from its pretrained network, and none was given",
                    }
                    .into(),
                });
            }
            match cfg {
                $( $(#[cfg($cfg)])? AlgoConfig::$variant(p) => ($train)(p, data, pretrained, rng), )*
            }
        }
    };
}

// `train` gets `(params, data, pretrained network, rng)`; the network is there exactly
// when the line has a `pretrain`, which `train_from` checks.
algorithms! {
    /// Behaviour cloning.
    Bc(BcParams) = "bc", version "3", pretrain bc::pretraining,
        train |p, d, g: Option<Mlp>, _| bc::train(p, d, g.expect("checked"));
    /// Discrete batch-constrained Q-learning.
    Bcq(BcqParams) = "bcq", version "3", pretrain bcq::pretraining,
        train |p, d, g: Option<Mlp>, r| bcq::train(p, d, g.expect("checked"), r);
    /// BCQ with state clipping.
    Mbsqi(MbsqiParams) = "mbsqi", version "4", pretrain mbsqi::pretraining,
        train |p, d, g: Option<Mlp>, r| mbsqi::train(p, d, g.expect("checked"), r);
    /// Policy optimisation through importance sampling.
    Pois(PoisParams) = "pois", version "2",
        train |p, d, _, r| pois::train(p, pois::Start::Random, d, r);
    /// BC initialisation, then POIS.
    BcPois(PoisParams) = "bc_pois", version "3", pretrain pois::bc_pretraining,
        train |p, d, g: Option<Mlp>, r| pois::train(p, pois::Start::Bc(g.expect("checked")), d, r);
    /// BC initialisation, then POIS on minibatches of trajectories.
    BcMiniPois(PoisParams) = "bc_mini_pois", version "3", defaults pois::mini_defaults,
        pretrain pois::bc_pretraining,
        train |p, d, g: Option<Mlp>, r| pois::train(p, pois::Start::Bc(g.expect("checked")), d, r);
    /// Pessimistic ensemble MDP.
    Pmdp(PmdpParams) = "pmdp", version "2", train |p, d, _, r| pmdp::train(p, d, r);
    /// Model-based offline policy optimisation.
    Mopo(MopoParams) = "mopo", version "1", train |p, d, _, r| mopo::train(p, d, r);
    /// Chain MDP horizon planner.
    Horizon(HorizonParams) = "horizon", version "1", train |p, d, _, r| horizon::train(p, d, r);
    /// External program.
    Command(CommandParams) = "command", version "1", train |p, d, _, r| refuse_command(p, d, r);
    /// d3rlpy's continuous BCQ (`d3rlpy.rs`), trained by the Python worker.
    D3rlpyBcq(d3rlpy::D3rlpyParams) = "d3rlpy-bcq", version "1", defaults d3rlpy::bcq_defaults,
        train d3rlpy::refuse;
    /// d3rlpy's CQL.
    D3rlpyCql(d3rlpy::D3rlpyParams) = "d3rlpy-cql", version "1", defaults d3rlpy::cql_defaults,
        train d3rlpy::refuse;
    /// d3rlpy's AWAC.
    D3rlpyAwac(d3rlpy::D3rlpyParams) = "d3rlpy-awac", version "1", defaults d3rlpy::awac_defaults,
        train d3rlpy::refuse;
    /// A test-only algorithm (`dummy.rs`): this line and its file are all it takes.
    Dummy(dummy::DummyParams) = "dummy", cfg(test), version "1", train dummy::train;
}

/// Trains one AH pair on `data` in one random stream: its pretraining, if any, is fitted
/// from `rng` first (benches and tests; a pipeline runs the fit as a task of its own and
/// calls [`train_from`]).
pub fn train(cfg: &AlgoConfig, data: &Dataset, rng: &mut ChaCha20Rng) -> Result<Policy> {
    let pretrained = cfg.pretraining(0).map(|p| p.fit(data, rng)).transpose()?;
    train_from(cfg, data, pretrained, rng)
}

/// `command` pairs run through [`train_command`], which needs a working directory.
fn refuse_command(_: &CommandParams, _: &Dataset, _: &mut ChaCha20Rng) -> Result<Policy> {
    Err(crate::Error::Algo {
        algo: "command",
        msg: "external commands need a working directory; use train_command".into(),
    })
}
