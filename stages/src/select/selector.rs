//! The selection procedures, by the names users type, and the choice they make.
//!
//! Every selector turns a row of the [`ScoreTable`] into one number and picks the AH pair
//! with the highest. A NaN number (missing or failed evaluation, or a mean containing one)
//! never wins. Ties are broken by a uniform draw from the caller's random stream (the
//! select task's own stream, seeded by its key, or the figure procedure's stream) over the
//! tied pairs in id order, so a tie never favours an id for its spelling: in the chain of
//! Theorem 1 every horizon that learned the same policy ties, and the bare default
//! `horizon` (h = 6) would otherwise win every such tie. The draw is consumed only when
//! there is a tie, and row order does not matter.

use std::cmp::Ordering;
use std::fmt;
use std::str::FromStr;

use rand::Rng;
use serde::{Deserialize, Serialize};

use super::methods::METHODS;
use super::{AhId, AhScores, Evaluation, ScoreTable};
use crate::{Error, Result};

/// One selection procedure, defined once (one file in `select/methods/`, listed in
/// [`METHODS`]): its name, what it reads and how it scores a row. Everything else (the
/// pipeline check, the planner, the select stage, the figure procedure, the report and
/// the error message that lists the selectors) asks a [`Selector`], which asks this.
pub(crate) trait Method: Sync + 'static {
    /// The name users write (`one-split`), or the stem of a counted family (`rrs` for
    /// `rrs-K`).
    fn stem(&self) -> &'static str;
    /// The count a family takes (`K` of `rrs-K`), if it takes one.
    fn count(&self) -> Option<Count>;
    /// What the selector reads with count `n` (0 for one without a count).
    fn needs(&self, n: usize) -> Needs;
    /// The selection score of one row on the given RRS evaluations (ignored by
    /// selectors that read none). NaN when an evaluation is missing or NaN.
    fn score(&self, n: usize, row: &AhScores, set: &SplitSet) -> f64;
    /// The retrain seeds, of `n`, whose true values report this method's choice: all of
    /// them, except for a method that chooses on true values (the oracle), which reports
    /// on the seeds it did not choose on.
    fn reported_seeds(&self, n: usize) -> std::ops::Range<usize> {
        0..n
    }
    /// Whether this is SSR, the method the report's paired differences compare every
    /// other method with.
    fn is_ssr(&self) -> bool {
        false
    }
    /// Its columns in the paper's Table *alldomains* (`flow report`), shown for every
    /// pipeline, in [`METHODS`]' order. None by default: a pipeline that lists the
    /// selector then gets a column of its own for it, after the declared ones.
    fn table_columns(&self) -> &'static [Column] {
        &[]
    }
}

/// A column a [`Method`] declares in Table *alldomains*, with its LaTeX heading.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Column {
    /// The selector itself (one without a count): `oracle`.
    Own(&'static str),
    /// The family with this count: `cv-5`.
    Count(usize, &'static str),
    /// The family with any count, headed by its stem: `nested-cv`.
    AnyCount(&'static str),
}

/// The columns of Table *alldomains* that the selectors declare, in [`METHODS`]' order:
/// what `flow report` hands the report (`flow_report::PipelineInput::columns`).
pub fn table_columns() -> Vec<flow_results::TableColumn> {
    let mut cols = Vec::new();
    for m in METHODS {
        for c in m.table_columns() {
            let (name, n, any_count, latex) = match *c {
                Column::Own(latex) => (m.stem().to_string(), 0, false, latex),
                Column::Count(n, latex) => (format!("{}-{n}", m.stem()), n, false, latex),
                Column::AnyCount(latex) => (m.stem().to_string(), 0, true, latex),
            };
            cols.push(flow_results::TableColumn {
                name,
                any_count,
                latex: latex.to_string(),
                // The oracle selects on the true values: it is the bar, not a contender.
                contends: !m.needs(n).truth,
            });
        }
    }
    cols
}

/// A counted family's count: its letter in the docs and its least value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Count {
    /// `K` or `M`.
    pub letter: char,
    /// The least count.
    pub min: usize,
}

/// What a selector reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Needs {
    /// How many RRS splits it averages (the first `K` by default; `K` drawn ones in the
    /// figure procedure); `None` for a selector that reads no choice of splits.
    pub rrs_splits: Option<usize>,
    /// Whether it reads the swap of each split it uses.
    pub swaps: bool,
    /// The M-fold partition it reads.
    pub folds: Option<usize>,
    /// Whether it reads the BCa bounds of its splits' scores instead of the scores.
    pub bca: bool,
    /// Whether it reads true values (the oracle: selection on the test set).
    pub truth: bool,
    /// The BVFT tournament it reads (on the first RRS split, whatever the figure draws).
    pub bvft: Option<super::BvftStrategy>,
}

