//! Pipeline files: the YAML schema ([`spec`]), its checks, and the expansion into the
//! engine's task graph ([`expand`]). The pipeline builds tasks through the task kinds of
//! [`crate::stage`]; the stages never import the pipeline.

mod executor;
mod expand;
mod expand_bvft;
mod expand_gym;
mod gym;
pub mod limits;
mod slice;
mod spec;
mod validate;
mod waves;

pub use executor::{ExecutorKind, ExecutorSpec};
pub use expand::{Expanded, ExternalInput};
pub use gym::{GymComponent, GymData, GymSource};
pub use slice::Slice;
pub use spec::{
    AlgoEntry, BehaviorSpec, DatasetSpec, MixtureSpec, PipelineFile, RrsSpec, SplitsSpec,
};
pub use validate::{Ah, Pipeline, Source, load};
pub use waves::{Wave, WaveOf, Waves};
