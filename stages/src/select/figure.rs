//! The paper's figure procedure (appendix "Figure Generation Procedure"), made fair
//! across methods.
//!
//! The paper trains and scores every AH pair on every RRS split and on its swap, then,
//! for methods that use fewer splits than exist, samples the splits many times (500 in
//! the heat maps) and averages the true value of the chosen policy. Here:
//!
//! - **One pool for every method.** The pool is fixed by the pipeline file
//!   ([`SplitPool`], default: all built splits and their swaps), never by which selectors
//!   are listed, so `one-split`'s numbers do not move when `cv-2` is added.
//! - **Every split-based method is drawn** whenever the pool holds more than it uses:
//!   `one-split` and `bca` draw one half (or split), `rrs-K` draws `K` halves, `cv-2` one
//!   split and `nested-cv-K` `K` splits (each split brings its swap, whatever the pool).
//!   With the default pool of `2n` halves, `rrs-5` on 5 splits is drawn too ("we randomly
//!   sample from these 10 scores", the paper's wording for 5 splits). A method that uses
//!   the whole pool, or no split (`cv-M`, `oracle`), is one deterministic draw.
//! - Each draw takes `K` distinct items uniformly by a partial Fisher-Yates shuffle
//!   (`random_range`) on the caller's ChaCha stream; ties in a draw's selection are drawn
//!   from the same stream (see [`Selector::select_with`]).
//! - A draw is **best** when the chosen pair's true value equals the best true value of
//!   the table (so pairs that learn the very same policy all count as the oracle's).
//! - A draw **fails in the sense of Theorem 1** when none of its splits is a successful
//!   split: one whose two halves both hold a best-return trajectory ([`draws`]'s
//!   `coverage`). With 3 optimal episodes of 200 a single 50/50 split fails with
//!   probability 0.246. The summary's `split_failure` is the fraction of draws that fail,
//!   its `pool_failure` the probability of failing exact over the pool (hypergeometric,
//!   [`MethodDraws::failure`]): for `one-split`, the fraction of all built splits that
//!   fail.
//!
//! The true value of a chosen pair is the table's `true_value`: the mean over the
//! pipeline's retrain seeds of the pair trained on all data. The oracle is cross-fitted:
//! it picks on the first half of the retrain seeds and its draw reports the mean over the
//! other half (`Selector::reported_value`), so its value is not the maximum of noisy means
//! (with one retrain seed it cannot be, and is). `best` and `regret` still compare with the
//! table's best mean over every seed.

use rand::Rng;
use serde::{Deserialize, Serialize};

use super::{AhId, Evaluation, ScoreTable, Selector, SplitSet};
use crate::{Error, Result};

/// What `one-split`, `bca` and `rrs-K` are drawn from (`splits.rrs.pool`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SplitPool {
    /// The 2n directed halves: every split and every swap (the paper's procedure).
    #[default]
    Halves,
    /// The n splits only (train on `train_k`, score on `valid_k`).
    Splits,
}

/// One draw of the figure procedure.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Draw {
    /// The pair the method chose on the drawn splits.
    pub ah: AhId,
    /// Its true value (mean over retrain seeds; for the oracle, over the seeds it did not
    /// pick on).
    pub true_value: f64,
    /// Whether that is the best true value of the table.
    pub best: bool,
    /// How many pairs tied for the choice.
    pub tied: usize,
    /// Theorem 1's failure: no drawn split has a best-return trajectory on both sides
    /// (`None` for methods that draw no split, or without coverage).
    pub failed: Option<bool>,
}

/// The draws of one method. `resampled` is false when the method was one deterministic
/// draw (it uses the whole pool, or no split).
#[derive(Debug, Clone, PartialEq)]
pub struct MethodDraws {
    /// The method.
    pub selector: Selector,
    /// Its draws.
    pub draws: Vec<Draw>,
    /// Whether the draws differ in their splits.
    pub resampled: bool,
    /// The probability that a draw fails in the sense of Theorem 1, exact over the pool
    /// (what the fraction of failing draws estimates): `C(F, K) / C(m, K)` when `F` of the
    /// pool's `m` items fail and the method draws `K`; for `one-split`, the fraction of all
    /// built splits that fail. `None` for methods that draw no split, or without coverage.
    pub failure: Option<f64>,
}

/// `C(f, k) / C(m, k)`: the probability that `k` items drawn without replacement from `m`
/// are all among `f` given ones.
fn all_drawn_among(f: usize, m: usize, k: usize) -> f64 {
    (0..k)
        .map(|i| f.saturating_sub(i) as f64 / (m - i) as f64)
        .product()
}

