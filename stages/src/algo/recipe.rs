//! `recipe: paper | authors` of the BC and POIS families (issue 24, the Sepsis level gap):
//! train as the paper's text says, or as the authors' public code does.
//!
//! Two places where the authors' code (StanfordAI4HI/Split-select-retrain,
//! pois/sepsis_offline_pg.py) and the paper's text disagree:
//! - **The safety threshold.** The paper's BC objective masks actions with
//!   `pi_b(a|s) < alpha` out of the target. The code computes that mask
//!   (`compute_is_weights_for_nn_policy`'s `gr_mask`) and never uses it: `bc_train_policy`
//!   fits the raw behaviour probabilities, the importance weights use the raw `pi_b` and an
//!   unrestricted softmax, and `save_policy_to_csv` exports the unmasked softmax. So under
//!   `authors` the pair's `safety` changes nothing: every training runs at safety 0 (the
//!   pair keeps its `safety` value, so the grid's pairs and their count are the paper's;
//!   pairs that differ only in it train identically and share their BC fit). One residual
//!   difference: flow's softmax at safety 0 still leaves out actions the behaviour row
//!   gives probability exactly 0, which Sepsis' epsilon-noised and TutorBot's uniform
//!   behaviour never do.
//! - **The POIS objective.** The paper's text: `WIS - lambda / ESS` (flow's `paper`, weights
//!   clipped to `[1e-16, 1e3]`). The code's `minibatch_offpolicy_pg_training` (BC +
//!   mini-POIS) maximises the clipped, unnormalised IS estimate `sum_i w_i G_i / n` with
//!   weights clipped to `[1e-16, 1e2]`, minus `lambda / sqrt(ESS)` with `ESS = (sum w)^2 /
//!   sum w^2`; its full-batch `offpolicy_pg_training` (POIS, BC + POIS) maximises the
//!   `train_ope_method` it is given minus the same `lambda / sqrt(ESS)`. The only
//!   `train_ope_method` the public code passes is `wis_ope` (clip `1e3`; the sweep driver
//!   that ran the paper's grid is not public), so `authors` uses WIS there.
//!
//! The default (`paper`) is left out of the serialised parameters, hence out of every key:
//! no existing training changed.

use serde::{Deserialize, Serialize};

/// Which description a BC- or POIS-family pair is trained by.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Recipe {
    /// The paper's text (appendix "Sepsis-POMDP and Sepsis-MDP Experiment Details").
    #[default]
    Paper,
    /// The authors' public code.
    Authors,
}

impl Recipe {
    /// Whether this is the default (left out of the serialised parameters).
    pub(crate) fn is_paper(&self) -> bool {
        *self == Recipe::Paper
    }

    /// The safety threshold the training applies: the pair's own under the paper's text,
    /// 0 under the authors' code, which computes the mask and never applies it.
    pub(crate) fn safety(&self, safety: f64) -> f64 {
        match self {
            Recipe::Paper => safety,
            Recipe::Authors => 0.0,
        }
    }

    /// The POIS objective of a pair with penalty weight `lambda`, trained on the whole
    /// training set per step (`full_batch`) or on minibatches of trajectories.
    pub(crate) fn objective(&self, lambda: f64, full_batch: bool) -> Form {
        match (self, full_batch) {
            (Recipe::Paper, _) => Form {
                estimate: Estimate::Wis,
                penalty: Penalty::InverseEss,
                cap: 1e3,
                lambda,
            },
            (Recipe::Authors, true) => Form {
                estimate: Estimate::Wis,
                penalty: Penalty::InverseSqrtEss,
                cap: 1e3,
                lambda,
            },
            (Recipe::Authors, false) => Form {
                estimate: Estimate::Is,
                penalty: Penalty::InverseSqrtEss,
                cap: 1e2,
                lambda,
            },
        }
    }
}

/// The POIS objective `J = estimate - penalty` ([`super::pois::objective`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Form {
    /// The value estimate maximised.
    pub estimate: Estimate,
    /// What the effective sample size costs.
    pub penalty: Penalty,
    /// Upper clip of the cumulative importance weights (the lower is `1e-16`).
    pub cap: f64,
    /// The penalty's weight (`ess_penalty`).
    pub lambda: f64,
}

/// The importance-sampling estimate of the batch's return.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Estimate {
    /// `sum w G / sum w`.
    Wis,
    /// `sum w G / n`.
    Is,
}

