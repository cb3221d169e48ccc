//! The task kinds of an SSR pipeline: one kind per file, each with its typed parameters
//! (shared by the planner in [`crate::pipeline`] and the stage), its version and its run.
//! Artifacts are JSON (floats round-trip exactly).
//!
//! Adding a kind: write `<kind>.rs` with a unit struct implementing
//! [`flow_engine::TaskKind`] and register it in [`registry`].

mod artifact;
pub(crate) mod bca;
pub(crate) mod bridge;
pub(crate) mod coverage;
pub(crate) mod dataset;
pub(crate) mod evaluate;
pub(crate) mod file;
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
pub use train::{FileRef, TrainParams, TrainTasks, TrainTemplate, file_task, train_task};
pub use truth::{truth_of, truth_task, truth_template};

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
        .register(truth::TruthStage)
        .register(coverage::CoverageStage)
        .register(scores::ScoresStage)
        .register(select::SelectStage)
        .register(retrain::RetrainStage)
        .register(report::ReportStage);
    r
}

/// JSON encoding of an artifact.
pub(crate) fn to_json<T: serde::Serialize>(v: &T) -> Result<Vec<u8>, flow_engine::StageError> {
    serde_json::to_vec(v).map_err(|e| flow_engine::StageError::wrap("encoding artifact", e))
}

/// A stages error as a stage failure.
pub(crate) fn fail(e: crate::Error) -> flow_engine::StageError {
    flow_engine::StageError::msg(e.to_string())
}

#[cfg(test)]
mod tests {
    use flow_engine::TaskKind;

    #[test]
    fn registry_has_every_kind() {
        let r = super::registry();
        for name in [
            super::file::FileStage::NAME,
            super::dataset::DatasetStage::NAME,
            super::split::SplitStage::NAME,
            super::subset::SubsetStage::NAME,
            super::pretrain::PretrainStage::NAME,
            super::train::TrainStage::NAME,
            super::evaluate::EvaluateStage::NAME,
            super::bca::BcaStage::NAME,
            super::truth::TruthStage::NAME,
            super::coverage::CoverageStage::NAME,
            super::scores::ScoresStage::NAME,
            super::select::SelectStage::NAME,
            super::retrain::RetrainStage::NAME,
            super::report::ReportStage::NAME,
        ] {
            assert!(r.contains(name), "{name}");
        }
        assert_eq!(r.names().count(), 14);
    }
}
