//! Batch Value-Function Tournament (BVFT; Xie and Jiang 2021) over FQE Q-functions, as
//! the paper's appendix and the authors' `ope/BVFT.py` (StanfordAI4HI/Split-select-retrain)
//! define it, and the FQE grid that feeds it (Zhang and Jiang 2021, "BVFT-FQE").
//!
//! **Candidates.** A candidate is a Q-function on the logged transitions `t` of one dataset:
//! `q[t] = Q(s_t, a_t)` and its backup `y[t] = r_t + gamma max_a' Q(s_{t+1}, a')`, with
//! `y[t] = r_t` at a trajectory's last step (the authors' `r_plus_vfsp`: the max backup of
//! their tabular and Sepsis code, for Q-functions from FQE too).
//!
//! **Discretisation** at resolution `eps`, as the authors' `discretize`: over all
//! candidates of one tournament, `vmin`/`vmax` are the least and greatest `q`; there are
//! `nb = floor((vmax - vmin) / eps) + 1` edges `linspace(vmin, vmax, nb)`, and `q[t]` falls
//! in bin `#{edges < q[t]}` (`np.digitize(.., right=True)`).
//!
//! **Loss.** For candidates `i`, `j`, the transitions are grouped by the pair of bins
//! `(bin_i(t), bin_j(t))`; within each group the backup `y_i` is replaced by its mean
//! (the projection onto the piecewise-constant class), and
//! `E(i; j) = sqrt(mean_t (q_i[t] - mean_group(y_i)[t])^2)` (`compute_loss`; the same
//! grouping gives `E(j; i)`). The loss of `i` at `eps` is `max_j E(i; j)` over every `j`,
//! itself included; its final loss is the minimum over the resolutions
//! (`get_bvft_ranking`). The least final loss is the best candidate.
//!
//! **FQE grid.** [`FqeVariant`]s are settings of flow's FQE (`fqe.rs`: a tabular table or
//! linear FQE, swept `iterations` times, ridge `ridge`). The first of [`default_variants`]
//! is flow's FQE estimator itself (the "optimal FQE" that one-split, CV and RRS use).
//!
//! **Differences from the authors' code** (read for facts; also in `docs/reproduction.md`):
//! - Their Q-functions come from a neural FQE (`ope/fqe.py`: two GELU layers of 128, Adam
//!   at 3e-4, Polyak 0.005, smooth-L1, trained on transitions whose actions are replaced by
//!   `argmax pi(s)`, with a max target); flow's are its own FQE (an exact tabular sweep of
//!   `sum_a' pi(a'|s') Q(s', a')` targets, or linear FQE on TutorBot's features).
//! - Their Sepsis FQE grid is not public (the paper: F = 5 in its cost table, 4 settings
//!   on Hopper, 8 neural variants in its sensitivity table). A converged tabular FQE has no
//!   hyperparameter, so flow's grid is the number of sweeps (200, 2, 5, 10).
//! - Their Sepsis backup hard-codes `gamma = 0.99`; flow uses its FQE's discount (1: the
//!   paper's returns are undiscounted).
//! - The max runs over every action, as theirs; a tabular FQE keeps `Q = 0` for pairs the
//!   data never logged, where their network extrapolates some value.
//! - Strategy 2 scores a policy by flow's FQE estimate `mean V(s_0)` of the winning
//!   setting; theirs (`get_q_values_per_traj`) by `Q(s_0, argmax pi(s_0))`.
//! - Ties: equal losses (pairs that learned the same policy) are drawn by the select
//!   stage's stream; their `np.argsort` takes the lowest index.
//!
//! Shapes: every candidate of a tournament holds one value per transition of the same
//! dataset, in trajectory-then-step order.

use serde::{Deserialize, Serialize};

use super::OpeConfig;
use super::fqe::{self, QModel};
use crate::data::{Dataset, Policy};
use crate::{Error, Result};

