//! The task kinds of an SSR pipeline: one kind per file, each with its typed parameters
//! (shared by the planner in [`crate::pipeline`] and the stage), its version and its run.
//! Each kind names its output type; artifacts are that type's JSON (floats round-trip
//! exactly), or the raw bytes of an ingested file.
//!
//! Adding a kind: write `<kind>.rs` with a unit struct implementing
//! [`flow_engine::TaskKind`] and register it in [`registry`].

mod artifact;
pub(crate) mod bca;
pub(crate) mod bridge;
pub(crate) mod bvft;
pub(crate) mod bvft_fqe;
pub(crate) mod coverage;
pub(crate) mod dataset;
pub(crate) mod evaluate;
pub(crate) mod file;
pub(crate) mod gym;
pub(crate) mod pretrain;
pub(crate) mod report;
pub(crate) mod retrain;
pub(crate) mod scores;
pub(crate) mod select;
pub(crate) mod split;
pub(crate) mod subset;
pub(crate) mod train;
pub(crate) mod truth;

pub use artifact::{
    ReportFiles, RetrainResult, ScoreRow, ScoresArtifact, SelectArtifact, SplitArtifact,
};
pub use bca::BcaParams;
pub use bridge::read_csv_bytes;
pub use dataset::{BehaviorPolicy, DatasetParams};
pub use file::FileParams;
pub use gym::fqe::FqeSettings;
pub(crate) use report::combine as combine_report;
pub use train::{FileRef, TrainParams};
pub(crate) use train::{TrainTemplate, file_task};
pub(crate) use truth::{truth_of, truth_template};

/// Every task kind this crate provides.
pub fn registry() -> flow_engine::StageRegistry {
    let mut r = flow_engine::StageRegistry::new();
    r.register(file::FileStage)
        .register(dataset::DatasetStage)
        .register(split::SplitStage)
        .register(subset::SubsetStage)
        .register(pretrain::PretrainStage)
        .register(train::TrainStage)
        .register(evaluate::EvaluateStage)
        .register(bca::BcaStage)
        .register(bvft_fqe::BvftFqeStage)
        .register(bvft::BvftStage)
        .register(truth::TruthStage)
        .register(coverage::CoverageStage)
        .register(scores::ScoresStage)
        .register(select::SelectStage)
        .register(retrain::RetrainStage)
        .register(report::ReportStage)
        .register(gym::coverage::GymCoverageStage)
        .register(gym::data::GymDataStage)
        .register(gym::split::GymSplitStage)
        .register(gym::subset::GymSubsetStage)
        .register(gym::train::GymTrainStage)
        .register(gym::fqe::GymFqeStage)
        .register(gym::truth::GymTruthStage)
        .register(gym::retrain::GymRetrainStage);
    r
}

/// A stages error as a stage failure.
pub(crate) fn fail(e: crate::Error) -> flow_engine::StageError {
    flow_engine::StageError::msg(e.to_string())
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeSet;

    /// Every kind defined in this folder is registered, and nothing else is: the kinds are
    /// read from the source files (each `impl TaskKind for X` and its `NAME`), so a kind
    /// added without its `.register(...)` line fails here.
    #[test]
    fn registry_has_every_kind_defined_in_this_folder() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("src/stage");
        // The files of this folder and of its subfolders (a kind split into a folder).
        let mut files = Vec::new();
        let mut dirs = vec![dir];
        while let Some(d) = dirs.pop() {
            for e in std::fs::read_dir(&d).unwrap() {
                let path = e.unwrap().path();
                if path.is_dir() {
                    dirs.push(path);
                } else {
                    files.push(path);
                }
            }
        }
        let mut defined = BTreeSet::new();
        for path in files {
            let text = std::fs::read_to_string(path).unwrap();
            // At the start of a line: not this test's own mentions of it.
            for imp in text.split("\nimpl TaskKind for ").skip(1) {
                let name = imp
                    .split("const NAME: &'static str = \"")
                    .nth(1)
                    .and_then(|r| r.split('"').next())
                    .expect("a kind's NAME follows its impl");
                defined.insert(name.to_string());
            }
        }
        let registered: BTreeSet<String> = super::registry().names().map(String::from).collect();
        assert!(defined.len() >= 22, "{defined:?}");
        assert_eq!(defined, registered);
    }
}
