use std::fmt;
use std::str::FromStr;

/// A selection procedure's name as users write it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum SelectorName {
    /// `one-split`: the first RRS split.
    OneSplit,
    /// `bca`: BCa lower bound on the first RRS split.
    Bca,
    /// `cv-M`: M-fold CV; `cv-2` is the first RRS split and its swap.
    Cv(usize),
    /// `nested-cv-K`: K RRS splits and their swaps.
    NestedCv(usize),
    /// `rrs-K`: the first K RRS splits (SSR).
    Rrs(usize),
    /// `oracle`: best true value after retraining on all data.
    Oracle,
}

impl SelectorName {
    /// RRS repeats the selector needs.
    pub fn rrs_needed(self) -> usize {
        match self {
            SelectorName::OneSplit | SelectorName::Bca | SelectorName::Cv(2) => 1,
            SelectorName::NestedCv(k) | SelectorName::Rrs(k) => k,
            SelectorName::Cv(_) | SelectorName::Oracle => 0,
        }
    }

    /// Whether the selector reads swap evaluations (train on valid, score on train).
    pub fn needs_swaps(self) -> bool {
        matches!(self, SelectorName::Cv(2) | SelectorName::NestedCv(_))
    }

    /// The M-fold partition it needs, if one (`cv-2` uses the RRS split instead).
    pub fn folds_needed(self) -> Option<usize> {
        match self {
            SelectorName::Cv(m) if m != 2 => Some(m),
            _ => None,
        }
    }
}

impl fmt::Display for SelectorName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SelectorName::OneSplit => f.write_str("one-split"),
            SelectorName::Bca => f.write_str("bca"),
            SelectorName::Cv(m) => write!(f, "cv-{m}"),
            SelectorName::NestedCv(k) => write!(f, "nested-cv-{k}"),
            SelectorName::Rrs(k) => write!(f, "rrs-{k}"),
            SelectorName::Oracle => f.write_str("oracle"),
        }
    }
}

impl FromStr for SelectorName {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let num = |rest: &str, min: usize| -> Result<usize, String> {
            match rest.parse::<usize>() {
                Ok(n) if n >= min => Ok(n),
                _ => Err(format!(
                    "`{s}`: the number after the dash must be an integer >= {min}"
                )),
            }
        };
        match s {
            "one-split" => Ok(SelectorName::OneSplit),
            "bca" => Ok(SelectorName::Bca),
            "oracle" => Ok(SelectorName::Oracle),
            _ => {
                if let Some(r) = s.strip_prefix("nested-cv-") {
                    num(r, 1).map(SelectorName::NestedCv)
                } else if let Some(r) = s.strip_prefix("cv-") {
                    num(r, 2).map(SelectorName::Cv)
                } else if let Some(r) = s.strip_prefix("rrs-") {
                    num(r, 1).map(SelectorName::Rrs)
                } else {
                    Err(format!(
                        "unknown selector `{s}`, expected one of one-split, bca, cv-M, nested-cv-K, rrs-K, oracle"
                    ))
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_bad_ones_fail() {
        for s in [
            "one-split",
            "bca",
            "cv-2",
            "cv-5",
            "nested-cv-5",
            "rrs-2",
            "rrs-10",
            "oracle",
        ] {
            assert_eq!(s.parse::<SelectorName>().unwrap().to_string(), s);
        }
        for s in ["cv-1", "rrs-0", "rrs-x", "best", "nested-cv-"] {
            assert!(s.parse::<SelectorName>().is_err(), "{s}");
        }
        assert_eq!(SelectorName::Rrs(5).rrs_needed(), 5);
        assert_eq!(SelectorName::Cv(5).folds_needed(), Some(5));
        assert_eq!(SelectorName::Cv(2).folds_needed(), None);
    }
}