/// The paper's grid of discretisation resolutions (appendix "Batch Value Function
/// Tournament"): `[0.1, 0.2, 0.5, 0.7, 1.0, 3.0, 10.0]`.
pub(crate) const RESOLUTIONS: [f64; 7] = [0.1, 0.2, 0.5, 0.7, 1.0, 3.0, 10.0];

/// More bins than this at one resolution is an error (a candidate of enormous range).
const MAX_BINS: usize = 1 << 24;

/// One setting of flow's FQE.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct FqeVariant {
    /// Maximum sweeps (`OpeConfig::fqe_iterations`).
    pub iterations: usize,
    /// Ridge of linear FQE (`OpeConfig::fqe_ridge`; no effect on a table).
    pub ridge: f64,
}

impl FqeVariant {
    /// The estimators' settings with this variant's sweeps and ridge.
    pub(crate) fn config(self) -> OpeConfig {
        OpeConfig {
            fqe_iterations: self.iterations,
            fqe_ridge: self.ridge,
            ..OpeConfig::default()
        }
    }
}

/// The FQE grid of `bvft-pi-plus-fqe`: flow's FQE (200 sweeps, ridge 1e-3) first, then
/// the same FQE stopped after 2, 5 and 10 sweeps. Four settings, as the paper's Hopper
/// experiment ("4 FQE hyperparameters"); the authors' Sepsis grid is not public.
pub(crate) fn default_variants() -> Vec<FqeVariant> {
    let d = OpeConfig::default();
    [d.fqe_iterations, 2, 5, 10]
        .into_iter()
        .map(|iterations| FqeVariant {
            iterations,
            ridge: d.fqe_ridge,
        })
        .collect()
}

/// One FQE fit of a policy: the model and its estimate (mean over trajectories of
/// `V(s_0) = sum_a pi(a|s_0) Q(s_0, a)`, flow's FQE estimate).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct FqeFit {
    /// The fitted Q-function.
    pub model: QModel,
    /// Its estimate of the policy's value on the data it was fitted on.
    pub estimate: f64,
}

/// Fits FQE of `policy` on `data` once per variant, in order.
pub(crate) fn fit_variants(
    data: &Dataset,
    policy: &Policy,
    variants: &[FqeVariant],
) -> Result<Vec<FqeFit>> {
    let base = OpeConfig::default();
    let pass = super::weights::policy_pass(data, policy, base.clip)?;
    variants
        .iter()
        .map(|v| {
            let cfg = v.config();
            cfg.validate()?;
            let model = fqe::fit(data, policy, &pass, &cfg)?;
            let (_, vs) = fqe::step_values(data, &pass, &model);
            let estimate = vs.iter().map(|v| v[0]).sum::<f64>() / vs.len() as f64;
            Ok(FqeFit { model, estimate })
        })
        .collect()
}

/// A Q-function on a dataset's transitions: `q[t] = Q(s_t, a_t)` and the max backup `y[t]`.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Candidate {
    /// `Q(s_t, a_t)`.
    pub q: Vec<f64>,
    /// `r_t + gamma max_a' Q(s_{t+1}, a')`; `r_t` at a trajectory's last step.
    pub backup: Vec<f64>,
}

/// `model` on every transition of `data`, with discount `gamma`.
pub(crate) fn candidate(data: &Dataset, model: &QModel, gamma: f64) -> Result<Candidate> {
    let na = data.n_actions();
    if model.n_actions() != na {
        return Err(Error::ShapeMismatch {
            what: "bvft candidate",
            expected: format!("{na} actions"),
            got: format!("{} actions", model.n_actions()),
        });
    }
    let n = data.transitions();
    let (mut q, mut backup) = (Vec::with_capacity(n), Vec::with_capacity(n));
    let mut buf = vec![0.0; na];
    for traj in &data.trajectories {
        for (t, s) in traj.steps.iter().enumerate() {
            model.check(s.obs, &s.features)?;
            model.q_into(s.obs, &s.features, &mut buf);
            q.push(buf[s.action as usize]);
            let mut y = s.reward;
            if let Some(s2) = traj.steps.get(t + 1) {
                model.check(s2.obs, &s2.features)?;
                model.q_into(s2.obs, &s2.features, &mut buf);
                y += gamma * buf.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            }
            backup.push(y);
        }
    }
    Ok(Candidate { q, backup })
}

