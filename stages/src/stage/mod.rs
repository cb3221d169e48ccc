//! Adapters from the numeric modules to the engine's [`Stage`](flow_engine::Stage) trait:
//! one stage per file. Artifacts are JSON (floats round-trip exactly).

mod artifact;
mod bca;
pub(crate) mod bridge;
mod dataset;
mod evaluate;
mod file;
mod report;
mod retrain;
mod scores;
mod select;
mod split;
mod subset;
mod train;
mod truth;

pub use artifact::{
    ReportFiles, RetrainResult, ScoreRow, ScoresArtifact, SelectArtifact, SplitArtifact,
};
pub use bridge::read_csv_bytes;

/// Stage kinds and their implementation versions. Bump a version whenever the stage's
/// output for the same inputs changes: every key downstream changes with it.
pub mod kinds {
    /// Ingested file bytes.
    pub const FILE: (&str, &str) = ("file", "1");
    /// Simulated or imported dataset.
    pub const DATASET: (&str, &str) = ("dataset", "1");
    /// An RRS split or an M-fold partition.
    pub const SPLIT: (&str, &str) = ("split", "1");
    /// A side of a split, as data.
    pub const SUBSET: (&str, &str) = ("subset", "1");
    /// One AH pair trained on one subset.
    pub const TRAIN: (&str, &str) = ("train", "1");
    /// One policy's OPE contributions on one subset.
    pub const EVALUATE: (&str, &str) = ("evaluate", "1");
    /// BCa lower bound of an evaluation.
    pub const BCA: (&str, &str) = ("bca", "1");
    /// True value of a trained policy.
    pub const TRUTH: (&str, &str) = ("truth", "1");
    /// The score table of every AH pair.
    pub const SCORES: (&str, &str) = ("scores", "1");
    /// One selector's choice.
    pub const SELECT: (&str, &str) = ("select", "1");
    /// A selector's choice retrained on all data, with its true value.
    pub const RETRAIN: (&str, &str) = ("retrain", "1");
    /// The files of `results/<name>/`.
    pub const REPORT: (&str, &str) = ("report", "2");
}

/// Every stage this crate provides.
pub fn registry() -> flow_engine::StageRegistry {
    let mut r = flow_engine::StageRegistry::new();
    r.register(file::FileStage)
        .register(dataset::DatasetStage)
        .register(split::SplitStage)
        .register(subset::SubsetStage)
        .register(train::TrainStage)
        .register(evaluate::EvaluateStage)
        .register(bca::BcaStage)
        .register(truth::TruthStage)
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
    #[test]
    fn registry_has_every_kind_at_its_version() {
        let r = super::registry();
        for (kind, version) in [
            super::kinds::FILE,
            super::kinds::DATASET,
            super::kinds::SPLIT,
            super::kinds::SUBSET,
            super::kinds::TRAIN,
            super::kinds::EVALUATE,
            super::kinds::BCA,
            super::kinds::TRUTH,
            super::kinds::SCORES,
            super::kinds::SELECT,
            super::kinds::RETRAIN,
            super::kinds::REPORT,
        ] {
            assert_eq!(r.version(kind).unwrap(), version);
        }
    }

    #[test]
    fn stages_are_send_and_sync() {
        fn check<T: Send + Sync>() {}
        check::<super::file::FileStage>();
        check::<super::dataset::DatasetStage>();
        check::<super::split::SplitStage>();
        check::<super::subset::SubsetStage>();
        check::<super::train::TrainStage>();
        check::<super::evaluate::EvaluateStage>();
        check::<super::bca::BcaStage>();
        check::<super::truth::TruthStage>();
        check::<super::scores::ScoresStage>();
        check::<super::select::SelectStage>();
        check::<super::retrain::RetrainStage>();
        check::<super::report::ReportStage>();
    }
}