impl Needs {
    /// The first `k` RRS splits' scores.
    pub(crate) fn splits(k: usize) -> Needs {
        Needs {
            rrs_splits: Some(k),
            ..Needs::default()
        }
    }
}

/// A selection procedure with its count, by the name users type (`one-split`, `bca`,
/// `cv-2`, `cv-M`, `nested-cv-K`, `rrs-K`, `oracle`; paper appendix "Experiment Detail
/// Summary"). Ordered as the paper's table lists the methods, then by count.
#[derive(Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Selector {
    /// Position in [`METHODS`].
    method: u8,
    /// The count (0 without one).
    n: usize,
}

impl Selector {
    fn method(self) -> &'static dyn Method {
        METHODS[self.method as usize]
    }

    /// SSR with `k` splits (`rrs-k`).
    pub fn ssr(k: usize) -> Selector {
        let method = METHODS
            .iter()
            .position(|m| m.is_ssr())
            .expect("SSR is listed");
        Selector {
            method: method as u8,
            n: k,
        }
    }

    /// Every selector users may write, as they write it (`rrs-K` for a family).
    pub fn syntax() -> Vec<String> {
        METHODS
            .iter()
            .map(|m| match m.count() {
                Some(c) => format!("{}-{} ({} >= {})", m.stem(), c.letter, c.letter, c.min),
                None => m.stem().to_string(),
            })
            .collect()
    }

    /// What it reads.
    pub fn needs(self) -> Needs {
        self.method().needs(self.n)
    }

    /// RRS repeats the selector reads (a BVFT selector: the first split's).
    pub fn rrs_needed(self) -> usize {
        let n = self.needs();
        n.rrs_splits.unwrap_or(usize::from(n.bvft.is_some()))
    }

    /// The M-fold partition it reads, if one (`cv-2` uses the first RRS split instead).
    pub fn folds_needed(self) -> Option<usize> {
        self.needs().folds
    }

    /// How many RRS splits the selector averages over (`None`: it uses no choice among
    /// splits: `cv-M`, `oracle`). `one-split`, `bca` and `cv-2` use one.
    pub fn rrs_splits_used(self) -> Option<usize> {
        self.needs().rrs_splits
    }

    /// Whether the selector needs the swap of each split it uses.
    pub fn needs_swaps(self) -> bool {
        self.needs().swaps
    }

    /// Whether it reads BCa bounds (then every RRS score gets one).
    pub fn needs_bca(self) -> bool {
        self.needs().bca
    }

    /// Whether it reads true values: the oracle, which is the target, not a method.
    pub fn needs_truth(self) -> bool {
        self.needs().truth
    }

    /// The retrain seeds, of `n`, whose true values report the choice: all of them but
    /// for the oracle, which picks on the first half and reports on the rest
    /// (cross-fitted; the same one seed when there is one).
    pub fn reported_seeds(self, n: usize) -> std::ops::Range<usize> {
        self.method().reported_seeds(n)
    }

    /// The true value that reports a choice of `row`: its mean over
    /// [`Selector::reported_seeds`] (the row's mean over every seed for every selector but
    /// the oracle).
    pub fn reported_value(self, row: &AhScores) -> Option<f64> {
        let n = row.true_values.len();
        let seeds = self.reported_seeds(n);
        if seeds == (0..n) {
            return row.true_value;
        }
        Some(super::methods::mean(row.true_values[seeds].iter().copied()))
    }

    /// Whether this is SSR (`rrs-K`).
    pub fn is_ssr(self) -> bool {
        self.method().is_ssr()
    }

    /// The evaluations the selector reads, for its default splits `0..K`. The pipeline
    /// rejects a selector whose evaluations its file does not build. `bca` reads the
    /// bootstrap of split 0 (its policy is trained on `train_0`).
    pub fn required(self) -> Vec<Evaluation> {
        let n = self.needs();
        let k = n.rrs_splits.unwrap_or(0);
        if n.truth {
            vec![Evaluation::TrueValue]
        } else if let Some(s) = n.bvft {
            vec![Evaluation::Bvft(s)]
        } else if n.bca {
            (0..k).map(Evaluation::BcaSplit).collect()
        } else if let Some(m) = n.folds {
            (0..m).map(|j| Evaluation::Fold { m, j }).collect()
        } else {
            let mut v: Vec<Evaluation> = (0..k).map(Evaluation::Split).collect();
            if n.swaps {
                v.extend((0..k).map(Evaluation::Swap));
            }
            v
        }
    }

    /// The selection score of one row on the given RRS evaluations (ignored by selectors
    /// that use none). NaN when an evaluation is missing or NaN.
    pub fn score_with(self, row: &AhScores, set: &SplitSet) -> f64 {
        self.method().score(self.n, row, set)
    }

    /// Errors naming the first evaluation the table lacks.
    pub fn check(self, table: &ScoreTable) -> Result<()> {
        if table.rows.is_empty() {
            return Err(Error::Data("the score table has no AH pairs".into()));
        }
        match table.first_missing(&self.required()) {
            None => Ok(()),
            Some((e, ah)) => Err(Error::Data(format!(
                "selector `{self}` needs the {e}, which AH pair `{ah}` lacks"
            ))),
        }
    }
}

