//! Summaries of a sample in a fixed order, so the same input gives the same bytes anywhere.

/// Mean, or `None` for an empty sample.
pub(crate) fn mean(xs: &[f64]) -> Option<f64> {
    (!xs.is_empty()).then(|| xs.iter().sum::<f64>() / xs.len() as f64)
}

/// Sample standard deviation (n - 1), or `None` below two values.
pub(crate) fn sd(xs: &[f64]) -> Option<f64> {
    let m = mean(xs)?;
    (xs.len() > 1)
        .then(|| (xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (xs.len() - 1) as f64).sqrt())
}

/// The five numbers of a box plot and the sample's size, mean and sd.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Summary {
    pub n: usize,
    pub mean: f64,
    pub sd: Option<f64>,
    pub min: f64,
    pub q1: f64,
    pub median: f64,
    pub q3: f64,
    pub max: f64,
}

impl Summary {
    /// `None` for an empty sample; NaNs are dropped first.
    pub(crate) fn of(xs: &[f64]) -> Option<Summary> {
        let mut v: Vec<f64> = xs.iter().copied().filter(|x| !x.is_nan()).collect();
        v.sort_by(f64::total_cmp);
        let mean = mean(&v)?;
        Some(Summary {
            n: v.len(),
            mean,
            sd: sd(&v),
            min: v[0],
            q1: quantile(&v, 0.25),
            median: quantile(&v, 0.5),
            q3: quantile(&v, 0.75),
            max: v[v.len() - 1],
        })
    }

    /// Standard error of the mean.
    pub(crate) fn se(&self) -> Option<f64> {
        self.sd.map(|s| s / (self.n as f64).sqrt())
    }
}

/// Quantile of a sorted, non-empty sample by linear interpolation between order statistics
/// (numpy's default, R's type 7).
pub(crate) fn quantile(sorted: &[f64], p: f64) -> f64 {
    let h = (sorted.len() - 1) as f64 * p;
    let lo = h.floor() as usize;
    let hi = h.ceil() as usize;
    sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
}

/// A number for a CSV cell: Rust's shortest round-trip form; empty for none or non-finite.
pub(crate) fn cell(x: Option<f64>) -> String {
    match x {
        Some(v) if v.is_finite() => format!("{v}"),
        _ => String::new(),
    }
}

/// A number for a person: decimals chosen by the magnitude of `scale`, so a value and its
/// standard error are printed alike.
pub(crate) fn show(x: f64, scale: f64) -> String {
    let a = scale.abs();
    let d = if a >= 1000.0 {
        0
    } else if a >= 100.0 {
        1
    } else if a >= 10.0 {
        2
    } else {
        3
    };
    let s = format!("{x:.d$}");
    // No "-0.000".
    if s.trim_start_matches('-')
        .chars()
        .all(|c| c == '0' || c == '.')
    {
        s.trim_start_matches('-').to_string()
    } else {
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_interpolate_like_numpy() {
        let v = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(quantile(&v, 0.25), 1.75);
        assert_eq!(quantile(&v, 0.5), 2.5);
        let s = Summary::of(&[4.0, 1.0, 3.0, 2.0]).unwrap();
        assert_eq!((s.min, s.q3, s.max, s.mean), (1.0, 3.25, 4.0, 2.5));
        assert!(Summary::of(&[]).is_none());
    }

    #[test]
    fn numbers_for_people() {
        assert_eq!(show(-0.00001, 0.5), "0.000");
        assert_eq!(show(201.1666, 201.0), "201.2");
        assert_eq!(show(0.01234, 201.0), "0.0");
        assert_eq!(cell(Some(0.1)), "0.1");
        assert_eq!(cell(Some(f64::NAN)), "");
    }
}
