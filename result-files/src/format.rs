//! How a number is written in a result file: Rust's `{}` (the shortest text that reads back
//! as the same `f64`, `1` rather than `1.0`) when finite, an empty cell otherwise.

use std::fmt;

use serde::de::{self, Deserializer, Visitor};
use serde::{Deserialize, Serialize, Serializer};

/// A number's cell: `{v}` when finite, empty otherwise.
pub(crate) fn num<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
    if v.is_finite() {
        s.collect_str(v)
    } else {
        s.serialize_str("")
    }
}

/// An optional number's cell: empty for `None`, else as [`num`].
pub(crate) fn opt_num<S: Serializer>(v: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
    match v {
        Some(v) => num(v, s),
        None => s.serialize_str(""),
    }
}

/// `{v}` when finite, empty otherwise.
fn text(v: Option<f64>) -> String {
    match v {
        Some(v) if v.is_finite() => format!("{v}"),
        _ => String::new(),
    }
}

fn parse(cell: &str) -> Result<Option<f64>, String> {
    if cell.is_empty() {
        return Ok(None);
    }
    cell.parse()
        .map(Some)
        .map_err(|_| format!("`{cell}` is not a number"))
}

/// Numbers in one cell, separated by spaces, each as [`num`] writes it (a missing one is
/// an empty item). A list of one missing number reads back as the empty list.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct NumList(pub Vec<Option<f64>>);

impl Serialize for NumList {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let items: Vec<String> = self.0.iter().map(|v| text(*v)).collect();
        s.serialize_str(&items.join(" "))
    }
}

impl<'de> Deserialize<'de> for NumList {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_str(CellVisitor(|cell: &str| {
            if cell.is_empty() {
                return Ok(NumList(Vec::new()));
            }
            cell.split(' ')
                .map(parse)
                .collect::<Result<_, _>>()
                .map(NumList)
        }))
    }
}

/// Cross-validation means in one cell: `folds:mean` per fold count, separated by spaces
/// (`5:0.25 10:0.3`), the mean as [`num`] writes it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CvMeans(pub Vec<(usize, Option<f64>)>);

impl Serialize for CvMeans {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let items: Vec<String> = self
            .0
            .iter()
            .map(|(m, v)| format!("{m}:{}", text(*v)))
            .collect();
        s.serialize_str(&items.join(" "))
    }
}

impl<'de> Deserialize<'de> for CvMeans {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_str(CellVisitor(|cell: &str| {
            cell.split_whitespace()
                .map(|item| {
                    let (m, v) = item
                        .split_once(':')
                        .ok_or_else(|| format!("`{item}` is not `folds:mean`"))?;
                    let m = m
                        .parse()
                        .map_err(|_| format!("`{m}` is not a number of folds"))?;
                    Ok((m, parse(v)?))
                })
                .collect::<Result<_, String>>()
                .map(CvMeans)
        }))
    }
}

/// Reads one cell's text with `f`.
struct CellVisitor<F>(F);

impl<T, F: FnOnce(&str) -> Result<T, String>> Visitor<'_> for CellVisitor<F> {
    type Value = T;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("a cell of numbers")
    }

    fn visit_str<E: de::Error>(self, v: &str) -> Result<T, E> {
        (self.0)(v).map_err(E::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_are_written_as_display_and_blank_when_not_finite() {
        assert_eq!(text(Some(1.0)), "1");
        assert_eq!(text(Some(0.1 + 0.2)), "0.30000000000000004");
        assert_eq!(text(Some(1e-20)), "0.00000000000000000001");
        assert_eq!(text(Some(f64::NAN)), "");
        assert_eq!(text(Some(f64::INFINITY)), "");
        assert_eq!(text(None), "");
    }
}
