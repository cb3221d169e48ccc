//! The one YAML parse of a pipeline file: saphyr-parser's events folded into a tree of
//! nodes that keep their spans. Values (through [`super::de`]) and locations (through
//! [`super::SourceMap`]) both come from this tree, so they cannot disagree.

use std::collections::HashMap;

use saphyr_parser::{Event, Marker, Parser, ScalarStyle, ScanError, Tag};

/// How deep collections may nest. Pipeline files need about 5 levels; the limit keeps a
/// hostile file (`[[[[...`) from costing time or stack.
pub const MAX_DEPTH: usize = 64;

/// How many nodes a document may hold once aliases are expanded, so that a "billion
/// laughs" file of anchors is refused instead of filling memory.
pub const MAX_NODES: usize = 1_000_000;

/// Where a node is: byte offsets into the text (for rendering) and the 1-based line and
/// column (in characters) of its start (for messages).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Span {
    pub start: usize,
    pub end: usize,
    pub line: usize,
    pub column: usize,
}

/// A parsed YAML value with its span.
#[derive(Debug, Clone)]
pub struct Node {
    pub span: Span,
    pub kind: Kind,
}

#[derive(Debug, Clone)]
pub enum Kind {
    Scalar(Scalar),
    Seq(Vec<Node>),
    /// Entries in file order; keys are scalars and unique.
    Map(Vec<(Node, Node)>),
}

/// A scalar's text, and whether it is plain (so `15` is a number, `~` null) or forced to
/// be a string by quotes, a block style or `!!str`.
#[derive(Debug, Clone)]
pub struct Scalar {
    pub text: String,
    pub plain: bool,
}

impl Node {
    /// Nodes in this subtree, counting each alias expansion.
    fn count(&self) -> usize {
        match &self.kind {
            Kind::Scalar(_) => 1,
            Kind::Seq(items) => 1 + items.iter().map(Node::count).sum::<usize>(),
            Kind::Map(entries) => {
                1 + entries
                    .iter()
                    .map(|(k, v)| k.count() + v.count())
                    .sum::<usize>()
            }
        }
    }

    /// Collection levels in this subtree (a scalar has 0). Bounded by [`MAX_DEPTH`].
    fn height(&self) -> usize {
        match &self.kind {
            Kind::Scalar(_) => 0,
            Kind::Seq(items) => 1 + items.iter().map(Node::height).max().unwrap_or(0),
            Kind::Map(entries) => 1 + entries.iter().map(|(_, v)| v.height()).max().unwrap_or(0),
        }
    }

    /// A plain null (`~`, `null` or nothing at all).
    pub fn is_null(&self) -> bool {
        matches!(&self.kind, Kind::Scalar(s) if s.plain && is_null(&s.text))
    }
}

pub fn is_null(text: &str) -> bool {
    matches!(text, "" | "~" | "null" | "Null" | "NULL")
}

/// A syntax or structure error, at a span.
#[derive(Debug, Clone)]
pub struct YamlError {
    pub span: Span,
    pub msg: String,
}

/// Turns saphyr's character positions into byte offsets. Positions arrive almost in order,
/// so a cursor walking from the last one costs little even on long non-ASCII files.
struct Offsets<'a> {
    text: &'a str,
    ascii: bool,
    chars: usize,
    bytes: usize,
}

impl Offsets<'_> {
    fn byte(&mut self, char_index: usize) -> usize {
        if self.ascii {
            return char_index.min(self.text.len());
        }
        while self.chars < char_index && self.bytes < self.text.len() {
            let c = self.text[self.bytes..]
                .chars()
                .next()
                .map_or(1, char::len_utf8);
            self.bytes += c;
            self.chars += 1;
        }
        while self.chars > char_index && self.bytes > 0 {
            self.bytes -= 1;
            while !self.text.is_char_boundary(self.bytes) {
                self.bytes -= 1;
            }
            self.chars -= 1;
        }
        self.bytes
    }

    fn span(&mut self, s: saphyr_parser::Span) -> Span {
        Span {
            start: self.byte(s.start.index()),
            end: self.byte(s.end.index()),
            line: s.start.line(),
            column: s.start.col() + 1,
        }
    }

    fn point(&mut self, m: &Marker) -> Span {
        let start = self.byte(m.index());
        Span {
            start,
            end: start,
            line: m.line(),
            column: m.col() + 1,
        }
    }
}

enum Frame {
    Seq {
        span: Span,
        anchor: usize,
        items: Vec<Node>,
    },
    Map {
        span: Span,
        anchor: usize,
        entries: Vec<(Node, Node)>,
        key: Option<Node>,
        /// Key text -> line of its first occurrence.
        seen: HashMap<String, usize>,
    },
}

struct Builder<'a> {
    offsets: Offsets<'a>,
    stack: Vec<Frame>,
    anchors: HashMap<usize, (Node, usize, usize)>,
    nodes: usize,
    root: Option<Node>,
}

