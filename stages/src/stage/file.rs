use flow_engine::{Stage, StageError, TaskContext};

/// Bytes from outside the cache (a CSV file). `flow run` records them before executing;
/// a stage never reads a path, so this task can only be found, never computed.
pub(crate) struct FileStage;

impl Stage for FileStage {
    fn kind(&self) -> &'static str {
        super::kinds::FILE.0
    }
    fn version(&self) -> &'static str {
        super::kinds::FILE.1
    }
    fn run(&self, _ctx: &TaskContext<'_>) -> Result<Vec<u8>, StageError> {
        Err(StageError::msg(
            "file content is ingested by `flow run`; it cannot be recomputed here",
        ))
    }
}
