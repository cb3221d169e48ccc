//! Loading pipeline files with errors that point into the YAML.
//!
//! Domain crates define their own schema types (with `deny_unknown_fields`) and call
//! [`load_yaml`]. Serde errors come back with the file, line, column and field path;
//! semantic checks made afterwards call [`SourceMap::error`] with a field path such as
//! `algorithms[1].grid.epochs` and get the same located [`SpecError`].

mod locate;
mod spec_error;

pub use locate::SourceMap;
pub use spec_error::SpecError;

use std::path::Path;

use serde::de::DeserializeOwned;

/// Reads and parses a YAML file into `T`, returning the value and a [`SourceMap`] for
/// locating later semantic errors.
pub fn load_yaml<T: DeserializeOwned>(path: &Path) -> Result<(T, SourceMap), SpecError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| SpecError::unlocated(path, format!("cannot read: {e}")))?;
    parse_yaml(path, text)
}

/// Parses YAML text (named `path` in messages) into `T`.
pub fn parse_yaml<T: DeserializeOwned>(
    path: &Path,
    text: String,
) -> Result<(T, SourceMap), SpecError> {
    let map = SourceMap::new(path, text);
    let de = serde_norway::Deserializer::from_str(map.text());
    match serde_path_to_error::deserialize::<_, T>(de) {
        Ok(v) => Ok((v, map)),
        Err(e) => {
            let field = e.path().to_string();
            let inner = e.inner();
            let mut msg = inner.to_string();
            // serde_norway appends " at line L column C"; the location is reported separately.
            if let Some(i) = msg.find(" at line ") {
                msg.truncate(i);
            }
            let field = if field == "." { String::new() } else { field };
            if let Some(rest) = msg.strip_prefix(&format!("{field}: ")) {
                msg = rest.to_string(); // serde_norway repeats the path the error already names
            }
            Err(match inner.location() {
                // A custom error raised by a type's own `Deserialize` comes back at 1:1;
                // the field path locates it better.
                Some(loc) if !(field.len() > 0 && loc.line() == 1 && loc.column() == 1) => {
                    map.error_at(&field, loc.line(), loc.column(), msg)
                }
                _ => map.error(&field, msg),
            })
        }
    }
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
}