fn err(span: Span, msg: impl Into<String>) -> YamlError {
    YamlError {
        span,
        msg: msg.into(),
    }
}

/// Whether a tag leaves a scalar plain (`!!int 5`, none) or makes it a string (`!!str`).
/// Other tags are refused: nothing in a pipeline file uses them, and silently dropping
/// one would change what the file means.
fn scalar_is_plain(tag: Option<&Tag>, style: ScalarStyle, span: Span) -> Result<bool, YamlError> {
    let plain = style == ScalarStyle::Plain;
    match tag {
        None => Ok(plain),
        Some(t) if t.is_yaml_core_schema() || t.handle == "!!" => match t.suffix.as_str() {
            "str" => Ok(false),
            "int" | "float" | "bool" | "null" => Ok(plain),
            other => Err(err(span, format!("unsupported tag `!!{other}`"))),
        },
        Some(t) => Err(err(span, format!("unsupported tag `{t}`"))),
    }
}

fn check_collection_tag(tag: Option<&Tag>, span: Span) -> Result<(), YamlError> {
    match tag {
        None => Ok(()),
        Some(t)
            if (t.is_yaml_core_schema() || t.handle == "!!")
                && matches!(t.suffix.as_str(), "map" | "seq") =>
        {
            Ok(())
        }
        Some(t) => Err(err(span, format!("unsupported tag `{t}`"))),
    }
}

impl Builder<'_> {
    fn open(&mut self, span: Span) -> Result<(), YamlError> {
        if self.stack.len() >= MAX_DEPTH {
            return Err(err(
                span,
                format!("nesting deeper than {MAX_DEPTH} levels is not allowed"),
            ));
        }
        self.count(1, span)
    }

    fn count(&mut self, n: usize, span: Span) -> Result<(), YamlError> {
        self.nodes += n;
        if self.nodes > MAX_NODES {
            return Err(err(
                span,
                format!("the document holds more than {MAX_NODES} values (aliases expanded)"),
            ));
        }
        Ok(())
    }

    fn remember(&mut self, anchor: usize, node: &Node) {
        if anchor > 0 {
            self.anchors
                .insert(anchor, (node.clone(), node.count(), node.height()));
        }
    }

    /// Attaches a finished node to its parent (or makes it the document).
    fn push(&mut self, node: Node) -> Result<(), YamlError> {
        match self.stack.last_mut() {
            None => {
                self.root = Some(node);
                Ok(())
            }
            Some(Frame::Seq { items, .. }) => {
                items.push(node);
                Ok(())
            }
            Some(Frame::Map {
                entries, key, seen, ..
            }) => match key.take() {
                Some(k) => {
                    entries.push((k, node));
                    Ok(())
                }
                None => {
                    let Kind::Scalar(s) = &node.kind else {
                        return Err(err(node.span, "a mapping key must be a plain value"));
                    };
                    if let Some(first) = seen.get(&s.text) {
                        return Err(err(
                            node.span,
                            format!("duplicate key `{}` (first given on line {first})", s.text),
                        ));
                    }
                    seen.insert(s.text.clone(), node.span.line);
                    *key = Some(node);
                    Ok(())
                }
            },
        }
    }

    fn event(&mut self, ev: Event<'_>, raw: saphyr_parser::Span) -> Result<bool, YamlError> {
        let span = self.offsets.span(raw);
        match ev {
            Event::Nothing | Event::StreamStart | Event::DocumentEnd => {}
            Event::StreamEnd => return Ok(false),
            Event::DocumentStart(_) => {
                if self.root.is_some() {
                    return Err(err(
                        span,
                        "a second YAML document starts here; a pipeline file holds exactly one",
                    ));
                }
            }
            Event::Scalar(text, style, anchor, tag) => {
                let plain = scalar_is_plain(tag.as_deref(), style, span)?;
                self.count(1, span)?;
                let node = Node {
                    span,
                    kind: Kind::Scalar(Scalar {
                        text: text.into_owned(),
                        plain,
                    }),
                };
                self.remember(anchor, &node);
                self.push(node)?;
            }
            Event::Alias(id) => {
                let Some((node, count, height)) = self.anchors.get(&id).cloned() else {
                    return Err(err(span, "alias to an unknown anchor"));
                };
                if self.stack.len() + height > MAX_DEPTH {
                    return Err(err(
                        span,
                        format!("nesting deeper than {MAX_DEPTH} levels is not allowed"),
                    ));
                }
                self.count(count, span)?;
                // The copy sits where the alias is, so errors inside it point here.
                let mut node = node;
                node.span = span;
                self.push(node)?;
            }
            Event::SequenceStart(anchor, tag) => {
                check_collection_tag(tag.as_deref(), span)?;
                self.open(span)?;
                self.stack.push(Frame::Seq {
                    span,
                    anchor,
                    items: Vec::new(),
                });
            }
            Event::MappingStart(anchor, tag) => {
                check_collection_tag(tag.as_deref(), span)?;
                self.open(span)?;
                self.stack.push(Frame::Map {
                    span,
                    anchor,
                    entries: Vec::new(),
                    key: None,
                    seen: HashMap::new(),
                });
            }
            Event::SequenceEnd | Event::MappingEnd => {
                let (node, anchor) = match self.stack.pop() {
                    Some(Frame::Seq {
                        span: start,
                        anchor,
                        items,
                    }) => (
                        Node {
                            span: Span {
                                end: span.end.max(start.end),
                                ..start
                            },
                            kind: Kind::Seq(items),
                        },
                        anchor,
                    ),
                    Some(Frame::Map {
                        span: start,
                        anchor,
                        entries,
                        ..
                    }) => (
                        Node {
                            span: Span {
                                end: span.end.max(start.end),
                                ..start
                            },
                            kind: Kind::Map(entries),
                        },
                        anchor,
                    ),
                    None => return Err(err(span, "unbalanced collection end")),
                };
                self.remember(anchor, &node);
                self.push(node)?;
            }
        }
        Ok(true)
    }
}