impl fmt::Display for Selector {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let m = self.method();
        match m.count() {
            Some(_) => write!(f, "{}-{}", m.stem(), self.n),
            None => f.write_str(m.stem()),
        }
    }
}

impl fmt::Debug for Selector {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Selector({self})")
    }
}

/// [`Selector::syntax`], made once for error messages.
static SYNTAX: std::sync::LazyLock<Vec<&'static str>> = std::sync::LazyLock::new(|| {
    Selector::syntax()
        .into_iter()
        .map(|x| &*Box::leak(x.into_boxed_str()))
        .collect()
});

impl FromStr for Selector {
    type Err = Error;

    /// The first method of [`METHODS`] whose name fits: an exact name, or a family's
    /// stem, a dash and a count of at least its least value.
    fn from_str(s: &str) -> Result<Self> {
        let bad = |why: String| Error::Param {
            field: "selector".into(),
            msg: format!("`{s}`: {why}; expected {}", Selector::syntax().join(", ")),
        };
        for (i, m) in METHODS.iter().enumerate() {
            let method = i as u8;
            let Some(c) = m.count() else {
                if s == m.stem() {
                    return Ok(Selector { method, n: 0 });
                }
                continue;
            };
            let Some(tail) = s.strip_prefix(m.stem()).and_then(|t| t.strip_prefix('-')) else {
                continue;
            };
            let n: usize = tail
                .parse()
                .map_err(|_| bad("the count is not a whole number".into()))?;
            if n < c.min {
                return Err(bad(format!("the count must be at least {}", c.min)));
            }
            return Ok(Selector { method, n });
        }
        Err(Error::Name(crate::names::UnknownName {
            what: "selector",
            got: s.to_string(),
            expected: &SYNTAX,
        }))
    }
}

impl Serialize for Selector {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for Selector {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        d.deserialize_str(crate::names::ParseVisitor::<Selector>::new())
    }
}

