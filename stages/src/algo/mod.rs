//! The offline RL algorithms. Each file trains one algorithm family into a [`Policy`];
//! [`train`] dispatches on the [`AlgoConfig`].
//!
//! Contract shared by every algorithm: `train(params, data, rng)` is a pure function of its
//! arguments (all randomness from `rng`, no threads inside), and for tabular domains it
//! returns a [`Policy::Table`] over every observation.

mod bc;
mod bcq;
mod command;
mod horizon;
mod mbsqi;
mod mopo;
mod params;
mod pmdp;
mod pois;

use rand_chacha::ChaCha20Rng;

pub use command::{
    CommandContext, CommandOutcome, DepFile, MAX_DEP_BYTES, MAX_DEP_FILES, check as check_command,
    dependency_files, kill_running_commands, train_command,
};
pub use params::{
    ALGORITHMS, AlgoConfig, BcParams, BcqParams, CommandParams, HorizonParams, MbsqiParams,
    MopoParams, PmdpParams, PoisParams,
};

use crate::data::{Dataset, Policy};
use crate::error::Result;

/// Trains one AH pair on `data`. `command` pairs need a [`CommandContext`] and go through
/// [`train_command`]; passing one here is an error.
pub fn train(cfg: &AlgoConfig, data: &Dataset, rng: &mut ChaCha20Rng) -> Result<Policy> {
    match cfg {
        AlgoConfig::Bc(p) => bc::train(p, data, rng),
        AlgoConfig::Bcq(p) => bcq::train(p, data, rng),
        AlgoConfig::Mbsqi(p) => mbsqi::train(p, data, rng),
        AlgoConfig::Pois(p) => pois::train(p, pois::Init::Random, data, rng),
        AlgoConfig::BcPois(p) | AlgoConfig::BcMiniPois(p) => {
            pois::train(p, pois::Init::Bc, data, rng)
        }
        AlgoConfig::Pmdp(p) => pmdp::train(p, data, rng),
        AlgoConfig::Mopo(p) => mopo::train(p, data, rng),
        AlgoConfig::Horizon(p) => horizon::train(p, data, rng),
        AlgoConfig::Command(_) => Err(crate::Error::Algo {
            algo: "command",
            msg: "external commands need a working directory; use train_command".into(),
        }),
    }
}
