use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use super::SpecError;
use super::de::join;
use super::yaml::{Kind, Node, Span};

/// Where each field path of a YAML document is: the span of a mapping key or sequence
/// item (`spots`) and of a value (`values`). Paths are written like
/// `algorithms[1].grid.epochs`. Built from the same node tree the values were read from.
#[derive(Debug, Clone)]
pub struct SourceMap {
    file: PathBuf,
    text: Arc<str>,
    spots: BTreeMap<String, Span>,
    values: BTreeMap<String, Span>,
}

fn index(
    node: &Node,
    path: &str,
    spots: &mut BTreeMap<String, Span>,
    values: &mut BTreeMap<String, Span>,
) {
    values.insert(path.to_string(), node.span);
    match &node.kind {
        Kind::Scalar(_) => {}
        Kind::Seq(items) => {
            for (i, item) in items.iter().enumerate() {
                let p = format!("{path}[{i}]");
                spots.insert(p.clone(), item.span);
                index(item, &p, spots, values);
            }
        }
        Kind::Map(entries) => {
            for (k, v) in entries {
                let key = match &k.kind {
                    Kind::Scalar(s) => s.text.as_str(),
                    _ => "?",
                };
                let p = join(path, key);
                spots.insert(p.clone(), k.span);
                index(v, &p, spots, values);
            }
        }
    }
}

impl SourceMap {
    /// Indexes a parsed document (`None` when it did not parse: every path then falls
    /// back to the start of the file).
    pub(crate) fn from_node(file: &Path, text: String, root: Option<&Node>) -> SourceMap {
        let mut spots = BTreeMap::new();
        let mut values = BTreeMap::new();
        if let Some(root) = root {
            index(root, "", &mut spots, &mut values);
        }
        SourceMap {
            file: file.to_path_buf(),
            text: text.into(),
            spots,
            values,
        }
    }

    /// The file name.
    pub fn file(&self) -> &Path {
        &self.file
    }

    /// The text (without a byte-order mark).
    pub fn text(&self) -> &str {
        &self.text
    }

    /// The span of the value at `path` (of its key when the value is absent), falling back
    /// to the nearest ancestor that exists in the document.
    fn span(&self, path: &str) -> Span {
        let mut p = path;
        loop {
            if let Some(s) = self.values.get(p).or_else(|| self.spots.get(p)) {
                return *s;
            }
            match p.rfind(['.', '[']) {
                Some(i) => p = &p[..i],
                None => {
                    return self.values.get("").copied().unwrap_or(Span {
                        start: 0,
                        end: 0,
                        line: 1,
                        column: 1,
                    });
                }
            }
        }
    }

    /// Line, column (1-based) and byte offset of the value at `path` (of its key when the
    /// value is absent), falling back to the nearest ancestor that exists in the document.
    pub fn locate(&self, path: &str) -> (usize, usize, usize) {
        let s = self.span(path);
        (s.line, s.column, s.start)
    }

    /// A located error about the name of the field at `path` (an unknown key): points at
    /// the key rather than its value.
    pub fn key_error(&self, path: &str, msg: impl Into<String>) -> SpecError {
        let span = self
            .spots
            .get(path)
            .copied()
            .unwrap_or_else(|| self.span(path));
        self.at(path, span, msg)
    }

    /// A located error about the field at `path`.
    pub fn error(&self, path: &str, msg: impl Into<String>) -> SpecError {
        self.at(path, self.span(path), msg)
    }

    /// An error at an explicit 1-based line and column (in characters).
    pub fn error_at(
        &self,
        path: &str,
        line: usize,
        column: usize,
        msg: impl Into<String>,
    ) -> SpecError {
        let line_start: usize = self
            .text
            .split_inclusive('\n')
            .take(line.saturating_sub(1))
            .map(str::len)
            .sum();
        let offset = self.text[line_start.min(self.text.len())..]
            .char_indices()
            .nth(column.saturating_sub(1))
            .map_or(self.text.len(), |(i, _)| line_start + i);
        let span = Span {
            start: offset,
            end: offset,
            line,
            column,
        };
        self.at(path, span, msg)
    }

    pub(crate) fn at(&self, path: &str, span: Span, msg: impl Into<String>) -> SpecError {
        let start = span.start.min(self.text.len());
        // The label covers the span's first line: a whole block mapping would be noise.
        let end = span.end.clamp(start, self.text.len());
        let len = self.text[start..end].find('\n').unwrap_or(end - start);
        SpecError {
            file: self.file.clone(),
            line: span.line,
            column: span.column,
            field: path.to_string(),
            msg: msg.into(),
            offset: start,
            len,
            source_text: self.text.clone(),
        }
    }
}