/// Each candidate's bin at one resolution, as dense ranks: `rank[t]` in `0..distinct`.
struct Binned {
    rank: Vec<u32>,
    distinct: usize,
}

/// `linspace(vmin, vmax, nb)` as numpy computes it: `k * step + vmin`, the last edge `vmax`.
fn edges(vmin: f64, vmax: f64, nb: usize) -> Vec<f64> {
    if nb == 1 {
        return vec![vmin];
    }
    let step = (vmax - vmin) / (nb - 1) as f64;
    let mut e: Vec<f64> = (0..nb).map(|k| k as f64 * step + vmin).collect();
    e[nb - 1] = vmax;
    e
}

fn bin(c: &Candidate, edges: &[f64]) -> Binned {
    // `np.digitize(x, edges, right=True)`: the i with edges[i-1] < x <= edges[i].
    let raw: Vec<usize> =
        c.q.iter()
            .map(|&x| edges.partition_point(|&e| e < x))
            .collect();
    let mut seen: Vec<usize> = raw.clone();
    seen.sort_unstable();
    seen.dedup();
    let rank = raw
        .iter()
        .map(|b| seen.binary_search(b).unwrap_or(0) as u32)
        .collect();
    Binned {
        rank,
        distinct: seen.len(),
    }
}

/// Reusable group sums of one pairwise comparison.
#[derive(Default)]
struct Groups {
    count: Vec<u32>,
    sum_i: Vec<f64>,
    sum_j: Vec<f64>,
    cell: Vec<usize>,
}

impl Groups {
    /// `(E(i; j), E(j; i))`: the groups are the cells `(bin_i, bin_j)`.
    fn losses(&mut self, ci: &Candidate, bi: &Binned, cj: &Candidate, bj: &Binned) -> (f64, f64) {
        let n = ci.q.len();
        let cells = bi.distinct * bj.distinct;
        let dense = cells <= 4 * n + 1024;
        self.cell.clear();
        if dense {
            self.cell.extend(
                bi.rank
                    .iter()
                    .zip(&bj.rank)
                    .map(|(&a, &b)| a as usize * bj.distinct + b as usize),
            );
        } else {
            // Many bins on both sides: number the occupied cells instead.
            let mut ids = std::collections::HashMap::new();
            for (&a, &b) in bi.rank.iter().zip(&bj.rank) {
                let next = ids.len();
                self.cell.push(*ids.entry((a, b)).or_insert(next));
            }
        }
        let m = if dense {
            cells
        } else {
            self.cell.iter().max().map_or(0, |c| c + 1)
        };
        self.count.clear();
        self.count.resize(m, 0);
        self.sum_i.clear();
        self.sum_i.resize(m, 0.0);
        self.sum_j.clear();
        self.sum_j.resize(m, 0.0);
        for (t, &c) in self.cell.iter().enumerate() {
            self.count[c] += 1;
            self.sum_i[c] += ci.backup[t];
            self.sum_j[c] += cj.backup[t];
        }
        let (mut ei, mut ej) = (0.0, 0.0);
        for (t, &c) in self.cell.iter().enumerate() {
            let k = f64::from(self.count[c]);
            ei += (ci.q[t] - self.sum_i[c] / k).powi(2);
            ej += (cj.q[t] - self.sum_j[c] / k).powi(2);
        }
        ((ei / n as f64).sqrt(), (ej / n as f64).sqrt())
    }
}