/// The items a method draws from.
fn items(table: &ScoreTable, selector: Selector, pool: SplitPool) -> Result<Vec<Evaluation>> {
    let n = table.n_splits();
    let swapped = table.n_swapped_splits();
    if selector.needs_swaps() {
        return Ok((0..swapped).map(Evaluation::Split).collect());
    }
    match pool {
        SplitPool::Splits => Ok((0..n).map(Evaluation::Split).collect()),
        SplitPool::Halves => {
            if swapped < n {
                return Err(Error::Data(format!(
                    "the figure pool of halves needs the swaps of all {n} splits; {swapped} are scored"
                )));
            }
            let mut v: Vec<Evaluation> = (0..n).map(Evaluation::Split).collect();
            v.extend((0..n).map(Evaluation::Swap));
            Ok(v)
        }
    }
}

fn split_of(e: &Evaluation) -> usize {
    match e {
        Evaluation::Split(k) | Evaluation::Swap(k) => *k,
        _ => unreachable!("the figure pool holds splits and swaps only"),
    }
}

/// `n_draws` draws of `selector`'s splits from `pool` (one draw when the method is not
/// resampled), each with the pair chosen and its true value. `coverage[k]`: whether split
/// `k` is a successful split (both halves hold a best-return trajectory). Errors when the
/// table lacks true values or what the method reads, or `n_draws` is 0.
pub fn draws<R: Rng + ?Sized>(
    table: &ScoreTable,
    selector: Selector,
    pool: SplitPool,
    coverage: Option<&[bool]>,
    n_draws: usize,
    rng: &mut R,
) -> Result<MethodDraws> {
    if n_draws == 0 {
        return Err(Error::Param {
            field: "draws".into(),
            msg: "the figure procedure needs at least one draw".into(),
        });
    }
    let best = table
        .oracle_value()
        .ok_or_else(|| Error::Data("the figure procedure needs true values".into()))?;
    let one = |set: &SplitSet, failed: Option<bool>, rng: &mut R| -> Result<Draw> {
        let c = selector.select_with(table, set, rng)?;
        let true_value = c
            .true_value
            .ok_or_else(|| Error::Data(format!("AH pair `{}` has no true value", c.ah)))?;
        // A best pair is one whose mean over every retrain seed is the table's best; the
        // oracle reports its pick on the seeds it did not pick on, so that value is not it.
        let pair_value = if selector.needs_truth() {
            table
                .rows
                .iter()
                .find(|r| r.id == c.ah)
                .and_then(|r| r.true_value)
        } else {
            Some(true_value)
        };
        Ok(Draw {
            best: pair_value == Some(best),
            ah: c.ah,
            true_value,
            tied: c.tied,
            failed,
        })
    };
    let Some(k) = selector.rrs_splits_used() else {
        selector.check(table)?;
        let d = one(&selector.default_splits(), None, rng)?;
        return Ok(MethodDraws {
            selector,
            draws: vec![d],
            resampled: false,
            failure: None,
        });
    };
    let mut items = items(table, selector, pool)?;
    let m = items.len();
    if k > m {
        return Err(Error::Data(format!(
            "`{selector}` uses {k} split(s), the figure pool holds {m}"
        )));
    }
    let as_set = |drawn: &[Evaluation]| {
        if selector.needs_swaps() || pool == SplitPool::Splits {
            SplitSet::Splits(drawn.iter().map(split_of).collect())
        } else {
            SplitSet::Halves(drawn.to_vec())
        }
    };
    let failed = |drawn: &[Evaluation]| {
        coverage.map(|c| {
            drawn
                .iter()
                .all(|e| !c.get(split_of(e)).copied().unwrap_or(false))
        })
    };
    let failure = coverage.map(|c| {
        let f = items
            .iter()
            .filter(|e| !c.get(split_of(e)).copied().unwrap_or(false))
            .count();
        all_drawn_among(f, m, k)
    });
    if k == m {
        let d = one(&as_set(&items), failed(&items), rng)?;
        return Ok(MethodDraws {
            selector,
            draws: vec![d],
            resampled: false,
            failure,
        });
    }
    let mut out = Vec::with_capacity(n_draws);
    for _ in 0..n_draws {
        for i in 0..k {
            let j = rng.random_range(i..m);
            items.swap(i, j);
        }
        let drawn = &items[..k];
        out.push(one(&as_set(drawn), failed(drawn), rng)?);
    }
    Ok(MethodDraws {
        selector,
        draws: out,
        resampled: true,
        failure,
    })
}

/// The `q` quantile of `sorted` (ascending, non-empty) by linear interpolation between
/// order statistics, as numpy's default.
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    let h = (sorted.len() - 1) as f64 * q;
    let lo = h.floor() as usize;
    let hi = h.ceil() as usize;
    sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
}