/// Parses one YAML document. An empty file (or one of only comments) is an error, as are
/// a second document, duplicate keys, non-scalar keys, unknown tags and nesting deeper
/// than [`MAX_DEPTH`]. A leading byte-order mark must already be stripped.
pub fn parse(text: &str) -> Result<Node, YamlError> {
    let mut b = Builder {
        offsets: Offsets {
            text,
            ascii: text.is_ascii(),
            chars: 0,
            bytes: 0,
        },
        stack: Vec::new(),
        anchors: HashMap::new(),
        nodes: 0,
        root: None,
    };
    let mut parser = Parser::new_from_str(text);
    while let Some(next) = parser.next_event() {
        match next {
            Ok((ev, span)) => {
                if !b.event(ev, span)? {
                    break;
                }
            }
            Err(e) => {
                // Block collections open around the point of error; flow ones are
                // counted again by the walk in `scan_error`.
                let block = b
                    .stack
                    .iter()
                    .filter(|f| {
                        let start = match f {
                            Frame::Seq { span, .. } | Frame::Map { span, .. } => span.start,
                        };
                        !matches!(text.as_bytes().get(start), Some(b'[' | b'{'))
                    })
                    .count();
                return Err(scan_error(&mut b.offsets, &e, block));
            }
        }
    }
    match b.root {
        Some(root) if !root.is_null() => Ok(root),
        _ => Err(err(
            Span {
                start: 0,
                end: 0,
                line: 1,
                column: 1,
            },
            "the file holds no YAML document (it is empty or only comments)",
        )),
    }
}

/// saphyr's scanner reads a run of `[` ahead of the events and stops at 255 flow levels
/// ("recursion limit exceeded"), before the event loop sees level [`MAX_DEPTH`] + 1.
/// Such an error is reported as the nesting error it is, at that level's bracket.
fn scan_error(offsets: &mut Offsets<'_>, e: &ScanError, block: usize) -> YamlError {
    let mut span = offsets.point(e.marker());
    if span.line == 0 {
        span.line = 1;
    }
    if e.info() == "recursion limit exceeded" {
        let target = (MAX_DEPTH + 1).saturating_sub(block).max(1);
        if let Some(at) = flow_opener_at_level(offsets.text, span.start, 256, target) {
            let before = &offsets.text[..at];
            let line_start = before.rfind('\n').map_or(0, |i| i + 1);
            span = Span {
                start: at,
                end: at + 1,
                line: 1 + before.matches('\n').count(),
                column: 1 + before[line_start..].chars().count(),
            };
        }
        return err(
            span,
            format!("nesting deeper than {MAX_DEPTH} levels is not allowed"),
        );
    }
    let mut msg = e.info().to_string();
    if msg.contains("quoted scalar") {
        // An unclosed quote runs into the next lines, where saphyr reports "invalid
        // indentation" or "end of stream": say what the likely mistake is.
        msg.push_str(" (is a closing quote missing?)");
    }
    err(span, msg)
}

/// Walking back from the flow opener at `offset` (at flow level `level`), the byte offset
/// of its enclosing opener at flow level `target`. Brackets inside quotes would mislead
/// it; it only places an error already found.
fn flow_opener_at_level(text: &str, offset: usize, level: usize, target: usize) -> Option<usize> {
    let bytes = text.as_bytes();
    let (mut level, mut closed) = (level, 0usize);
    if level == target {
        return Some(offset);
    }
    for i in (0..offset.min(bytes.len())).rev() {
        match bytes[i] {
            b']' | b'}' => closed += 1,
            b'[' | b'{' if closed > 0 => closed -= 1,
            b'[' | b'{' => {
                level -= 1;
                if level == target {
                    return Some(i);
                }
            }
            _ => {}
        }
    }
    None
}
