//! How good a selector's choice and ranking are, measured with the true values.
//!
//! - regret: oracle true value minus the chosen pair's true value (>= 0);
//! - top-k regret: oracle true value minus the best true value among the selector's top `k`
//!   pairs (ranked by score, ties by smaller id, NaN scores excluded); `k = 1` is the regret;
//! - Kendall tau-b and Spearman rho (average ranks for ties) between the selector's scores
//!   and the true values, over the pairs where both are numbers.

use serde::{Deserialize, Serialize};

use super::selector::beats;
use super::{Choice, ScoreTable, Selector};
use crate::{Error, Result};

/// Regret of a choice: oracle true value minus the chosen pair's. Errors when the table or
/// the choice has no true value.
pub fn regret(table: &ScoreTable, choice: &Choice) -> Result<f64> {
    let best = table
        .oracle_value()
        .ok_or_else(|| Error::Data("regret needs true values".into()))?;
    let chosen = choice
        .true_value
        .ok_or_else(|| Error::Data(format!("AH pair `{}` has no true value", choice.ah)))?;
    Ok(best - chosen)
}

/// Oracle true value minus the best true value among the selector's top `k` pairs
/// (`k >= 1`; fewer pairs than `k` means all scored pairs). Errors without true values or
/// when no pair has a score.
pub fn top_k_regret(table: &ScoreTable, selector: Selector, k: usize) -> Result<f64> {
    if k == 0 {
        return Err(Error::Param {
            field: "k".into(),
            msg: "top-k regret needs k >= 1".into(),
        });
    }
    let best = table
        .oracle_value()
        .ok_or_else(|| Error::Data("top-k regret needs true values".into()))?;
    let scores = selector.scores(table);
    let mut ranked: Vec<usize> = (0..table.rows.len())
        .filter(|&i| !scores[i].is_nan())
        .collect();
    if ranked.is_empty() {
        return Err(Error::Data(format!(
            "selector `{selector}`: no AH pair has a score"
        )));
    }
    ranked.sort_by(|&i, &j| {
        let (ri, rj) = (&table.rows[i], &table.rows[j]);
        if beats(scores[i], &ri.id, scores[j], &rj.id) {
            std::cmp::Ordering::Less
        } else {
            std::cmp::Ordering::Greater
        }
    });
    let top = ranked
        .iter()
        .take(k)
        .filter_map(|&i| table.rows[i].true_value)
        .filter(|v| !v.is_nan())
        .reduce(f64::max)
        .ok_or_else(|| Error::Data("the top pairs have no true values".into()))?;
    Ok(best - top)
}

/// Rank agreement between a selector's scores and the true values.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Correlations {
    /// Kendall tau-b.
    pub kendall_tau_b: f64,
    /// Spearman rho.
    pub spearman_rho: f64,
    /// Pairs used (score and true value both numbers).
    pub n: usize,
}

/// Kendall tau-b and Spearman rho of the selector's scores against the true values.
pub fn correlations(table: &ScoreTable, selector: Selector) -> Correlations {
    let scores = selector.scores(table);
    let (x, y): (Vec<f64>, Vec<f64>) = table
        .rows
        .iter()
        .zip(scores)
        .filter_map(|(r, s)| r.true_value.map(|t| (s, t)))
        .filter(|(s, t)| !s.is_nan() && !t.is_nan())
        .unzip();
    Correlations {
        kendall_tau_b: kendall_tau_b(&x, &y),
        spearman_rho: spearman_rho(&x, &y),
        n: x.len(),
    }
}

/// Kendall's tau-b of two equally long samples, `O(n^2)`. NaN for fewer than 2 values or
/// when either sample is constant.
pub fn kendall_tau_b(x: &[f64], y: &[f64]) -> f64 {
    assert_eq!(
        x.len(),
        y.len(),
        "kendall_tau_b: samples of different lengths"
    );
    let n = x.len();
    let (mut conc, mut disc, mut tie_x, mut tie_y) = (0i64, 0i64, 0i64, 0i64);
    for i in 0..n {
        for j in i + 1..n {
            let dx = x[i] - x[j];
            let dy = y[i] - y[j];
            if dx == 0.0 && dy == 0.0 {
                tie_x += 1;
                tie_y += 1;
            } else if dx == 0.0 {
                tie_x += 1;
            } else if dy == 0.0 {
                tie_y += 1;
            } else if (dx > 0.0) == (dy > 0.0) {
                conc += 1;
            } else {
                disc += 1;
            }
        }
    }
    let n0 = (n * n.saturating_sub(1) / 2) as f64;
    let denom = ((n0 - tie_x as f64) * (n0 - tie_y as f64)).sqrt();
    if denom == 0.0 {
        return f64::NAN;
    }
    (conc - disc) as f64 / denom
}