/// The cost of a small effective sample size `ESS = (sum w)^2 / sum w^2`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Penalty {
    /// `lambda / ESS` (the paper).
    InverseEss,
    /// `lambda / sqrt(ESS)` (the authors' code).
    InverseSqrtEss,
}

impl Form {
    /// `(J, dJ/dw)` of weights `w` (clipped already) and returns `g`, both per trajectory;
    /// `None` when every weight is 0. The `paper` form's arithmetic is exactly that of
    /// POIS version 2, so its trainings kept their bits.
    pub(crate) fn value_and_slopes(
        &self,
        w: &[f64],
        g: &[f64],
        slopes: &mut Vec<f64>,
    ) -> Option<f64> {
        let s1: f64 = w.iter().sum();
        let s2: f64 = w.iter().map(|w| w * w).sum();
        slopes.clear();
        if s1 <= 0.0 {
            return None;
        }
        let n = w.len() as f64;
        let weighted: f64 = w.iter().zip(g).map(|(w, g)| w * g).sum();
        let v = match self.estimate {
            Estimate::Wis => weighted / s1,
            Estimate::Is => weighted / n,
        };
        let lambda = self.lambda;
        let j = match self.penalty {
            Penalty::InverseEss => v - lambda * s2 / (s1 * s1),
            Penalty::InverseSqrtEss => v - lambda * s2.sqrt() / s1,
        };
        for (&wi, &gi) in w.iter().zip(g) {
            let dv = match self.estimate {
                Estimate::Wis => (gi - v) / s1,
                Estimate::Is => gi / n,
            };
            let dp = match self.penalty {
                Penalty::InverseEss => lambda * (2.0 * wi / (s1 * s1) - 2.0 * s2 / (s1 * s1 * s1)),
                Penalty::InverseSqrtEss => {
                    let r = s2.sqrt();
                    lambda * (wi / (r * s1) - r / (s1 * s1))
                }
            };
            slopes.push(dv - dp);
        }
        Some(j)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slopes_match_finite_differences_for_every_form() {
        let w = [0.5, 2.0, 0.0, 1.25];
        let g = [1.0, -1.0, 1.0, 0.25];
        for recipe in [Recipe::Paper, Recipe::Authors] {
            for full in [true, false] {
                let form = recipe.objective(0.3, full);
                let mut slopes = Vec::new();
                form.value_and_slopes(&w, &g, &mut slopes).unwrap();
                for k in 0..w.len() {
                    let (mut up, mut down) = (w, w);
                    up[k] += 1e-6;
                    down[k] -= 1e-6;
                    let mut tmp = Vec::new();
                    let ju = form.value_and_slopes(&up, &g, &mut tmp).unwrap();
                    let jd = form.value_and_slopes(&down, &g, &mut tmp).unwrap();
                    let fd = (ju - jd) / 2e-6;
                    assert!(
                        (fd - slopes[k]).abs() < 1e-7,
                        "{form:?} w{k}: {fd} vs {}",
                        slopes[k]
                    );
                }
            }
        }
    }

    #[test]
    fn the_authors_forms_are_their_codes_numbers() {
        // Two trajectories of weight 1 and 3, returns 1 and -1.
        let (w, g) = ([1.0, 3.0], [1.0, -1.0]);
        let mut s = Vec::new();
        // Minibatch: IS = (1 - 3) / 2 = -1; ESS = 16 / 10; J = -1 - 0.5 / sqrt(1.6).
        let j = Recipe::Authors
            .objective(0.5, false)
            .value_and_slopes(&w, &g, &mut s);
        assert!((j.unwrap() - (-1.0 - 0.5 / 1.6f64.sqrt())).abs() < 1e-15);
        // Full batch: WIS = -2 / 4 = -0.5; same penalty.
        let j = Recipe::Authors
            .objective(0.5, true)
            .value_and_slopes(&w, &g, &mut s);
        assert!((j.unwrap() - (-0.5 - 0.5 / 1.6f64.sqrt())).abs() < 1e-15);
        // The paper: WIS - lambda / ESS.
        let j = Recipe::Paper
            .objective(0.5, false)
            .value_and_slopes(&w, &g, &mut s);
        assert!((j.unwrap() - (-0.5 - 0.5 / 1.6)).abs() < 1e-15);
        assert_eq!(Recipe::Authors.objective(0.5, false).cap, 1e2);
        assert_eq!(Recipe::Authors.safety(0.05), 0.0);
        assert_eq!(Recipe::Paper.safety(0.05), 0.05);
        assert!(Recipe::default().is_paper());
    }
}
