use flow_engine::{Bytes, StageError, TaskContext, TaskKind};
use serde::{Deserialize, Serialize};

/// Bytes from outside the cache (a CSV file). `flow run` records them before executing;
/// a stage never reads a path, so this task can only be found, never computed.
pub(crate) struct FileStage;

/// A file is known by its content alone.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FileParams {
    /// blake3 of the bytes, hex.
    pub blake3: String,
    /// Length in bytes.
    pub len: usize,
}

impl FileParams {
    /// The parameters of a file with these bytes.
    pub fn of(bytes: &[u8]) -> FileParams {
        FileParams {
            blake3: blake3::hash(bytes).to_hex().to_string(),
            len: bytes.len(),
        }
    }
}

impl TaskKind for FileStage {
    const NAME: &'static str = "file";
    const VERSION: &'static str = "1";
    type Params = FileParams;
    type Inputs = ();
    type Output = Bytes;

    /// Milliseconds: a cluster run computes it in its coordinating process.
    fn local(_: &FileParams) -> bool {
        true
    }

    fn run(&self, _: FileParams, _: (), _ctx: &TaskContext<'_>) -> Result<Bytes, StageError> {
        Err(StageError::msg(
            "file content is ingested by `flow run`; it cannot be recomputed here",
        ))
    }
}
