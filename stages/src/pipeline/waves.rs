//! A pipeline's graph in waves, so that a run of many replicates holds one replicate's
//! tasks at a time (issue 25: memory flat in the number of replicates).
//!
//! Replicate `r`'s tasks depend on no other replicate's (`slice.rs`), so the graph of
//! [`Pipeline::expand`] splits into one wave per replicate and a last wave of the report
//! alone. The tasks every replicate shares (an imported file, its import, the subset of
//! all its data) are the first wave's; a later wave is expanded [`Dag::after`] the first,
//! which makes them tasks it reads rather than its own, and the report's wave reads each
//! replicate's score table and retrainings. The waves' tasks are exactly the whole graph's, each in one
//! wave, with the same keys (test `waves_are_the_whole_graph`), so a run by waves caches
//! what a run of the whole graph does. A pipeline of one replicate is one wave: the whole.

use flow_engine::{Dag, TaskKey, TaskKind};

use std::sync::Arc;

use flow_engine::KeySet;

use super::expand::ExternalInput;
use super::validate::Pipeline;
use crate::stage::report::{ReportInputs, ReportStage};

/// What a wave holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WaveOf {
    /// The whole graph (a pipeline of one replicate), whose report has this key.
    Whole(TaskKey),
    /// Replicate `r` (from 0) without the report.
    Replicate(u32),
    /// The report alone, with this key.
    Report(TaskKey),
}

/// One wave: its tasks, the files to record before it runs, and what it is.
#[derive(Debug)]
pub struct Wave {
    /// Its tasks.
    pub dag: Dag,
    /// Files to ingest before running it (the first wave's).
    pub external: Vec<ExternalInput>,
    /// What it holds.
    pub of: WaveOf,
}

impl Wave {
    /// The report's key, in the wave that holds the report.
    pub fn report(&self) -> Option<TaskKey> {
        match self.of {
            WaveOf::Whole(k) | WaveOf::Report(k) => Some(k),
            WaveOf::Replicate(_) => None,
        }
    }
}

/// The waves of a pipeline, expanded one at a time as they are asked for.
pub struct Waves<'p> {
    pipeline: &'p Pipeline,
    /// The replicates still to expand.
    next: std::ops::Range<u32>,
    /// The keys of the first wave, once given.
    first: Option<Arc<KeySet<TaskKey>>>,
    /// The report's inputs from the replicate waves given so far.
    inputs: ReportInputs,
    done: bool,
}

impl Pipeline {
    /// The graph of [`Pipeline::expand`] in waves: one per replicate, then the report; or
    /// the whole graph as one wave for a pipeline of one replicate.
    pub fn waves(&self) -> Waves<'_> {
        Waves {
            pipeline: self,
            next: self.replicate_range(),
            first: None,
            inputs: ReportInputs::default(),
            done: false,
        }
    }

    /// How many waves [`Pipeline::waves`] gives.
    pub fn wave_count(&self) -> usize {
        match self.replicate_range().len() {
            0 | 1 => 1,
            n => n + 1,
        }
    }

    /// The last wave, which holds the report (the whole graph for one replicate),
    /// expanding the graph a wave at a time.
    pub fn report_wave(&self) -> flow_engine::Result<Wave> {
        let mut last = None;
        for wave in self.waves() {
            // Each replicate's wave is dropped before the next is expanded.
            let wave = wave?;
            if wave.report().is_some() {
                last = Some(wave);
            }
        }
        Ok(last.expect("the last wave holds the report"))
    }

    /// The key of the report task, expanding the graph a wave at a time.
    pub fn report_key(&self) -> flow_engine::Result<TaskKey> {
        Ok(self
            .report_wave()?
            .report()
            .expect("the last wave holds the report"))
    }
}

impl Iterator for Waves<'_> {
    type Item = flow_engine::Result<Wave>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        let p = self.pipeline;
        if p.wave_count() == 1 {
            self.done = true;
            return Some(p.expand().map(|e| Wave {
                dag: e.dag,
                external: e.external,
                of: WaveOf::Whole(e.report),
            }));
        }
        Some(match self.next.next() {
            Some(r) => self.replicate(r),
            None => {
                self.done = true;
                self.report()
            }
        })
    }
}