/// The RRS evaluations a split-based selector averages.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SplitSet {
    /// Split indices: `one-split` and `rrs-K` read split `k`; `cv-2` and `nested-cv-K`
    /// read `(split k + swap k) / 2`.
    Splits(Vec<usize>),
    /// Directed halves, each [`Evaluation::Split`] or [`Evaluation::Swap`] (train on one
    /// half, score on the other): `one-split` and `rrs-K` average the named scores; `cv-2`
    /// and `nested-cv-K` use the pair of each named split.
    Halves(Vec<Evaluation>),
}

/// The pair a selector picked.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Choice {
    /// The chosen pair.
    pub ah: AhId,
    /// Its selection score (for `oracle`, its mean true value over the retrain seeds it
    /// picks on).
    pub score: f64,
    /// Its true value, when the table has one ([`Selector::reported_value`]: for `oracle`,
    /// the mean over the retrain seeds it did not pick on).
    pub true_value: Option<f64>,
    /// How many pairs shared the best score (1: no tie; the choice was drawn among them).
    pub tied: usize,
}

impl Selector {
    /// The default splits: `0..K` for selectors that use `K` RRS splits, else none.
    pub fn default_splits(self) -> SplitSet {
        SplitSet::Splits((0..self.rrs_splits_used().unwrap_or(0)).collect())
    }

    /// Picks the pair with the highest score on the default splits, ties drawn from `rng`.
    /// Shapes: any number of rows; errors if the table lacks an evaluation the selector
    /// needs or no row scores a number.
    pub fn select<R: Rng + ?Sized>(self, table: &ScoreTable, rng: &mut R) -> Result<Choice> {
        self.check(table)?;
        self.select_with(table, &self.default_splits(), rng)
    }

    /// Picks the pair with the highest score on the given RRS evaluations (the figure
    /// procedure's drawn splits), ties drawn from `rng`. Does not check the table; missing
    /// scores are NaN.
    pub fn select_with<R: Rng + ?Sized>(
        self,
        table: &ScoreTable,
        set: &SplitSet,
        rng: &mut R,
    ) -> Result<Choice> {
        let scored: Vec<(&AhScores, f64)> = table
            .rows
            .iter()
            .map(|r| (r, self.score_with(r, set)))
            .filter(|(_, s)| !s.is_nan())
            .collect();
        let best = scored
            .iter()
            .map(|(_, s)| *s)
            .reduce(f64::max)
            .ok_or_else(|| Error::Data(format!("selector `{self}`: no AH pair has a score")))?;
        let mut tied: Vec<&AhScores> = scored
            .iter()
            .filter(|(_, s)| *s == best)
            .map(|(r, _)| *r)
            .collect();
        tied.sort_by(|a, b| a.id.cmp(&b.id));
        let row = if tied.len() == 1 {
            tied[0]
        } else {
            tied[rng.random_range(0..tied.len())]
        };
        Ok(Choice {
            ah: row.id.clone(),
            score: best,
            true_value: self.reported_value(row),
            tied: tied.len(),
        })
    }

    /// Every row's score on the default splits, in the table's row order.
    pub fn scores(self, table: &ScoreTable) -> Vec<f64> {
        let splits = self.default_splits();
        table
            .rows
            .iter()
            .map(|r| self.score_with(r, &splits))
            .collect()
    }
}