/// Mean and sample standard deviation (`None` below 2 values).
pub fn mean_sd(xs: &[f64]) -> (f64, Option<f64>) {
    let n = xs.len() as f64;
    let m = xs.iter().sum::<f64>() / n;
    let sd = (xs.len() > 1)
        .then(|| (xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt());
    (m, sd)
}

/// What one method's draws say, in one replicate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DrawSummary {
    /// Number of draws.
    pub n: usize,
    /// Mean true value of the chosen pairs.
    pub mean: f64,
    /// Its standard error over draws (`None` for one draw).
    pub se: Option<f64>,
    /// 5% and 95% quantiles of the draws' true values.
    pub p05: f64,
    /// See `p05`.
    pub p95: f64,
    /// Fraction of draws choosing a best pair.
    pub p_best: f64,
    /// Best true value minus `mean`.
    pub regret: f64,
    /// Fraction of draws failing in the sense of Theorem 1.
    pub split_failure: Option<f64>,
    /// The probability that a draw fails, exact over the pool ([`MethodDraws::failure`];
    /// for `one-split`, the fraction of all built splits that fail).
    #[serde(default)]
    pub pool_failure: Option<f64>,
}

impl MethodDraws {
    /// The summary of these draws against the best true value `best`.
    pub fn summary(&self, best: f64) -> DrawSummary {
        let v: Vec<f64> = self.draws.iter().map(|d| d.true_value).collect();
        let (mean, sd) = mean_sd(&v);
        let mut sorted = v.clone();
        sorted.sort_by(f64::total_cmp);
        let n = v.len();
        let fails: Vec<bool> = self.draws.iter().filter_map(|d| d.failed).collect();
        DrawSummary {
            n,
            mean,
            se: sd.map(|s| s / (n as f64).sqrt()),
            p05: quantile(&sorted, 0.05),
            p95: quantile(&sorted, 0.95),
            p_best: self.draws.iter().filter(|d| d.best).count() as f64 / n as f64,
            regret: best - mean,
            split_failure: (fails.len() == n)
                .then(|| fails.iter().filter(|f| **f).count() as f64 / n as f64),
            pool_failure: self.failure.filter(|_| fails.len() == n),
        }
    }
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;
    use rand_chacha::ChaCha20Rng;

    use super::*;
    use crate::select::selector::tests::{sel, table};

    fn mean_of(sel: Selector, pool: SplitPool, n: usize, seed: u64) -> (f64, bool) {
        let mut rng = ChaCha20Rng::seed_from_u64(seed);
        let d = draws(&table(), sel, pool, None, n, &mut rng).unwrap();
        (d.summary(4.0).mean, d.resampled)
    }

    #[test]
    fn averages_over_drawn_splits() {
        // Tolerances 0.05: with 3000 draws the standard errors are about 0.01.
        // rrs-1 on splits: 0 -> a (true 1), 1 -> c (2), 2 -> c (2): 5/3.
        let (v, r) = mean_of(sel("rrs-1"), SplitPool::Splits, 3000, 7);
        assert!(r && (v - 5.0 / 3.0).abs() < 0.05, "{v}");
        // rrs-2 on split pairs: {0,1} -> a, {0,2} -> a, {1,2} -> c: 4/3.
        let (v, _) = mean_of(sel("rrs-2"), SplitPool::Splits, 3000, 7);
        assert!((v - 4.0 / 3.0).abs() < 0.05, "{v}");
        // cv-2 per split: s_0 -> a (1), s_1 -> c (2), s_2 -> c (2): 5/3, whatever the pool.
        let (v, _) = mean_of(sel("cv-2"), SplitPool::Halves, 3000, 7);
        assert!((v - 5.0 / 3.0).abs() < 0.05, "{v}");
        // one-split on the 6 halves: split 0 -> a (1), split 1 -> c, split 2 -> c,
        // swap 0 -> b (3, the only positive), swap 1 -> c, swap 2 -> c: (1 + 3 + 4 * 2) / 6.
        let (v, _) = mean_of(sel("one-split"), SplitPool::Halves, 3000, 7);
        assert!((v - 2.0).abs() < 0.05, "{v}");
        // rrs-3 with 3 splits is drawn from the 6 halves too: not the default split set.
        let (_, r) = mean_of(sel("rrs-3"), SplitPool::Halves, 10, 7);
        assert!(r);
    }

    #[test]
    fn bca_is_drawn_from_the_pool() {
        let mut t = table();
        // bca on split k and swap k: only swap 2 favours b (true 3); else a (true 1).
        for r in &mut t.rows {
            let fav = r.id.0 == "a";
            r.bca_splits = vec![if fav { 1.0 } else { 0.0 }; 3];
            r.bca_swaps = vec![if fav { 1.0 } else { 0.0 }; 3];
            if r.id.0 == "b" {
                r.bca_swaps[2] = 2.0;
            }
        }
        let mut rng = ChaCha20Rng::seed_from_u64(1);
        let d = draws(&t, sel("bca"), SplitPool::Halves, None, 3000, &mut rng).unwrap();
        let v = d.summary(4.0).mean;
        assert!((v - (5.0 + 3.0) / 6.0).abs() < 0.05, "{v}");
        let mut rng = ChaCha20Rng::seed_from_u64(1);
        let d = draws(&t, sel("bca"), SplitPool::Splits, None, 100, &mut rng).unwrap();
        assert!(d.draws.iter().all(|x| x.ah.0 == "a"));
    }

