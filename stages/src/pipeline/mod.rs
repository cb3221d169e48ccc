//! Pipeline files: the YAML schema ([`spec`]), its checks, and the expansion into the
//! engine's task graph ([`expand`]).

mod expand;
mod selector;
mod spec;
mod validate;

pub use expand::{Expanded, ExternalInput, ah_id, train_task, truth_task};
pub use selector::SelectorName;
pub use spec::{BcaSpec, BehaviorSpec, DatasetSpec, PipelineFile, RrsSpec, SplitsSpec, Truth};
pub use validate::{Ah, ESTIMATORS, Pipeline, Source, load};
