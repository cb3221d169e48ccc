//! Upper bounds on every size a pipeline file sets, checked when the file is loaded (exit
//! 2, nothing written) so that a typo like `trajectories: 1000000000000` is refused instead
//! of exhausting memory or running for ever. The README lists them; the algorithms' own
//! bounds (epochs, iterations, ensembles, layers, batch) are in `algo::hyperparams`.

/// Trajectories a simulated dataset may have.
pub const MAX_TRAJECTORIES: usize = 200_000;
/// RRS repeats.
pub const MAX_REPEATS: usize = 1_000;
/// Folds of one CV partition.
pub const MAX_FOLDS: usize = 100;
/// AH pairs one pipeline may expand to (the paper's largest grid has 540).
pub const MAX_AH_PAIRS: usize = 10_000;
/// BCa bootstrap resamples.
pub const MAX_RESAMPLES: usize = 100_000;
/// Rollouts of a rollout true value.
pub const MAX_ROLLOUTS: usize = 10_000_000;
/// Dataset replicates (`replicates`).
pub const MAX_REPLICATES: usize = 100;
/// All-data retrainings per AH pair (`retrain.seeds`).
pub const MAX_RETRAIN_SEEDS: usize = 100;
/// Draws of the figure procedure per method (`figure.draws`).
pub const MAX_DRAWS: usize = 100_000;
/// Length of a pipeline name (a folder name under `results/`).
pub const MAX_NAME_LEN: usize = 100;

/// `Err(message)` when `n` is above `max`.
pub fn at_most(what: &str, n: usize, max: usize) -> Result<(), String> {
    if n > max {
        Err(format!("{what} {n} is above the limit of {max}"))
    } else {
        Ok(())
    }
}