/// Each candidate's BVFT loss at one resolution: `max_j E(i; j)`, `j` over all candidates.
fn losses_at(cands: &[Candidate], vmin: f64, vmax: f64, eps: f64) -> Result<Vec<f64>> {
    let span = (vmax - vmin) / eps;
    if !(span.is_finite() && span < MAX_BINS as f64) {
        return Err(Error::Data(format!(
            "bvft: Q-values span [{vmin}, {vmax}], too wide for resolution {eps}"
        )));
    }
    let e = edges(vmin, vmax, span as usize + 1);
    let binned: Vec<Binned> = cands.iter().map(|c| bin(c, &e)).collect();
    let mut worst = vec![f64::NEG_INFINITY; cands.len()];
    let mut g = Groups::default();
    for i in 0..cands.len() {
        for j in i..cands.len() {
            let (ei, ej) = g.losses(&cands[i], &binned[i], &cands[j], &binned[j]);
            worst[i] = worst[i].max(ei);
            worst[j] = worst[j].max(ej);
        }
    }
    Ok(worst)
}

/// Each candidate's final BVFT loss: the minimum over `resolutions` of its loss at each
/// (lower is better). Errors on no candidate, no transition, candidates of different
/// lengths, a non-finite Q-value or a resolution that is not positive and finite.
pub(crate) fn losses(cands: &[Candidate], resolutions: &[f64]) -> Result<Vec<f64>> {
    let n = cands.first().map_or(0, |c| c.q.len());
    if n == 0 || resolutions.is_empty() {
        return Err(Error::Data(
            "bvft needs candidates, transitions and resolutions".into(),
        ));
    }
    if let Some(c) = cands.iter().find(|c| c.q.len() != n || c.backup.len() != n) {
        return Err(Error::ShapeMismatch {
            what: "bvft candidate",
            expected: format!("{n} transitions"),
            got: format!("{} transitions", c.q.len()),
        });
    }
    if let Some(&eps) = resolutions.iter().find(|e| !(e.is_finite() && **e > 0.0)) {
        return Err(Error::Param {
            field: "resolutions".into(),
            msg: format!("a resolution must be positive and finite, got {eps}"),
        });
    }
    let all = || cands.iter().flat_map(|c| c.q.iter().chain(&c.backup));
    if all().any(|x| !x.is_finite()) {
        return Err(Error::Data(
            "bvft: a Q-value or backup is not finite".into(),
        ));
    }
    let vmin = cands
        .iter()
        .flat_map(|c| &c.q)
        .copied()
        .fold(f64::INFINITY, f64::min);
    let vmax = cands
        .iter()
        .flat_map(|c| &c.q)
        .copied()
        .fold(f64::NEG_INFINITY, f64::max);
    let mut best = vec![f64::INFINITY; cands.len()];
    for &eps in resolutions {
        for (b, l) in best.iter_mut().zip(losses_at(cands, vmin, vmax, eps)?) {
            *b = b.min(l);
        }
    }
    Ok(best)
}

