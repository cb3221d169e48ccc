use std::path::{Path, PathBuf};
use std::sync::Arc;

use miette::{
    Diagnostic, LabeledSpan, MietteError, MietteSpanContents, SourceCode, SourceSpan, SpanContents,
};

/// A bad pipeline file: where, which field, what is wrong. Displays as
/// `file:line:column: field: message` (`file: message` when nothing could be read); as a
/// [`miette::Diagnostic`] it labels the span in the YAML, so a graphical report handler
/// can show the line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SpecError {
    /// The pipeline file.
    pub file: PathBuf,
    /// 1-based line (0 when the file could not be read at all).
    pub line: usize,
    /// 1-based column, in characters.
    pub column: usize,
    /// Field path such as `algorithms[1].grid.epochs`; empty for the whole document.
    pub field: String,
    /// What is wrong.
    pub msg: String,
    /// Byte offset of the location in the file, for rendering.
    pub offset: usize,
    /// Byte length of the labelled span (0 for a point), for rendering.
    pub len: usize,
    /// The file's text, for rendering; shared with the [`super::SourceMap`], not copied.
    pub source_text: Arc<str>,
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
            len: 0,
            source_text: Arc::from(""),
        }
    }
}

impl std::fmt::Display for SpecError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}:", self.file.display())?;
        if self.line > 0 {
            write!(f, "{}:{}:", self.line, self.column)?;
        }
        if !self.field.is_empty() {
            write!(f, " `{}`:", self.field)?;
        }
        write!(f, " {}", self.msg)
    }
}

impl std::error::Error for SpecError {}

impl Diagnostic for SpecError {
    fn source_code(&self) -> Option<&dyn SourceCode> {
        (self.line > 0).then_some(self as &dyn SourceCode)
    }

    fn labels(&self) -> Option<Box<dyn Iterator<Item = LabeledSpan> + '_>> {
        if self.line == 0 {
            return None;
        }
        let span = SourceSpan::new(self.offset.into(), self.len);
        Some(Box::new(std::iter::once(
            LabeledSpan::new_primary_with_span(Some(self.msg.clone()), span),
        )))
    }
}

/// The file's text under the file's name, so the snippet's header reads `p.yaml:3:7`.
impl SourceCode for SpecError {
    fn read_span<'a>(
        &'a self,
        span: &SourceSpan,
        context_lines_before: usize,
        context_lines_after: usize,
    ) -> Result<Box<dyn SpanContents<'a> + 'a>, MietteError> {
        let text: &str = &self.source_text;
        let inner = text.read_span(span, context_lines_before, context_lines_after)?;
        Ok(Box::new(MietteSpanContents::new_named(
            self.file.display().to_string(),
            inner.data(),
            *inner.span(),
            inner.line(),
            inner.column(),
            inner.line_count(),
        )))
    }
}
