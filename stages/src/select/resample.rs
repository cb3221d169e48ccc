//! The paper's figure procedure (appendix "Figure Generation Procedure"): methods that use
//! fewer RRS splits than were built (one-split, nested CV, RRS-K with K below the number
//! of splits) are scored on randomly drawn splits many times (500 in the heat maps), and the
//! true values of the pairs they choose are averaged.
//!
//! The paper trains on every split and on its swap and then draws, for one-split and
//! RRS-K, from those 2n directed scores ("we randomly sample from these 10 scores" for 5
//! splits): [`SplitPool::Halves`]. [`SplitPool::Splits`] draws from the n splits only. `cv-2`
//! and `nested-cv-K` always draw whole splits (each brings its swap). A selector that uses
//! all n splits, or none (`bca`, `cv-M`, `oracle`), is not resampled.
//!
//! Each draw takes `K` distinct items uniformly from the pool by a partial Fisher-Yates
//! shuffle (`random_range`) on the passed ChaCha stream, so the result is a pure function of
//! the table, the selector, the pool, the draw count and the stream's state.

use rand::Rng;
use rand_chacha::ChaCha20Rng;
use serde::{Deserialize, Serialize};

use super::{Evaluation, ScoreTable, Selector, SplitSet};
use crate::{Error, Result};

/// What the figure procedure draws from for `one-split` and `rrs-K`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SplitPool {
    /// The 2n directed scores: every split and every swap (the paper's procedure).
    #[default]
    Halves,
    /// The n splits only (train on `train_k`, score on `valid_k`).
    Splits,
}

/// Mean true value of the pair `selector` chooses over `draws` random draws of its RRS
/// splits from `pool` (see the module docs for what is resampled). Errors when the table
/// lacks true values or enough splits, or `draws` is 0 for a resampled selector.
pub fn resampled_true_value(
    table: &ScoreTable,
    selector: Selector,
    pool: SplitPool,
    draws: usize,
    rng: &mut ChaCha20Rng,
) -> Result<f64> {
    let true_of = |set: &SplitSet| -> Result<f64> {
        let c = selector.select_with(table, set)?;
        c.true_value
            .ok_or_else(|| Error::Data(format!("AH pair `{}` has no true value", c.ah)))
    };
    selector.check(table)?;
    let Some(k) = selector.rrs_splits_used() else {
        return true_of(&selector.default_splits());
    };
    let n = if selector.needs_swaps() {
        table.n_swapped_splits()
    } else {
        table.n_splits()
    };
    if k >= n {
        return true_of(&selector.default_splits());
    }
    if draws == 0 {
        return Err(Error::Param {
            field: "draws".into(),
            msg: "the figure procedure needs at least one draw".into(),
        });
    }
    let halves = pool == SplitPool::Halves && !selector.needs_swaps();
    let mut items: Vec<Evaluation> = (0..n).map(Evaluation::Split).collect();
    if halves {
        if table.n_swapped_splits() < n {
            return Err(Error::Data(format!(
                "drawing from splits and swaps needs the swaps of all {n} splits"
            )));
        }
        items.extend((0..n).map(Evaluation::Swap));
    }
    let m = items.len();
    let mut total = 0.0;
    for _ in 0..draws {
        for i in 0..k {
            let j = rng.random_range(i..m);
            items.swap(i, j);
        }
        let drawn = &items[..k];
        let set = if halves {
            SplitSet::Halves(drawn.to_vec())
        } else {
            SplitSet::Splits(
                drawn
                    .iter()
                    .map(|e| match e {
                        Evaluation::Split(k) => *k,
                        _ => unreachable!("the split pool holds splits only"),
                    })
                    .collect(),
            )
        };
        total += true_of(&set)?;
    }
    Ok(total / draws as f64)
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;

    use super::*;
    use crate::select::selector::tests::table;

    fn run(sel: Selector, pool: SplitPool, draws: usize, seed: u64) -> f64 {
        let mut rng = ChaCha20Rng::seed_from_u64(seed);
        resampled_true_value(&table(), sel, pool, draws, &mut rng).unwrap()
    }

    #[test]
    fn averages_over_drawn_splits() {
        // Tolerances 0.05: with 2000 draws the standard errors are about 0.01.
        // rrs-1 on splits: 0 -> a (true 1), 1 -> c (2), 2 -> c (2): expectation 5/3.
        let v = run(Selector::Rrs(1), SplitPool::Splits, 2000, 7);
        assert!((v - 5.0 / 3.0).abs() < 0.05, "{v}");
        // rrs-2 on split pairs: {0,1} -> a, {0,2} -> a, {1,2} -> c: 4/3.
        let v = run(Selector::Rrs(2), SplitPool::Splits, 2000, 7);
        assert!((v - 4.0 / 3.0).abs() < 0.05, "{v}");
        // cv-2 per split: s_0 -> a (1), s_1 -> c (2), s_2 -> c (2): 5/3, whatever the pool.
        let v = run(Selector::Cv2, SplitPool::Halves, 2000, 7);
        assert!((v - 5.0 / 3.0).abs() < 0.05, "{v}");
        // one-split on the 6 halves: split 0 -> a (1), split 1 -> c, split 2 -> c,
        // swap 0 -> b (3, the only positive), swap 1 -> c, swap 2 -> c: (1 + 3 + 4 * 2) / 6 = 2.
        let v = run(Selector::OneSplit, SplitPool::Halves, 3000, 7);
        assert!((v - 2.0).abs() < 0.05, "{v}");
    }

    #[test]
    fn deterministic_and_exact_cases() {
        assert_eq!(
            run(Selector::OneSplit, SplitPool::Halves, 50, 3),
            run(Selector::OneSplit, SplitPool::Halves, 50, 3)
        );
        // All three splits used: no draw, rrs-3 chooses c (true 2), whatever the pool.
        assert_eq!(run(Selector::Rrs(3), SplitPool::Halves, 5, 0), 2.0);
        // cv-5 and bca do not choose splits.
        assert_eq!(run(Selector::CvFold(5), SplitPool::Halves, 5, 0), 2.0);
        assert_eq!(run(Selector::Bca, SplitPool::Splits, 5, 0), 1.0);
        let mut rng = ChaCha20Rng::seed_from_u64(0);
        let t = table();
        assert!(
            resampled_true_value(&t, Selector::Rrs(4), SplitPool::Splits, 5, &mut rng).is_err()
        );
        assert!(
            resampled_true_value(&t, Selector::Rrs(1), SplitPool::Splits, 0, &mut rng).is_err()
        );
    }
}
