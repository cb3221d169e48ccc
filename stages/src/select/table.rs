//! The score table: every AH pair's OPE score on every subset evaluation a pipeline built.

use std::collections::BTreeMap;
use std::fmt;

use serde::{Deserialize, Serialize};

/// The label of one algorithm-hyperparameter pair, e.g. `bcq-lr0.001-...`.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(transparent)]
pub struct AhId(pub String);

impl fmt::Display for AhId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl From<&str> for AhId {
    fn from(s: &str) -> Self {
        AhId(s.to_owned())
    }
}

/// The two BVFT-FQE strategies of Zhang and Jiang (2021), as the paper's appendix names
/// them (`select/methods/bvft.rs`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BvftStrategy {
    /// Strategy 1, "pi x FQE": every policy's FQE Q-function in one tournament.
    PiXFqe,
    /// Strategy 2, "pi + FQE": per policy, a tournament of its FQE settings.
    PiPlusFqe,
}

impl fmt::Display for BvftStrategy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            BvftStrategy::PiXFqe => "pi-x-fqe",
            BvftStrategy::PiPlusFqe => "pi-plus-fqe",
        })
    }
}

/// One subset evaluation a selector may need.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Evaluation {
    /// RRS split `k`: train on `train_k`, score on `valid_k`.
    Split(usize),
    /// The swap of split `k`: train on `valid_k`, score on `train_k`.
    Swap(usize),
    /// Fold `j` of the `m`-fold partition: train on the other folds, score on fold `j`.
    Fold {
        /// Number of folds.
        m: usize,
        /// Held-out fold.
        j: usize,
    },
    /// BCa lower bound of the score of split `k` (policy trained on `train_k`).
    BcaSplit(usize),
    /// BCa lower bound of the score of the swap of split `k` (trained on `valid_k`).
    BcaSwap(usize),
    /// True value of the policy retrained on all data (mean over the retrain seeds).
    TrueValue,
    /// The BVFT score of the policy trained on `train_0`, on `valid_0`.
    Bvft(BvftStrategy),
}

impl fmt::Display for Evaluation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Evaluation::Split(k) => write!(f, "rrs split {k}"),
            Evaluation::Swap(k) => write!(f, "swap of rrs split {k}"),
            Evaluation::Fold { m, j } => write!(f, "fold {j} of the {m}-fold partition"),
            Evaluation::BcaSplit(k) => write!(f, "bca lower bound on rrs split {k}"),
            Evaluation::BcaSwap(k) => write!(f, "bca lower bound on the swap of rrs split {k}"),
            Evaluation::TrueValue => f.write_str("true value of the retrained policy"),
            Evaluation::Bvft(s) => write!(f, "bvft {s} score on rrs split 0"),
        }
    }
}

/// One AH pair's scores. A NaN score marks an evaluation that ran but gave no number
/// (e.g. training failed); it never wins a selection. JSON writes NaN as `null` and reads
/// `null` back as NaN.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AhScores {
    /// The pair.
    pub id: AhId,
    /// `splits[k]`: score of split `k`.
    #[serde(default, with = "nan_null::vec")]
    pub splits: Vec<f64>,
    /// `swaps[k]`: score of the swap of split `k`.
    #[serde(default, with = "nan_null::vec")]
    pub swaps: Vec<f64>,
    /// `folds[m][j]`: score of fold `j` of the `m`-fold partition.
    #[serde(default, with = "nan_null::map")]
    pub folds: BTreeMap<usize, Vec<f64>>,
    /// `bca_splits[k]`: BCa lower bound of the score of split `k`.
    #[serde(default, with = "nan_null::vec")]
    pub bca_splits: Vec<f64>,
    /// `bca_swaps[k]`: BCa lower bound of the score of the swap of split `k`.
    #[serde(default, with = "nan_null::vec")]
    pub bca_swaps: Vec<f64>,
    /// True value of the policy retrained on all data: the mean over `true_values`.
    #[serde(default)]
    pub true_value: Option<f64>,
    /// `true_values[r]`: true value of the all-data training with retrain seed `r`.
    #[serde(default, with = "nan_null::vec")]
    pub true_values: Vec<f64>,
    /// BVFT strategy 1's score on split 0 (minus the BVFT loss), when it was computed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bvft_pi_x_fqe: Option<f64>,
    /// BVFT strategy 2's score on split 0 (the chosen FQE's estimate), when computed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bvft_pi_plus_fqe: Option<f64>,
}

impl AhScores {
    /// A row with no scores yet.
    pub fn new(id: impl Into<AhId>) -> Self {
        AhScores {
            id: id.into(),
            splits: Vec::new(),
            swaps: Vec::new(),
            folds: BTreeMap::new(),
            bca_splits: Vec::new(),
            bca_swaps: Vec::new(),
            true_value: None,
            true_values: Vec::new(),
            bvft_pi_x_fqe: None,
            bvft_pi_plus_fqe: None,
        }
    }

    /// The score of one evaluation, `None` when the row lacks it.
    pub fn get(&self, e: Evaluation) -> Option<f64> {
        match e {
            Evaluation::Split(k) => self.splits.get(k).copied(),
            Evaluation::Swap(k) => self.swaps.get(k).copied(),
            Evaluation::Fold { m, j } => self.folds.get(&m).and_then(|f| f.get(j)).copied(),
            Evaluation::BcaSplit(k) => self.bca_splits.get(k).copied(),
            Evaluation::BcaSwap(k) => self.bca_swaps.get(k).copied(),
            Evaluation::TrueValue => self.true_value,
            Evaluation::Bvft(BvftStrategy::PiXFqe) => self.bvft_pi_x_fqe,
            Evaluation::Bvft(BvftStrategy::PiPlusFqe) => self.bvft_pi_plus_fqe,
        }
    }

