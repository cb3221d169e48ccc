//! Loading pipeline files with errors that point into the YAML.
//!
//! Domain crates define their own schema types (with `deny_unknown_fields`) and call
//! [`load_yaml`]. The text is parsed once, by saphyr-parser, into a tree of nodes that
//! keep their spans; serde reads the schema types from that tree, and a [`SourceMap`] of
//! the same tree locates every later semantic check ([`SourceMap::error`] with a field
//! path such as `algorithms[1].grid.epochs`). Syntax, type and semantic errors are thus
//! all the same located [`SpecError`].
//!
//! Limits, so that no file costs more than a moment to refuse: at most [`MAX_FILE_BYTES`]
//! bytes, collections nested at most [`MAX_DEPTH`] deep, and at most [`MAX_NODES`] values
//! once aliases are expanded.

mod de;
mod locate;
mod spec_error;
mod yaml;

pub use locate::SourceMap;
pub use spec_error::SpecError;
pub use yaml::{MAX_DEPTH, MAX_NODES};

use std::io::Read;
use std::path::Path;

use serde::de::DeserializeOwned;

/// Largest pipeline file read: 16 MiB. Real ones are a few hundred bytes.
pub const MAX_FILE_BYTES: usize = 16 << 20;

/// Reads and parses a YAML file into `T`, returning the value and a [`SourceMap`] for
/// locating later semantic errors.
pub fn load_yaml<T: DeserializeOwned>(path: &Path) -> Result<(T, SourceMap), SpecError> {
    let cannot = |e: std::io::Error| SpecError::unlocated(path, format!("cannot read: {e}"));
    let file = std::fs::File::open(path).map_err(cannot)?;
    let mut bytes = Vec::new();
    // `take` rather than the file's size: a pipe or /dev/zero has none.
    file.take(MAX_FILE_BYTES as u64 + 1)
        .read_to_end(&mut bytes)
        .map_err(cannot)?;
    if bytes.len() > MAX_FILE_BYTES {
        return Err(too_large(path));
    }
    let text = match String::from_utf8(bytes) {
        Ok(t) => t,
        Err(e) => {
            let valid = e.utf8_error().valid_up_to();
            let text = String::from_utf8_lossy(e.as_bytes()).into_owned();
            let before = &e.as_bytes()[..valid];
            let line = 1 + before.iter().filter(|&&b| b == b'\n').count();
            let line_start = before
                .iter()
                .rposition(|&b| b == b'\n')
                .map_or(0, |i| i + 1);
            let column = 1 + String::from_utf8_lossy(&before[line_start..])
                .chars()
                .count();
            let map = SourceMap::from_node(path, text, None);
            return Err(map.error_at("", line, column, "the file is not valid UTF-8"));
        }
    };
    parse_yaml(path, text)
}

fn too_large(path: &Path) -> SpecError {
    SpecError::unlocated(
        path,
        format!(
            "the file is larger than {} MiB, the limit for a pipeline file",
            MAX_FILE_BYTES >> 20
        ),
    )
}

/// Parses YAML text (named `path` in messages) into `T`. A leading byte-order mark is
/// dropped.
pub fn parse_yaml<T: DeserializeOwned>(
    path: &Path,
    text: String,
) -> Result<(T, SourceMap), SpecError> {
    if text.len() > MAX_FILE_BYTES {
        return Err(too_large(path));
    }
    let text = match text.strip_prefix('\u{feff}') {
        Some(rest) => rest.to_string(),
        None => text,
    };
    let root = match yaml::parse(&text) {
        Ok(root) => root,
        Err(e) => return Err(SourceMap::from_node(path, text, None).at("", e.span, e.msg)),
    };
    let value = T::deserialize(de::De {
        node: &root,
        path: String::new(),
    });
    let map = SourceMap::from_node(path, text, Some(&root));
    match value {
        Ok(v) => Ok((v, map)),
        Err(de::Error {
            msg,
            at: Some((field, span)),
        }) => Err(map.at(&field, span, msg)),
        Err(de::Error { msg, at: None }) => Err(map.error("", msg)),
    }
}