/// Spearman's rho: Pearson correlation of average ranks. NaN for fewer than 2 values or
/// a constant sample.
pub fn spearman_rho(x: &[f64], y: &[f64]) -> f64 {
    assert_eq!(
        x.len(),
        y.len(),
        "spearman_rho: samples of different lengths"
    );
    let (rx, ry) = (average_ranks(x), average_ranks(y));
    let n = x.len() as f64;
    let (mx, my) = (rx.iter().sum::<f64>() / n, ry.iter().sum::<f64>() / n);
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in rx.iter().zip(&ry) {
        sxy += (a - mx) * (b - my);
        sxx += (a - mx) * (a - mx);
        syy += (b - my) * (b - my);
    }
    if sxx == 0.0 || syy == 0.0 {
        return f64::NAN;
    }
    sxy / (sxx * syy).sqrt()
}

/// 1-based ranks, ties sharing their average rank.
fn average_ranks(v: &[f64]) -> Vec<f64> {
    let mut order: Vec<usize> = (0..v.len()).collect();
    order.sort_by(|&a, &b| v[a].total_cmp(&v[b]));
    let mut ranks = vec![0.0; v.len()];
    let mut i = 0;
    while i < order.len() {
        let mut j = i;
        while j + 1 < order.len() && v[order[j + 1]] == v[order[i]] {
            j += 1;
        }
        let r = (i + j) as f64 / 2.0 + 1.0;
        for &o in &order[i..=j] {
            ranks[o] = r;
        }
        i = j + 1;
    }
    ranks
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::select::selector::tests::{sel, table};

    fn rng() -> rand_chacha::ChaCha20Rng {
        rand::SeedableRng::seed_from_u64(0)
    }

    #[test]
    fn correlations_by_hand() {
        // One swapped pair of 4: 5 concordant, 1 discordant -> 4/6; sum d^2 = 2 -> 0.8.
        let (x, y) = ([1.0, 2.0, 3.0, 4.0], [1.0, 3.0, 2.0, 4.0]);
        assert!((kendall_tau_b(&x, &y) - 4.0 / 6.0).abs() < 1e-12);
        assert!((spearman_rho(&x, &y) - 0.8).abs() < 1e-12);
        // Ties: nc = 4, nd = 0, one tie in each -> 4 / sqrt(5 * 5) = 0.8.
        // Average ranks [1.5,1.5,3,4] and [1,2.5,2.5,4] -> 3.75 / 4.5.
        let (x, y) = ([1.0, 1.0, 2.0, 3.0], [1.0, 2.0, 2.0, 3.0]);
        assert!((kendall_tau_b(&x, &y) - 0.8).abs() < 1e-12);
        assert!((spearman_rho(&x, &y) - 3.75 / 4.5).abs() < 1e-12);
        assert!(kendall_tau_b(&[1.0, 1.0], &[1.0, 2.0]).is_nan());
        assert!(spearman_rho(&[1.0], &[1.0]).is_nan());
    }

    #[test]
    fn measures_on_the_table() {
        let t = table();
        // rrs-3 scores a 5/3, b 2, c 8/3, d 1; true a 1, b 3, c 2, d 4.
        // Kendall: concordant (c,a), (b,a); the other 4 discordant -> -2/6.
        // Spearman: score ranks d1 a2 b3 c4, true ranks a1 c2 b3 d4, sum d^2 = 14 -> -0.4.
        let c = correlations(&t, sel("rrs-3"));
        assert_eq!(c.n, 4);
        assert!((c.kendall_tau_b + 1.0 / 3.0).abs() < 1e-12);
        assert!((c.spearman_rho + 0.4).abs() < 1e-12);
        // cv-5 drops d (NaN score): a 1, b 2, c 3 vs true 1, 3, 2 -> tau 1/3, rho 0.5.
        let c = correlations(&t, sel("cv-5"));
        assert_eq!(c.n, 3);
        assert!((c.kendall_tau_b - 1.0 / 3.0).abs() < 1e-12);
        assert!((c.spearman_rho - 0.5).abs() < 1e-12);
        // Ranking c, b, a, d: top-1 true 2, top-2 3, top-4 4; oracle 4.
        let choice = sel("rrs-3").select(&t, &mut rng()).unwrap();
        assert_eq!(regret(&t, &choice).unwrap(), 2.0);
        assert_eq!(top_k_regret(&t, sel("rrs-3"), 1).unwrap(), 2.0);
        assert_eq!(top_k_regret(&t, sel("rrs-3"), 2).unwrap(), 1.0);
        assert_eq!(top_k_regret(&t, sel("rrs-3"), 3).unwrap(), 1.0);
        assert_eq!(top_k_regret(&t, sel("rrs-3"), 9).unwrap(), 0.0);
        assert!(top_k_regret(&t, sel("rrs-3"), 0).is_err());
        assert_eq!(
            regret(&t, &sel("oracle").select(&t, &mut rng()).unwrap()).unwrap(),
            0.0
        );
    }
}