    /// Sets the true values of the all-data trainings, one per retrain seed, and their
    /// mean (NaN when any is NaN, so a failed retraining never looks best).
    pub fn set_true_values(&mut self, values: Vec<f64>) {
        self.true_value = if values.is_empty() {
            None
        } else {
            Some(values.iter().sum::<f64>() / values.len() as f64)
        };
        self.true_values = values;
    }
}

impl From<String> for AhId {
    fn from(s: String) -> Self {
        AhId(s)
    }
}

/// Scores of every AH pair; rows in any order (selection does not depend on it).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScoreTable {
    /// One row per AH pair.
    pub rows: Vec<AhScores>,
}

impl ScoreTable {
    /// The first of `needed` that some row lacks, with that row's id; `None` when every row
    /// has them all.
    pub fn first_missing(&self, needed: &[Evaluation]) -> Option<(Evaluation, &AhId)> {
        needed.iter().find_map(|&e| {
            self.rows
                .iter()
                .find(|r| r.get(e).is_none())
                .map(|r| (e, &r.id))
        })
    }

    /// Number of RRS splits present in every row.
    pub fn n_splits(&self) -> usize {
        self.rows.iter().map(|r| r.splits.len()).min().unwrap_or(0)
    }

    /// Number of RRS splits whose score and swap score are present in every row.
    pub fn n_swapped_splits(&self) -> usize {
        self.rows
            .iter()
            .map(|r| r.splits.len().min(r.swaps.len()))
            .min()
            .unwrap_or(0)
    }

    /// The best true value over the AH pairs (NaN and missing values skipped), `None` if no
    /// row has one.
    pub fn oracle_value(&self) -> Option<f64> {
        self.rows
            .iter()
            .filter_map(|r| r.true_value)
            .filter(|v| !v.is_nan())
            .reduce(f64::max)
    }
}

/// Serde helpers writing NaN as `null` (JSON has no NaN) and reading `null` as NaN.
mod nan_null {
    fn to_opt(v: &[f64]) -> Vec<Option<f64>> {
        v.iter().map(|x| (!x.is_nan()).then_some(*x)).collect()
    }

    fn from_opt(v: Vec<Option<f64>>) -> Vec<f64> {
        v.into_iter().map(|x| x.unwrap_or(f64::NAN)).collect()
    }

    pub(super) mod vec {
        use serde::{Deserialize, Deserializer, Serialize, Serializer};

        pub(crate) fn serialize<S: Serializer>(v: &[f64], s: S) -> Result<S::Ok, S::Error> {
            super::to_opt(v).serialize(s)
        }

        pub(crate) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
            Ok(super::from_opt(Vec::<Option<f64>>::deserialize(d)?))
        }
    }

    pub(super) mod map {
        use std::collections::BTreeMap;

        use serde::{Deserialize, Deserializer, Serialize, Serializer};

        pub(crate) fn serialize<S: Serializer>(
            m: &BTreeMap<usize, Vec<f64>>,
            s: S,
        ) -> Result<S::Ok, S::Error> {
            m.iter()
                .map(|(k, v)| (*k, super::to_opt(v)))
                .collect::<BTreeMap<_, _>>()
                .serialize(s)
        }

        pub(crate) fn deserialize<'de, D: Deserializer<'de>>(
            d: D,
        ) -> Result<BTreeMap<usize, Vec<f64>>, D::Error> {
            Ok(BTreeMap::<usize, Vec<Option<f64>>>::deserialize(d)?
                .into_iter()
                .map(|(k, v)| (k, super::from_opt(v)))
                .collect())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lookups_and_missing() {
        let mut r = AhScores::new("a");
        r.splits = vec![1.0, 2.0];
        r.swaps = vec![3.0];
        r.folds.insert(5, vec![0.0; 5]);
        assert_eq!(r.get(Evaluation::Split(1)), Some(2.0));
        assert_eq!(r.get(Evaluation::Swap(1)), None);
        assert_eq!(r.get(Evaluation::Fold { m: 5, j: 4 }), Some(0.0));
        assert_eq!(r.get(Evaluation::Fold { m: 3, j: 0 }), None);
        let t = ScoreTable { rows: vec![r] };
        assert_eq!(t.n_splits(), 2);
        assert_eq!(t.n_swapped_splits(), 1);
        let (e, id) = t
            .first_missing(&[Evaluation::Split(0), Evaluation::Swap(1)])
            .unwrap();
        assert_eq!((e, id.0.as_str()), (Evaluation::Swap(1), "a"));
        assert!(t.first_missing(&[Evaluation::Split(0)]).is_none());
        let json = serde_json::to_string(&t).unwrap();
        assert_eq!(serde_json::from_str::<ScoreTable>(&json).unwrap(), t);
        // NaN survives a JSON round trip as null.
        let mut t = t;
        t.rows[0].splits[0] = f64::NAN;
        let json = serde_json::to_string(&t).unwrap();
        assert!(json.contains("[null,2.0]"), "{json}");
        let back: ScoreTable = serde_json::from_str(&json).unwrap();
        assert!(back.rows[0].splits[0].is_nan());
    }
}
