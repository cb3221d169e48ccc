//! Drawing an index from a discrete distribution: the one inverse-CDF walk every
//! simulator and model-based algorithm uses, so they consume their streams alike.

use rand::Rng;

/// The index `u` (uniform in `[0, 1)`) falls on under `probs`; the last index absorbs
/// rounding when the probabilities sum to slightly less than 1.
pub fn sample_index(probs: &[f64], u: f64) -> usize {
    let mut acc = 0.0;
    for (i, p) in probs.iter().enumerate() {
        acc += p;
        if u < acc {
            return i;
        }
    }
    probs.len().saturating_sub(1)
}

/// [`sample_index`] with one uniform from `rng`.
pub fn draw<R: Rng + ?Sized>(probs: &[f64], rng: &mut R) -> usize {
    sample_index(probs, rng.random())
}

#[cfg(test)]
mod tests {
    use super::sample_index;

    #[test]
    fn walks_the_cumulative_distribution_and_the_last_index_absorbs_rounding() {
        let p = [0.2, 0.5, 0.3];
        assert_eq!(sample_index(&p, 0.0), 0);
        assert_eq!(sample_index(&p, 0.19), 0);
        assert_eq!(sample_index(&p, 0.2), 1);
        assert_eq!(sample_index(&p, 0.69), 1);
        assert_eq!(sample_index(&p, 0.71), 2);
        assert_eq!(sample_index(&[0.3, 0.3], 0.99), 1);
    }
}
