use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use yaml_rust2::parser::{Event, MarkedEventReceiver, Parser};
use yaml_rust2::scanner::Marker;

use super::SpecError;

/// Where each field path of a YAML document starts: the position of a mapping key, or of
/// a sequence item. Paths are written like `algorithms[1].grid.epochs`.
#[derive(Debug, Clone)]
pub struct SourceMap {
    file: PathBuf,
    text: String,
    spots: BTreeMap<String, (usize, usize, usize)>,
    values: BTreeMap<String, (usize, usize, usize)>,
}

enum Frame {
    Map {
        path: String,
        next_is_key: bool,
        key: Option<String>,
    },
    Seq {
        path: String,
        index: usize,
    },
}

struct Collector {
    stack: Vec<Frame>,
    spots: BTreeMap<String, (usize, usize, usize)>,
    values: BTreeMap<String, (usize, usize, usize)>,
}

fn join(parent: &str, key: &str) -> String {
    if parent.is_empty() {
        key.to_string()
    } else {
        format!("{parent}.{key}")
    }
}

impl Collector {
    /// The path of the node that starts now, recording its position, and advancing the
    /// parent's key/value or index state.
    fn node_path(&mut self, mark: Marker, scalar: Option<&str>) -> Option<String> {
        let spot = (mark.line(), mark.col() + 1, mark.index());
        match self.stack.last_mut() {
            None => Some(String::new()),
            Some(Frame::Map {
                path,
                next_is_key,
                key,
            }) => {
                if *next_is_key {
                    *next_is_key = false;
                    let k = scalar.unwrap_or("?").to_string();
                    let p = join(path, &k);
                    self.spots.entry(p).or_insert(spot);
                    *key = Some(k);
                    None
                } else {
                    *next_is_key = true;
                    let p = join(path, key.as_deref().unwrap_or("?"));
                    self.values.entry(p.clone()).or_insert(spot);
                    Some(p)
                }
            }
            Some(Frame::Seq { path, index }) => {
                let p = format!("{path}[{index}]");
                *index += 1;
                self.spots.entry(p.clone()).or_insert(spot);
                Some(p)
            }
        }
    }
}

impl MarkedEventReceiver for Collector {
    fn on_event(&mut self, ev: Event, mark: Marker) {
        match ev {
            Event::Scalar(s, ..) => {
                self.node_path(mark, Some(&s));
            }
            Event::Alias(_) => {
                self.node_path(mark, None);
            }
            Event::MappingStart(..) => {
                if let Some(path) = self.node_path(mark, None) {
                    self.stack.push(Frame::Map {
                        path,
                        next_is_key: true,
                        key: None,
                    });
                } else {
                    // a mapping used as a key: track it so the structure stays balanced
                    self.stack.push(Frame::Map {
                        path: "?".into(),
                        next_is_key: true,
                        key: None,
                    });
                }
            }
            Event::SequenceStart(..) => {
                let path = self.node_path(mark, None).unwrap_or_else(|| "?".into());
                self.stack.push(Frame::Seq { path, index: 0 });
            }
            Event::MappingEnd | Event::SequenceEnd => {
                self.stack.pop();
            }
            _ => {}
        }
    }
}

impl SourceMap {
    /// Indexes `text`. A document that does not parse yields an empty map (serde reports
    /// the syntax error with its own location).
    pub fn new(file: &Path, text: String) -> SourceMap {
        let mut c = Collector {
            stack: Vec::new(),
            spots: BTreeMap::new(),
            values: BTreeMap::new(),
        };
        let _ = Parser::new_from_str(&text).load(&mut c, false);
        SourceMap {
            file: file.to_path_buf(),
            text,
            spots: c.spots,
            values: c.values,
        }
    }

    /// The file name.
    pub fn file(&self) -> &Path {
        &self.file
    }

    /// The text.
    pub fn text(&self) -> &str {
        &self.text
    }

    /// Line, column (1-based) and byte offset of the value at `path` (of its key when the
    /// value is absent), falling back to the nearest ancestor that exists in the document.
    pub fn locate(&self, path: &str) -> (usize, usize, usize) {
        let mut p = path.to_string();
        loop {
            if let Some(s) = self.values.get(&p).or_else(|| self.spots.get(&p)) {
                return *s;
            }
            match p.rfind(['.', '[']) {
                Some(i) => p.truncate(i),
                None => return (1, 1, 0),
            }
        }
    }

    /// A located error about the name of the field at `path` (an unknown key): points at
    /// the key rather than its value.
    pub fn key_error(&self, path: &str, msg: impl Into<String>) -> SpecError {
        let (line, column, offset) = self
            .spots
            .get(path)
            .copied()
            .unwrap_or_else(|| self.locate(path));
        self.make(path, line, column, offset, msg.into())
    }

    /// A located error about the field at `path`.
    pub fn error(&self, path: &str, msg: impl Into<String>) -> SpecError {
        let (line, column, offset) = self.locate(path);
        self.make(path, line, column, offset, msg.into())
    }

    /// An error at an explicit position (serde's own location).
    pub fn error_at(
        &self,
        path: &str,
        line: usize,
        column: usize,
        msg: impl Into<String>,
    ) -> SpecError {
        let offset = self
            .text
            .split_inclusive('\n')
            .take(line.saturating_sub(1))
            .map(str::len)
            .sum::<usize>()
            + column.saturating_sub(1);
        self.make(path, line, column, offset.min(self.text.len()), msg.into())
    }

    fn make(
        &self,
        path: &str,
        line: usize,
        column: usize,
        offset: usize,
        msg: String,
    ) -> SpecError {
        SpecError {
            file: self.file.clone(),
            line,
            column,
            field: path.to_string(),
            msg,
            offset,
            source_text: self.text.clone(),
        }
    }
}
