//! A slice of a pipeline's replicates, run in a sitting of its own
//! (`flow run P --replicates 4-6`), and the combination of the slices' results into the
//! files one run of all of them writes (`flow combine P`).
//!
//! Replicate `r`'s tasks do not depend on how many replicates the pipeline lists or which
//! others run, so a slice computes exactly the tasks of those replicates in a whole run.
//! Its report covers only them and goes to `results/<name>.replicates-4-6/`; the report
//! files of consecutive slices from replicate 1 combine (`Pipeline::combine`) into the
//! files of a run of replicates `1..=N`, byte for byte (test `slices_combine_into_the_whole`).

use std::fmt;
use std::ops::Range;
use std::str::FromStr;

use crate::stage::ReportFiles;

use super::Pipeline;

/// Replicates `first..first + count` (from 0), written `A-B` (from 1, both included) or `A`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub struct Slice {
    /// The first replicate, from 0.
    pub first: u32,
    /// How many.
    pub count: u32,
}

impl Slice {
    /// The replicates, from 0.
    pub fn range(self) -> Range<u32> {
        self.first..self.first + self.count
    }
}

impl fmt::Display for Slice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}-{}", self.first + 1, self.first + self.count)
    }
}

impl FromStr for Slice {
    type Err = String;

    fn from_str(s: &str) -> Result<Slice, String> {
        let num = |t: &str| {
            t.trim().parse::<u32>().ok().filter(|&n| n >= 1).ok_or_else(|| {
                format!("`{s}` is not a replicate or a range of them: expected A or A-B, from 1 (e.g. 4-6)")
            })
        };
        let (a, b) = match s.split_once('-') {
            Some((a, b)) => (num(a)?, num(b)?),
            None => {
                let a = num(s)?;
                (a, a)
            }
        };
        if b < a {
            return Err(format!("`{s}`: the range ends before it starts"));
        }
        Ok(Slice {
            first: a - 1,
            count: b - a + 1,
        })
    }
}

/// The folder suffix of a slice's results: `<name>.replicates-4-6`.
const SUFFIX: &str = ".replicates-";

impl Pipeline {
    /// The replicates this pipeline's expansion holds, from 0: all of them, or its slice.
    pub fn replicate_range(&self) -> Range<u32> {
        match self.slice {
            Some(s) => s.range(),
            None => 0..self.replicates,
        }
    }

    /// The pipeline cut to the replicates of `slice`, whose results folder is
    /// `<name>.replicates-A-B`. A slice past the pipeline's `replicates` is refused.
    pub fn only(mut self, slice: Slice) -> Result<Pipeline, String> {
        if self.slice.is_some() {
            return Err("the pipeline is a slice already".into());
        }
        if slice.first + slice.count > self.replicates {
            return Err(format!(
                "--replicates {slice}: {} lists {} replicate(s)",
                self.file.display(),
                self.replicates
            ));
        }
        self.name = Self::slice_name(&self.name, slice);
        self.slice = Some(slice);
        Ok(self)
    }

    /// The results folder name of `slice` of the pipeline called `name`.
    pub fn slice_name(name: &str, slice: Slice) -> String {
        format!("{name}{SUFFIX}{slice}")
    }

    /// The slice a results folder name `folder` holds, when it is one of this pipeline's.
    pub fn slice_of(&self, folder: &str) -> Option<Slice> {
        let rest = folder.strip_prefix(&self.name)?.strip_prefix(SUFFIX)?;
        let s: Slice = rest.parse().ok()?;
        (s.to_string() == rest).then_some(s)
    }

