use std::path::{Path, PathBuf};

/// A bad pipeline file: where, which field, what is wrong. Displays as
/// `file:line:column: field: message`; with `miette` it renders a span into the YAML.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{}:{line}:{column}: {}{msg}", file.display(), if field.is_empty() { String::new() } else { format!("`{field}`: ") })]
pub struct SpecError {
    /// The pipeline file.
    pub file: PathBuf,
    /// 1-based line (0 when the file could not be read at all).
    pub line: usize,
    /// 1-based column.
    pub column: usize,
    /// Field path such as `algorithms[1].grid.epochs`; empty for the whole document.
    pub field: String,
    /// What is wrong.
    pub msg: String,
    /// Byte offset of the location in the file, for rendering.
    pub offset: usize,
    /// The file's text, for rendering.
    pub source_text: String,
}

impl SpecError {
    pub(crate) fn unlocated(file: &Path, msg: impl Into<String>) -> SpecError {
        SpecError {
            file: file.to_path_buf(),
            line: 0,
            column: 0,
            field: String::new(),
            msg: msg.into(),
            offset: 0,
            source_text: String::new(),
        }
    }
}
