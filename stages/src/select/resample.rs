//! The paper's figure procedure: a method that uses fewer RRS splits than were built is
//! scored on randomly drawn splits many times (500 in the heat maps), and the true values
//! of the pairs it chooses are averaged.
//!
//! Each draw takes `K` distinct splits uniformly from the `n` available (for `cv-2` and
//! `nested-cv-K`, from the splits that also have swaps) by a partial Fisher-Yates shuffle
//! driven by the passed ChaCha stream, so the result is a pure function of the table, the
//! selector, the draw count and the stream's state.

use rand::Rng;
use rand_chacha::ChaCha20Rng;

use super::{ScoreTable, Selector};
use crate::{Error, Result};

/// Mean true value of the pair `selector` chooses over `draws` random choices of its RRS
/// splits. Selectors that use no choice among splits (`bca`, `cv-M`, `oracle`), or that
/// use all available splits, choose once and return that pair's true value (the rng is
/// then untouched). Errors when the table lacks true values or enough splits, or `draws`
/// is 0.
pub fn resampled_true_value(
    table: &ScoreTable,
    selector: Selector,
    draws: usize,
    rng: &mut ChaCha20Rng,
) -> Result<f64> {
    let true_of = |splits: &[usize]| -> Result<f64> {
        let c = selector.select_with(table, splits)?;
        c.true_value
            .ok_or_else(|| Error::Data(format!("AH pair `{}` has no true value", c.ah)))
    };
    let Some(k) = selector.rrs_splits_used() else {
        selector.check(table)?;
        return true_of(&[]);
    };
    let available = if selector.needs_swaps() {
        table.n_swapped_splits()
    } else {
        table.n_splits()
    };
    if k > available {
        return Err(Error::Data(format!(
            "selector `{selector}` uses {k} splits; the table has {available}"
        )));
    }
    if k == available {
        return true_of(&selector.default_splits());
    }
    if draws == 0 {
        return Err(Error::Param {
            field: "draws".into(),
            msg: "the figure procedure needs at least one draw".into(),
        });
    }
    let mut pool: Vec<usize> = (0..available).collect();
    let mut total = 0.0;
    for _ in 0..draws {
        for i in 0..k {
            let j = rng.random_range(i..available);
            pool.swap(i, j);
        }
        total += true_of(&pool[..k])?;
    }
    Ok(total / draws as f64)
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;

    use super::*;
    use crate::select::selector::tests::table;

    #[test]
    fn averages_over_drawn_splits() {
        let t = table();
        let mut rng = ChaCha20Rng::seed_from_u64(7);
        // rrs-1 per split: 0 -> a (true 1), 1 -> c (2), 2 -> c (2): expectation 5/3.
        // 2000 draws: standard error sqrt(2/9 / 2000) ~ 0.011; tolerance 0.05.
        let v = resampled_true_value(&t, Selector::Rrs(1), 2000, &mut rng).unwrap();
        assert!((v - 5.0 / 3.0).abs() < 0.05, "{v}");
        // rrs-2 per pair of splits: {0,1} -> a, {0,2} -> a, {1,2} -> c: 4/3.
        let v = resampled_true_value(&t, Selector::Rrs(2), 2000, &mut rng).unwrap();
        assert!((v - 4.0 / 3.0).abs() < 0.05, "{v}");
        // cv-2 per split: s_0 -> a (1), s_1 -> c (2), s_2 -> c (2): 5/3.
        let v = resampled_true_value(&t, Selector::Cv2, 2000, &mut rng).unwrap();
        assert!((v - 5.0 / 3.0).abs() < 0.05, "{v}");
    }

    #[test]
    fn deterministic_and_exact_cases() {
        let t = table();
        let run = |seed| {
            let mut rng = ChaCha20Rng::seed_from_u64(seed);
            resampled_true_value(&t, Selector::OneSplit, 50, &mut rng).unwrap()
        };
        assert_eq!(run(3), run(3));
        let mut rng = ChaCha20Rng::seed_from_u64(0);
        // All three splits used: no draw, rrs-3 chooses c (true 2).
        assert_eq!(
            resampled_true_value(&t, Selector::Rrs(3), 5, &mut rng).unwrap(),
            2.0
        );
        // cv-5 and bca do not choose splits.
        assert_eq!(
            resampled_true_value(&t, Selector::CvFold(5), 5, &mut rng).unwrap(),
            2.0
        );
        assert_eq!(
            resampled_true_value(&t, Selector::Bca, 5, &mut rng).unwrap(),
            1.0
        );
        assert!(resampled_true_value(&t, Selector::Rrs(4), 5, &mut rng).is_err());
        assert!(resampled_true_value(&t, Selector::Rrs(1), 0, &mut rng).is_err());
    }
}