/// The ranking order of the top-k measure: higher score first, then smaller id. Scores
/// are not NaN. (Selection itself draws among ties; a ranking needs a total order.)
pub(crate) fn beats(s: f64, id: &AhId, other: f64, other_id: &AhId) -> bool {
    match s.partial_cmp(&other) {
        Some(Ordering::Greater) => true,
        Some(Ordering::Less) => false,
        _ => id < other_id,
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// Four pairs, 3 RRS splits with swaps, a 5-fold partition, BCa and true values:
    ///
    /// | ah | splits        | swaps         | cv-5 mean | bca  | true |
    /// |----|---------------|---------------|-----------|------|------|
    /// | a  | 5, 0, 0       | 0, 0, 0       | 1         | 0.5  | 1    |
    /// | b  | 1, 2, 3       | 3, 2, 1       | 2         | 0.1  | 3    |
    /// | c  | 0, 4, 4       | 0, 4, 4       | 3         | NaN  | 2    |
    /// | d  | 1, 1, 1       | 1, 1, 1       | NaN       | 0.5  | 4    |
    pub(crate) fn table() -> ScoreTable {
        let row = |id: &str, splits: [f64; 3], swaps: [f64; 3], cv: f64, bca: f64, t: f64| {
            let mut r = AhScores::new(id);
            r.splits = splits.to_vec();
            r.swaps = swaps.to_vec();
            r.folds.insert(5, vec![cv; 5]);
            r.bca_splits = vec![bca, 0.0, 0.0];
            r.true_value = Some(t);
            r
        };
        ScoreTable {
            rows: vec![
                row("d", [1.0; 3], [1.0; 3], f64::NAN, 0.5, 4.0),
                row("c", [0.0, 4.0, 4.0], [0.0, 4.0, 4.0], 3.0, f64::NAN, 2.0),
                row("b", [1.0, 2.0, 3.0], [3.0, 2.0, 1.0], 2.0, 0.1, 3.0),
                row("a", [5.0, 0.0, 0.0], [0.0; 3], 1.0, 0.5, 1.0),
            ],
        }
    }

    pub(crate) fn sel(s: &str) -> Selector {
        s.parse().unwrap()
    }

    fn rng() -> rand_chacha::ChaCha20Rng {
        rand::SeedableRng::seed_from_u64(0)
    }

    fn pick(s: &str) -> (String, f64) {
        let c = s
            .parse::<Selector>()
            .unwrap()
            .select(&table(), &mut rng())
            .unwrap();
        (c.ah.0, c.score)
    }

    #[test]
    fn parse_and_display() {
        for s in [
            "one-split",
            "bca",
            "cv-2",
            "cv-5",
            "nested-cv-3",
            "rrs-10",
            "oracle",
        ] {
            assert_eq!(s.parse::<Selector>().unwrap().to_string(), s);
        }
        assert_eq!("cv-5".parse::<Selector>().unwrap(), sel("cv-5"));
        assert_eq!("cv-2".parse::<Selector>().unwrap(), sel("cv-2"));
        for s in [
            "cv-1",
            "rrs-0",
            "rrs-x",
            "rrs",
            "cv",
            "k-fold",
            "nested-cv-0",
        ] {
            assert!(s.parse::<Selector>().is_err(), "{s}");
        }
        assert_eq!(sel("rrs-5").rrs_needed(), 5);
        assert_eq!(sel("cv-2").rrs_needed(), 1);
        assert!(sel("cv-2").needs_swaps() && !sel("rrs-2").needs_swaps());
        assert_eq!(sel("cv-5").folds_needed(), Some(5));
        assert_eq!(sel("cv-2").folds_needed(), None);
        let j = serde_json::to_string(&sel("rrs-5")).unwrap();
        assert_eq!(j, "\"rrs-5\"");
        assert_eq!(serde_json::from_str::<Selector>(&j).unwrap(), sel("rrs-5"));
    }

    #[test]
    fn each_selector_on_the_table() {
        // one-split: split 0 = a 5, b 1, c 0, d 1 -> a.
        assert_eq!(pick("one-split"), ("a".into(), 5.0));
        // bca: a 0.5 and d 0.5 tie, c NaN never wins -> a or d, drawn.
        let (id, score) = pick("bca");
        assert!(score == 0.5 && (id == "a" || id == "d"), "{id}");
        // cv-2: (split0 + swap0)/2 = a 2.5, b 2, c 0, d 1 -> a.
        assert_eq!(pick("cv-2"), ("a".into(), 2.5));
        // cv-5: a 1, b 2, c 3, d NaN -> c.
        assert_eq!(pick("cv-5"), ("c".into(), 3.0));
        // nested-cv-2: s_0, s_1 = a 2.5, 0; b 2, 2; c 0, 4; d 1, 1 -> b and c tie at 2.
        let (id, score) = pick("nested-cv-2");
        assert!(score == 2.0 && (id == "b" || id == "c"), "{id}");
        // nested-cv-3: a 5/6, b 2, c 8/3, d 1 -> c.
        assert_eq!(pick("nested-cv-3").0, "c");
        // rrs-2: a 2.5, b 1.5, c 2, d 1 -> a.  rrs-3: a 5/3, b 2, c 8/3, d 1 -> c.
        assert_eq!(pick("rrs-2"), ("a".into(), 2.5));
        assert_eq!(pick("rrs-3").0, "c");
        assert_eq!(pick("oracle"), ("d".into(), 4.0));
    }

    #[test]
    fn ties_are_drawn_from_the_stream_and_ignore_row_order() {
        let t = table();
        let mut seen = std::collections::BTreeSet::new();
        for seed in 0..40 {
            let mut r: rand_chacha::ChaCha20Rng = rand::SeedableRng::seed_from_u64(seed);
            let c = sel("bca").select(&t, &mut r).unwrap();
            assert_eq!(c.tied, 2);
            // The same stream picks the same pair whatever the row order.
            let mut rev = t.clone();
            rev.rows.reverse();
            let mut r2: rand_chacha::ChaCha20Rng = rand::SeedableRng::seed_from_u64(seed);
            assert_eq!(sel("bca").select(&rev, &mut r2).unwrap(), c);
            seen.insert(c.ah.0);
        }
        assert_eq!(seen.into_iter().collect::<Vec<_>>(), ["a", "d"]);
        // No tie: no draw is consumed.
        let mut r: rand_chacha::ChaCha20Rng = rand::SeedableRng::seed_from_u64(1);
        let c = sel("rrs-3").select(&t, &mut r).unwrap();
        assert_eq!((c.ah.0.as_str(), c.tied), ("c", 1));
        let mut fresh: rand_chacha::ChaCha20Rng = rand::SeedableRng::seed_from_u64(1);
        assert_eq!(
            rand::Rng::random::<u64>(&mut r),
            rand::Rng::random::<u64>(&mut fresh)
        );
    }

    #[test]
    fn missing_evaluations_are_rejected() {
        let t = table();
        let err = sel("rrs-5").check(&t).unwrap_err().to_string();
        assert!(err.contains("rrs split 3"), "{err}");
        assert!(sel("cv-3").select(&t, &mut rng()).is_err());
        assert!(sel("nested-cv-4").select(&t, &mut rng()).is_err());
        let mut t = t;
        t.rows[0].swaps.clear();
        assert!(sel("cv-2").select(&t, &mut rng()).is_err());
        assert!(sel("rrs-3").select(&t, &mut rng()).is_ok());
        assert_eq!(
            sel("nested-cv-2").required(),
            vec![
                Evaluation::Split(0),
                Evaluation::Split(1),
                Evaluation::Swap(0),
                Evaluation::Swap(1)
            ]
        );
    }

    #[test]
    fn nan_never_wins_and_all_nan_is_an_error() {
        let mut t = table();
        for r in &mut t.rows {
            r.splits[0] = f64::NAN;
        }
        assert!(sel("one-split").select(&t, &mut rng()).is_err());
        t.rows[2].splits[0] = -100.0; // b
        assert_eq!(sel("one-split").select(&t, &mut rng()).unwrap().ah.0, "b");
        // Row order does not matter.
        let mut r = table();
        r.rows.reverse();
        for s in ["one-split", "bca", "cv-2", "cv-5", "nested-cv-2", "rrs-3"] {
            let s: Selector = s.parse().unwrap();
            assert_eq!(
                s.select(&r, &mut rng()).unwrap(),
                s.select(&table(), &mut rng()).unwrap()
            );
        }
    }
}