impl Waves<'_> {
    fn replicate(&mut self, r: u32) -> flow_engine::Result<Wave> {
        let dag = match &self.first {
            Some(first) => Dag::after(first.clone()),
            None => Dag::new(),
        };
        let (dag, mut external, inputs) = self.pipeline.expand_replicates(dag, r..r + 1)?;
        crate::stage::registry().check_dag(&dag)?;
        // The shared files are ingested with the first wave.
        external.retain(|x| dag.get(&x.spec.key()).is_some());
        if self.first.is_none() {
            self.first = Some(Arc::new(dag.key_set()));
        }
        self.inputs.replicates.extend(inputs.replicates);
        Ok(Wave {
            dag,
            external,
            of: WaveOf::Replicate(r),
        })
    }

    fn report(&mut self) -> flow_engine::Result<Wave> {
        let mut dag = Dag::new();
        let inputs = std::mem::take(&mut self.inputs);
        for rep in &inputs.replicates {
            dag.earlier_key(rep.scores.key());
            for d in &rep.retrains {
                dag.earlier_key(d.key());
            }
        }
        let p = self.pipeline.report_params();
        let report = dag.add_task(ReportStage::task(&p, &inputs, "report")?)?;
        crate::stage::registry().check_dag(&dag)?;
        Ok(Wave {
            dag,
            external: Vec::new(),
            of: WaveOf::Report(report.key()),
        })
    }
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeSet;

    use super::*;

    /// A pipeline of `replicates` on an imported CSV, so that the waves share a file.
    fn csv_pipeline(replicates: u32) -> (Pipeline, tempfile::TempDir) {
        super::super::expand::tests::csv_pipeline(&format!("replicates: {replicates}\n"))
    }

    /// Issue 25: the waves of a pipeline of 3 replicates are its whole graph, each task in
    /// exactly one wave with the same parameters, inputs and label, each earlier task a
    /// wave reads in a wave before it, and the last wave the report with the whole
    /// graph's key. No wave holds more than one replicate (with the shared file).
    #[test]
    fn waves_are_the_whole_graph() {
        let (p, _d) = csv_pipeline(3);
        let whole = p.expand().unwrap();
        let waves: Vec<Wave> = p.waves().map(Result::unwrap).collect();
        assert_eq!(waves.len(), p.wave_count());
        assert_eq!(waves.len(), 4);
        let mut seen = BTreeSet::new();
        for (i, w) in waves.iter().enumerate() {
            for k in w.dag.earlier() {
                assert!(seen.contains(k), "wave {i} reads {k:?} of no earlier wave");
            }
            for t in w.dag.tasks() {
                let k = t.key();
                assert!(seen.insert(k), "task `{}` in two waves", t.label);
                let there = whole.dag.get(&k).expect("a task of the whole graph");
                assert_eq!(
                    (&t.label, &t.fingerprint),
                    (&there.label, &there.fingerprint)
                );
            }
            assert_eq!(
                w.external.is_empty(),
                i > 0,
                "the first wave holds the file"
            );
        }
        assert_eq!(seen.len(), whole.dag.len());
        assert_eq!(waves[3].of, WaveOf::Report(whole.report));
        assert_eq!(waves[3].dag.len(), 1);
        assert_eq!(p.report_key().unwrap(), whole.report);
        // The first wave, with the shared tasks, is the largest: a third of the whole.
        let first = waves[0].dag.len();
        assert!(waves.iter().all(|w| w.dag.len() <= first));
        assert!(
            2 * first < whole.dag.len(),
            "{first} of {}",
            whole.dag.len()
        );

        // One replicate: one wave, the whole graph.
        let (one, _d1) = csv_pipeline(1);
        let waves: Vec<Wave> = one.waves().map(Result::unwrap).collect();
        let whole = one.expand().unwrap();
        assert_eq!(waves.len(), 1);
        assert_eq!(waves[0].of, WaveOf::Whole(whole.report));
        assert_eq!(waves[0].dag.len(), whole.dag.len());
    }
}