/// Parses YAML text into `T` with the same parser and rules as [`load_yaml`], for tests
/// and small snippets.
pub fn from_str<T: DeserializeOwned>(text: &str) -> Result<T, SpecError> {
    parse_yaml(Path::new("<string>"), text.to_string()).map(|(v, _)| v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Doc {
        name: String,
        items: Vec<Item>,
    }

    #[derive(Debug, Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Item {
        algo: String,
        #[serde(default)]
        n: u32,
    }

    fn parse(text: &str) -> Result<(Doc, SourceMap), SpecError> {
        parse_yaml(Path::new("p.yaml"), text.to_string())
    }

    #[test]
    fn unknown_key_is_located() {
        let e = parse("name: x\nitems:\n  - algo: bc\n  - algo: bcq\n    nn: 3\n").unwrap_err();
        assert_eq!((e.line, e.column), (5, 5), "{e}");
        assert!(e.to_string().contains("nn"), "{e}");
        assert!(e.to_string().starts_with("p.yaml:5:5"), "{e}");
    }

    #[test]
    fn wrong_type_is_located_with_field_path() {
        let e = parse("name: x\nitems:\n  - algo: bc\n    n: lots\n").unwrap_err();
        assert_eq!(e.line, 4, "{e}");
        assert_eq!(e.field, "items[0].n");
    }

    #[test]
    fn semantic_errors_are_located_by_path() {
        let (_, map) = parse("name: x\nitems:\n  - algo: bc\n  - algo: nope\n").unwrap();
        let e = map.error("items[1].algo", "unknown algorithm `nope`");
        assert_eq!((e.line, e.column), (4, 11), "{e}");
        let e = map.error("items[1].missing.deeper", "x");
        assert_eq!(e.line, 4, "falls back to the nearest located ancestor: {e}");
    }

    #[test]
    fn broken_yaml_is_located() {
        let e = parse("name: x\nitems: [\n").unwrap_err();
        assert!(e.line >= 2, "{e}");
    }

    /// A schema shaped like the pipeline file's: nested structs, defaults, a string-or-map
    /// enum read through `deserialize_any`, and free-form JSON values.
    #[derive(Debug, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Pipe {
        name: String,
        #[serde(default)]
        seed: u64,
        dataset: Data,
        #[serde(default)]
        grid: std::collections::BTreeMap<String, Vec<serde_json::Value>>,
        #[serde(default)]
        truth: Option<Truth>,
    }

    #[derive(Debug, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Data {
        env: String,
        trajectories: Option<usize>,
    }

    #[derive(Debug, PartialEq)]
    enum Truth {
        Exact,
        Rollouts(usize),
    }

    impl<'de> Deserialize<'de> for Truth {
        fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
            struct V;
            impl<'de> serde::de::Visitor<'de> for V {
                type Value = Truth;
                fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                    f.write_str("`exact` or `{rollouts: N}`")
                }
                fn visit_str<E: serde::de::Error>(self, s: &str) -> Result<Truth, E> {
                    match s {
                        "exact" => Ok(Truth::Exact),
                        other => Err(E::custom(format!("unknown truth `{other}`"))),
                    }
                }
                fn visit_map<A: serde::de::MapAccess<'de>>(
                    self,
                    mut m: A,
                ) -> Result<Truth, A::Error> {
                    let mut n = None;
                    while let Some(k) = m.next_key::<String>()? {
                        if k != "rollouts" {
                            return Err(serde::de::Error::unknown_field(&k, &["rollouts"]));
                        }
                        n = Some(m.next_value::<usize>()?);
                    }
                    n.map(Truth::Rollouts)
                        .ok_or_else(|| serde::de::Error::missing_field("rollouts"))
                }
            }
            d.deserialize_any(V)
        }
    }

    const PIPE: &str = "name: p\nseed: 3\ndataset:\n  env: chain\n  trajectories: 40\n";

    fn pipe(text: &str) -> Result<(Pipe, SourceMap), SpecError> {
        parse_yaml(Path::new("p.yaml"), text.to_string())
    }

    fn pipe_err(text: &str) -> SpecError {
        match pipe(text) {
            Ok((p, _)) => panic!("accepted: {p:?}"),
            Err(e) => e,
        }
    }

    #[test]
    fn the_schema_reads_defaults_options_and_string_or_map_values() {
        let (p, _) = pipe(PIPE).unwrap();
        assert_eq!(
            (p.name.as_str(), p.seed, p.dataset.env.as_str()),
            ("p", 3, "chain")
        );
        assert_eq!(p.dataset.trajectories, Some(40));
        assert_eq!(p.truth, None);
        let (p, _) = pipe(&format!("{PIPE}truth: exact\n")).unwrap();
        assert_eq!(p.truth, Some(Truth::Exact));
        let (p, _) = pipe(&format!("{PIPE}truth: {{rollouts: 7}}\n")).unwrap();
        assert_eq!(p.truth, Some(Truth::Rollouts(7)));
        let (p, _) = pipe(&format!("{PIPE}truth:\n")).unwrap();
        assert_eq!(p.truth, None, "an empty value is null");
        let e = pipe_err(&format!("{PIPE}truth: {{rollouts: 7, n: 1}}\n"));
        assert_eq!(
            (e.line, e.column, e.field.as_str()),
            (6, 22, "truth.n"),
            "{e}"
        );
        let e = pipe_err(&format!("{PIPE}truth: {{}}\n"));
        assert!(e.msg.contains("missing field `rollouts`"), "{e}");
        assert_eq!((e.line, e.column), (6, 8), "{e}");
        let e = pipe_err("name: p\n");
        assert!(e.msg.contains("missing field `dataset`"), "{e}");
        // A scalar reads as text where a string is wanted, as with serde_yaml.
        let (p, _) = pipe(&PIPE.replace("name: p", "name: 2024")).unwrap();
        assert_eq!(p.name, "2024");
    }

    #[test]
    fn json_values_keep_integers_floats_and_nesting() {
        let text = format!(
            "{PIPE}grid:\n  epochs: [15, -3, 0x10]\n  lr: [0.1, -0.0, 1e3]\n  \
             hidden: [[32, 32], [64]]\n  s: ['15', \"x\", true, ~, 1.2.3]\n"
        );
        let (p, _) = pipe(&text).unwrap();
        let epochs = &p.grid["epochs"];
        assert!(
            epochs[0].is_u64() && epochs[0] == serde_json::json!(15),
            "{epochs:?}"
        );
        assert!(epochs[1].is_i64() && epochs[1] == serde_json::json!(-3));
        assert_eq!(epochs[2], serde_json::json!(16));
        let lr = &p.grid["lr"];
        assert!(lr[0].is_f64() && lr[0].as_f64() == Some(0.1), "{lr:?}");
        let neg_zero = lr[1].as_f64().unwrap();
        assert!(lr[1].is_f64() && neg_zero == 0.0 && neg_zero.is_sign_negative());
        assert!(lr[2].is_f64() && lr[2].as_f64() == Some(1000.0));
        assert_eq!(
            p.grid["hidden"],
            vec![serde_json::json!([32, 32]), serde_json::json!([64])]
        );
        assert_eq!(
            p.grid["s"],
            vec![
                serde_json::json!("15"),
                serde_json::json!("x"),
                serde_json::json!(true),
                serde_json::Value::Null,
                serde_json::json!("1.2.3"),
            ]
        );
    }

    #[test]
    fn wrong_types_point_at_the_value() {
        let e = pipe_err(&PIPE.replace("seed: 3", "seed: lots"));
        assert_eq!((e.line, e.column, e.field.as_str()), (2, 7, "seed"), "{e}");
        assert!(e.msg.contains("invalid type"), "{e}");
        let e = pipe_err(&PIPE.replace("seed: 3", "seed: '3'"));
        assert_eq!(
            (e.line, e.column),
            (2, 7),
            "a quoted number is a string: {e}"
        );
        let e = pipe_err(&PIPE.replace("seed: 3", "seed: 99999999999999999999999"));
        assert!(e.msg.contains("out of range"), "{e}");
        assert_eq!(e.line, 2);
        let e = pipe_err(&PIPE.replace("trajectories: 40", "trajectories: [40]"));
        assert_eq!(
            (e.line, e.column, e.field.as_str()),
            (5, 17, "dataset.trajectories")
        );
    }

    #[test]
    fn a_byte_order_mark_is_dropped() {
        let (p, map) = pipe(&format!("\u{feff}{PIPE}")).unwrap();
        assert_eq!(p.name, "p");
        assert_eq!(
            map.locate("name"),
            (1, 7, 6),
            "columns count from after the mark"
        );
    }

    #[test]
    fn a_duplicate_key_is_located_at_its_second_occurrence() {
        let e = pipe_err(&PIPE.replace("seed: 3\n", "seed: 3\nseed: 4\n"));
        assert_eq!((e.line, e.column), (3, 1), "{e}");
        assert!(e.msg.contains("duplicate key `seed`"), "{e}");
        assert!(e.msg.contains("line 2"), "{e}");
        let e = pipe_err(&PIPE.replace("  env: chain\n", "  env: chain\n  env: tutorbot\n"));
        assert_eq!((e.line, e.column), (5, 3), "{e}");
        let e = pipe_err(&format!("{PIPE}grid: {{a: [1], a: [2]}}\n"));
        assert_eq!((e.line, e.column), (6, 16), "{e}");
    }

    #[test]
    fn a_second_document_is_refused_at_its_start() {
        let e = pipe_err(&format!("{PIPE}---\nname: q\n"));
        assert_eq!((e.line, e.column), (6, 1), "{e}");
        assert!(e.msg.contains("second YAML document"), "{e}");
        // One document with explicit markers is fine.
        assert!(pipe(&format!("---\n{PIPE}...\n")).is_ok());
    }

    #[test]
    fn empty_comment_only_and_non_mapping_files_are_located() {
        for text in ["", "\n\n", "# only a comment\n", "---\n", "~\n"] {
            let e = pipe_err(text);
            assert_eq!((e.line, e.column), (1, 1), "{text:?}: {e}");
            assert!(e.msg.contains("no YAML document"), "{text:?}: {e}");
        }
        let e = pipe_err("# a list\n- name: p\n");
        assert_eq!((e.line, e.column), (2, 1), "{e}");
        assert!(e.msg.contains("invalid type: sequence"), "{e}");
        let e = pipe_err("just words\n");
        assert!(e.msg.contains("invalid type: string"), "{e}");
    }

    #[test]
    fn tabs_and_unterminated_quotes_are_located() {
        let e = pipe_err("name: p\ndataset:\n\tenv: chain\n");
        assert_eq!(e.line, 3, "{e}");
        assert!(e.msg.contains("tab"), "{e}");
        let e = pipe_err("name: \"p\nseed: 3\n");
        assert_eq!((e.line, e.column), (1, 7), "at the opening quote: {e}");
        assert!(e.msg.contains("closing quote missing"), "{e}");
        let e = pipe_err("name: 'p\n");
        assert!(e.msg.contains("closing quote missing"), "{e}");
    }

    #[test]
    fn deep_nesting_is_refused_at_the_limit() {
        let deep = format!("name: p\nseed: {}", "[".repeat(100_000));
        let e = pipe_err(&deep);
        assert!(e.msg.contains("nesting deeper than 64"), "{e}");
        // The mapping is level 1, so the 64th bracket (column 7 + 63) is level 65.
        assert_eq!((e.line, e.column), (2, 6 + MAX_DEPTH), "{e}");
        let e = pipe_err(&format!("a:\n  b:\n    c: {}", "{x: ".repeat(300)));
        assert!(e.msg.contains("nesting deeper than 64"), "{e}");
        assert_eq!((e.line, e.column), (3, 8 + 4 * (MAX_DEPTH - 3)), "{e}");
        let block: String = (0..100_000)
            .map(|i| format!("{}- \n", "  ".repeat(i % 1000)))
            .collect();
        let _ = pipe_err(&block);
        let nested_maps: String = (0..70)
            .map(|i| format!("{}k{i}:\n", " ".repeat(i)))
            .collect();
        let e = pipe_err(&nested_maps);
        assert!(e.msg.contains("nesting deeper than 64"), "{e}");
        assert_eq!(e.line, MAX_DEPTH + 1, "{e}");
        // 64 levels are fine as YAML (the schema then refuses them as a wrong type).
        let ok = format!("{}{}", "[".repeat(MAX_DEPTH), "]".repeat(MAX_DEPTH));
        assert!(yaml::parse(&ok).is_ok());
    }

    #[test]
    fn aliases_expand_but_cannot_explode() {
        let (p, _) = pipe("name: &n p\ndataset: {env: *n}\n").unwrap();
        assert_eq!(p.dataset.env, "p");
        let mut bomb = String::from("a: &a [x, x, x, x, x, x, x, x, x, x]\n");
        for i in 1..8 {
            let prev = (b'a' + i - 1) as char;
            let cur = (b'a' + i) as char;
            bomb.push_str(&format!("{cur}: &{cur} [*{prev}, *{prev}, *{prev}, *{prev}, *{prev}, *{prev}, *{prev}, *{prev}, *{prev}, *{prev}]\n"));
        }
        let e = pipe_err(&bomb);
        assert!(e.msg.contains("more than 1000000 values"), "{e}");
    }

    #[test]
    fn files_over_the_size_limit_are_refused_unread() {
        let big = format!("{PIPE}#{}\n", "x".repeat(MAX_FILE_BYTES));
        let e = pipe_err(&big);
        assert!(e.msg.contains("larger than 16 MiB"), "{e}");
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("big.yaml");
        std::fs::write(&path, &big).unwrap();
        let e = load_yaml::<Pipe>(&path).unwrap_err();
        assert!(e.msg.contains("larger than 16 MiB"), "{e}");
        assert!(
            e.to_string().starts_with(&format!("{}: ", path.display())),
            "{e}"
        );
    }

    #[test]
    fn invalid_utf8_is_located() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.yaml");
        std::fs::write(&path, b"name: p\nseed: \xff\n").unwrap();
        let e = load_yaml::<Pipe>(&path).unwrap_err();
        assert_eq!((e.line, e.column), (2, 7), "{e}");
        assert!(e.msg.contains("UTF-8"), "{e}");
    }

    #[test]
    fn the_source_map_locates_every_level_of_a_nested_grid() {
        let text = "name: p\nalgorithms:\n  - algo: pmdp\n    grid: {beta: [[0, 0.1]]}\n";
        let node = yaml::parse(text).unwrap();
        let map = SourceMap::from_node(Path::new("p.yaml"), text.to_string(), Some(&node));
        assert_eq!(map.locate("algorithms[0].grid"), (4, 11, 45));
        assert_eq!(map.locate("algorithms[0].grid.beta").0, 4);
        assert_eq!(map.locate("algorithms[0].grid.beta").1, 18);
        assert_eq!(map.locate("algorithms[0].grid.beta[0]").1, 19);
        assert_eq!(map.locate("algorithms[0].grid.beta[0][1]").1, 23);
        let e = map.error("algorithms[0].grid.beta", "pmdp: `beta` wants a number");
        assert_eq!((e.line, e.column), (4, 18), "{e}");
        assert_eq!(&text[e.offset..e.offset + e.len], "[[0, 0.1]]");
        let e = map.key_error("algorithms[0].grid.beta", "x");
        assert_eq!((e.line, e.column), (4, 12), "points at the key: {e}");
        // A path the file lacks falls back to its nearest ancestor.
        assert_eq!(map.locate("algorithms[0].grid.gamma").1, 11);
        assert_eq!(map.locate("nothing.here"), (1, 1, 0));
    }

    #[test]
    fn non_ascii_text_keeps_byte_offsets_and_character_columns() {
        let text = "name: é\nseed: ü\n";
        let e = pipe_err(text);
        assert_eq!((e.line, e.column), (2, 7), "{e}");
        assert_eq!(&e.source_text[e.offset..e.offset + e.len], "ü");
    }

    #[test]
    fn unsupported_tags_and_complex_keys_are_refused() {
        let e = pipe_err("name: !custom p\n");
        assert!(e.msg.contains("unsupported tag"), "{e}");
        let e = pipe_err("? [a]\n: 1\n");
        assert!(e.msg.contains("mapping key"), "{e}");
        let (p, _) = pipe(&PIPE.replace("seed: 3", "seed: !!int 3")).unwrap();
        assert_eq!(p.seed, 3);
    }

    #[test]
    fn diagnostics_label_the_span() {
        use miette::Diagnostic;
        let e = pipe_err(&PIPE.replace("seed: 3", "seed: lots"));
        let labels: Vec<_> = e.labels().unwrap().collect();
        assert_eq!(labels.len(), 1);
        assert_eq!((labels[0].offset(), labels[0].len()), (14, 4));
        assert!(e.source_code().is_some());
        let unread = SpecError::unlocated(Path::new("x.yaml"), "cannot read");
        assert!(unread.source_code().is_none());
        assert_eq!(unread.to_string(), "x.yaml: cannot read");
    }

    #[test]
    fn from_str_uses_the_same_rules() {
        assert_eq!(from_str::<u32>("7").unwrap(), 7);
        assert!(from_str::<std::collections::BTreeMap<String, u32>>("a: 1\na: 2\n").is_err());
    }
}