    /// The report files of replicates `1..=N` from those of slices (replicate order, the
    /// first from replicate 1, each next one starting where the last ended; `N` their end,
    /// at most the pipeline's `replicates`): the files a run of the pipeline cut to its
    /// first `N` replicates writes.
    pub fn combine(&self, slices: &[(Slice, &ReportFiles)]) -> Result<ReportFiles, String> {
        let mut next = 0;
        for (s, _) in slices {
            if s.first != next {
                return Err(if s.first > next {
                    format!(
                        "replicate(s) {} missing before {s}",
                        Slice {
                            first: next,
                            count: s.first - next
                        }
                    )
                } else {
                    format!("slice {s} overlaps the slice before it")
                });
            }
            next = s.first + s.count;
        }
        if next == 0 || next > self.replicates {
            return Err(format!(
                "the slices end at replicate {next}; the pipeline lists {}",
                self.replicates
            ));
        }
        let mut p = self.report_params();
        p.first_replicate = 0;
        p.replicates = next;
        let files: Vec<_> = slices.iter().map(|(_, f)| &f.files).collect();
        Ok(ReportFiles {
            files: crate::stage::combine_report(&p, &files)?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::{report_files, run_expanded};

    /// A small Sepsis pipeline of 3 replicates (two cheap algorithms, RRS-3 and CV-5, the
    /// cross-fitted oracle) in a folder of its own.
    fn three_replicates() -> (Pipeline, tempfile::TempDir) {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("p.yaml");
        std::fs::write(
            &p,
            "name: t\nseed: 3\ndataset: {env: sepsis-pomdp, trajectories: 40}\n\
             splits:\n  rrs: {repeats: 3}\n  cv: [5]\n\
             algorithms:\n  - algo: pmdp\n    grid: {beta: [0, 0.5], iterations: [20]}\n\
             \x20 - algo: pois\n    grid: {epochs: [1, 2], hidden: [[8, 8]]}\n\
             ope: wis\nselectors: [one-split, bca, cv-2, cv-5, rrs-2, rrs-3, oracle]\n\
             retrain: {seeds: 2}\nreplicates: 3\n",
        )
        .unwrap();
        (super::super::load(&p).unwrap(), dir)
    }

    /// Issue 24: replicates run in separate sittings combine into the files one run of all
    /// of them writes, byte for byte (methods.csv, paired.csv and summary.md included),
    /// and a slice computes exactly its replicates' tasks of the whole run.
    #[test]
    fn slices_combine_into_the_whole() {
        let (p, _d) = three_replicates();
        let cache = tempfile::tempdir().unwrap();
        let whole_plan = p.expand().unwrap();
        let whole = report_files(&run_expanded(&whole_plan, cache.path(), 2), &whole_plan);
        assert!(whole.files.contains_key("paired.csv"));

        let (a, b): (Slice, Slice) = ("1".parse().unwrap(), "2-3".parse().unwrap());
        let fresh = tempfile::tempdir().unwrap();
        let mut parts = Vec::new();
        let mut slice_keys = std::collections::BTreeSet::new();
        for s in [a, b] {
            let cut = p.clone().only(s).unwrap();
            assert_eq!(cut.name, format!("t.replicates-{s}"));
            let e = cut.expand().unwrap();
            // Each sitting on a cache of its own (another machine).
            let sitting = fresh.path().join(s.to_string());
            parts.push((s, report_files(&run_expanded(&e, &sitting, 1), &e)));
            slice_keys.extend(
                e.dag
                    .tasks()
                    .filter(|t| t.stage() != "report")
                    .map(|t| t.key()),
            );
        }
        let whole_keys: std::collections::BTreeSet<_> = whole_plan
            .dag
            .tasks()
            .filter(|t| t.stage() != "report")
            .map(|t| t.key())
            .collect();
        assert_eq!(
            slice_keys, whole_keys,
            "the slices' tasks are the whole run's"
        );
        // A slice's own report numbers its replicates as the whole run does.
        assert!(parts[1].1.files["replicates.csv"].contains("\n2,"));
        assert!(!parts[1].1.files["replicates.csv"].contains("\n1,"));

        let refs: Vec<(Slice, &ReportFiles)> = parts.iter().map(|(s, f)| (*s, f)).collect();
        let combined = p.combine(&refs).unwrap();
        assert_eq!(
            combined.files.keys().collect::<Vec<_>>(),
            whole.files.keys().collect::<Vec<_>>()
        );
        for (name, text) in &whole.files {
            assert_eq!(&combined.files[name], text, "{name}");
        }

        // Replicate 1 alone combines into its own slice's files (a pipeline of 1).
        assert_eq!(p.combine(&refs[..1]).unwrap(), parts[0].1);
        let gap = p.combine(&refs[1..]).unwrap_err();
        assert!(gap.contains("replicate(s) 1-1 missing before 2-3"), "{gap}");
        let twice = p.combine(&[refs[0], refs[0]]).unwrap_err();
        assert!(twice.contains("overlaps"), "{twice}");
    }

    #[test]
    fn slices_parse_from_one_and_print_back() {
        let s: Slice = "4-6".parse().unwrap();
        assert_eq!((s.first, s.count, s.to_string()), (3, 3, "4-6".to_string()));
        let one: Slice = "2".parse().unwrap();
        assert_eq!(
            (one.first, one.count, one.to_string()),
            (1, 1, "2-2".to_string())
        );
        for bad in ["0", "0-2", "3-2", "a", "1-", "-3", ""] {
            assert!(bad.parse::<Slice>().is_err(), "{bad}");
        }
    }
}