    #[test]
    fn deterministic_exact_and_failing_cases() {
        assert_eq!(
            mean_of(sel("one-split"), SplitPool::Halves, 50, 3),
            mean_of(sel("one-split"), SplitPool::Halves, 50, 3)
        );
        // The whole pool: no draw, rrs-3 on the 3 splits chooses c (true 2).
        assert_eq!(mean_of(sel("rrs-3"), SplitPool::Splits, 5, 0), (2.0, false));
        // cv-5 and oracle do not choose splits.
        assert_eq!(mean_of(sel("cv-5"), SplitPool::Halves, 5, 0), (2.0, false));
        assert_eq!(
            mean_of(sel("oracle"), SplitPool::Halves, 5, 0),
            (4.0, false)
        );
        let mut rng = ChaCha20Rng::seed_from_u64(0);
        let t = table();
        assert!(draws(&t, sel("rrs-4"), SplitPool::Splits, None, 5, &mut rng).is_err());
        assert!(draws(&t, sel("rrs-1"), SplitPool::Splits, None, 0, &mut rng).is_err());
        let mut no_swaps = table();
        no_swaps.rows[0].swaps.clear();
        assert!(
            draws(
                &no_swaps,
                sel("rrs-1"),
                SplitPool::Halves,
                None,
                5,
                &mut rng
            )
            .is_err()
        );
    }

    #[test]
    fn summary_and_theorem_failures() {
        // Split 0 fails, splits 1 and 2 succeed.
        let cov = [false, true, true];
        let mut rng = ChaCha20Rng::seed_from_u64(5);
        let d = draws(
            &table(),
            sel("one-split"),
            SplitPool::Halves,
            Some(&cov),
            6000,
            &mut rng,
        )
        .unwrap();
        let s = d.summary(4.0);
        assert!((s.split_failure.unwrap() - 1.0 / 3.0).abs() < 0.03, "{s:?}");
        // Exactly over the pool: 2 of its 6 halves fail (split 0 and its swap).
        assert!((s.pool_failure.unwrap() - 1.0 / 3.0).abs() < 1e-12, "{s:?}");
        // rrs-2 on the halves fails when both drawn halves are split 0's: 1 of C(6, 2).
        let mut rng = ChaCha20Rng::seed_from_u64(5);
        let d = draws(
            &table(),
            sel("rrs-2"),
            SplitPool::Halves,
            Some(&cov),
            10,
            &mut rng,
        )
        .unwrap();
        assert!((d.summary(4.0).pool_failure.unwrap() - 1.0 / 15.0).abs() < 1e-12);
        assert_eq!(all_drawn_among(2, 6, 3), 0.0);
        assert_eq!(all_drawn_among(3, 3, 3), 1.0);
        // d (true 4) is never chosen by one-split.
        assert_eq!(s.p_best, 0.0);
        assert!((s.regret - (4.0 - s.mean)).abs() < 1e-12);
        assert!(s.p05 <= s.mean && s.mean <= s.p95);
        // rrs-2 on splits fails only when both drawn splits fail: never here.
        let mut rng = ChaCha20Rng::seed_from_u64(5);
        let d = draws(
            &table(),
            sel("rrs-2"),
            SplitPool::Splits,
            Some(&cov),
            300,
            &mut rng,
        )
        .unwrap();
        assert_eq!(d.summary(4.0).split_failure, Some(0.0));
        assert_eq!(quantile(&[0.0, 1.0, 2.0, 3.0], 0.5), 1.5);
        assert_eq!(quantile(&[0.0, 10.0], 0.05), 0.5);
    }

    #[test]
    fn ties_are_drawn_not_spelled() {
        // Every pair scores the same on split 0: one-split must pick each about equally.
        let mut t = table();
        for r in &mut t.rows {
            r.splits = vec![1.0; 3];
            r.swaps = vec![1.0; 3];
        }
        let mut rng = ChaCha20Rng::seed_from_u64(9);
        let d = draws(
            &t,
            sel("one-split"),
            SplitPool::Halves,
            None,
            4000,
            &mut rng,
        )
        .unwrap();
        for id in ["a", "b", "c", "d"] {
            let f = d.draws.iter().filter(|x| x.ah.0 == id).count() as f64 / 4000.0;
            assert!((f - 0.25).abs() < 0.03, "{id}: {f}");
        }
        assert!(d.draws.iter().all(|x| x.tied == 4));
    }
}
