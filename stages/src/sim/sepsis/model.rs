//! The exact sparse transition model of the Sepsis simulator, enumerated from the rules.

use std::sync::OnceLock;

use super::dynamics::enumerate_step;
use super::state::{Action, N_ACTIONS, N_FULL, State, initial_distribution};

/// `P(s' | s, a)` for every full state and action in compressed rows, plus the reward of
/// every state and the initial distribution.
#[derive(Debug, Clone)]
pub struct SepsisModel {
    /// Row `s * 8 + a` spans `next[offsets[row]..offsets[row + 1]]`; length `1440 * 8 + 1`.
    offsets: Vec<usize>,
    /// Next full-state indices, sorted within a row.
    next: Vec<u32>,
    /// Probabilities matching `next`; each row sums to 1.
    prob: Vec<f64>,
    /// Reward of arriving in each full state, length 1440.
    pub reward: Vec<f64>,
    /// Initial distribution over full states (absorbing draws rejected), length 1440.
    pub initial: Vec<f64>,
}

impl SepsisModel {
    /// Enumerates the model (about 11,520 rows; a few milliseconds in release).
    pub fn build() -> SepsisModel {
        let mut offsets = Vec::with_capacity(N_FULL * N_ACTIONS + 1);
        let mut next = Vec::new();
        let mut prob = Vec::new();
        offsets.push(0);
        for s in 0..N_FULL {
            let st = State::from_full(s);
            for a in 0..N_ACTIONS {
                for (j, p) in enumerate_step(&st, Action::from_index(a)) {
                    next.push(j as u32);
                    prob.push(p);
                }
                offsets.push(next.len());
            }
        }
        SepsisModel {
            offsets,
            next,
            prob,
            reward: (0..N_FULL).map(|s| State::from_full(s).reward()).collect(),
            initial: initial_distribution(),
        }
    }

    /// The model built once per process.
    pub fn cached() -> &'static SepsisModel {
        static MODEL: OnceLock<SepsisModel> = OnceLock::new();
        MODEL.get_or_init(SepsisModel::build)
    }

    /// `(next states, probabilities)` of full state `s` under action `a`.
    pub fn row(&self, s: usize, a: usize) -> (&[u32], &[f64]) {
        let r = s * N_ACTIONS + a;
        let (lo, hi) = (self.offsets[r], self.offsets[r + 1]);
        (&self.next[lo..hi], &self.prob[lo..hi])
    }

    /// Number of stored non-zero transitions.
    pub fn nnz(&self) -> usize {
        self.next.len()
    }

    /// True if arriving in `s` ends an episode (death or discharge).
    pub fn is_terminal(&self, s: usize) -> bool {
        self.reward[s] != 0.0
    }
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;
    use rand_chacha::ChaCha20Rng;

    use super::*;
    use crate::sim::sepsis::dynamics::{RngDraw, step};

    /// Monte-Carlo step frequencies agree with the exact rows: for a spread of (s, a),
    /// 20,000 draws each, every outcome's count lies within 5 binomial standard errors
    /// (plus one count), and no outcome outside the exact support appears.
    #[test]
    fn monte_carlo_frequencies_match_exact_model() {
        let m = SepsisModel::cached();
        let mut rng = ChaCha20Rng::seed_from_u64(7);
        let n = 20_000usize;
        for s in (0..N_FULL).step_by(37) {
            let st = State::from_full(s);
            for a in 0..N_ACTIONS {
                let (next, prob) = m.row(s, a);
                let mut counts = vec![0usize; next.len()];
                for _ in 0..n {
                    let j = step(&st, Action::from_index(a), &mut RngDraw(&mut rng)).full_index();
                    let k = next
                        .iter()
                        .position(|&x| x as usize == j)
                        .unwrap_or_else(|| panic!("outcome {j} of ({s},{a}) not in model"));
                    counts[k] += 1;
                }
                for (c, p) in counts.iter().zip(prob) {
                    let se = (n as f64 * p * (1.0 - p)).sqrt();
                    let diff = (*c as f64 - n as f64 * p).abs();
                    assert!(
                        diff <= 5.0 * se + 1.0,
                        "({s},{a}): count {c}, expected {}",
                        n as f64 * p
                    );
                }
            }
        }
    }

    #[test]
    fn model_rows_are_distributions() {
        let m = SepsisModel::cached();
        for s in 0..N_FULL {
            for a in 0..N_ACTIONS {
                let (_, p) = m.row(s, a);
                assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-12);
            }
        }
        assert!(m.nnz() > N_FULL * N_ACTIONS);
    }
}