/// The index of the least loss; the first of equal ones.
pub(crate) fn argmin(losses: &[f64]) -> Option<usize> {
    let mut best: Option<usize> = None;
    for (i, &l) in losses.iter().enumerate() {
        if !l.is_nan() && best.is_none_or(|b| l < losses[b]) {
            best = Some(i);
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cand(q: &[f64], backup: &[f64]) -> Candidate {
        Candidate {
            q: q.to_vec(),
            backup: backup.to_vec(),
        }
    }

    #[test]
    fn edges_and_bins_follow_numpy() {
        // np.linspace(0, 1, 3) = [0, 0.5, 1]; np.digitize([0, 0.2, 0.5, 0.7, 1], e, right=True)
        // = [0, 1, 1, 2, 2].
        let e = edges(0.0, 1.0, 3);
        assert_eq!(e, [0.0, 0.5, 1.0]);
        let b = bin(&cand(&[0.0, 0.2, 0.5, 0.7, 1.0], &[0.0; 5]), &e);
        assert_eq!((b.rank, b.distinct), (vec![0, 1, 1, 2, 2], 3));
        // One edge: everything at vmin is bin 0, everything above bin 1.
        let b = bin(&cand(&[0.0, 0.3], &[0.0; 2]), &edges(0.0, 0.3, 1));
        assert_eq!(b.rank, [0, 1]);
    }

    /// Two candidates on four transitions, by hand. Candidate A: q = [0, 0, 1, 1], backups
    /// [0, 0, 1, 1] (its own fixed point). Candidate B: q = [0, 1, 0, 1], backups
    /// [1, 1, 1, 1]. vmin 0, vmax 1; at eps 1: 2 edges [0, 1], bins = q.
    /// - E(A; A): groups {0,1}, {2,3}: A's backups are constant on them, loss 0.
    /// - E(B; B): groups {0,2}, {1,3}: residuals q - 1 = [-1, 0, -1, 0], loss sqrt(1/2).
    /// - (A, B): four singleton cells, each backup its own mean: E(A; B) = 0,
    ///   E(B; A) = sqrt(mean([1, 0, 1, 0])) = sqrt(1/2).
    ///
    /// At eps 10 (one edge at 0; bins: q = 0 -> 0, q = 1 -> 1) the same. Final: A 0,
    /// B sqrt(1/2).
    #[test]
    fn a_fixed_point_beats_a_wrong_candidate_by_hand() {
        let a = cand(&[0.0, 0.0, 1.0, 1.0], &[0.0, 0.0, 1.0, 1.0]);
        let b = cand(&[0.0, 1.0, 0.0, 1.0], &[1.0; 4]);
        let l = losses(&[a.clone(), b.clone()], &[1.0, 10.0]).unwrap();
        assert_eq!(l[0], 0.0);
        assert!((l[1] - 0.5f64.sqrt()).abs() < 1e-15, "{l:?}");
        assert_eq!(argmin(&l), Some(0));
        // Order does not matter.
        let r = losses(&[b, a], &[1.0, 10.0]).unwrap();
        assert_eq!((r[0], r[1]), (l[1], l[0]));
    }

    /// The coarse grouping of another candidate can raise a loss: A alone is grouped
    /// finely, but against C (one bin) its backups are pooled.
    /// A: q = [0, 1], backup = [0, 1]; C: q = [0.5, 0.5], backup [0.5, 0.5].
    /// vmin 0, vmax 1, eps 1: edges [0, 1]; A's bins [0, 1], C's [1, 1].
    /// E(A; C): cells (0,1), (1,1): singletons, 0. E(A; A): 0. So A's loss is 0.
    /// E(C; C): one group, backup mean 0.5, residual 0: 0. E(C; A): singletons: 0.
    /// At eps 3 (one edge at 0): A's bins [0, 1], C's [1, 1]: the same, 0 for both.
    /// Now D: q = [0, 0], backup [1, -1] (mean 0 but not its fixed point pointwise):
    /// E(D; D) one group: 0; E(D; A) singletons: sqrt(mean([1, 1])) = 1. D's loss 1.
    #[test]
    fn another_candidates_finer_groups_expose_a_wrong_one() {
        let a = cand(&[0.0, 1.0], &[0.0, 1.0]);
        let d = cand(&[0.0, 0.0], &[1.0, -1.0]);
        let l = losses(&[a, d], &[1.0, 3.0]).unwrap();
        assert_eq!(l, [0.0, 1.0]);
    }

    #[test]
    fn the_minimum_over_resolutions_is_kept() {
        // B of the first test, alone, at eps 1: bins [0, 1, 0, 1]; at eps 0.1: the same
        // groups. Its loss against itself is sqrt(1/2) at every resolution.
        let b = cand(&[0.0, 1.0, 0.0, 1.0], &[1.0; 4]);
        let one = losses(std::slice::from_ref(&b), &[1.0]).unwrap();
        let many = losses(std::slice::from_ref(&b), &RESOLUTIONS).unwrap();
        assert_eq!(one, many);
        // A candidate whose values all sit in one bin at coarse resolutions: q = [0, 0.05],
        // backups [0.05, 0]. At eps 0.1 (edges [0]): bins [0, 1], singletons, loss
        // sqrt(mean(0.05^2, 0.05^2)) = 0.05; there is no coarser grouping (one edge at
        // every eps), so 0.05 at all.
        let c = cand(&[0.0, 0.05], &[0.05, 0.0]);
        let l = losses(std::slice::from_ref(&c), &RESOLUTIONS).unwrap();
        assert!((l[0] - 0.05).abs() < 1e-15, "{l:?}");
    }

    #[test]
    fn bad_inputs_are_errors() {
        let a = cand(&[0.0, 1.0], &[0.0, 1.0]);
        assert!(losses(&[], &RESOLUTIONS).is_err());
        assert!(losses(std::slice::from_ref(&a), &[]).is_err());
        assert!(losses(std::slice::from_ref(&a), &[0.0]).is_err());
        assert!(losses(&[a.clone(), cand(&[0.0], &[0.0])], &[1.0]).is_err());
        assert!(losses(&[cand(&[f64::NAN, 1.0], &[0.0, 1.0])], &[1.0]).is_err());
        // A range too wide for the finest resolution.
        assert!(losses(&[cand(&[0.0, 1e12], &[0.0, 0.0])], &[0.1]).is_err());
        assert_eq!(argmin(&[f64::NAN, 2.0, 1.0, 1.0]), Some(2));
        assert_eq!(argmin(&[f64::NAN]), None);
    }

    #[test]
    fn the_sparse_grouping_agrees_with_the_dense_one() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha20Rng::seed_from_u64(4);
        let mut make = |n: usize| {
            let q: Vec<f64> = (0..n).map(|_| rng.random::<f64>() * 100.0).collect();
            let y: Vec<f64> = (0..n).map(|_| rng.random::<f64>() * 100.0).collect();
            cand(&q, &y)
        };
        let (a, b) = (make(50), make(50));
        // eps 0.5 over a range of ~100: ~200 bins each, 200^2 cells > 4n + 1024: sparse.
        let e = edges(0.0, 100.0, 201);
        let (ba, bb) = (bin(&a, &e), bin(&b, &e));
        assert!(ba.distinct * bb.distinct > 4 * 50 + 1024);
        let (s1, s2) = Groups::default().losses(&a, &ba, &b, &bb);
        // Every cell is a singleton (50 random points in 200 x 200 cells, checked): the
        // loss is the plain Bellman residual.
        let br = |c: &Candidate| {
            (c.q.iter()
                .zip(&c.backup)
                .map(|(q, y)| (q - y).powi(2))
                .sum::<f64>()
                / 50.0)
                .sqrt()
        };
        let cells: std::collections::BTreeSet<(u32, u32)> = ba
            .rank
            .iter()
            .copied()
            .zip(bb.rank.iter().copied())
            .collect();
        assert_eq!(cells.len(), 50);
        assert!((s1 - br(&a)).abs() < 1e-12 && (s2 - br(&b)).abs() < 1e-12);
    }

    #[test]
    fn fqe_variants_on_a_tiny_dataset() {
        // `three()` of fqe.rs: FQE with 200 sweeps gives V(s0) = 0.72; 1 sweep 0.4.
        let data = fqe::tests::three();
        let pi = crate::ope::weights::tests::pi_08();
        let v = [
            FqeVariant {
                iterations: 200,
                ridge: 1e-3,
            },
            FqeVariant {
                iterations: 1,
                ridge: 1e-3,
            },
        ];
        let fits = fit_variants(&data, &pi, &v).unwrap();
        assert!((fits[0].estimate - 0.72).abs() < 1e-12);
        assert!((fits[1].estimate - 0.4).abs() < 1e-12);
        // The converged table is its own fixed point under the policy backup, not under
        // the max backup; both candidates are built and scored.
        let cands: Vec<Candidate> = fits
            .iter()
            .map(|f| candidate(&data, &f.model, 1.0).unwrap())
            .collect();
        assert_eq!(cands[0].q.len(), data.transitions());
        let l = losses(&cands, &RESOLUTIONS).unwrap();
        assert!(l.iter().all(|x| x.is_finite() && *x >= 0.0), "{l:?}");
        assert_eq!(default_variants()[0].config(), OpeConfig::default());
    }
}
